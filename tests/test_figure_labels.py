"""Log-axis tick labels as plain text: the same values matplotlib's mathtext labels show."""

import matplotlib

matplotlib.use("Agg")

from aliv3_ident.core.figures import light_log_ticks, new_figure, plain_log_label  # noqa: E402


def test_plain_log_label_converts_mathtext():
    assert plain_log_label(r"$\mathdefault{10^{-5}}$") == "10⁻⁵"
    assert plain_log_label(r"$\mathdefault{10^{0}}$") == "10⁰"
    assert plain_log_label(r"$\mathdefault{10^{12}}$") == "10¹²"
    assert plain_log_label(r"$\mathdefault{2\times10^{-3}}$") == "2×10⁻³"
    assert plain_log_label("") == ""
    assert plain_log_label("0.5") == "0.5"          # anything else passes through


def test_log_axes_label_their_decades_without_mathtext():
    fig, ax = new_figure()
    ax.loglog([1e-3, 1e1], [1e-5, 1e-1])
    light_log_ticks(ax)
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert "10⁻³" in labels and not any("$" in t for t in labels)
