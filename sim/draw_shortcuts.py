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
  returns the first one's result when the box it is placed in and the view are those of the first
  (a layout engine moves the axes between the two: then it searches again).
- **Ticks updated again and again.**  An axis computes its ticks (locations, labels, which to
  draw) and its tick labels' extents when it is drawn, when the layout measures it and once more
  for each axis it shares its labels' position with (a figure of six stacked subplots: up to six
  times per draw).  Within one draw, for the same view and data limits and the same axes box, the
  answer is the same: it is computed once per such state (a third of the updates of a run).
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


def _memo_for_draw(func, state=None):
    """``func`` remembered for the draw, by its arguments: numbers by value, anything else (the
    renderer, a list of ticks) by identity, kept alive with the answer so that no other object
    takes its id; with ``state`` by ``state()`` too (what else the answer depends on)."""
    seen: dict = {}

    def call(*args):
        key = tuple(a if isinstance(a, (int, float)) else id(a) for a in args)
        if state is not None:
            key += tuple(state())
        if key not in seen:
            seen[key] = (args, func(*args))
        return seen[key][1]
    return call


def _legend_state(leg):
    """What a ``loc="best"`` legend's place depends on besides its size: the box it is placed in
    and, in an axes, the view limits (where the data it avoids lie) [px, data units]."""
    parent = getattr(leg, "parent", None)
    view = tuple(parent.viewLim.bounds) if hasattr(parent, "viewLim") else ()
    return (*leg.get_bbox_to_anchor().bounds, *view)


def _tick_state(axis):
    """What an axis' ticks depend on within one draw: its view and data limits and its axes' box [px]."""
    return (*axis.get_view_interval(), *axis.get_data_interval(), *axis.axes.bbox.bounds)


def _memo_ticks(axis, undo) -> None:
    """Remember, for the draw, ``axis``' tick update and tick label extents per :func:`_tick_state`."""
    for name in ("_update_ticks", "_get_ticklabel_bboxes"):
        setattr(axis, name, _memo_for_draw(getattr(axis, name), lambda: _tick_state(axis)))
        undo.append((axis, "method", name))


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
    """Within the block, ``fig``'s axes create tick artists for the drawn ticks only and update
    them once per state, its ``loc="best"`` legends search for their place once and its legend
    boxes compute their sizes once (see the module docstring).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure about to be drawn; its locators, axis and box methods and legend offsets are
        restored on exit.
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
                if "_update_ticks" not in vars(axis):
                    _memo_ticks(axis, undo)
        legends = list(fig.legends) + [ax.legend_ for ax in fig.get_axes() if ax.legend_ is not None]
        for leg in legends:
            box = getattr(leg, "_legend_box", None)
            if getattr(leg, "_loc", None) == 0 and box is not None and hasattr(leg, "_findoffset"):
                box.set_offset(_memo_for_draw(leg._findoffset, lambda leg=leg: _legend_state(leg)))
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
