"""Reporting experiments: summary rows, markdown tables, policy panels, results files.

:func:`summarize` turns runs (or the flat rows of
:func:`~centroid_gym.experiments.run.apply_references`) into one row per (scenario,
target discount, method) with the mean and standard error over seeds;
:func:`markdown_table` prints them; :func:`plot_run` draws the paper-style policy panels
of one run. :func:`fmt_number`, :func:`write_text`, :func:`write_json` and
:func:`save_figure` are the small pieces every results file is written with (atomically:
a reader never sees half a file).
"""

from __future__ import annotations

import json
import os
import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from centroid_gym._io import atomic_open
from centroid_gym.experiments.run import RESULT_FIELDS, ScenarioRun, expert_panel_inputs
from centroid_gym.experiments.scenarios import EnvConfig, make_env
from centroid_gym.mdp import TabularModel
from centroid_gym.planning import occupancy
from centroid_gym.plotting import PolicyPanel, plot_policy_panels

__all__ = [
    "DATASET_FOOTNOTE",
    "NO_TRUE_REWARD",
    "fmt_number",
    "markdown_table",
    "plot_run",
    "save_figure",
    "summarize",
    "write_json",
    "write_text",
]


def fmt_number(x: float, digits: int = 2) -> str:
    """``x`` rounded to ``digits`` decimals, with no "-0.00" for a value that rounds to zero."""
    return f"{x:.{digits}f}".replace("-0." + "0" * digits, "0." + "0" * digits)


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


def write_json(path: str | os.PathLike[str], value: Any, **options: Any) -> None:
    """Write ``value`` as JSON to ``path`` atomically; ``options`` go to :func:`json.dump`."""
    with atomic_open(path, "w") as fh:
        json.dump(value, fh, **options)


def save_figure(fig: Any, path: str | os.PathLike[str], *, dpi: int = 110, **options: Any) -> None:
    """Save a matplotlib figure as PNG to ``path`` atomically (``bbox_inches="tight"`` unless
    ``options`` say otherwise)."""
    options.setdefault("bbox_inches", "tight")
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=dpi, **options)


#: Columns of :func:`summarize`: ``(MethodResult attribute, table header)``.
_METRICS = (
    ("suboptimality", "subopt. (true r)"),
    ("env_suboptimality", "subopt. (target env r)"),
    ("expected_suboptimality", "E regret (paper prior)"),
    ("hypercube_suboptimality", "E subopt. (hypercube)"),
    ("occupancy_l1", "L1 to d_E"),
    ("violation", "violation"),
    ("seconds", "time (s)"),
)


def _rows_of(runs: Sequence[ScenarioRun | Mapping[str, Any]]) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for run in runs:
        if isinstance(run, ScenarioRun):
            for r in run.results:
                row = {k: getattr(r, k) for k in RESULT_FIELDS}
                rows.append(row | {"scenario": run.scenario.name, "n_episodes": run.scenario.n_episodes})
                if run.scenario.expert_dataset is not None:
                    rows[-1]["expert"] = "dataset"
        else:
            rows.append(dict(run))
    for row in rows:
        if row.get("expert") == "dataset":
            # No true reward: what was measured is the target environment's own reward.
            row["env_suboptimality"], row["suboptimality"] = row["suboptimality"], None
    return rows


def summarize(runs: Sequence[ScenarioRun | Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Mean and standard error over seeds (``std / sqrt(seeds)``, ``_se``) of every
    metric, one row per (scenario, target discount, method), in the order the runs list
    them. ``runs``: :class:`ScenarioRun` objects or the flat rows of
    :func:`apply_references`. The prior criterion also gets ``expected_suboptimality_draws``,
    the mean over seeds of its standard error from the normalisation's draws. A scenario
    whose expert is a dataset has no true reward: its rows say so (``"expert": "dataset"``),
    their ``suboptimality`` is ``nan`` and ``env_suboptimality`` holds the score under the
    target environment's own reward (``nan`` for the other scenarios, where the two are one)."""
    groups: dict[tuple[str, float, str], list[dict[str, Any]]] = {}
    for row in _rows_of(runs):
        groups.setdefault((row["scenario"], row["target_gamma"], row["method"]), []).append(row)
    out = []
    for (name, g, method), items in groups.items():
        row: dict[str, Any] = {
            "scenario": name,
            "gamma'": g,
            "method": method,
            "seeds": len(items),
            "n_episodes": items[0].get("n_episodes"),
        }
        if items[0].get("expert") == "dataset":
            row["expert"] = "dataset"
        for key, _ in _METRICS:
            vals = np.array([r.get(key) for r in items], dtype=np.float64)  # None (not measured) -> NaN
            finite = vals[np.isfinite(vals)]
            row[key] = float(finite.mean()) if finite.size else float("nan")
            row[key + "_se"] = float(finite.std(ddof=1) / np.sqrt(finite.size)) if finite.size > 1 else 0.0
        flags = [r.get("converged") for r in items if r.get("converged") is not None]
        # A row converged when every seed did; None for a method with nothing to converge.
        row["converged"] = all(flags) if flags else None
        errs = np.array([r.get("expected_stderr") for r in items], dtype=np.float64)
        row["expected_suboptimality_draws"] = float(errs.mean()) if np.isfinite(errs).all() else float("nan")
        out.append(row)
    return out


def _fmt(mean: float, se: float, digits: int) -> str:
    if not np.isfinite(mean):
        return "n/a"
    shown = f"{se:.{digits}f}"
    # A mean that rounds to zero prints as 0, not -0.
    value = f"{mean:.{digits}f}".replace("-0." + "0" * digits, "0." + "0" * digits)
    return value + (f" ± {shown}" if float(shown) > 0 else "")


def markdown_table(
    rows: Sequence[Mapping[str, Any]], *, times: bool = True, metrics: Sequence[str] | None = None
) -> str:
    """The rows of :func:`summarize` as a markdown table: mean ± standard error over
    seeds; the prior criterion also shows (in brackets) its standard error from the
    normalisation's draws, shared by every method of the row group; the last columns are
    the number of seeds and of demonstrations ``N``. Rows of an expert from a dataset show
    :data:`NO_TRUE_REWARD` in the true-reward column, and :data:`DATASET_FOOTNOTE` follows
    the table.

    Args:
        rows: the rows of :func:`summarize`.
        times: include the wall-time column (the one figure that differs between two runs
            of the same jobs).
        metrics: the metric keys to show (default: every measured one).
    """
    # A metric no row measured (e.g. the hypercube column without PolicyWalk) is left out.
    chosen = [(k, h) for k, h in _METRICS if metrics is None or k in metrics]
    chosen = [(k, h) for k, h in chosen if times or k != "seconds"]
    dataset = any(r.get("expert") == "dataset" for r in rows)
    # The true-reward column stays when a dataset row lacks it: its cells say why.
    metrics = [
        (k, h)
        for k, h in chosen
        if any(np.isfinite(r.get(k, np.nan)) for r in rows) or (k == "suboptimality" and dataset)
    ]
    head = ["scenario", "gamma'", "method", *(h for _, h in metrics), "seeds", "N"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        label = str(r["method"]) + (" (not converged)" if r.get("converged") is False else "")
        cells = [str(r["scenario"]), format(r["gamma'"], "g"), label]
        for key, _ in metrics:
            if key == "suboptimality" and r.get("expert") == "dataset":
                cells.append(NO_TRUE_REWARD)
                continue
            if key == "env_suboptimality" and r.get("expert") != "dataset":
                cells.append("= true r")  # a planned expert's true reward is the target's own
                continue
            cell = _fmt(r.get(key, np.nan), r.get(key + "_se", 0.0), 4 if key == "seconds" else 3)
            draws = r.get("expected_suboptimality_draws", float("nan"))
            if key == "expected_suboptimality" and np.isfinite(r[key]) and np.isfinite(draws):
                cell += f" [{draws:.3f}]"
            cells.append(cell)
        n = r.get("n_episodes")
        cells += [str(r["seeds"]), "?" if n is None else str(n)]
        lines.append("| " + " | ".join(cells) + " |")
    if dataset:
        lines += ["", DATASET_FOOTNOTE]
    return "\n".join(lines) + "\n"


#: The true-reward cell of a scenario whose expert is a dataset.
NO_TRUE_REWARD = "—, no true reward: expert from dataset"
#: Said under a table with such rows.
DATASET_FOOTNOTE = (
    "Rows marked *no true reward* have an expert from a recorded dataset: the reward it acted "
    "for is unknown, so they are scored by the prior criterion (the feasible set of the "
    "dataset's empirical policy on the states it visits) and, in *subopt. (target env r)*, by "
    "the target environment's own reward (n/a when it pays none)."
)


def _goal_cells(reward: np.ndarray) -> np.ndarray | None:
    """``(S,)`` bool: the cells of the largest positive reward when the reward is a function
    of the state alone (the grids); ``None`` otherwise (a reward paid on entering a cell,
    as in FrozenLake, sits on its neighbours, which are not the goal)."""
    r = np.asarray(reward)
    if not np.all(r == r[:, :1]) or r.max() <= 0:
        return None
    return r[:, 0] == r.max()


def _layout(config: EnvConfig, model: TabularModel) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``(cliff, goal)`` masks ``(S,)`` of a grid the reward does not show: CliffWalking's
    cliff (its ``_cliff`` layout) and goal (the only terminal state of its model); ``None``
    for environments without a cliff."""
    cliff = getattr(make_env(config).unwrapped, "_cliff", None)
    if cliff is None or np.asarray(cliff).size != model.mdp.n_states:
        return None, None
    return np.asarray(cliff, dtype=bool).ravel(), np.asarray(model.mdp.terminal, dtype=bool)


def plot_run(
    run: ScenarioRun,
    path: Any,
    *,
    methods: Sequence[str] = ("mimic", "centroid"),
) -> Any:
    """The paper-style policy panels of one run: the expert in ``M`` (on its support,
    shaded by its occupancy), then for each target discount the chosen methods in
    ``M'`` shaded by their occupancy there. ``"centroid"`` stands for the centroid of
    the scenario's own model. A method that breaks the budget says so in its title.
    Returns the figure (written to ``path``)."""
    sc = run.scenario
    if sc.grid is None:
        raise ValueError(f"scenario {sc.name!r} has no grid layout to draw (its states are not cells)")
    expert = expert_panel_inputs(run)
    cliff, goal = _layout(sc.source, run.source)
    goal = _goal_cells(run.source.reward) if goal is None else goal
    who = "expert" if sc.expert_dataset is None else "dataset expert"  # its empirical policy
    panels = [PolicyPanel(run.expert, f"{who} in M (gamma={sc.gamma:g})", goal=goal, cliff=cliff, **expert)]
    target_cliff, target_goal = _layout(sc.target, next(iter(run.targets.values())))
    wanted = [f"centroid-{sc.model}" if m == "centroid" else m for m in methods]
    for g, target in run.targets.items():
        forbidden = target.cost.max(axis=1) > 0 if sc.budget is not None else None
        for m in wanted:
            hits = [r for r in run.results if r.method == m and r.target_gamma == g]
            if not hits:
                raise ValueError(f"method {m!r} was not run for gamma'={g:g}; run it first")
            pi = hits[0].policy
            title = f"{m} in M' (gamma'={g:g})"
            if hits[0].violation > 1e-9:
                title += f"\nBREAKS the constraint (cost {hits[0].violation:.2f} > 0)"
            panels.append(
                PolicyPanel(
                    pi,
                    title,
                    occupancy=occupancy(target.mdp, pi),
                    start=np.asarray(target.mdp.initial),
                    forbidden=forbidden,
                    goal=_goal_cells(target.reward) if target_goal is None else target_goal,
                    cliff=target_cliff,
                )
            )
    # The arrows are actions, drawn as the move they make in M: a target that changes the
    # dynamics (reversed arrows, slips) moves the agent elsewhere, which the shading shows.
    caption = (
        "Arrows: the action chosen in each cell, drawn as the move it makes in M; where M' changes "
        "the dynamics the agent may move elsewhere (the shading shows where it goes)."
    )
    caption = textwrap.fill(caption, width=max(60, 40 * len(panels)))  # within the figure's width
    return plot_policy_panels(panels, shape=sc.grid, directions=sc.directions, path=path, caption=caption)
