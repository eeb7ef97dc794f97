"""Small helpers shared by the simulator modules: JSON conversion, checks, figures, dotted lookups.

The simulator never imports aliv3_ident (it must run from a parameter file alone), so it keeps
its own copy of the JSON, check and lookup helpers; the figure factory and :func:`png_bytes` here
are the only ones (the identification figures and the runner use them too).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

__all__ = ["jsonable", "check", "new_figure", "inch_margins", "png_bytes", "encode_png", "INCHES", "PNG_DPI",
           "get_path", "STYLE", "wilson_interval"]

#: resolution of every saved figure [dots per inch]
PNG_DPI = 110
#: zlib level of the PNG files (:func:`encode_png`): on 11 of the run's figures level 1 encodes 1.6x
#: faster than the default 6 for files 8 % larger
PNG_COMPRESS_LEVEL = 1

#: bins of the linear axes' tick locators (``MaxNLocator(nbins=...)``: about 5 ticks)
TICK_BINS = 4
#: matplotlib rc settings applied to every simulator figure (no pyplot global state is touched)
STYLE = {"axes.grid": True, "grid.alpha": 0.3, "font.size": 9, "legend.fontsize": 8,
         "axes.titlesize": 10, "axes.titley": 1.0, "figure.dpi": 110}


def jsonable(v: Any) -> Any:
    """Convert numpy scalars/arrays (and complex numbers) to plain JSON values; NaN/inf -> None.

    Parameters
    ----------
    v : Any
        Value; mappings and sequences are converted recursively, complex -> [real, imag].
    """
    if isinstance(v, Mapping):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (complex, np.complexfloating)):
        return [float(v.real), float(v.imag)]
    return v


def check(name: str, ours, thesis, unit: str, status: str, reason: str = "") -> dict:
    """One comparison as a plain dict (the runner turns it into its ``Check``).

    ``thesis`` holds only a value printed in the thesis (or None); ``status`` is 'matches',
    'differs', 'warning' or 'info'; ``reason`` explains a difference or the basis of the tolerance.

    Parameters
    ----------
    name : str
        What is compared.
    ours, thesis : Any
        Our value and the thesis's printed one (None if not printed), in ``unit``.
    unit : str
        Unit of both values.
    status : str
        'matches', 'differs', 'warning' or 'info'.
    reason : str
        Explanation.
    """
    return {"name": name, "ours": jsonable(ours), "thesis": jsonable(thesis), "unit": unit,
            "status": status, "reason": reason}


#: fixed margins [in] of :func:`new_figure` ``inches``: y tick labels of up to ~7 characters and a
#: y label on the left, x tick labels and label below, one title line above
INCHES = {"left": 0.8, "right": 0.12, "bottom": 0.5, "top": 0.32, "wgap": 0.75, "hgap": 0.5}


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
    """A matplotlib ``Figure`` and its axes, built without pyplot (safe in threads and workers).

    Returns ``(fig, axes)`` like ``plt.subplots``; the caller hands ``fig`` to the runner, which
    saves it as PNG.

    Parameters
    ----------
    nrows, ncols : int
        Grid of axes (``squeeze=True``: a single axes object for 1 x 1).
    figsize : (float, float)
        Figure size in inches.
    margins : dict, optional
        Fixed ``Figure.subplots_adjust`` fractions (left, right, bottom, top, wspace, hspace)
        instead of matplotlib's constrained layout, which costs a second drawing pass (~30 % of
        the saving time): for the multi-panel figures drawn many times per run.
    inches : dict, optional
        The same as margins in inches (:func:`inch_margins`; ``{}`` for the defaults :data:`INCHES`).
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


def get_path(tree: Mapping, dotted: str, default: Any = KeyError) -> Any:
    """The node at a dotted key (``motors.1.line.slope``); ``default`` when missing, else KeyError.

    Parameters
    ----------
    tree : Mapping
        Nested mappings and lists (a digit part indexes a list).
    dotted : str
        The key ('' gives ``tree``).
    default : Any
        Returned when the key is missing; if left as ``KeyError``, KeyError names the missing prefix.
    """
    node: Any = tree
    parts = dotted.split(".") if dotted else []
    for i, part in enumerate(parts):
        if isinstance(node, Mapping) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            if default is KeyError:
                raise KeyError(".".join(parts[: i + 1]))
            return default
    return node


#: most entries of each of :func:`_text_canvas`'s process-wide caches (text metrics, glyph layouts);
#: a run of the default campaign holds ~2000 distinct strings
TEXT_CACHE_MAX = 20000


def _text_canvas():
    """The Agg canvas class of :func:`png_bytes`: ``FigureCanvasAgg`` whose renderer remembers, for
    the whole process, the size and the glyph layout of every plain-text string it has drawn, and
    every glyph bitmap it has rendered (by the position's fraction of a pixel), and which draws
    under :func:`sim.draw_shortcuts.lighter_draw` (no tick artists out of view, one search per
    ``loc="best"`` legend).

    Matplotlib caches text metrics per renderer, i.e. per figure, so every figure of a run measured
    and shaped its tick labels, legend entries and titles again (~10 % of the figures' CPU).  Both
    are functions of the string, the font files, the size [pt], the dpi and the hinting only, so the
    pixels are unchanged.  Mathtext is not cached.  The layout cache needs matplotlib >= 3.11 (whose
    Agg text drawing calls ``FT2Font._layout``); older versions get the metrics cache only.
    """
    global _TEXT_CANVAS
    if _TEXT_CANVAS is not None:
        return _TEXT_CANVAS
    from matplotlib import rcParams
    from matplotlib.backends import backend_agg
    from matplotlib.font_manager import fontManager, get_font
    from matplotlib.ft2font import FT2Font

    try:
        from matplotlib.ft2font import RenderMode
    except ImportError:         # older matplotlib: it has no glyph-by-glyph drawing to cache either
        RenderMode = None
    metrics: dict = {}
    layouts: dict = {}
    glyphs: dict = {}
    with_layout = hasattr(FT2Font, "_layout")
    with_glyphs = (with_layout and RenderMode is not None and hasattr(FT2Font, "_render_glyph")
                   and hasattr(FT2Font, "_set_transform"))

    def memo(cache: dict, key, make):
        """``cache[key]``, made by ``make()`` the first time."""
        hit = cache.get(key)
        if hit is None:
            if len(cache) >= TEXT_CACHE_MAX:
                cache.clear()
            hit = cache[key] = make()
        return hit

    class Font:
        """An ``FT2Font`` whose ``_layout`` results are remembered (any other attribute is the font's)."""

        __slots__ = ("font", "key")

        def __init__(self, font, key):
            self.font, self.key = font, key

        def __getattr__(self, name):
            return getattr(self.font, name)

        def _layout(self, s, flags, features=None, language=None):
            # per font object, kept in the entry: its glyph items point into that font (a font that
            # matplotlib's LRU let go and made again is another key, so no item outlives its font)
            return memo(layouts, (id(self.font), self.key, s, flags, features, language),
                        lambda: (self.font, self.font._layout(s, flags=flags, features=features,
                                                              language=language)))[1]

    class Renderer(backend_agg.RendererAgg):
        def _font_key(self, prop):
            files = fontManager._find_fonts_by_props(prop)
            return files, (tuple(files), prop.get_size_in_points(), self.dpi, backend_agg.get_hinting_flag())

        def _prepare_font(self, font_prop):
            font = super()._prepare_font(font_prop)
            return Font(font, self._font_key(font_prop)[1]) if with_layout else font

        def _get_font_height_metrics(self, prop):
            """(ascent, descent, line gap) [px] of the font of ``prop``, as ``Text._get_layout``
            computes them from the OS/2 or hhea table when the renderer does not say."""
            files, key = self._font_key(prop)

            def make():
                font = get_font(files)
                for table, gap, up, down in (("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"),
                                             ("hhea", "lineGap", "ascent", "descent")):
                    t = font.get_sfnt_table(table)
                    if t is not None:
                        scale = 1 / font.get_sfnt_table("head")["unitsPerEm"] * key[1] * self.dpi / 72  # as matplotlib
                        return t[up] * scale, -t[down] * scale, t[gap] * scale
                return None, None, None
            return memo(metrics, (key, None), make)

        def _draw_text_glyphs_and_boxes(self, gc, x, y, angle, items, boxes):
            """Agg's glyph-by-glyph text drawing, each glyph's bitmap remembered.

            Agg renders every glyph at its position to 1/64 pixel (``FT2Font._set_transform``);
            the bitmap depends on the font, size, dpi, glyph, angle and the position's fraction of
            a pixel only, and moves with the position's whole pixels: rendered once per fraction
            and drawn shifted, the pixels are Agg's (tested on every figure of a run).
            """
            boxes = list(boxes)
            if boxes or not with_glyphs:
                return super()._draw_text_glyphs_and_boxes(gc, x, y, angle, items, boxes)
            cos, sin = math.cos(math.radians(angle)), math.sin(math.radians(angle))
            flags = backend_agg.get_hinting_flag()
            hinting_factor = rcParams["text.hinting_factor"]
            aa = bool(gc.get_antialiased())
            height = self.height
            matrices: dict = {}
            for font, size, index, slant, extend, dx, dy in items:  # dy is upwards
                X = round(0x40 * (x + dx * cos - dy * sin))
                Y = round(0x40 * (height - y + dx * sin + dy * cos))           # FreeType's y is upwards
                key = (font.fname, getattr(font, "face_index", 0), hinting_factor, size,
                       self.dpi, index, slant, extend, angle, X & 63, Y & 63, flags, aa)
                hit = glyphs.get(key)
                if hit is None:
                    m = matrices.get((slant, extend))
                    if m is None:
                        m = matrices[slant, extend] = (0x10000 * np.array([[cos, -sin], [sin, cos]])
                                                       @ [[extend, extend * slant], [0, 1]]).round().astype(int)
                    font.set_size(size, self.dpi)
                    font._set_transform(m, [X & 63, Y & 63])
                    bitmap = font._render_glyph(index, flags, RenderMode.NORMAL if aa else RenderMode.MONO)
                    buffer = np.array(bitmap.buffer)
                    if not aa:
                        buffer *= 0xff
                    hit = memo(glyphs, key, lambda: (buffer, bitmap.left, bitmap.top))
                buffer, left, top = hit
                # draw_text_image's y is downwards & the bitmap's bottom side
                self._renderer.draw_text_image(buffer, left + (X >> 6),
                                               int(height) - (top + (Y >> 6)) + buffer.shape[0], 0, gc)

        def get_text_width_height_descent(self, s, prop, ismath):
            if ismath:
                return super().get_text_width_height_descent(s, prop, ismath)
            files, key = self._font_key(prop)

            def make():
                font = get_font(files)
                font.clear()
                font.set_size(key[1], self.dpi)
                font.set_text(s, 0.0, flags=key[3])
                w, h = font.get_width_height()      # [1/64 px]
                return w / 64.0, h / 64.0, font.get_descent() / 64.0
            return memo(metrics, (key, s), make)

    class Canvas(backend_agg.FigureCanvasAgg):
        def get_renderer(self):
            key = (*self.get_width_height(physical=True), self.figure.dpi)
            if self._lastKey != key:
                self.renderer = Renderer(*key)
                self._lastKey = key
            return self.renderer

        def draw(self):
            from sim.draw_shortcuts import lighter_draw

            with lighter_draw(self.figure):       # ticks out of view, legends placed twice: left out
                super().draw()

    _TEXT_CANVAS = Canvas
    return Canvas


#: the class :func:`_text_canvas` made (None: not yet; set back to None, the caches start empty)
_TEXT_CANVAS = None


def encode_png(rgba, dpi: float) -> bytes:
    """The PNG file [bytes] of an Agg buffer ``rgba`` (h, w, 4) uint8 at ``dpi`` [1/inch].

    Written here because Pillow's encoder spends most of its time choosing a prediction filter for
    every row (34 ms of a 1100 x 880 figure; 13 ms here): rows are stored unfiltered and deflated at
    :data:`PNG_COMPRESS_LEVEL`, as RGB when every pixel is opaque (smaller files than Pillow's RGBA
    for plots), RGBA otherwise.  Lossless: the decoded pixels are the buffer's (tested); the
    ``Software`` text and the resolution chunk are those matplotlib writes.

    Parameters
    ----------
    rgba : array_like (h, w, 4) of uint8
        The image, top row first.
    dpi : float
        Resolution, written as pixels per metre.
    """
    import zlib

    import matplotlib

    img = np.asarray(rgba, dtype=np.uint8)
    h, w = img.shape[:2]
    opaque = bool((img[..., 3] == 255).all())
    ch = 3 if opaque else 4
    rows = np.empty((h, 1 + w * ch), np.uint8)
    rows[:, 0] = 0                                           # filter type None
    rows[:, 1:] = (img[..., :3] if opaque else img).reshape(h, w * ch)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return len(data).to_bytes(4, "big") + kind + data + zlib.crc32(kind + data).to_bytes(4, "big")

    ppm = int(dpi / 0.0254 + 0.5).to_bytes(4, "big")
    software = f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/".encode("latin-1")
    return b"".join((b"\x89PNG\r\n\x1a\n",
                     chunk(b"IHDR", w.to_bytes(4, "big") + h.to_bytes(4, "big") + bytes((8, 2 if opaque else 6, 0, 0, 0))),
                     chunk(b"tEXt", b"Software\x00" + software),
                     chunk(b"pHYs", ppm + ppm + b"\x01"),
                     chunk(b"IDAT", zlib.compress(rows.tobytes(), PNG_COMPRESS_LEVEL)),
                     chunk(b"IEND", b"")))


def png_bytes(fig, *, release: bool = True) -> bytes:
    """The PNG file [bytes] of a matplotlib figure at :data:`PNG_DPI`.

    Drawn by the Agg canvas itself rather than ``Figure.savefig``: savefig draws a figure with a
    layout engine twice (a dry pass, then the real one); the canvas draws it once with the same
    layout (pixel-identical PNGs on every figure of a run, ~10 % less CPU).  A canvas the figure
    already has at that resolution is reused (with its text-metrics cache: a figure redrawn with
    new data, as :class:`sim.stages.figures.StatesFigure`, costs a third less); the canvas is
    :func:`_text_canvas`'s, whose text metrics and layouts outlive the figure.  The pixels are
    written by :func:`encode_png`.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    release : bool
        Close a pyplot-managed figure afterwards.
    """
    import sys

    global _TEXT_CANVAS
    canvas = _text_canvas()
    if not isinstance(fig.canvas, canvas) or fig.dpi != PNG_DPI:
        fig.set_dpi(PNG_DPI)
        canvas(fig)
    try:
        fig.canvas.draw()
    except Exception:  # noqa: BLE001 - the caching canvas leans on matplotlib internals: plain Agg from now on
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        _TEXT_CANVAS = FigureCanvasAgg
        FigureCanvasAgg(fig)
        fig.canvas.draw()
    out = encode_png(fig.canvas.buffer_rgba(), fig.dpi)
    plt = sys.modules.get("matplotlib.pyplot")
    if release and plt is not None:        # pyplot-managed figures are released through pyplot
        plt.close(fig)
    return out


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (default 95 %).

    Parameters
    ----------
    k, n : int
        Successes and trials.
    z : float
        Standard-normal quantile (1.959964 for 95 %).

    Returns
    -------
    (float, float)
        Lower and upper bounds [-]; (nan, nan) for n = 0.
    """
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    z2 = z * z
    den = 1.0 + z2 / n
    mid = (p + z2 / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))
