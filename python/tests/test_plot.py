"""Result.plot_3d: a matplotlib figure of the 3-D scene."""

import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")


def test_plot_3d_returns_a_figure_of_the_scene(result1, tmp_path):
    from matplotlib.figure import Figure

    fig = result1.plot_3d()
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.name == "3d"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    for name in result1.scenario.vehicle_names:
        assert any(label.startswith(name + " (T = ") for label in labels)
    texts = {t.get_text().strip() for t in ax.texts}
    for name in ["TH1", "TH2", "TH3", "NF1", "NF2", "NF3", "RD1", "RD2", "RD3", "T1", "T2"]:
        assert name in texts, name
    # one 3-D line per trajectory, its ground track, the AAR box edges
    assert len(ax.lines) >= 2 * len(result1.scenario.vehicle_names)
    out = tmp_path / "scene.png"
    fig.savefig(out, dpi=60)
    assert out.stat().st_size > 10_000


def test_plot_3d_draws_into_given_axes(result1):
    import matplotlib.pyplot as plt

    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    assert result1.plot_3d(ax=ax, n=51) is fig
