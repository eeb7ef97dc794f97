"""Work matplotlib does while drawing a figure that changes no pixel, left out for one draw.

Used by the caching Agg canvas of :func:`sim.util.png_bytes` around each ``draw``; every change is
undone afterwards, so the figure is the caller's again (a figure redrawn with new data, as
:class:`sim.stages.figures.StatesFigure`, is wrapped anew each time).  Pixel-identical to plain Agg
(tested on figures built for it and on every figure of a run).

- **Ticks outside the view.**  An axis' locator returns locations beyond the view limits too
  (``MaxNLocator`` one step on each side, ``LogLocator`` a decade or more); matplotlib makes,
  positions and labels a tick artist for each (three lines and two texts) and then draws only those
  inside the view.  The locator is wrapped so that it returns the drawn ones only, with matplotlib's
  own test (``_interval_contains_close`` in the axis' transformed coordinates): about 40 % of a
  run's tick artists, ~6 % of its figures' CPU.  The tick labels' formatter then sees only those
  locations; its choice of digits, offset and exponent was the same for every figure of a run
  (the tests compare the pixels).
- **Legends placed twice.**  A ``loc="best"`` legend searches for its place once when its extent
  is measured and again when it is drawn, in the same draw with the same data; the second search
  returns the first one's result.
- **Legend boxes measured again and again.**  The packers of a legend (its columns, rows and text
  areas) compute their sizes from their children's on every extent query and draw, ~3 times per
  draw at each level; within one draw the sizes cannot change, so each box's first answer is kept.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

__all__ = ["lighter_draw"]


def _in_view_locator(inner, axis, contains):
    """``inner`` (a matplotlib Locator) returning only the locations inside ``axis``' view."""
    from matplotlib import ticker

    class InView(ticker.Locator):
        def __call__(self):
            locs = np.asarray(inner())
            lo, hi = axis.get_view_interval()
            tr = axis.get_transform()
            interval = tr.transform([min(lo, hi), max(lo, hi)])
            keep = np.zeros(len(locs), bool)
            for k, loc in enumerate(locs):
                try:
                    keep[k] = bool(contains(interval, tr.transform(loc)))
                except AssertionError:          # as matplotlib: a location the scale cannot map
                    pass
            return locs[keep]

        # the rest of the Locator API is the wrapped locator's own (Locator's defaults would
        # differ, e.g. LogLocator's limits of a flat or non-positive line); other attributes too
        def tick_values(self, vmin, vmax):
            return inner.tick_values(vmin, vmax)

        def nonsingular(self, v0, v1):
            return inner.nonsingular(v0, v1)

        def view_limits(self, vmin, vmax):
            return inner.view_limits(vmin, vmax)

        def set_params(self, **kwargs):
            return inner.set_params(**kwargs)

        def raise_if_exceeds(self, locs):
            return inner.raise_if_exceeds(locs)

        def __getattr__(self, name):
            return getattr(inner, name)

    out = InView()
    out.axis = axis
    return out


def _memo_for_draw(func):
    """``func`` remembered for the draw, by its arguments: numbers by value, anything else (the
    renderer) by identity."""
    seen: dict = {}

    def call(*args):
        key = tuple(a if isinstance(a, (int, float)) else id(a) for a in args)
        if key not in seen:
            seen[key] = func(*args)
        return seen[key]
    return call


def _memo_boxes(box, undo) -> None:
    """Remember, for the draw, the size computations of ``box`` and of the offset boxes under it."""
    from matplotlib.offsetbox import OffsetBox

    stack = [box]
    while stack:
        node = stack.pop()
        if not isinstance(node, OffsetBox):
            continue
        for name in ("_get_bbox_and_child_offsets", "get_bbox"):
            if getattr(type(node), name) is not getattr(OffsetBox, name) and name not in vars(node):
                setattr(node, name, _memo_for_draw(getattr(node, name)))
                undo.append((node, "method", name))
        stack.extend(node.get_children())


@contextmanager
def lighter_draw(fig):
    """Within the block, ``fig``'s axes create tick artists for the drawn ticks only, its
    ``loc="best"`` legends search for their place once and its legend boxes compute their sizes
    once (see the module docstring).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure about to be drawn; its locators, legend offsets and box methods are restored on exit.
    """
    from matplotlib import ticker
    from matplotlib import transforms

    contains = getattr(transforms, "_interval_contains_close", None)
    undo = []
    try:
        for ax in fig.get_axes():
            for axis in ax._axis_map.values() if hasattr(ax, "_axis_map") else (ax.xaxis, ax.yaxis):
                for group in (axis.major, axis.minor):
                    loc = group.locator
                    if contains is None or isinstance(loc, ticker.NullLocator):
                        continue
                    group.locator = _in_view_locator(loc, axis, contains)
                    undo.append((group, "locator", loc))
        legends = list(fig.legends) + [ax.legend_ for ax in fig.get_axes() if ax.legend_ is not None]
        for leg in legends:
            box = getattr(leg, "_legend_box", None)
            if getattr(leg, "_loc", None) == 0 and box is not None and hasattr(leg, "_findoffset"):
                box.set_offset(_memo_for_draw(leg._findoffset))
                undo.append((box, "offset", leg._findoffset))
            if box is not None:
                _memo_boxes(box, undo)
        yield
    finally:
        for obj, what, old in reversed(undo):
            if what == "locator":
                obj.locator = old
            elif what == "method":
                delattr(obj, old)
            else:
                obj.set_offset(old)
