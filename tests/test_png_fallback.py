"""png_bytes falls back to matplotlib's plain Agg canvas when the text-caching canvas fails."""
import matplotlib

matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402

from sim import util  # noqa: E402


def _fig():
    fig = Figure()
    ax = fig.add_subplot()
    ax.plot([1, 2, 3])
    ax.set_title("a title")
    return fig


def _pixels(png: bytes):
    import io

    import numpy as np
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))


def test_a_failing_caching_canvas_gives_the_plain_canvas_png(monkeypatch):
    import io

    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    plain = _fig()
    FigureCanvasAgg(plain)
    plain.set_dpi(util.PNG_DPI)
    buf = io.BytesIO()
    plain.canvas.print_png(buf)

    class Broken(FigureCanvasAgg):
        def draw(self, *a, **k):
            raise AttributeError("an internal matplotlib changed")

    monkeypatch.setattr(util, "_TEXT_CANVAS", None)
    monkeypatch.setattr(util, "_text_canvas", lambda: Broken)
    out = util.png_bytes(_fig())
    assert np.array_equal(_pixels(out), _pixels(buf.getvalue()))
    assert util._TEXT_CANVAS is FigureCanvasAgg


def test_encode_png_is_lossless_with_matplotlibs_metadata():
    """The hand-written encoder: the decoded pixels are the buffer's (opaque: RGB, else RGBA), and
    the resolution and Software text are those matplotlib writes through Pillow."""
    import io

    import matplotlib
    import numpy as np
    from PIL import Image

    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (37, 53, 4), dtype=np.uint8)
    img[..., 3] = 255
    png = util.encode_png(img, 110)
    im = Image.open(io.BytesIO(png))
    assert im.mode == "RGB" and np.array_equal(np.asarray(im), img[..., :3])
    assert round(im.info["dpi"][0]) == 110 and im.info["Software"].startswith(f"Matplotlib version{matplotlib.__version__}")
    img[3, 5, 3] = 17                                          # one translucent pixel: RGBA
    png = util.encode_png(img, 72)
    Image.open(io.BytesIO(png)).verify()                       # chunk CRCs and structure
    im = Image.open(io.BytesIO(png))
    assert im.mode == "RGBA" and np.array_equal(np.asarray(im), img)


def _text_heavy_figure(shift: float):
    """Text at many 1/64-pixel phases (tick labels, a rotated label, a legend, repeated strings)."""
    import numpy as np

    fig = Figure(figsize=(5.3, 3.1))
    axs = fig.subplots(1, 2)
    for k, ax in enumerate(axs):
        x = np.linspace(0.0, 10.0 + shift + k, 50)
        ax.plot(x, np.sin(x) * (1 + shift), label="omega1")
        ax.plot(x, np.cos(x), label="omega2 [rad/s]")
        ax.set_ylabel("rotor speed [rad/s]")          # rotated 90 degrees
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
        for j in range(7):
            ax.text(0.05 + 0.13 * j + shift / 97.0, 0.1 + 0.11 * j, "Wg 0.5", transform=ax.transAxes,
                    rotation=17 * j, fontsize=6 + j)
    fig.suptitle(f"phase {shift:.4f}")
    return fig


def test_the_caching_canvas_draws_plain_aggs_pixels(monkeypatch):
    """Text metrics, layouts and glyph bitmaps remembered across figures change no pixel."""
    import io

    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    def plain_png(fig):
        FigureCanvasAgg(fig)
        fig.set_dpi(util.PNG_DPI)
        buf = io.BytesIO()
        fig.canvas.print_png(buf)
        return buf.getvalue()

    monkeypatch.setattr(util, "_TEXT_CANVAS", None)           # caches start empty
    shifts = [0.0, 0.013, 0.37, 0.5, 0.013, 1.0 / 64, 0.0]     # repeats: drawn from the caches
    cached = [util.png_bytes(_text_heavy_figure(s)) for s in shifts]
    assert util._TEXT_CANVAS is not FigureCanvasAgg           # the caching canvas drew them
    for s, png in zip(shifts, cached):
        a, b = (np.asarray(Image.open(io.BytesIO(x)).convert("RGBA")) for x in (png, plain_png(_text_heavy_figure(s))))
        assert a.shape == b.shape and np.array_equal(a, b), f"phase {s}: pixels differ from plain Agg"
    assert cached[0] != cached[2]                             # the figures do differ


def _ticky_figure(k: int):
    """Linear, log and symlog axes whose locators return locations outside the view, with
    ``loc="best"`` legends on the axes and a fixed one on the figure."""
    import numpy as np

    fig = Figure(figsize=(6.0, 3.6))
    axs = fig.subplots(2, 2)
    x = np.linspace(0.05, 9.7 + k, 80)
    axs[0, 0].plot(x, np.sin(x) * 0.37, label="sin")
    axs[0, 0].plot(x, np.cos(x) * 0.29, label="cos")
    axs[0, 1].loglog(x, 3e-4 * x ** 2.3 + 1e-5, label="power")
    axs[0, 1].set_xlim(0.07, 8.3)
    axs[1, 0].semilogy(x, np.exp(-x) + 1e-6, label="decay")
    axs[1, 0].axhline(2e-3, ls=":", label="floor")
    axs[1, 1].plot(x, 1e5 * (x - 3), label="large")          # offset / exponent of the formatter
    axs[1, 1].set_yscale("symlog", linthresh=1e4)
    axs[1, 1].set_xlim(0.3, 9.1)
    if k == 1:                        # degenerate limits: the locators' own nonsingular() decides them
        axs[0, 1].cla()
        axs[0, 1].loglog(x, np.full_like(x, 3e-3), label="flat")
        axs[1, 0].cla()
        axs[1, 0].semilogy(x, np.where(x < 2, 0.0, x), label="zeros")
        axs[0, 0].plot(x, np.full_like(x, 2.5), label="flat linear")
    if k == 2:                        # a twin axis and a colorbar (its own locator) drawn under the shortcuts
        axs[0, 0].twinx().plot(x, 40 * x, color="k")
        sc = axs[1, 1].scatter(x, 1e5 * (x - 3), c=x, s=4)
        fig.colorbar(sc, ax=axs[1, 1])
    if k == 3:                        # stacked axes sharing x, labels aligned, a layout engine: each
        fig = Figure(figsize=(5.0, 6.0), layout="constrained")     # axis' ticks asked for by its siblings
        axs = fig.subplots(4, 1, sharex=True)
        for i, ax in enumerate(axs):
            ax.plot(x, (10.0 ** (2 * i)) * np.sin(x * (i + 1)), label=f"state {i}")
            ax.set_ylabel(f"x{i} [unit]")
        axs[-1].set_xlabel("t [s]")
        fig.align_ylabels(axs)
        axs = np.asarray(axs).reshape(2, 2)
    for ax in axs.flat:
        ax.legend(loc="best")
    fig.legend(["one"], loc="upper center")                    # not "best": left alone
    return fig


def test_lighter_draw_changes_no_pixel_and_makes_fewer_tick_artists(monkeypatch):
    """Ticks out of view left out and updated once per state, one search per 'best' legend and
    legend sizes kept for the draw: plain Agg's pixels, fewer tick artists, and the figure's
    locators, axis methods, legend offsets and box methods are its own again after the draw."""
    import io

    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    monkeypatch.setattr(util, "_TEXT_CANVAS", None)
    for k in range(4):
        plain = _ticky_figure(k)
        FigureCanvasAgg(plain)
        plain.set_dpi(util.PNG_DPI)
        buf = io.BytesIO()
        plain.canvas.print_png(buf)
        ours = _ticky_figure(k)
        locators = [(a.major.locator, a.minor.locator) for ax in ours.axes for a in (ax.xaxis, ax.yaxis)]
        offsets = [ax.legend_._legend_box._offset for ax in ours.axes if ax.legend_ is not None]
        png = util.png_bytes(ours)
        a, b = (np.asarray(Image.open(io.BytesIO(x)).convert("RGBA")) for x in (png, buf.getvalue()))
        assert a.shape == b.shape and np.array_equal(a, b), f"figure {k}: pixels differ from plain Agg"
        n_plain = sum(len(a.majorTicks) + len(a.minorTicks) for ax in plain.axes for a in (ax.xaxis, ax.yaxis))
        n_ours = sum(len(a.majorTicks) + len(a.minorTicks) for ax in ours.axes for a in (ax.xaxis, ax.yaxis))
        assert n_ours < 0.9 * n_plain, (n_ours, n_plain)
        assert locators == [(a.major.locator, a.minor.locator) for ax in ours.axes for a in (ax.xaxis, ax.yaxis)]
        assert offsets == [ax.legend_._legend_box._offset for ax in ours.axes if ax.legend_ is not None]
        assert not any({"_update_ticks", "_get_ticklabel_bboxes"} & set(vars(a))
                       for ax in ours.axes for a in (ax.xaxis, ax.yaxis))      # the axes' own methods again
        boxes = [ax.legend_._legend_box for ax in ours.axes if ax.legend_ is not None]
        while boxes:                                             # no remembered size left behind
            box = boxes.pop()
            assert not {"get_bbox", "_get_bbox_and_child_offsets"} & set(vars(box)), type(box)
            boxes.extend(c for c in box.get_children() if hasattr(c, "get_children") and hasattr(c, "get_bbox"))
        assert util.png_bytes(ours) == png                       # drawn again: the same PNG
