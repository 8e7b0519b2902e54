"""Figures in the style of the paper's grid plots (section ``sec: experiments``), plus
the line and bar charts of the benchmarks.

A grid panel draws a policy on a ``rows x cols`` grid whose state index is
``row * cols + col``. Every mark is named in a legend under the figure:

* each action is a black arrow whose length is proportional to its probability; the
  "stay" action is a black dot whose area is;
* a state where the policy is uniform (no preference: the LP's choice where a policy
  gets no occupancy, BC outside the support) is a grey star instead, so it does not read
  as "stay";
* cells are shaded by the state occupancy relative to the panel's maximum, on a
  logarithmic scale by default (a colour bar gives it), so a path stays visible beside
  the absorbing cell that holds most of the mass; cells never visited stay white;
* the start cell is outlined red and the goal cell outlined green (outlines, so their
  shading stays visible); forbidden cells are hatched brown over their shading, holes
  (FrozenLake) filled dark, a cliff (CliffWalking) dark red; cells outside a partial
  policy's domain (its support) are hatched light grey and carry no arrow;
* a panel can carry a flag, a second title line in orange with an orange frame, for a
  panel that differs from what a reader would expect (e.g. from the paper's figure), and
  a row of panels a caption above its legend, for what the marks cannot say.

Everything renders with the Agg backend into PNG files written whole (a temporary file,
then ``os.replace``). Figures are made with :class:`matplotlib.figure.Figure` and an Agg
canvas, not through ``pyplot``, so importing this module never changes the user's
matplotlib backend.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import matplotlib
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import ListedColormap, LogNorm, Normalize, to_rgb
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from centroid_gym._checks import as_float_array, check_int, check_policy, describe
from centroid_gym._grid import CLIFFWALKING_DIRECTIONS, FROZENLAKE_DIRECTIONS, GRID_DIRECTIONS
from centroid_gym._io import atomic_open

__all__ = [
    "CLIFFWALKING_DIRECTIONS",
    "FROZENLAKE_DIRECTIONS",
    "GRID_DIRECTIONS",
    "PolicyPanel",
    "contrast_text_color",
    "draw_policy",
    "plot_bars",
    "plot_curves",
    "plot_policy_panels",
    "save_figure",
]


_START = "#d62728"
_GOAL = "#2ca02c"
_FORBIDDEN = "#8c564b"
_HOLE = "#3a3a3a"
_CLIFF = "#8b1a1a"
_UNIFORM = "#8a8a8a"
_UNDEFINED = "#b0b0b0"
_FLAG = "#d95f02"
#: Arrow length (in cells) of an action taken with probability 1.
_ARROW = 0.42
#: Dot area (points^2) of "stay" taken with probability 1.
_DOT = 60.0
#: Probabilities at or below this are not drawn.
_DRAW_MIN = 1e-3
#: A row whose entries differ by less than this is drawn as "uniform".
_UNIFORM_ATOL = 1e-9
#: Occupancy colour map: the light and dark ends of "Blues" (arrows stay readable).
_SHADE = ListedColormap(matplotlib.colormaps["Blues"](np.linspace(0.06, 0.78, 256))).with_extremes(
    bad="white", under=matplotlib.colormaps["Blues"](0.06)
)
_OCCUPANCY_SCALES = ("log", "linear")

#: Legend entries, in the order shown: key -> (handle factory, label).
_LEGEND: dict[str, tuple[Any, str]] = {
    "move": (
        lambda: Line2D([], [], color="black", marker=r"$\rightarrow$", markersize=11, linestyle="none"),
        "move (arrow length ~ probability)",
    ),
    "stay": (
        lambda: Line2D([], [], color="black", marker="o", markersize=5, linestyle="none"),
        "stay (dot area ~ probability)",
    ),
    "uniform": (
        lambda: Line2D([], [], color=_UNIFORM, marker="*", markersize=9, linestyle="none"),
        "uniform policy (no preference)",
    ),
    "start": (
        lambda: Patch(facecolor="none", edgecolor=_START, linewidth=2.0),
        "start",
    ),
    "goal": (
        lambda: Patch(facecolor="none", edgecolor=_GOAL, linewidth=2.0),
        "goal",
    ),
    "forbidden": (
        lambda: Patch(facecolor=(*_rgb(_FORBIDDEN), 0.3), edgecolor=_FORBIDDEN, hatch="xx", linewidth=0.8),
        "forbidden (costly) cell",
    ),
    "hole": (
        lambda: Patch(facecolor=_HOLE, edgecolor=_HOLE),
        "hole (episode ends)",
    ),
    "cliff": (
        lambda: Patch(facecolor=_CLIFF, edgecolor=_CLIFF),
        "cliff (a large penalty, back to the start)",
    ),
    "undefined": (
        lambda: Patch(facecolor="white", edgecolor=_UNDEFINED, hatch="////", linewidth=0.5),
        "outside the policy's support (not defined)",
    ),
}


def _rgb(color: str) -> tuple[float, float, float]:
    return to_rgb(color)


def contrast_text_color(background: Any) -> str:
    """``"black"`` or ``"white"``, whichever reads better on ``background`` (any matplotlib
    colour, e.g. ``cmap(norm(value))`` of a heatmap cell): the one of higher contrast by
    the relative luminance of WCAG 2 (sRGB linearised, ``0.2126 R + 0.7152 G + 0.0722 B``).
    Black wins above a luminance of about 0.18."""
    rgb = np.asarray(to_rgb(background))
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    luminance = float(linear @ np.array([0.2126, 0.7152, 0.0722]))
    # Contrast ratios (L1 + 0.05) / (L2 + 0.05) against white (L = 1) and black (L = 0).
    return "black" if (luminance + 0.05) / 0.05 >= 1.05 / (luminance + 0.05) else "white"


@dataclass(frozen=True)
class PolicyPanel:
    """One panel of a row of grid plots."""

    policy: np.ndarray
    """``(S, A)`` policy to draw."""
    title: str = ""
    """Title above the panel."""
    occupancy: np.ndarray | None = None
    """``(S,)`` state occupancy (or ``(S, A)``, summed over actions) shading the cells."""
    start: np.ndarray | None = None
    """``(S,)`` start distribution or bool mask; its support is outlined red."""
    forbidden: np.ndarray | None = None
    """``(S,)`` bool mask of forbidden cells, hatched brown."""
    domain: np.ndarray | None = None
    """``(S,)`` bool mask of the states where the policy is defined (its support):
    hatched light grey and without arrows elsewhere."""
    goal: np.ndarray | None = None
    """``(S,)`` bool mask (or non-negative numbers) of goal cells, outlined green."""
    holes: np.ndarray | None = None
    """``(S,)`` bool mask of holes (cells that end the episode), filled dark, no arrows."""
    cliff: np.ndarray | None = None
    """``(S,)`` bool mask of cliff cells (a large penalty that sends the agent back to the
    start, as in CliffWalking: it never stays there), filled dark red, no arrows."""
    flag: str = ""
    """A warning shown as a second, orange title line (and an orange frame)."""


def _mask(x: Any, n: int, name: str) -> np.ndarray:
    if x is None:
        return np.zeros(n, dtype=bool)
    arr = np.asarray(x)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {describe(arr)}")
    if arr.dtype == np.bool_:
        return arr
    # Numbers (a start distribution, a cost): finite, positive where marked; NaN is refused.
    return as_float_array(arr, name=name) > 0


def _check_scale(occupancy_scale: Any, occupancy_floor: Any) -> tuple[str, float]:
    if occupancy_scale not in _OCCUPANCY_SCALES:
        raise ValueError(f"occupancy_scale must be one of {_OCCUPANCY_SCALES}, got {occupancy_scale!r}")
    number = isinstance(occupancy_floor, int | float | np.integer | np.floating)
    if isinstance(occupancy_floor, bool) or not number or not 0 < float(occupancy_floor) < 1:
        raise ValueError(f"occupancy_floor must be a number in (0, 1), got {occupancy_floor!r}")
    return str(occupancy_scale), float(occupancy_floor)


def _norm(scale: str, floor: float) -> Normalize:
    """Relative occupancy (``occ / max``) to colour: log from ``floor`` to 1, or linear
    from 0 to 1.25 (so the darkest cell is not black)."""
    return LogNorm(vmin=floor, vmax=1.0) if scale == "log" else Normalize(vmin=0.0, vmax=1.25)


def _cell_rects(
    ax: Axes, cells: np.ndarray, cols: int, *, inset: float = 0.0, zorder: float = 2.5, **style: Any
) -> None:
    for s in np.flatnonzero(cells).tolist():
        r, c = divmod(s, cols)
        side = 1 - 2 * inset
        ax.add_patch(Rectangle((c - 0.5 + inset, r - 0.5 + inset), side, side, zorder=zorder, **style))


def _draw(
    ax: Axes,
    policy: Any,
    *,
    shape: tuple[int, int],
    occupancy: Any,
    start: Any,
    forbidden: Any,
    domain: Any,
    goal: Any,
    holes: Any,
    directions: Sequence[tuple[int, int]],
    title: str,
    flag: str,
    scale: str,
    floor: float,
    cliff: Any = None,
) -> set[str]:
    """Draw one panel; return the legend keys of the marks it holds."""
    rows = check_int(shape[0], name="shape[0]", minimum=1)
    cols = check_int(shape[1], name="shape[1]", minimum=1)
    S = rows * cols
    if len(directions) < 1:
        raise ValueError("directions must name one (d_row, d_col) per action, got none")
    pi = check_policy(policy, S, len(directions))
    start_mask = _mask(start, S, "start")
    forbidden_mask = _mask(forbidden, S, "forbidden")
    goal_mask = _mask(goal, S, "goal")
    hole_mask = _mask(holes, S, "holes")
    cliff_mask = _mask(cliff, S, "cliff")
    defined = np.ones(S, dtype=bool) if domain is None else _mask(domain, S, "domain")
    marks: set[str] = set()

    shade = np.full(S, np.nan)
    if occupancy is not None:
        occ = as_float_array(occupancy, name="occupancy")
        if occ.ndim == 2:
            occ = occ.sum(axis=1)
        if occ.shape != (S,):
            raise ValueError(f"occupancy must have shape ({S},) or ({S}, A), got shape {occ.shape}")
        if occ.max() > 0:
            shade = np.where(occ > 0, occ / occ.max(), np.nan)  # never visited: white
    ax.imshow(
        np.ma.masked_invalid(shade.reshape(rows, cols)), cmap=_SHADE, norm=_norm(scale, floor), origin="upper"
    )
    if hole_mask.any():
        _cell_rects(ax, hole_mask, cols, facecolor=_HOLE, edgecolor=_HOLE, zorder=2.0)
        marks.add("hole")
    if cliff_mask.any():
        _cell_rects(ax, cliff_mask, cols, facecolor=_CLIFF, edgecolor=_CLIFF, zorder=2.0)
        marks.add("cliff")
    if forbidden_mask.any():
        _cell_rects(
            ax, forbidden_mask, cols, facecolor=(*_rgb(_FORBIDDEN), 0.3), edgecolor=_FORBIDDEN,
            hatch="xx", linewidth=0.0, zorder=2.0,
        )
        marks.add("forbidden")
    undefined = ~defined & ~hole_mask & ~cliff_mask & ~forbidden_mask & ~goal_mask
    if undefined.any():
        _cell_rects(
            ax, undefined, cols, facecolor="none", edgecolor=_UNDEFINED, hatch="////", linewidth=0.0,
            zorder=1.5,
        )
        marks.add("undefined")
    if start_mask.any():
        _cell_rects(ax, start_mask, cols, inset=0.04, fill=False, edgecolor=_START, linewidth=2.2, zorder=4.0)
        marks.add("start")
    if goal_mask.any():
        _cell_rects(ax, goal_mask, cols, inset=0.13, fill=False, edgecolor=_GOAL, linewidth=2.2, zorder=4.0)
        marks.add("goal")

    r, c = np.divmod(np.arange(S), cols)
    dirs = np.asarray(directions, dtype=np.float64)
    moving = np.any(dirs != 0, axis=1)
    shown = defined & ~hole_mask & ~cliff_mask
    uniform = shown & (np.ptp(pi, axis=1) <= _UNIFORM_ATOL) if pi.shape[1] > 1 else np.zeros(S, dtype=bool)
    live = (shown & ~uniform)[:, None] & (pi > _DRAW_MIN)
    # Arrows: one per (state, moving action) with probability above the threshold.
    s_idx, a_idx = np.nonzero(live & moving[None, :])
    if s_idx.size:
        length = _ARROW * pi[s_idx, a_idx]
        ax.quiver(
            c[s_idx],
            r[s_idx],
            dirs[a_idx, 1] * length,
            dirs[a_idx, 0] * length,
            angles="xy",
            scale_units="xy",
            scale=1.0,
            width=0.012,
            headwidth=3.5,
            headlength=3.5,
            headaxislength=3.0,
            color="black",
            zorder=3.0,
        )
        marks.add("move")
    s_idx, a_idx = np.nonzero(live & ~moving[None, :])
    if s_idx.size:
        ax.scatter(c[s_idx], r[s_idx], s=_DOT * pi[s_idx, a_idx], color="black", zorder=3)
        marks.add("stay")
    if uniform.any():
        u = np.flatnonzero(uniform)
        ax.scatter(c[u], r[u], s=55.0, marker="*", color=_UNIFORM, linewidths=0, zorder=3)
        marks.add("uniform")

    ax.set_xticks(np.arange(-0.5, cols, 1.0), minor=True)
    ax.set_yticks(np.arange(-0.5, rows, 1.0), minor=True)
    ax.grid(which="minor", color="0.75", linewidth=0.5)
    ax.tick_params(which="both", bottom=False, left=False, labelbottom=False, labelleft=False)
    ax.set_xlim(-0.5, cols - 0.5)
    ax.set_ylim(rows - 0.5, -0.5)
    if flag:
        ax.set_title(f"{title}\n! {flag}" if title else f"! {flag}", fontsize=9, color=_FLAG)
        for spine in ax.spines.values():
            spine.set_edgecolor(_FLAG)
            spine.set_linewidth(2.0)
    elif title:
        ax.set_title(title, fontsize=9)
    return marks


def _legend_handles(marks: set[str]) -> tuple[list[Artist], list[str]]:
    keys = [k for k in _LEGEND if k in marks]
    return [_LEGEND[k][0]() for k in keys], [_LEGEND[k][1] for k in keys]


def _colorbar_label(scale: str, floor: float) -> str:
    if scale == "log":
        return f"state occupancy / panel max\n(log scale; below {floor:g}: lightest, 0: white)"
    return "state occupancy / panel max\n(linear; 0: white)"


def draw_policy(
    ax: Axes,
    policy: Any,
    *,
    shape: tuple[int, int],
    occupancy: Any = None,
    start: Any = None,
    forbidden: Any = None,
    domain: Any = None,
    directions: Sequence[tuple[int, int]] = GRID_DIRECTIONS,
    title: str = "",
    goal: Any = None,
    holes: Any = None,
    cliff: Any = None,
    flag: str = "",
    occupancy_scale: str = "log",
    occupancy_floor: float = 1e-3,
    legend: bool = False,
    colorbar: bool = False,
) -> Axes:
    """Draw ``policy: (S, A)`` on ``ax`` as the paper's grid figures do (the marks are
    listed in the module docstring).

    Args:
        ax: matplotlib axes to draw on.
        policy: ``(S, A)`` policy with ``S = rows * cols``, state ``row * cols + col``.
        shape: ``(rows, cols)``.
        occupancy: ``(S,)`` or ``(S, A)`` occupancy; cells are shaded by the state
            occupancy relative to its maximum (darker blue = more, white = never
            visited). Default: no shading.
        start: ``(S,)`` start distribution or mask; cells with positive mass are outlined red.
        forbidden: ``(S,)`` bool (or a per-state cost), cells hatched brown.
        domain: ``(S,)`` bool, states where the policy is defined; hatched light grey and
            without arrows elsewhere.
        directions: ``(d_row, d_col)`` per action; ``(0, 0)`` is drawn as a dot.
        title: panel title.
        goal: ``(S,)`` bool, goal cells, outlined green.
        holes: ``(S,)`` bool, cells that end the episode (FrozenLake's holes), filled
            dark and without arrows.
        cliff: ``(S,)`` bool, cells that cost a large penalty and send the agent back to
            the start (CliffWalking's cliff), filled dark red and without arrows.
        flag: a warning drawn as an orange second title line, with an orange frame.
        occupancy_scale: ``"log"`` (default: relative occupancy from ``occupancy_floor``
            to 1 on a log scale, so a path stays visible beside a dominant cell) or
            ``"linear"``.
        occupancy_floor: in ``(0, 1)``, the relative occupancy drawn lightest on the log scale.
        legend: add a legend of the marks drawn, under the axes.
        colorbar: add a colour bar of the occupancy scale beside the axes.

    Returns:
        ``ax``.
    """
    scale, floor = _check_scale(occupancy_scale, occupancy_floor)
    marks = _draw(
        ax, policy, shape=shape, occupancy=occupancy, start=start, forbidden=forbidden, domain=domain,
        goal=goal, holes=holes, directions=directions, title=title, flag=flag, scale=scale, floor=floor,
        cliff=cliff,
    )
    if legend and marks:
        handles, labels = _legend_handles(marks)
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.02), fontsize=7,
                  frameon=False, ncols=2)
    if colorbar and occupancy is not None:
        ax.figure.colorbar(
            ScalarMappable(_norm(scale, floor), _SHADE), ax=ax, fraction=0.046, pad=0.03,
            extend="min" if scale == "log" else "neither",
        ).set_label(_colorbar_label(scale, floor), fontsize=7)
    return ax


def _figure(figsize: tuple[float, float], *, layout: str | None = None) -> Figure:
    fig = Figure(figsize=figsize, layout=layout)
    FigureCanvasAgg(fig)  # render with Agg whatever pyplot's backend is
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str], *, dpi: int = 110) -> str:
    """Write ``fig`` as a PNG to ``path`` whole (temporary file, then ``os.replace``);
    a pyplot figure is closed afterwards. Returns the path."""
    path = os.fspath(path)
    try:
        with atomic_open(path, "wb") as fh:
            fig.savefig(fh, format="png", dpi=dpi, bbox_inches="tight")
    finally:
        if fig.canvas.manager is not None:  # made by pyplot: release it
            import matplotlib.pyplot as plt

            plt.close(fig)
    return path


def plot_policy_panels(
    panels: Sequence[PolicyPanel],
    *,
    shape: tuple[int, int],
    path: str | os.PathLike[str] | None = None,
    directions: Sequence[tuple[int, int]] = GRID_DIRECTIONS,
    panel_size: float = 2.4,
    suptitle: str = "",
    occupancy_scale: str = "log",
    occupancy_floor: float = 1e-3,
    legend: bool = True,
    caption: str = "",
) -> Figure:
    """Several grid panels in a row, with titles (the layout of the paper's figures), a
    legend of every mark drawn under them and, when a panel is shaded, one colour bar of
    the occupancy scale (each panel is shaded relative to its own maximum).

    Args:
        panels: the panels, left to right.
        shape: ``(rows, cols)`` of the grid.
        path: if given, the PNG is written there and the figure closed.
        directions: ``(d_row, d_col)`` per action (see :data:`GRID_DIRECTIONS`).
        panel_size: inches per panel.
        suptitle: title of the whole row.
        occupancy_scale: ``"log"`` (default) or ``"linear"``, as in :func:`draw_policy`.
        occupancy_floor: the relative occupancy drawn lightest on the log scale.
        legend: draw the legend (default) under the panels.
        caption: a line of text under the panels (and the legend), for what the marks
            alone cannot say (e.g. "arrows are action labels; in M' each action moves the
            other way").

    Returns:
        The figure.
    """
    if not panels:
        raise ValueError("panels must hold at least one PolicyPanel, got none")
    for i, p in enumerate(panels):
        if not isinstance(p, PolicyPanel):
            raise TypeError(f"panels[{i}] must be a PolicyPanel, got {describe(p)}")
    scale, floor = _check_scale(occupancy_scale, occupancy_floor)
    rows, cols = shape
    shaded = any(p.occupancy is not None for p in panels)
    flagged = any(p.flag for p in panels)
    height = panel_size * rows / max(rows, cols) + 0.4 + (0.2 if flagged else 0.0)
    width = panel_size * len(panels) + (0.9 if shaded else 0.0)
    fig = _figure((width, height), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)
    marks: set[str] = set()
    for ax, p in zip(axes[0], panels, strict=True):
        marks |= _draw(
            ax,
            p.policy,
            shape=shape,
            occupancy=p.occupancy,
            start=p.start,
            forbidden=p.forbidden,
            domain=p.domain,
            goal=p.goal,
            holes=p.holes,
            cliff=p.cliff,
            directions=directions,
            title=p.title,
            flag=p.flag,
            scale=scale,
            floor=floor,
        )
    if shaded:
        bar = fig.colorbar(
            ScalarMappable(_norm(scale, floor), _SHADE), ax=list(axes[0]), fraction=0.9 / width / len(panels),
            pad=0.01, shrink=0.9, extend="min" if scale == "log" else "neither",
        )
        bar.set_label(_colorbar_label(scale, floor), fontsize=7)
        bar.ax.tick_params(labelsize=7)
    handles, labels = _legend_handles(marks) if legend else ([], [])
    if handles or caption:
        # One box under the panels: the caption as its title, then the entries.
        ncols = max(1, min(4 if len(panels) > 1 else 2, len(handles)))
        lines = -(-len(handles) // ncols) + (caption.count("\n") + 1 if caption else 0)
        extra = 0.2 + 0.17 * lines
        fig.set_size_inches(width, height + extra)
        fig.legend(
            handles, labels, loc="outside lower center", ncols=ncols, fontsize=7, frameon=False,
            title=caption or None, title_fontsize=7.5,
        )
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_curves(
    curves: Mapping[str, tuple[Any, Any] | tuple[Any, Any, Any]],
    *,
    xlabel: str,
    ylabel: str,
    title: str = "",
    logx: bool = False,
    logy: bool = False,
    dashed: Sequence[str] = (),
    legend_outside: bool = False,
    path: str | os.PathLike[str] | None = None,
) -> Figure:
    """Line plot of named curves (learning curves, error against N, time against S).

    Args:
        curves: ``name -> (x, y)`` or ``(x, y, err)``; ``err`` draws a shaded band
            ``y +- err``.
        xlabel, ylabel, title: labels.
        logx, logy: logarithmic axes.
        dashed: names drawn dashed (for instance the theoretical bounds).
        legend_outside: the legend right of the axes (many curves: inside it hides some).
        path: if given, the PNG is written there and the figure closed.

    Returns:
        The figure.
    """
    if not curves:
        raise ValueError("curves must hold at least one curve, got none")
    fig = _figure((7.0 if legend_outside else 5.2, 3.6))
    ax = fig.subplots()
    for name, curve in curves.items():
        if len(curve) not in (2, 3):
            raise ValueError(f"curves[{name!r}] must be (x, y) or (x, y, err), got {len(curve)} items")
        x = as_float_array(curve[0], name=f"curves[{name!r}] x")
        y = as_float_array(curve[1], name=f"curves[{name!r}] y", shape=x.shape)
        (line,) = ax.plot(x, y, "--" if name in dashed else "-", marker="o", markersize=3, label=name)
        if len(curve) == 3:
            err = as_float_array(curve[2], name=f"curves[{name!r}] err", shape=x.shape)
            ax.fill_between(x, y - err, y + err, color=line.get_color(), alpha=0.2, linewidth=0)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if legend_outside:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    else:
        ax.legend(fontsize=7)
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_bars(
    values: Mapping[str, Mapping[str, float]],
    *,
    ylabel: str,
    errors: Mapping[str, Mapping[str, float]] | None = None,
    title: str = "",
    path: str | os.PathLike[str] | None = None,
) -> Figure:
    """Grouped bar chart: ``values[group][bar]`` (e.g. scenario -> method -> metric).

    A bar too short to see (``|value|`` at most 1 % of the largest ``|value|``, zero
    included) gets a marker at its value in its colour, so "zero" cannot be mistaken for
    "missing"; a missing or NaN entry leaves a gap marked "n/a". ``errors``
    has the same layout and draws error bars (none where the error is missing, NaN or 0).

    Returns:
        The figure (closed and written to ``path`` when given).
    """
    if not values:
        raise ValueError("values must hold at least one group, got none")
    groups = list(values)
    bars: list[str] = []
    for g in groups:
        bars.extend(b for b in values[g] if b not in bars)
    width = 0.8 / max(1, len(bars))
    fig = _figure((max(5.0, 1.1 * len(groups) + 2.0), 3.8))
    ax = fig.subplots()
    x = np.arange(len(groups), dtype=np.float64)
    heights = np.array([float(values[g].get(b, np.nan)) for g in groups for b in bars])
    finite = np.abs(heights[np.isfinite(heights)])
    tiny = 0.01 * (float(finite.max()) if finite.size else 0.0)
    missing: list[float] = []
    any_zero = False
    for j, b in enumerate(bars):
        h = np.array([float(values[g].get(b, np.nan)) for g in groups])
        err = None
        if errors is not None:
            err = np.array([float(errors.get(g, {}).get(b, np.nan)) for g in groups])
            # No error bar (not even its caps, which would read as a value) where none is known or it is 0.
            err = np.where(err > 0, err, np.nan)
            err = None if np.isnan(err).all() else err
        pos = x + (j - (len(bars) - 1) / 2) * width
        container = ax.bar(pos, np.nan_to_num(h), width, yerr=err, label=b, capsize=2)
        zero = np.abs(h) <= tiny  # NaN compares False
        if zero.any():
            any_zero = True
            color = container.patches[0].get_facecolor()
            ax.plot(pos[zero], h[zero], linestyle="none", marker="D", markersize=3.5, color=color,
                    markeredgecolor="black", markeredgewidth=0.4, clip_on=False, zorder=4)
        missing.extend(pos[np.isnan(h)].tolist())
    if missing:
        top = ax.get_ylim()[1]
        for xm in missing:
            ax.text(xm, 0.02 * top, "n/a", rotation=90, ha="center", va="bottom", fontsize=6, color="0.4")
    ax.axhline(0.0, color="0.3", linewidth=0.6)
    ax.set_xticks(x)
    ax.set_xticklabels(groups, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    if any_zero:
        handles.append(Line2D([], [], linestyle="none", marker="D", markersize=3.5, color="white",
                              markeredgecolor="black", markeredgewidth=0.6))
        labels.append("value ~0 (too small to see)")
    ax.legend(handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
