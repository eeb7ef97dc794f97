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

        def __getattr__(self, name):            # nonsingular, view_limits, tick_values, ...
            return getattr(inner, name)

    out = InView()
    out.axis = axis
    return out


def _memo_offset(find):
    """``find(width, height, xdescent, ydescent, renderer)`` remembered for the draw."""
    seen: dict = {}

    def offset(width, height, xdescent, ydescent, renderer):
        key = (width, height, xdescent, ydescent, id(renderer))
        if key not in seen:
            seen[key] = find(width, height, xdescent, ydescent, renderer)
        return seen[key]
    return offset


@contextmanager
def lighter_draw(fig):
    """Within the block, ``fig``'s axes create tick artists for the drawn ticks only and its
    ``loc="best"`` legends search for their place once (see the module docstring).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure about to be drawn; its locators and legend offsets are restored on exit.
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
                box.set_offset(_memo_offset(leg._findoffset))
                undo.append((box, "offset", leg._findoffset))
        yield
    finally:
        for obj, what, old in reversed(undo):
            if what == "locator":
                obj.locator = old
            else:
                obj.set_offset(old)
