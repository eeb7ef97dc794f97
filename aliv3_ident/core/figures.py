"""One figure factory for every identification and report figure (no pyplot global state)."""

from __future__ import annotations

__all__ = ["new_figure", "STYLE"]

#: matplotlib rc settings of every figure the identification stages draw
STYLE = {"axes.grid": True, "grid.alpha": 0.3, "font.size": 9, "legend.fontsize": 8,
         "axes.titlesize": 10, "figure.dpi": 110}


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize=(6.4, 4.0), **subplot_kw):
    """A matplotlib ``Figure`` and its axes, built without pyplot.

    Parameters
    ----------
    nrows, ncols : int
        Grid of axes, as ``plt.subplots``.
    figsize : (float, float)
        Size in inches (the runner saves at 110 dpi).

    Returns
    -------
    (Figure, Axes or array of Axes)
    """
    import matplotlib
    from matplotlib.figure import Figure

    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=figsize, layout="constrained")
        axes = fig.subplots(nrows, ncols, squeeze=True, **subplot_kw)
    return fig, axes
