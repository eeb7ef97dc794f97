"""One figure factory for every identification and report figure (no pyplot global state)."""

from __future__ import annotations

import copy
import re

__all__ = ["new_figure", "inch_margins", "light_log_ticks", "plain_log_label", "INCHES", "STYLE"]

#: bins of the linear axes' tick locators (``MaxNLocator(nbins=...)``: about 5 ticks)
TICK_BINS = 4
#: matplotlib rc settings of every figure the identification stages draw
STYLE = {"axes.grid": True, "grid.alpha": 0.3, "font.size": 9, "legend.fontsize": 8,
         "axes.titlesize": 10, "axes.titley": 1.0, "figure.dpi": 110}


#: fixed margins [in] of :func:`new_figure` ``inches``: y tick labels of up to ~8 characters and a
#: y label on the left, x tick labels and label below, one title line above
INCHES = {"left": 0.85, "right": 0.15, "bottom": 0.5, "top": 0.32, "wgap": 0.8, "hgap": 0.5}


def inch_margins(figsize, nrows: int = 1, ncols: int = 1, **inches) -> dict:
    """``Figure.subplots_adjust`` fractions of margins and gaps given in inches (defaults :data:`INCHES`).

    Parameters
    ----------
    figsize : (float, float)
        Figure size [in].
    nrows, ncols : int
        Grid of axes.
    **inches : float
        ``left``, ``right``, ``bottom``, ``top`` margins and ``wgap``/``hgap`` between axes [in].
    """
    m = {**INCHES, **inches}
    W, H = figsize
    aw = (W - m["left"] - m["right"] - m["wgap"] * (ncols - 1)) / ncols
    ah = (H - m["bottom"] - m["top"] - m["hgap"] * (nrows - 1)) / nrows
    return {"left": m["left"] / W, "right": 1 - m["right"] / W, "bottom": m["bottom"] / H,
            "top": 1 - m["top"] / H, "wspace": m["wgap"] / aw, "hspace": m["hgap"] / ah}


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize=(6.4, 4.0), margins=None, inches=None, **subplot_kw):
    """A matplotlib ``Figure`` and its axes, built without pyplot.

    Parameters
    ----------
    nrows, ncols : int
        Grid of axes, as ``plt.subplots``.
    figsize : (float, float)
        Size in inches (the runner saves at 110 dpi).
    margins : dict, optional
        Fixed ``Figure.subplots_adjust`` fractions (left, right, bottom, top, wspace, hspace)
        instead of matplotlib's constrained layout, which costs a second drawing pass (~30 % of
        the saving time): for the multi-panel figures drawn many times per run.
    inches : dict, optional
        The same as margins in inches (:func:`inch_margins`; ``{}`` for the defaults :data:`INCHES`).

    Returns
    -------
    (Figure, Axes or array of Axes)
    """
    import matplotlib
    from matplotlib.figure import Figure

    if inches is not None:
        margins = inch_margins(figsize, nrows, ncols, **inches)
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=figsize, layout=None if margins else "constrained")
        if margins:
            fig.subplots_adjust(**margins)
        axes = fig.subplots(nrows, ncols, squeeze=True, **subplot_kw)
    for ax in getattr(axes, "flat", [axes]):
        # 3 to 5 ticks per linear axis instead of matplotlib's up to 11: tick artists are most
        # of the drawing time (a 6-panel figure: 0.60 s -> 0.38 s); log axes get their own locator
        ax.locator_params(nbins=TICK_BINS, min_n_ticks=3)
    return fig, axes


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
