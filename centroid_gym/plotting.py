"""Figures in the style of the paper's grid plots (section ``sec: experiments``), plus
the line and bar charts of the benchmarks.

A grid panel draws a policy on a ``rows x cols`` grid whose state index is
``row * cols + col``: each action is an arrow whose length is proportional to its
probability, the "stay" action a dot whose area is, cells are shaded by the state
occupancy (darker blue = more), the start cell is red, forbidden cells brown, and cells
outside a partial policy's domain are left blank. Everything renders with the Agg
backend into PNG files written whole (a temporary file, then ``os.replace``). Figures
are made with :class:`matplotlib.figure.Figure` and an Agg canvas, not through
``pyplot``, so importing this module never changes the user's matplotlib backend.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from centroid_gym._checks import as_float_array, check_int, check_policy, describe
from centroid_gym._io import atomic_open

__all__ = [
    "CLIFFWALKING_DIRECTIONS",
    "FROZENLAKE_DIRECTIONS",
    "GRID_DIRECTIONS",
    "PolicyPanel",
    "draw_policy",
    "plot_bars",
    "plot_curves",
    "plot_policy_panels",
    "save_figure",
]

#: ``(d_row, d_col)`` per action of ``centroid_gym/GridWorld-v0``: left, right, up, down, stay.
GRID_DIRECTIONS: tuple[tuple[int, int], ...] = ((0, -1), (0, 1), (-1, 0), (1, 0), (0, 0))
#: FrozenLake's actions: left, down, right, up.
FROZENLAKE_DIRECTIONS: tuple[tuple[int, int], ...] = ((0, -1), (1, 0), (0, 1), (-1, 0))
#: CliffWalking's actions: up, right, down, left.
CLIFFWALKING_DIRECTIONS: tuple[tuple[int, int], ...] = ((-1, 0), (0, 1), (1, 0), (0, -1))

_START = "#d62728"
_FORBIDDEN = "#8c564b"
#: Arrow length (in cells) of an action taken with probability 1.
_ARROW = 0.42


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
    """``(S,)`` start distribution or bool mask; its support is drawn red."""
    forbidden: np.ndarray | None = None
    """``(S,)`` bool mask of forbidden cells, drawn brown."""
    domain: np.ndarray | None = None
    """``(S,)`` bool mask of the states where the policy is defined (blank elsewhere)."""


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
) -> Axes:
    """Draw ``policy: (S, A)`` on ``ax`` as the paper's grid figures do.

    Args:
        ax: matplotlib axes to draw on.
        policy: ``(S, A)`` policy with ``S = rows * cols``, state ``row * cols + col``.
        shape: ``(rows, cols)``.
        occupancy: ``(S,)`` or ``(S, A)`` occupancy; cells are shaded by the state
            occupancy relative to its maximum (darker blue = more). Default: no shading.
        start: ``(S,)`` start distribution or mask; cells with positive mass are red.
        forbidden: ``(S,)`` bool, cells drawn brown.
        domain: ``(S,)`` bool, states where the policy is defined; no arrows elsewhere.
        directions: ``(d_row, d_col)`` per action; ``(0, 0)`` is drawn as a dot.
        title: panel title.

    Returns:
        ``ax``.
    """
    rows = check_int(shape[0], name="shape[0]", minimum=1)
    cols = check_int(shape[1], name="shape[1]", minimum=1)
    S = rows * cols
    if len(directions) < 1:
        raise ValueError("directions must name one (d_row, d_col) per action, got none")
    pi = check_policy(policy, S, len(directions))
    start_mask = _mask(start, S, "start")
    forbidden_mask = _mask(forbidden, S, "forbidden")
    defined = np.ones(S, dtype=bool) if domain is None else _mask(domain, S, "domain")

    shade = np.zeros(S)
    if occupancy is not None:
        occ = as_float_array(occupancy, name="occupancy")
        if occ.ndim == 2:
            occ = occ.sum(axis=1)
        if occ.shape != (S,):
            raise ValueError(f"occupancy must have shape ({S},) or ({S}, A), got shape {occ.shape}")
        if occ.max() > 0:
            shade = occ / occ.max()
    ax.imshow(shade.reshape(rows, cols), cmap="Blues", vmin=0.0, vmax=1.25, origin="upper")
    # Start and forbidden cells are painted over the shading.
    paint = np.full(S, np.nan)
    paint[forbidden_mask] = 1.0
    paint[start_mask] = 0.0
    if not np.isnan(paint).all():
        ax.imshow(
            paint.reshape(rows, cols),
            cmap=ListedColormap([_START, _FORBIDDEN]),
            vmin=0.0,
            vmax=1.0,
            alpha=0.85,
            origin="upper",
        )

    r, c = np.divmod(np.arange(S), cols)
    dirs = np.asarray(directions, dtype=np.float64)
    moving = np.any(dirs != 0, axis=1)
    live = defined[:, None] & (pi > 1e-3)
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
        )
    s_idx, a_idx = np.nonzero(live & ~moving[None, :])
    if s_idx.size:
        ax.scatter(c[s_idx], r[s_idx], s=60.0 * pi[s_idx, a_idx], color="black", zorder=3)

    ax.set_xticks(np.arange(-0.5, cols, 1.0), minor=True)
    ax.set_yticks(np.arange(-0.5, rows, 1.0), minor=True)
    ax.grid(which="minor", color="0.75", linewidth=0.5)
    ax.tick_params(which="both", bottom=False, left=False, labelbottom=False, labelleft=False)
    ax.set_xlim(-0.5, cols - 0.5)
    ax.set_ylim(rows - 0.5, -0.5)
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def _figure(figsize: tuple[float, float]) -> Figure:
    fig = Figure(figsize=figsize)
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
) -> Figure:
    """Several grid panels in a row, with titles (the layout of the paper's figures).

    Args:
        panels: the panels, left to right.
        shape: ``(rows, cols)`` of the grid.
        path: if given, the PNG is written there and the figure closed.
        directions: ``(d_row, d_col)`` per action (see :data:`GRID_DIRECTIONS`).
        panel_size: inches per panel.
        suptitle: title of the whole row.

    Returns:
        The figure.
    """
    if not panels:
        raise ValueError("panels must hold at least one PolicyPanel, got none")
    for i, p in enumerate(panels):
        if not isinstance(p, PolicyPanel):
            raise TypeError(f"panels[{i}] must be a PolicyPanel, got {describe(p)}")
    rows, cols = shape
    height = panel_size * rows / max(rows, cols) + 0.4
    fig = _figure((panel_size * len(panels), height))
    axes = fig.subplots(1, len(panels), squeeze=False)
    for ax, p in zip(axes[0], panels, strict=True):
        draw_policy(
            ax,
            p.policy,
            shape=shape,
            occupancy=p.occupancy,
            start=p.start,
            forbidden=p.forbidden,
            domain=p.domain,
            directions=directions,
            title=p.title,
        )
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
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
    path: str | os.PathLike[str] | None = None,
) -> Figure:
    """Line plot of named curves (learning curves, error against N, time against S).

    Args:
        curves: ``name -> (x, y)`` or ``(x, y, err)``; ``err`` draws a shaded band
            ``y +- err``.
        xlabel, ylabel, title: labels.
        logx, logy: logarithmic axes.
        dashed: names drawn dashed (for instance the theoretical bounds).
        path: if given, the PNG is written there and the figure closed.

    Returns:
        The figure.
    """
    if not curves:
        raise ValueError("curves must hold at least one curve, got none")
    fig = _figure((5.2, 3.6))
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

    Missing or NaN entries leave a gap. ``errors`` has the same layout and draws error bars.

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
    for j, b in enumerate(bars):
        h = np.array([float(values[g].get(b, np.nan)) for g in groups])
        err = None
        if errors is not None:
            err = np.array([float(errors.get(g, {}).get(b, np.nan)) for g in groups])
            err = np.where(np.isnan(err), 0.0, err)
        ax.bar(x + (j - (len(bars) - 1) / 2) * width, np.nan_to_num(h), width, yerr=err, label=b, capsize=2)
    ax.set_xticks(x)
    ax.set_xticklabels(groups, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.tight_layout()
    if path is not None:
        save_figure(fig, path)
    return fig
