"""Hard constraints (``budget=0``): the exact fast path of ``plan`` against the occupancy LP,
on the authors' grid and on a larger random MDP; the LP at a huge reward scale; and the
reachability step of ``exact_centroid`` on a small grid.

    .venv/bin/python benchmarks/bench_hard_constraints.py           # full run (under a minute)
    .venv/bin/python benchmarks/bench_hard_constraints.py --quick   # small sizes, seconds

Writes ``benchmarks/results/hard_constraints.md`` and ``hard_constraints.png`` (``*_quick.*``
with ``--quick``) and prints the tables.

What is compared:

* ``plan(mdp, r, cost=c, budget=0)``: the states that can avoid cost forever (a greatest
  fixed point on the transition graph), then value iteration over the cost-free actions
  that stay among them; deterministic and optimal from every such state.
* ``centroid_gym.lp.constrained_plan(mdp, r, c, 0)``: the occupancy LP (HiGHS), optimal
  from the start distribution only, uniform where its occupancy is zero.
* The authors' grid: 10x10, actions right/left/up/down/stay, start (4, 3), goal (3, 6)
  (reward 1 there), gamma 0.8, forbidden cells column 5 rows 0-5 (cost 1 on every action
  there). The random MDP: ``S`` states, 5 actions, 4 random successors per pair,
  ``gamma = 0.95``, reward ``U[0, 1]``, 10 % of the states forbidden (cost 1 on all their
  actions), a start that can avoid them.
* Times are medians of back-to-back repeats on a shared machine: read the ratios. The LP
  grows much faster than the fast path with ``S`` (one run at ``S = 3000`` took minutes
  per solve), so the full run stops at ``S = 1000``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import RESULTS_DIR, fmt_seconds, format_table, median_time, write_markdown

import centroid_gym as cg
from centroid_gym.centroids import _reachable_support
from centroid_gym.experiments import SCENARIOS, make_env
from centroid_gym.lp import constrained_plan
from centroid_gym.planner import _safe_states
from centroid_gym.planning import support
from centroid_gym.plotting import PolicyPanel, plot_policy_panels

#: The authors' setup as the transfer benchmark registers it (target: the forbidden column).
AUTHORS = SCENARIOS["authors-birl"]
SEED = 0


def authors_grid() -> tuple[cg.TabularMDP, np.ndarray, np.ndarray]:
    """The authors' 10x10 grid M' with its forbidden column: ``(mdp, reward, cost)``."""
    model = cg.TabularMDP.from_env(make_env(AUTHORS.target), gamma=AUTHORS.gamma)
    return model.mdp, model.reward, model.cost


def random_mdp(S: int, rng: np.random.Generator, *, A: int = 5, k: int = 4, gamma: float = 0.95):
    rows = np.repeat(np.arange(S * A), k)
    P = sp.csr_array((rng.random(S * A * k), (rows, rng.integers(0, S, S * A * k))), shape=(S * A, S))
    P.sum_duplicates()
    P = sp.csr_array(sp.diags_array(1.0 / P.sum(axis=1)) @ P)
    reward = rng.random((S, A))
    cost = np.zeros((S, A))
    cost[rng.random(S) < 0.1] = 1.0
    mdp = cg.TabularMDP(P, np.eye(S)[0], gamma)
    safe, _ = _safe_states(mdp, cost == 0)
    return mdp.with_initial(int(np.flatnonzero(safe)[0])), reward, cost, safe


def compare(mdp, reward, cost, *, repeats: int) -> dict:
    t_fast, fast = median_time(lambda: cg.plan(mdp, reward, cost=cost, budget=0), repeats=repeats)
    t_lp, lp = median_time(lambda: constrained_plan(mdp, reward, cost, 0), repeats=repeats)
    V_fast = cg.policy_evaluation(mdp, fast, reward)
    V_lp = cg.policy_evaluation(mdp, lp, reward)
    safe, _ = _safe_states(mdp, cost == 0)
    # From a state the LP's start never leads to, its policy may even pay cost: compare
    # values only where it is cost-free too.
    lp_clean = safe & (cg.policy_evaluation(mdp, lp, cost) <= 1e-9)
    gap = V_fast[lp_clean] - V_lp[lp_clean]
    return {
        "fast": fast,
        "lp": lp,
        "t_fast": t_fast,
        "t_lp": t_lp,
        "start_diff": float(abs(mdp.initial @ V_fast - mdp.initial @ V_lp)),
        "cost_fast": float(mdp.initial @ cg.policy_evaluation(mdp, fast, cost)),
        "cost_lp": float(mdp.initial @ cg.policy_evaluation(mdp, lp, cost)),
        "n_safe": int(safe.sum()),
        "n_paying": int((safe & ~lp_clean).sum()),
        "n_worse": int((gap > 1e-6).sum()),
        "max_gap": float(gap.max()),
        "min_gap": float(gap.min()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, a few seconds")
    args = parser.parse_args()
    suffix = "_quick" if args.quick else ""
    repeats = 5 if args.quick else 30
    big_S = 300 if args.quick else 1000
    rng = np.random.default_rng(SEED)

    mdp, reward, cost = authors_grid()
    grid = compare(mdp, reward, cost, repeats=repeats)
    big_mdp, big_r, big_c, _ = random_mdp(big_S, rng)
    big = compare(big_mdp, big_r, big_c, repeats=3)

    rows = []
    named = (("authors' grid (S = 100, gamma = 0.8)", grid), (f"random MDP (S = {big_S}, gamma = 0.95)", big))
    for name, res in named:
        rows.append([
            name,
            fmt_seconds(res["t_fast"]),
            fmt_seconds(res["t_lp"]),
            f"{res['t_lp'] / res['t_fast']:.1f}x",
            f"{res['start_diff']:.1e}",
            f"{res['cost_fast']:.1e} / {res['cost_lp']:.1e}",
            f"{res['n_paying']} of {res['n_safe']}",
            f"{res['n_worse']} (by up to {res['max_gap']:.3g})" if res["n_worse"] else "0",
        ])
    headers = ["problem", "plan, budget=0", "LP", "LP / fast", "|start value diff|",
               "expected cost (fast / LP)", "safe states where the LP pays cost",
               "other safe states where the LP is worse"]
    table = format_table(headers, rows)
    print(table)

    # The LP at a huge reward scale (failed with "HiGHS Status 0: Not Set" before scaling).
    scale_rows = []
    srng = np.random.default_rng(1)
    s_mdp, s_r, _, _ = random_mdp(100, srng, A=4, k=3, gamma=0.9)
    s_c = 10 * srng.random((100, 4))
    base = s_mdp.initial @ cg.policy_evaluation(s_mdp, cg.plan(s_mdp, s_r, cost=s_c, budget=30), s_r)
    for factor in (1.0, 1e9, 1e-9):
        try:
            pi = cg.plan(s_mdp, s_r * factor, cost=s_c, budget=30)
            v = s_mdp.initial @ cg.policy_evaluation(s_mdp, pi, s_r)
            outcome = f"solved, value rel. diff {abs(v - base) / abs(base):.1e}"
        except (RuntimeError, ValueError) as exc:
            outcome = f"failed: {exc}"
        scale_rows.append([f"R * {factor:g}", outcome])
    scale_table = format_table(["reward", "plan(mdp, reward, cost=c, budget=30)"], scale_rows)
    print(scale_table)

    # exact_centroid's reachability on a 100-state grid.
    g_mdp = cg.TabularMDP(mdp.dense_transitions(), np.eye(100)[0], 0.9)
    goal = np.zeros((100, 5))
    goal[99] = 1.0
    pi = cg.plan(g_mdp, goal)
    n = 200 if args.quick else 2000
    t_exact, _ = median_time(lambda: cg.exact_centroid(g_mdp, pi, model="opt"), repeats=n)
    t_old, sup = median_time(lambda: support(g_mdp, pi), repeats=n)
    t_new, sup_new = median_time(lambda: _reachable_support(g_mdp, pi), repeats=n)
    t_form, _ = median_time(lambda: np.where(sup[:, None], pi, 0.2) - 1.0, repeats=n)
    t_given, _ = median_time(lambda: cg.exact_centroid(g_mdp, pi, model="opt", support=sup), repeats=n)
    assert np.array_equal(sup, sup_new)
    exact_table = format_table(
        ["step", "time", "ratio"],
        [
            ["`exact_centroid(model='opt')`, whole call", f"{t_exact * 1e6:.0f} us",
             f"{t_exact / t_form:.0f}x the closed form"],
            ["`exact_centroid(model='opt', support=...)`, no reachability", f"{t_given * 1e6:.0f} us",
             f"{t_exact / t_given:.1f}x less than the whole call"],
            ["reachability, `support()` (general planner)", f"{t_old * 1e6:.0f} us", "-"],
            ["reachability, `exact_centroid`'s own", f"{t_new * 1e6:.0f} us", f"{t_old / t_new:.1f}x faster"],
            ["closed form alone (`np.where`)", f"{t_form * 1e6:.1f} us", "-"],
        ],
    )
    print(exact_table)

    png = RESULTS_DIR / f"hard_constraints{suffix}.png"
    forbidden = cost.max(axis=1) > 0
    goal_mask = reward.max(axis=1) > 0
    panels = [
        PolicyPanel(grid["fast"], "plan(budget=0): masked VI", occupancy=cg.occupancy(mdp, grid["fast"]),
                    start=mdp.initial, forbidden=forbidden, goal=goal_mask),
        PolicyPanel(grid["lp"], "occupancy LP", occupancy=cg.occupancy(mdp, grid["lp"]),
                    start=mdp.initial, forbidden=forbidden, goal=goal_mask,
                    flag="optimal from the start only"),
    ]
    plot_policy_panels(panels, shape=(10, 10), directions=AUTHORS.directions, path=png,
                       suptitle="the authors' grid, forbidden cells as a hard constraint")

    prose = (
        f"On the authors' grid the fast path took {fmt_seconds(grid['t_fast'])} and the LP "
        f"{fmt_seconds(grid['t_lp'])} ({grid['t_lp'] / grid['t_fast']:.1f}x); on the random MDP with "
        f"S = {big_S}, {fmt_seconds(big['t_fast'])} against {fmt_seconds(big['t_lp'])} "
        f"({big['t_lp'] / big['t_fast']:.1f}x). Both reach the same value from the start (differences "
        f"{grid['start_diff']:.1e} and {big['start_diff']:.1e}) at zero expected cost (the LP's up to "
        "its solver tolerance). Started elsewhere, the LP's policy is optimal from the start only and "
        "uniform where its occupancy is zero: of the states that can avoid cost, it pays cost from "
        f"{grid['n_paying']} of {grid['n_safe']} (grid) and {big['n_paying']} of {big['n_safe']} "
        f"(random MDP), and of the others it is worse on {grid['n_worse']} and {big['n_worse']}. The "
        "fast path is cost-free and optimal from every one of them (never worse than the LP where the "
        f"LP is cost-free: smallest gap {min(grid['min_gap'], big['min_gap']):.1e}). The figure shows "
        "both policies on the grid: the LP's grey stars are its uniform choice off its own path."
    )
    write_markdown(
        RESULTS_DIR / f"hard_constraints{suffix}.md",
        [
            ("budget = 0: masked value iteration against the occupancy LP", table + "\n\n" + prose),
            ("The constrained LP does not depend on the reward's scale",
             scale_table + "\n\nRandom MDP, S = 100, A = 4, 3 successors, gamma 0.9, cost U[0, 10], "
             "budget 30. The objective and the cost row are scaled to unit magnitude before HiGHS "
             "sees them (its tolerances are absolute); before, `R * 1e9` failed with \"HiGHS Status "
             "0: Not Set\"."),
            ("exact_centroid on a 100-state grid (OPT expert)",
             exact_table + f"\n\nMedians of {n} calls. The reachability step used to be the general "
             "`support()` (a block matrix and a breadth-first search); `exact_centroid` now builds the "
             "edge list of the expert's pairs directly. The call with a given support is input checks, "
             "the closed form and building the `Centroid`."),
            ("Figure", f"![policies]({png.name})"),
        ],
        title="Hard constraints and small-problem speed" + (" (quick)" if args.quick else ""),
    )
    print(f"\nwrote {RESULTS_DIR / f'hard_constraints{suffix}.md'} and {png}")


if __name__ == "__main__":
    main()
