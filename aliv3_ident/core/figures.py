"""The identification figures' factory (the simulator's, :func:`sim.util.new_figure`, with wider
default margins) and the plain-text labels of log axes (no pyplot global state)."""

from __future__ import annotations

import copy
import re

__all__ = ["new_figure", "light_log_ticks", "plain_log_label", "INCHES"]

#: fixed margins [in] of :func:`new_figure` ``inches`` for the identification figures: y tick labels
#: of up to ~8 characters and a y label on the left, x tick labels and label below, one title line
#: above (a little wider than the simulator's defaults, ``sim.util.INCHES``)
INCHES = {"left": 0.85, "right": 0.15, "bottom": 0.5, "top": 0.32, "wgap": 0.8, "hgap": 0.5}


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize=(6.4, 4.0), margins=None, inches=None, **subplot_kw):
    """A matplotlib ``Figure`` and its axes, built without pyplot: :func:`sim.util.new_figure` (one
    style, tick density and margin rule for every figure of a run) with the margin defaults
    :data:`INCHES`.  Imported when called, so that importing this module loads no numpy.

    Parameters
    ----------
    nrows, ncols : int
        Grid of axes, as ``plt.subplots``.
    figsize : (float, float)
        Size in inches (the runner saves at 110 dpi).
    margins : dict, optional
        Fixed ``Figure.subplots_adjust`` fractions (left, right, bottom, top, wspace, hspace)
        instead of matplotlib's constrained layout.
    inches : dict, optional
        The same as margins in inches (``{}`` for the defaults :data:`INCHES`).

    Returns
    -------
    (Figure, Axes or array of Axes)
    """
    from sim.util import new_figure as _new_figure

    return _new_figure(nrows, ncols, figsize=figsize, margins=margins,
                       inches=None if inches is None else {**INCHES, **inches}, **subplot_kw)


_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def plain_log_label(label: str) -> str:
    """A log-axis tick label of matplotlib's ``LogFormatterSciNotation`` (mathtext, e.g.
    ``$\\mathdefault{2\\times10^{-3}}$``) as plain text with Unicode superscripts (``2×10⁻³``).

    Parameters
    ----------
    label : str
        The formatter's label ('' stays '').
    """
    m = re.fullmatch(r"\$\\mathdefault\{(?:([^{}]*?)\\times)?10\^\{([^{}]*)\}\}\$", label)
    if not m:
        return label
    mant, exp = m.groups()
    return (f"{mant}×" if mant else "") + "10" + exp.replace("\\minus", "-").replace("−", "-").translate(_SUPERSCRIPT)


def _plain_formatter(base):
    """``base`` (a LogFormatterSciNotation) whose labels are :func:`plain_log_label` text."""
    from matplotlib import ticker

    if not isinstance(base, ticker.LogFormatterSciNotation):
        return base

    class Plain(type(base)):
        def __call__(self, x, pos=None):
            return plain_log_label(super().__call__(x, pos))

    f = copy.copy(base)     # the same settings (base, label thresholds), plain labels
    f.__class__ = Plain
    return f


def light_log_ticks(ax) -> None:
    """Minor ticks of the log axes of ``ax`` at 2 and 5 per decade only, labels in plain text.

    Matplotlib's default (eight per decade) creates ~7x more tick artists, which makes a log-log
    figure about twice as slow to draw.  The default minor formatter is kept, so an axis spanning
    less than about a decade still labels its minor ticks.  The labels are written ``10⁻³`` with
    Unicode superscripts instead of mathtext (its parser was ~20 % of drawing a noise figure).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes (linear axes are left alone).
    """
    from matplotlib import ticker

    for axis in (ax.xaxis, ax.yaxis):
        if axis.get_scale() == "log":
            axis.set_minor_locator(ticker.LogLocator(subs=(2.0, 5.0)))
            axis.set_major_formatter(_plain_formatter(axis.get_major_formatter()))
            axis.set_minor_formatter(_plain_formatter(axis.get_minor_formatter()))
