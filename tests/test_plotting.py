"""Plotting: the figures are real images whose pixels depend on what is drawn."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.image import imread

import centroid_gym as cg
from centroid_gym.plotting import (
    PolicyPanel,
    draw_policy,
    plot_bars,
    plot_curves,
    plot_policy_panels,
    save_figure,
)


def grid_mdp(size: int = 5, gamma: float = 0.9) -> cg.TabularMDP:
    """Deterministic grid, actions left, right, up, down, stay; start in cell 0."""
    S = size * size
    r, c = np.divmod(np.arange(S), size)
    moves = [(0, -1), (0, 1), (-1, 0), (1, 0), (0, 0)]
    P = np.zeros((S, 5, S))
    for a, (dr, dc) in enumerate(moves):
        P[np.arange(S), a, np.clip(r + dr, 0, size - 1) * size + np.clip(c + dc, 0, size - 1)] = 1.0
    return cg.TabularMDP(P, np.eye(S)[0], gamma)


def render(tmp_path, name: str, panels, shape=(5, 5)) -> np.ndarray:
    path = plot_policy_panels(panels, shape=shape, path=tmp_path / name)
    assert path is not None
    return imread(tmp_path / name)


def one_hot(S: int, actions: np.ndarray) -> np.ndarray:
    pi = np.zeros((S, 5))
    pi[np.arange(S), actions] = 1.0
    return pi


def test_different_policies_give_different_pixels(tmp_path):
    S = 25
    right, down = one_hot(S, np.full(S, 1)), one_hot(S, np.full(S, 3))
    a = render(tmp_path, "right.png", [PolicyPanel(right, "right")])
    b = render(tmp_path, "down.png", [PolicyPanel(down, "right")])
    assert a.shape == b.shape
    assert a.std() > 0.05  # not a blank canvas
    assert np.abs(a - b).sum() > 100.0


def test_partial_policy_is_blank_outside_its_domain(tmp_path):
    S = 25
    pi = one_hot(S, np.full(S, 1))
    full = render(tmp_path, "full.png", [PolicyPanel(pi)])
    domain = np.zeros(S, dtype=bool)
    domain[:5] = True
    partial = render(tmp_path, "partial.png", [PolicyPanel(pi, domain=domain)])
    empty = render(tmp_path, "empty.png", [PolicyPanel(pi, domain=np.zeros(S, dtype=bool))])
    # Fewer arrows: darker pixels strictly decrease with the domain.
    ink = [float((img[..., :3].mean(axis=2) < 0.5).sum()) for img in (full, partial, empty)]
    assert ink[0] > ink[1] > ink[2]


def test_probability_sets_arrow_size(tmp_path):
    S = 25
    strong = one_hot(S, np.full(S, 1))
    weak = np.full((S, 5), 0.1)
    weak[:, 1] = 0.6
    ink = []
    for name, pi in (("strong.png", strong), ("weak.png", weak)):
        img = render(tmp_path, name, [PolicyPanel(pi)])
        ink.append(float((img[..., :3].mean(axis=2) < 0.5).sum()))
    assert ink[0] != ink[1]


def test_arrow_length_and_dot_area_are_proportional_to_probability():
    from matplotlib.collections import PathCollection
    from matplotlib.quiver import Quiver

    fig = Figure()
    ax = fig.subplots()
    # 2 x 2 grid: state 1 (row 0, col 1) goes left w.p. 0.6 and stays w.p. 0.4; state 2
    # (row 1, col 0) goes up for sure; states 0 and 3 move right with probability 1e-4
    # (below the drawing threshold) and down otherwise.
    pi = np.zeros((4, 5))
    pi[1, [0, 4]] = 0.6, 0.4
    pi[2, 2] = 1.0
    pi[[0, 3], 1], pi[[0, 3], 3] = 1e-4, 1 - 1e-4
    draw_policy(ax, pi, shape=(2, 2))
    (quiver,) = [c for c in ax.collections if isinstance(c, Quiver)]
    arrows = sorted(zip(quiver.X, quiver.Y, quiver.U, quiver.V, strict=True))
    # (x = col, y = row, dx, d_row): left of length 0.6 * L, up of L, two downs of ~L.
    L = 0.42
    expected = [(0, 0, 0, (1 - 1e-4) * L), (0, 1, 0, -L), (1, 0, -0.6 * L, 0), (1, 1, 0, (1 - 1e-4) * L)]
    np.testing.assert_allclose(np.array(arrows, dtype=float), np.array(expected, dtype=float), atol=1e-12)
    (dots,) = [c for c in ax.collections if isinstance(c, PathCollection)]
    np.testing.assert_allclose(dots.get_offsets(), [[1, 0]])
    np.testing.assert_allclose(dots.get_sizes(), [60.0 * 0.4])


def test_start_red_forbidden_brown_and_occupancy_shading(tmp_path):
    mdp = grid_mdp()
    reward = np.zeros((25, 5))
    reward[12] = 1.0
    pi = cg.plan(mdp, reward)
    forbidden = np.zeros(25, dtype=bool)
    forbidden[[3, 8]] = True
    img = render(
        tmp_path,
        "marks.png",
        [PolicyPanel(pi, "a", occupancy=cg.occupancy(mdp, pi), start=mdp.initial, forbidden=forbidden)],
    )
    rgb = img[..., :3]
    red = (rgb[..., 0] > 0.75) & (rgb[..., 1] < 0.35) & (rgb[..., 2] < 0.35)
    brown = (np.abs(rgb[..., 0] - 0.55) < 0.12) & (np.abs(rgb[..., 1] - 0.36) < 0.12) & (rgb[..., 2] < 0.42)
    blue = (rgb[..., 2] > 0.5) & (rgb[..., 0] < 0.35)  # a dark-blue cell: high occupancy
    assert red.sum() > 50 and brown.sum() > 100 and blue.sum() > 50


def test_panels_in_a_row_are_wider(tmp_path):
    pi = one_hot(25, np.zeros(25, dtype=np.int64))
    one = render(tmp_path, "one.png", [PolicyPanel(pi, "x")])
    three = render(tmp_path, "three.png", [PolicyPanel(pi, t) for t in "abc"])
    assert three.shape[1] > 2.5 * one.shape[1] and abs(three.shape[0] - one.shape[0]) < 0.2 * one.shape[0]


def test_curves_and_bars_depend_on_data(tmp_path):
    x = np.array([1.0, 10.0, 100.0])
    plot_curves({"err": (x, 1 / x), "bound": (x, 2 / x)}, xlabel="N", ylabel="e", logx=True, logy=True,
                dashed=["bound"], path=tmp_path / "c1.png")
    plot_curves({"err": (x, 1 / x, 0.1 / x)}, xlabel="N", ylabel="e", logx=True, logy=True,
                path=tmp_path / "c2.png")
    a, b = imread(tmp_path / "c1.png"), imread(tmp_path / "c2.png")
    assert a.shape != b.shape or np.abs(a - b).sum() > 10
    plot_bars({"s1": {"m1": 0.2, "m2": 0.8}}, ylabel="v", path=tmp_path / "b1.png")
    plot_bars({"s1": {"m1": 0.9, "m2": 0.1}}, ylabel="v", path=tmp_path / "b2.png")
    a, b = imread(tmp_path / "b1.png"), imread(tmp_path / "b2.png")
    assert a.shape == b.shape and np.abs(a - b).sum() > 10


def test_save_is_atomic_and_leaves_no_temporary_file(tmp_path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    draw_policy(ax, one_hot(4, np.array([0, 1, 2, 3])), shape=(2, 2))
    save_figure(fig, tmp_path / "x.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.png"]
    assert (tmp_path / "x.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_names_the_argument():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    with pytest.raises(ValueError, match="policy"):
        draw_policy(ax, np.ones((4, 5)), shape=(2, 2))
    with pytest.raises(ValueError, match="forbidden"):
        draw_policy(ax, np.full((4, 5), 0.2), shape=(2, 2), forbidden=np.zeros(3, dtype=bool))
    with pytest.raises(ValueError, match="start must be finite"):
        draw_policy(ax, np.full((4, 5), 0.2), shape=(2, 2), start=np.array([1.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="occupancy"):
        draw_policy(ax, np.full((4, 5), 0.2), shape=(2, 2), occupancy=np.ones(5))
    with pytest.raises(ValueError, match="panels"):
        plot_policy_panels([], shape=(2, 2))
    with pytest.raises(TypeError, match=r"panels\[0\]"):
        plot_policy_panels([np.zeros((4, 5))], shape=(2, 2))
    plt.close(fig)


# -- marks a reader must be able to tell apart ---------------------------------------------
def pixel(fig: Figure, ax, row: float, col: float) -> np.ndarray:
    """RGB in [0, 1] of the rendered canvas at the point (row, col) of the grid."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3] / 255.0
    x, y = ax.transData.transform((col, row))
    return img[int(np.rint(img.shape[0] - y)), int(np.rint(x))]


def test_start_is_outlined_so_its_shading_stays_visible():
    fig = Figure(figsize=(3, 3), dpi=100)
    ax = fig.subplots()
    occ = np.zeros(4)
    occ[0] = 1.0  # the start holds all the mass: darkest blue
    draw_policy(ax, np.full((4, 5), 0.2), shape=(2, 2), occupancy=occ, start=np.eye(4)[0])
    inside = pixel(fig, ax, 0.0, 0.3)  # off the centre mark, inside the cell
    edge = pixel(fig, ax, -0.46, 0.0)  # on the outline, near the top of the cell
    assert inside[2] > 0.5 and inside[0] < 0.35  # blue shading, not red paint
    assert edge[0] > 0.7 and edge[1] < 0.35 and edge[2] < 0.35  # the red outline


def test_log_scale_keeps_a_faint_path_visible_beside_a_dominant_cell():
    occ = np.array([1.0, 1e-2, 0.0, 0.0])
    shades = {}
    for scale in ("log", "linear"):
        fig = Figure(figsize=(3, 3), dpi=100)
        ax = fig.subplots()
        draw_policy(ax, np.full((4, 5), 0.2), shape=(2, 2), occupancy=occ, occupancy_scale=scale)
        shades[scale] = (pixel(fig, ax, 0.0, 1.3), pixel(fig, ax, 1.0, 0.3))  # path cell, unvisited cell
    white = np.ones(3)
    assert np.abs(shades["log"][0] - white).sum() > 0.5  # 1 % of the max: clearly tinted
    assert np.abs(shades["linear"][0] - white).sum() < np.abs(shades["log"][0] - white).sum() / 2
    np.testing.assert_allclose(shades["log"][1], white, atol=0.02)  # never visited: white
    with pytest.raises(ValueError, match="occupancy_scale must be one of"):
        draw_policy(ax, np.full((4, 5), 0.2), shape=(2, 2), occupancy=occ, occupancy_scale="sqrt")
    with pytest.raises(ValueError, match=r"occupancy_floor must be a number in \(0, 1\)"):
        draw_policy(ax, np.full((4, 5), 0.2), shape=(2, 2), occupancy=occ, occupancy_floor=0.0)


def test_uniform_cells_are_grey_stars_not_stay_dots():
    from matplotlib.collections import PathCollection
    from matplotlib.quiver import Quiver

    fig = Figure()
    ax = fig.subplots()
    pi = np.full((4, 5), 0.2)  # uniform in states 0 and 3
    pi[1] = [0.0, 0.0, 0.0, 0.0, 1.0]  # stays
    pi[2] = [0.0, 1.0, 0.0, 0.0, 0.0]  # moves right
    draw_policy(ax, pi, shape=(2, 2))
    dots = [c for c in ax.collections if isinstance(c, PathCollection)]
    offsets = {tuple(np.asarray(c.get_offsets()[0])): c for c in dots}
    by_cell = {tuple(map(tuple, np.asarray(c.get_offsets()))): c for c in dots}
    assert ((1.0, 0.0),) in by_cell  # the stay dot of state 1 (col 1, row 0), alone
    stars = by_cell[((0.0, 0.0), (1.0, 1.0))]  # states 0 and 3
    assert not np.allclose(stars.get_facecolor()[0][:3], 0.0)  # grey, not black
    assert stars.get_paths()[0] is not by_cell[((1.0, 0.0),)].get_paths()[0]
    assert len(offsets) == 2
    (quiver,) = [c for c in ax.collections if isinstance(c, Quiver)]
    np.testing.assert_allclose(np.c_[quiver.X, quiver.Y], [[0, 1]])  # only state 2's arrow


def test_legend_names_every_mark_drawn_and_nothing_else(tmp_path):
    S = 9
    pi = np.zeros((S, 5))
    pi[:, 1] = 1.0
    pi[4] = 0.2
    forbidden = np.zeros(S, dtype=bool)
    forbidden[2] = True
    domain = np.ones(S, dtype=bool)
    domain[8] = False
    panels = [
        PolicyPanel(
            pi, "a", occupancy=np.ones(S), start=np.eye(S)[0], forbidden=forbidden, goal=np.eye(S)[6] > 0
        ),
        PolicyPanel(pi, "b", domain=domain, flag="target = source here"),
    ]
    fig = plot_policy_panels(panels, shape=(3, 3), path=tmp_path / "legend.png")
    (legend,) = fig.legends
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == [
        "move (arrow length ~ probability)",
        "uniform policy (no preference)",
        "start",
        "goal",
        "forbidden (costly) cell",
        "outside the policy's support (not defined)",
    ]
    assert len(fig.axes) == 3  # two panels and one colour bar
    assert "log scale" in fig.axes[2].get_ylabel()
    flagged = fig.axes[1].title
    assert flagged.get_text() == "b\n! target = source here" and flagged.get_color() != "black"
    # No shading, no colour bar; holes get their own entry.
    holes = np.zeros(S, dtype=bool)
    holes[[3, 5]] = True
    fig = plot_policy_panels([PolicyPanel(pi, holes=holes)], shape=(3, 3))
    assert len(fig.axes) == 1
    assert "hole (episode ends)" in [t.get_text() for t in fig.legends[0].get_texts()]
    assert not plot_policy_panels([PolicyPanel(pi)], shape=(3, 3), legend=False).legends
    # A caption is the title of the box under the panels, with or without the entries.
    note = "arrows are action labels"
    (box,) = plot_policy_panels([PolicyPanel(pi)], shape=(3, 3), caption=note).legends
    assert box.get_title().get_text() == note and len(box.get_texts()) == 2
    (box,) = plot_policy_panels([PolicyPanel(pi)], shape=(3, 3), caption=note, legend=False).legends
    assert box.get_title().get_text() == note and not box.get_texts()


def test_holes_are_dark_and_carry_no_arrow():
    from matplotlib.quiver import Quiver

    fig = Figure(figsize=(3, 3), dpi=100)
    ax = fig.subplots()
    pi = np.zeros((4, 4))
    pi[:, 2] = 1.0  # FrozenLake "right" everywhere
    holes = np.array([False, True, False, False])
    from centroid_gym.plotting import FROZENLAKE_DIRECTIONS

    draw_policy(ax, pi, shape=(2, 2), holes=holes, directions=FROZENLAKE_DIRECTIONS)
    (quiver,) = [c for c in ax.collections if isinstance(c, Quiver)]
    assert (1.0, 0.0) not in set(zip(quiver.X.tolist(), quiver.Y.tolist(), strict=True))
    assert len(quiver.X) == 3
    assert pixel(fig, ax, 0.0, 1.3).max() < 0.35  # dark fill


def test_zero_height_bars_get_a_marker_and_missing_ones_say_so():
    from matplotlib.lines import Line2D

    values = {"g1": {"m1": 0.0, "m2": 0.5}, "g2": {"m1": 0.3, "m2": float("nan")}, "g3": {"m2": 0.004}}
    fig = plot_bars(values, ylabel="v")
    ax = fig.axes[0]
    markers = [ln for ln in ax.lines if isinstance(ln, Line2D) and ln.get_marker() == "D"]
    assert len(markers) == 2
    # m1 of g1 (exactly 0) and m2 of g3 (0.8 % of the largest bar); g3's missing m1 says n/a.
    np.testing.assert_allclose(markers[0].get_xydata(), [[-0.2, 0.0]])
    np.testing.assert_allclose(markers[1].get_xydata(), [[2.2, 0.004]])
    assert [t.get_text() for t in ax.texts] == ["n/a", "n/a"]
    assert "value ~0 (too small to see)" in [t.get_text() for t in ax.get_legend().get_texts()]
    fig = plot_bars({"g1": {"m1": 0.1, "m2": 0.5}}, ylabel="v")
    assert not [ln for ln in fig.axes[0].lines if ln.get_marker() == "D"]
    assert "value ~0 (too small to see)" not in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def test_error_bars_only_where_an_error_is_known():
    fig = plot_bars(
        {"g1": {"m1": 0.4, "m2": 0.5}},
        errors={"g1": {"m1": 0.1, "m2": 0.0}},
        ylabel="v",
    )
    ax = fig.axes[0]
    segments = [seg for coll in ax.collections for seg in coll.get_segments()]
    assert len(segments) == 1  # m1's error bar; m2's zero error draws nothing
    np.testing.assert_allclose(segments[0], [[-0.2, 0.3], [-0.2, 0.5]])


def test_a_legend_outside_leaves_the_axes_clear():
    x = np.linspace(0.0, 1.0, 5)
    curves = {f"c{i}": (x, np.full(5, 1.0)) for i in range(8)}  # every curve where a legend sits
    for outside in (False, True):
        fig = plot_curves(curves, xlabel="q", ylabel="y", legend_outside=outside)
        fig.canvas.draw()
        ax = fig.axes[0]
        legend = ax.get_legend().get_window_extent()
        axes = ax.get_window_extent()
        assert bool(legend.x0 >= axes.x1) == outside
        # Nothing cut off: the legend stays inside the figure.
        assert legend.x1 <= fig.bbox.x1 + 1
