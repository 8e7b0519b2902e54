"""Marks a reader needs: CliffWalking's cliff and goal on the panels, heatmap numbers in a
colour that reads on their cell."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.quiver import Quiver

from centroid_gym.plotting import CLIFFWALKING_DIRECTIONS, PolicyPanel, contrast_text_color, draw_policy


def test_cliff_cells_are_dark_red_without_arrows_and_in_the_legend():
    fig = Figure(figsize=(4, 2), dpi=100)
    ax = fig.subplots()
    pi = np.zeros((8, 4))
    pi[:, 1] = 1.0  # "right" everywhere
    cliff = np.zeros(8, dtype=bool)
    cliff[5:7] = True  # bottom row, the two middle cells
    draw_policy(ax, pi, shape=(2, 4), cliff=cliff, directions=CLIFFWALKING_DIRECTIONS, legend=True)
    (quiver,) = [c for c in ax.collections if isinstance(c, Quiver)]
    cells = set(zip(quiver.X.tolist(), quiver.Y.tolist(), strict=True))
    assert (1.0, 1.0) not in cells and (2.0, 1.0) not in cells and len(cells) == 6
    assert "cliff (a large penalty, back to the start)" in [t.get_text() for t in ax.get_legend().get_texts()]
    with pytest.raises(ValueError, match="cliff"):
        draw_policy(ax, pi, shape=(2, 4), cliff=np.zeros(7, dtype=bool), directions=CLIFFWALKING_DIRECTIONS)


def test_cliffwalking_panels_mark_the_cliff_and_the_goal(tmp_path, monkeypatch):
    import centroid_gym.experiments.report as report
    from centroid_gym.experiments import get_scenario, run_scenario

    seen: list[PolicyPanel] = []
    draw = report.plot_policy_panels
    monkeypatch.setattr(report, "plot_policy_panels",
                        lambda panels, **kw: seen.extend(panels) or draw(panels, **kw))
    run = run_scenario(get_scenario("cliffwalking"), seed=0, methods=["centroid-opt"], n_feasible=2)
    report.plot_run(run, tmp_path / "cliff.png", methods=("centroid",))
    cliff = np.zeros(48, dtype=bool)
    cliff[37:47] = True  # row 3, columns 1 to 10
    assert len(seen) == 2
    for panel in seen:  # the expert in M and the centroid in M'
        np.testing.assert_array_equal(panel.cliff, cliff)
        assert np.flatnonzero(panel.goal).tolist() == [47]  # the bottom-right corner


@pytest.mark.parametrize(
    ("background", "text"),
    [("white", "black"), ("black", "white"), ("#006837", "white"), ("#a50026", "white"),
     ("#ffffbf", "black"), ("#66bd63", "black"), ("0.75", "black")],
)
def test_heatmap_text_colour_follows_the_cells_luminance(background, text):
    # RdYlGn_r's dark green (0, the oracle) and dark red ends need white; its light middle black.
    assert contrast_text_color(background) == text


def test_heatmap_of_the_transfer_benchmark_writes_white_on_dark_cells(tmp_path, monkeypatch):
    import sys
    from pathlib import Path

    import matplotlib.figure

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import transfer

    texts = {}
    save = matplotlib.figure.Figure.savefig

    def spy(fig, *args, **kwargs):
        texts.update({t.get_text(): t.get_color() for t in fig.axes[0].texts})
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    transfer.plot_table_heatmap({"a": {"m": 0.0, "n": 0.75}, "b": {"m": 1.5, "n": 0.3}},
                                {"a": {}, "b": {}}, title="t", path=tmp_path / "h.png")
    assert texts == {"0.00": "white", "0.75": "black", "1.50": "white", "0.30": "black"}
