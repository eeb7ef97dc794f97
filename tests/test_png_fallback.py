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


def test_a_failing_caching_canvas_gives_the_plain_canvas_png(monkeypatch):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    plain = _fig()
    FigureCanvasAgg(plain)
    plain.set_dpi(util.PNG_DPI)
    import io

    buf = io.BytesIO()
    plain.canvas.print_png(buf, pil_kwargs={"compress_level": util.PNG_COMPRESS_LEVEL})

    class Broken(FigureCanvasAgg):
        def print_png(self, *a, **k):
            raise AttributeError("an internal matplotlib changed")

    monkeypatch.setattr(util, "_TEXT_CANVAS", None)
    monkeypatch.setattr(util, "_text_canvas", lambda: Broken)
    out = util.png_bytes(_fig())
    assert out == buf.getvalue()
    assert util._TEXT_CANVAS is FigureCanvasAgg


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
        fig.canvas.print_png(buf, pil_kwargs={"compress_level": util.PNG_COMPRESS_LEVEL})
        return buf.getvalue()

    monkeypatch.setattr(util, "_TEXT_CANVAS", None)           # caches start empty
    shifts = [0.0, 0.013, 0.37, 0.5, 0.013, 1.0 / 64, 0.0]     # repeats: drawn from the caches
    cached = [util.png_bytes(_text_heavy_figure(s)) for s in shifts]
    assert util._TEXT_CANVAS is not FigureCanvasAgg           # the caching canvas drew them
    for s, png in zip(shifts, cached):
        a, b = (np.asarray(Image.open(io.BytesIO(x)).convert("RGBA")) for x in (png, plain_png(_text_heavy_figure(s))))
        assert a.shape == b.shape and np.array_equal(a, b), f"phase {s}: pixels differ from plain Agg"
    assert cached[0] != cached[2]                             # the figures do differ
