"""Speed of the centroid estimators and of the reward wrapper.

    .venv/bin/python benchmarks/bench_centroids.py           # 10^7 transitions, 10^5 steps
    .venv/bin/python benchmarks/bench_centroids.py --quick   # 10^6 transitions, 3x10^4 steps

Writes ``benchmarks/results/centroids.md`` (or ``centroids_quick.md``) and the PNG
beside it, and prints the tables.

* ``estimate_centroid`` (MCE, so counting plus the log of the clipped policy) on
  10^7 transitions (S = 10^4, A = 5, random states and actions, episodes of 100 steps),
  every-occurrence and first-visit counting, against a bare ``np.bincount`` over the
  same precomputed ``s * A + a`` index: the floor of any counting estimator. Targets:
  at most 3x (every occurrence) and 10x (first visit).
* ``CentroidReward`` on ``gym.make("FrozenLake-v1")`` (its default wrappers included):
  stepping one fixed, pre-drawn action sequence, resetting when an episode ends, with
  and without the wrapper. Target: at most +10%.

Each pair is timed alternately (the baseline, then the measured code, repeated) and the
ratio is of the medians, so both sides see the same load of a shared machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import RESULTS_DIR, format_table, save_figure, step_loop, write_markdown

import centroid_gym as cg


def alternate(baseline, measured, *, repeats: int) -> tuple[float, float]:
    """Median seconds of ``baseline`` and of ``measured``, run alternately."""
    base, meas = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        baseline()
        base.append(time.perf_counter() - t)
        t = time.perf_counter()
        measured()
        meas.append(time.perf_counter() - t)
    return statistics.median(base), statistics.median(meas)


def estimator_rows(n_transitions: int, repeats: int) -> list[list[str]]:
    S, A, H = 10_000, 5, 100
    rng = np.random.default_rng(0)
    demos = cg.Demonstrations(
        states=rng.integers(0, S, n_transitions),
        actions=rng.integers(0, A, n_transitions),
        episode_starts=np.arange(0, n_transitions + 1, H),
        n_states=S,
        n_actions=A,
    )
    index = demos.states * A + demos.actions  # precomputed: the bare count gets it free

    def bare() -> np.ndarray:
        return np.bincount(index, minlength=S * A)

    # Same counts as the floor (every occurrence): the benchmark checks what it times.
    check = cg.estimate_centroid(demos, model="mce")
    assert np.array_equal(check.counts.ravel(), bare())
    rows = []
    for first_visit, target in ((False, 3.0), (True, 10.0)):
        base, meas = alternate(
            bare,
            lambda fv=first_visit: cg.estimate_centroid(demos, model="mce", first_visit=fv),
            repeats=repeats,
        )
        ratio = meas / base
        rows.append(
            [
                "first visit" if first_visit else "every occurrence",
                f"{n_transitions:,}",
                f"{base * 1e3:.1f}",
                f"{meas * 1e3:.1f}",
                f"{ratio:.2f}x",
                f"<= {target:g}x",
                "yes" if ratio <= target else "NO",
            ]
        )
    return rows


def wrapper_rows(n_steps: int, repeats: int) -> list[list[str]]:
    actions = np.random.default_rng(0).integers(0, 4, n_steps).tolist()
    raw = gym.make("FrozenLake-v1")
    mdp, reward, _ = cg.TabularMDP.from_env(raw, gamma=0.95)
    centroid = cg.exact_centroid(mdp, cg.plan(mdp, reward), model="mce")
    wrapped = cg.CentroidReward(gym.make("FrozenLake-v1"), centroid)
    assert step_loop(raw, actions) == step_loop(wrapped, actions)  # same trajectories
    base, meas = alternate(
        lambda: step_loop(raw, actions), lambda: step_loop(wrapped, actions), repeats=repeats
    )
    overhead = meas / base - 1.0
    return [
        [
            f"{n_steps:,}",
            f"{base / n_steps * 1e6:.2f}",
            f"{meas / n_steps * 1e6:.2f}",
            f"{overhead:+.1%}",
            "<= +10%",
            "yes" if overhead <= 0.10 else "NO",
        ]
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10x smaller sizes")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    n_transitions = 10**6 if args.quick else 10**7
    n_steps = 3 * 10**4 if args.quick else 10**5

    est = estimator_rows(n_transitions, args.repeats)
    est_headers = ["counting", "transitions", "bincount ms", "estimate ms", "ratio", "target", "met"]
    wrap = wrapper_rows(n_steps, args.repeats)
    wrap_headers = ["steps", "raw us/step", "wrapped us/step", "overhead", "target", "met"]
    est_table, wrap_table = format_table(est_headers, est), format_table(wrap_headers, wrap)
    print(est_table, "", wrap_table, sep="\n")

    name = "centroids_quick" if args.quick else "centroids"
    write_markdown(
        RESULTS_DIR / f"{name}.md",
        [
            ("estimate_centroid (MCE) vs a bare np.bincount, S = 10^4, A = 5", est_table),
            ("CentroidReward overhead on FrozenLake-v1 (fixed action sequence)", wrap_table),
            (
                "Notes",
                "Measured on a shared 2-core machine while other work ran: absolute times are "
                "noisy; each ratio is of medians of alternating runs under the same load "
                f"({args.repeats} repeats).",
            ),
        ],
        title="Centroid estimation and reward-wrapper speed",
    )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    labels = ["every occurrence\n/ bincount", "first visit\n/ bincount", "wrapper\n/ raw step"]
    ratios = [float(r[4].rstrip("x")) for r in est] + [1.0 + float(wrap[0][3].rstrip("%")) / 100]
    targets = [3.0, 10.0, 1.10]
    ax.bar(labels, ratios, color=["tab:blue", "tab:blue", "tab:green"])
    ax.scatter(labels, targets, marker="_", s=900, color="tab:red", label="target (at most)")
    ax.set_ylabel("time ratio")
    ax.set_yscale("log")
    ax.legend(loc="upper left")
    ax.set_title(f"{n_transitions:,} transitions; {n_steps:,} FrozenLake steps")
    save_figure(fig, RESULTS_DIR / f"{name}.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
