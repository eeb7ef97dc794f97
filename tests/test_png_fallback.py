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
