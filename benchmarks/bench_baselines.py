"""Wall time of the baselines against the closed-form centroid, and MaxEnt IRL against
the ``irl-maxent`` package.

    .venv/bin/python benchmarks/bench_baselines.py           # PolicyWalk 10^5 steps
    .venv/bin/python benchmarks/bench_baselines.py --quick   # PolicyWalk 10^4 steps

Writes ``benchmarks/results/baselines.md`` (or ``baselines_quick.md``) and the PNG
beside it, and prints the tables.

* The setting of Bajgar et al. 2024: the paper's gridworld (10x10 and 12x12, five
  actions, deterministic), gamma = 0.9, a Boltzmann expert (beta = 1) of the goal reward,
  50 demonstration pairs (5 episodes of 10 steps). The target MDP is the reversed grid.
  Timed, one after the other within each repeat (medians over the repeats, ratios to
  the centroid of the same run): ``estimate_centroid`` (BIRL) + ``plan``; MIMIC from the
  demonstrations; BC transfer; best case (BIRL); MaxEnt IRL (200 gradient steps) +
  plan; PolicyWalk (delta = 0.05, beta = 1) + plan, with its acceptance rate, effective
  sample size and re-plans.
* MaxEnt: ``maxent_irl`` and ``irl_maxent.maxent.irl`` for the same number of gradient
  steps on the same 12x12 grid with a terminal goal (``irl-maxent`` iterates its
  undiscounted forward pass until the goal absorbs the mass, so it needs one). Its
  model is state-only rewards and undiscounted; ours state-action and discounted: the
  work per gradient step (a policy from a reward, then its visitation) is what is
  compared, with the same learning rate (plain gradient ascent on visitation counts).
  Target: ours at least 10x faster.
* One BLAS thread (``OPENBLAS_NUM_THREADS=1`` unless set): on a small shared machine
  threaded OpenBLAS makes small dense solves 10-30x slower.
"""

from __future__ import annotations

import os

# One BLAS thread: on a small shared machine, threaded OpenBLAS makes a 144 x 144 solve
# 10-30x slower. Set before numpy is imported; both sides of every ratio share it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import ResultFiles, format_table
from centroid_envs.gridworld import GridWorldEnv

import centroid_gym as cg
from centroid_gym.baselines import bc_transfer, best_case, maxent_irl, mimic, policy_walk

GAMMA, BETA, DELTA = 0.9, 1.0, 0.05
MAXENT_STEPS = 200
#: The learning rate of both MaxEnt implementations in their comparison: both take plain
#: gradient-ascent steps on visitation counts; irl-maxent's backward pass overflows on
#: 12x12 at rates much larger than this.
MAXENT_COMPARE_LR = 0.005


def setting(size: int):
    source, reward, _ = GridWorldEnv(size=size).tabular_model(gamma=GAMMA)
    target = GridWorldEnv(size=size, reversed=True).tabular_model(gamma=GAMMA).mdp
    _, Q = cg.value_iteration(source, reward)
    expert = cg.boltzmann_policy(Q, temperature=BETA)
    demos = cg.sample_demonstrations(source, expert, n_episodes=5, horizon=10, seed=size)
    return source, target, demos


def time_baselines(size: int, *, repeats: int, pw_samples: int, pw_repeats: int) -> tuple[list, dict]:
    source, target, demos = setting(size)
    rng = np.random.default_rng(0)
    methods = {
        "centroid (estimate_centroid + plan)": lambda: cg.plan(
            target, cg.estimate_centroid(demos, model="birl").reward
        ),
        "MIMIC": lambda: mimic(target, demos, gamma=GAMMA).policy,
        "BC transfer": lambda: bc_transfer(target, demos).policy,
        "best case (BIRL)": lambda: best_case(source, target, demos, model="birl", rng=rng).policy,
        f"MaxEnt IRL ({MAXENT_STEPS} steps) + plan": lambda: maxent_irl(
            source, demos, solver="ascent", alpha=0.0, max_iter=MAXENT_STEPS, tol=1e-12, target=target
        ).policy,
    }
    times: dict[str, list[float]] = {name: [] for name in methods}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cg.ConvergenceWarning)  # MaxEnt runs all its steps
        for _ in range(repeats):
            for name, fn in methods.items():
                t = time.perf_counter()
                fn()
                times[name].append(time.perf_counter() - t)
    pw_name = f"PolicyWalk ({pw_samples} steps) + plan"
    times[pw_name] = []
    pw = None
    for i in range(pw_repeats):
        t = time.perf_counter()
        pw = policy_walk(source, demos, n_samples=pw_samples, burn_in=0, step_size=DELTA,
                         temperature=BETA, target=target, rng=np.random.default_rng(i))
        times[pw_name].append(time.perf_counter() - t)
        # The centroid again, right after, so the ratio sees the same load.
        t = time.perf_counter()
        methods["centroid (estimate_centroid + plan)"]()
        times["centroid (estimate_centroid + plan)"].append(time.perf_counter() - t)
    med = {name: statistics.median(ts) for name, ts in times.items()}
    base = med["centroid (estimate_centroid + plan)"]
    rows = [[f"{size}x{size}", name, f"{med[name] * 1e3:.2f} ms", f"{med[name] / base:.1f}x"] for name in med]
    info = {
        "size": size,
        "median": med,
        "pw_steps": pw_samples,
        "acceptance": pw.acceptance_rate,
        "ess_min": float(pw.ess.min()),
        "ess_median": float(np.median(pw.ess)),
        "replans": pw.n_replans,
        "us_per_step": med[pw_name] / pw_samples * 1e6,
    }
    return rows, info


def terminal_grid(size: int) -> tuple[cg.TabularMDP, np.ndarray]:
    """The gridworld with its goal (bottom-right) terminal, as each library models it:
    ours absorbing (the termination convention), and ``p[from, to, action]`` of the grid
    itself for ``irl-maxent``, which cuts the goal's outgoing transitions in its forward
    pass and needs them in its backward pass."""
    env = GridWorldEnv(size=size)
    S, A = size * size, 5
    goal = S - 1
    P = np.zeros((S, A, S))
    P[np.arange(S)[:, None], np.arange(A), env.next_state] = 1.0
    p_transition = np.transpose(P, (0, 2, 1)).copy()
    P[goal] = 0.0
    P[goal, :, goal] = 1.0
    mdp = cg.TabularMDP(P, np.eye(S)[0], GAMMA, terminal=np.arange(S) == goal)
    return mdp, p_transition


def maxent_comparison(size: int, *, steps: int, repeats: int) -> tuple[list, dict]:
    from irl_maxent import maxent as irlm
    from irl_maxent import optimizer as irlo
    from irl_maxent.trajectory import Trajectory

    mdp, p_transition = terminal_grid(size)
    S = mdp.n_states
    reward = np.zeros((S, 5))
    reward[S - 2] = 1.0  # next to the goal: the expert walks there and ends
    _, Q = cg.value_iteration(mdp, reward)
    expert = cg.boltzmann_policy(Q, temperature=BETA)
    # Episodes end at the terminal goal (the termination convention): no steps from it.
    demos = cg.sample_demonstrations(mdp, expert, n_episodes=5, horizon=10, seed=1)
    nxt = GridWorldEnv(size=size).next_state  # (S, A) deterministic successor
    trajectories = [
        Trajectory([(int(s), int(a), int(nxt[s, a])) for s, a in zip(st, ac, strict=True)])
        for st, ac in demos
    ]

    class FixedSteps(irlo.Sga):
        """Gradient ascent that stops moving after ``steps`` steps, which ends ``irl``'s loop."""

        def reset(self, parameters):
            super().reset(parameters)
            self.count = 0

        def step(self, grad, *args, **kwargs):
            if self.count < steps:
                super().step(grad, *args, **kwargs)
            self.count += 1

    def theirs():
        opt = FixedSteps(lr=MAXENT_COMPARE_LR)
        learned = irlm.irl(p_transition, np.eye(S), [S - 1], trajectories, opt, irlo.Constant(0.0), eps=1e-12)
        if not np.all(np.isfinite(learned)):
            raise RuntimeError("irl-maxent produced a non-finite reward (overflow in its backward pass)")
        return opt.count

    def ours():
        return maxent_irl(
            mdp, demos, solver="ascent", alpha=0.0, max_iter=steps, tol=1e-12, learning_rate=MAXENT_COMPARE_LR
        ).n_iter

    t_ours, t_theirs = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cg.ConvergenceWarning)
        for _ in range(repeats):
            t = time.perf_counter()
            n_theirs = theirs()
            t_theirs.append(time.perf_counter() - t)
            t = time.perf_counter()
            n_ours = ours()
            t_ours.append(time.perf_counter() - t)
    # irl() takes one more gradient evaluation after the last step (the one that moves nothing).
    assert n_ours == steps and n_theirs == steps + 1, (n_ours, n_theirs)
    a, b = statistics.median(t_ours), statistics.median(t_theirs)
    grid = f"{size}x{size} + terminal goal"
    rows = [
        [grid, "maxent_irl (ours)", steps, f"{a * 1e3:.1f} ms", f"{a / steps * 1e3:.2f} ms"],
        [grid, "irl_maxent.maxent.irl", steps + 1, f"{b * 1e3:.1f} ms", f"{b / (steps + 1) * 1e3:.2f} ms"],
    ]
    return rows, {"ours": a, "theirs": b, "speedup": (b / (steps + 1)) / (a / steps)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer PolicyWalk steps and repeats")
    args = parser.parse_args()
    repeats = 3 if args.quick else 5
    pw_samples = 10_000 if args.quick else 100_000
    pw_repeats = 1 if args.quick else 3
    rows, infos = [], []
    for size in (10, 12):
        r, info = time_baselines(size, repeats=repeats, pw_samples=pw_samples, pw_repeats=pw_repeats)
        rows += r
        infos.append(info)
    table = format_table(["grid", "method", "median wall time", "vs centroid"], rows)
    pw_rows = [
        [f"{i['size']}x{i['size']}", i["pw_steps"], f"{i['acceptance']:.3f}", f"{i['ess_min']:.0f}",
         f"{i['ess_median']:.0f}", i["replans"], f"{i['us_per_step']:.0f} us",
         f"{i['us_per_step']:.0f} s"]
        for i in infos
    ]
    pw_table = format_table(
        ["grid", "steps", "acceptance", "ESS min", "ESS median", "re-plans", "per step",
         "10^6 steps (extrapolated)"],
        pw_rows,
    )
    me_rows, me = maxent_comparison(12, steps=MAXENT_STEPS if not args.quick else 50, repeats=3)
    me_table = format_table(
        ["MDP", "implementation", "gradient steps", "median wall time", "per step"], me_rows
    )
    verdict = f"ours is {me['speedup']:.1f}x faster per gradient step (target: >= 10x)"
    print(table, "\n\n", pw_table, "\n\n", me_table, "\n", verdict, sep="")

    out = ResultFiles("baselines", quick=args.quick)
    notes = (
        "Measured on a shared 2-core machine while other work ran: absolute times are noisy; "
        "the ratios compare methods timed back to back in the same run (medians). "
        "Published PolicyWalk runs (Bajgar et al. 2024, 10^6 steps, their machine): 646 s on 6x6 "
        "and 2466 s on 12x12; the last column above extrapolates our per-step time linearly."
    )
    out.write_markdown(
        [
            ("Baselines against the centroid (gamma 0.9, 50 demonstration pairs, reversed target)", table),
            ("PolicyWalk chain", pw_table),
            ("MaxEnt IRL against irl-maxent", me_table + "\n\n" + verdict),
            ("Notes", notes),
        ],
        title="Baselines: wall time",
    )
    fig, ax = out.subplots(figsize=(8, 4))
    names = list(infos[0]["median"])
    x = np.arange(len(names))
    for k, info in enumerate(infos):
        ax.bar(x + 0.4 * k - 0.2, [info["median"][n] for n in names], width=0.4,
               label=f"{info['size']}x{info['size']}")
    ax.set_yscale("log")
    ax.set_xticks(x, [n.replace(" + plan", "").replace(" (", "\n(") for n in names], fontsize=7)
    ax.set_ylabel("median wall time (s)")
    ax.set_title("Baselines vs the closed-form centroid")
    ax.legend()
    out.save_figure(fig)


if __name__ == "__main__":
    main()
