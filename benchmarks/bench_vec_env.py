"""Cost per step of the VecEnv reward wrappers, at 1, 8 and 64 environments.

    .venv/bin/python benchmarks/bench_vec_env.py           # 5 repeats, 3,200 env-steps each
    .venv/bin/python benchmarks/bench_vec_env.py --quick   # 3 repeats, 1,280 env-steps each

Writes ``benchmarks/results/vec_env.md`` (or ``vec_env_quick.md``) and the PNG beside
it, and prints the table.

Three ways to step ``n`` copies of an environment (SB3's ``make_vec_env``, a
``DummyVecEnv`` with ``Monitor`` inside each copy), timed over the same pre-drawn actions:

* **raw**: the ``VecEnv`` alone (the environment's own reward), the floor;
* **per-env wrapper**: ``make_vec_env(lambda: CentroidReward(Monitor(env), centroid))``,
  one Python lookup per environment and step;
* **VecEnv wrapper**: ``VecCentroidReward(make_vec_env(env), centroid)``, one numpy
  gather over the ``n`` environments per step.

Two rewards: the tabular centroid on FrozenLake 8x8 (``CentroidReward`` against
``VecCentroidReward``), and a ``LearnedCentroid`` (an MLP of two 64-unit layers) on
CartPole (``LearnedCentroidReward`` against ``VecLearnedCentroidReward``: one network
call per environment and step against one per step). The cost of a wrapper is its time
minus the raw time, per environment-step (``n`` of them per ``VecEnv.step``). The three
ways are timed alternately, repeat after repeat, and each figure is the median of the
repeats, so all three see the same load of the shared machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import RESULTS_DIR, format_table, save_figure, write_markdown

import centroid_gym as cg
from centroid_gym.vec_env import VecCentroidReward, VecLearnedCentroidReward

N_ENVS = (1, 8, 64)


def lake() -> gym.Env:
    return gym.make("FrozenLake-v1", map_name="8x8", is_slippery=True)


def cartpole() -> gym.Env:
    return gym.make("CartPole-v1")


def learned_centroid() -> cg.LearnedCentroid:
    """A LearnedCentroid fitted on random CartPole-like rows (its speed, not its quality, is timed)."""
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(2_000, 4))
    return cg.LearnedCentroid(model="mce", hidden=(64, 64), max_epochs=3, seed=0).fit(
        obs, (obs[:, 2] + 0.3 * obs[:, 3] > 0).astype(np.int64)
    )


def builders(kind: str, n: int) -> dict:
    """Name -> a function that builds the VecEnv of ``n`` environments for that way."""
    if kind == "tabular":
        table = np.random.default_rng(1).normal(size=(64, 4))
        return {
            "raw": lambda: make_vec_env(lake, n_envs=n),
            "per-env wrapper": lambda: make_vec_env(
                lambda: cg.CentroidReward(Monitor(lake()), table), n_envs=n
            ),
            "VecEnv wrapper": lambda: VecCentroidReward(make_vec_env(lake, n_envs=n), table),
        }
    learned = learned_centroid()
    return {
        "raw": lambda: make_vec_env(cartpole, n_envs=n),
        "per-env wrapper": lambda: make_vec_env(
            lambda: cg.LearnedCentroidReward(Monitor(cartpole()), learned), n_envs=n
        ),
        "VecEnv wrapper": lambda: VecLearnedCentroidReward(make_vec_env(cartpole, n_envs=n), learned),
    }


def time_steps(venv, actions: np.ndarray) -> float:
    """Seconds to step ``venv`` through ``actions`` (``(T, n)``) from a seeded reset."""
    venv.seed(0)
    venv.reset()
    start = time.perf_counter()
    for row in actions:
        venv.step(row)
    return time.perf_counter() - start


def measure(kind: str, n: int, env_steps: int, repeats: int) -> dict[str, float]:
    """Median seconds per environment-step of each way, for ``n`` environments."""
    n_actions = 4 if kind == "tabular" else 2
    actions = np.random.default_rng(2).integers(n_actions, size=(max(1, env_steps // n), n))
    envs = {name: build() for name, build in builders(kind, n).items()}
    times: dict[str, list[float]] = {name: [] for name in envs}
    for venv in envs.values():  # one warm-up pass each (imports, first network call)
        time_steps(venv, actions[:10])
    for _ in range(repeats):
        for name, venv in envs.items():
            times[name].append(time_steps(venv, actions) / actions.size)
    return {name: statistics.median(ts) for name, ts in times.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 repeats of 1,280 env-steps")
    parser.add_argument("--out", default=str(RESULTS_DIR), help="results folder")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    repeats, env_steps = (3, 1_280) if args.quick else (5, 3_200)
    t0 = time.perf_counter()
    results = {
        kind: {n: measure(kind, n, env_steps, repeats) for n in N_ENVS} for kind in ("tabular", "learned")
    }
    rows = []
    for kind, label in (("tabular", "centroid, FrozenLake 8x8"), ("learned", "learned centroid, CartPole")):
        for n in N_ENVS:
            r = results[kind][n]
            per_env, vec = r["per-env wrapper"] - r["raw"], r["VecEnv wrapper"] - r["raw"]
            rows.append([label, str(n), f"{r['raw'] * 1e6:.1f}", f"{r['per-env wrapper'] * 1e6:.1f}",
                         f"{r['VecEnv wrapper'] * 1e6:.1f}", f"{per_env * 1e6:.1f}", f"{vec * 1e6:.1f}",
                         f"{per_env / vec:.1f}x" if vec > 0 else "-"])
    headers = ["reward", "n_envs", "raw VecEnv (us/env-step)", "per-env wrapper (us)",
               "VecEnv wrapper (us)", "cost of per-env wrapper (us)", "cost of VecEnv wrapper (us)",
               "ratio of costs"]
    table = format_table(headers, rows)
    print(table)
    total = time.perf_counter() - t0

    def cost(kind: str, n: int, way: str) -> float:
        return (results[kind][n][way] - results[kind][n]["raw"]) * 1e6

    def compare(kind: str, n: int) -> str:
        per_env, vec = cost(kind, n, "per-env wrapper"), cost(kind, n, "VecEnv wrapper")
        cheaper = "the VecEnv wrapper" if vec < per_env else "the per-env wrapper"
        return f"{n} env{'s' if n > 1 else ''}: {vec:.1f} us against {per_env:.1f} us ({cheaper} cheaper)"

    prose = "\n\n".join(
        f"**{label}**, added time per environment-step, VecEnv wrapper against per-env wrapper: "
        + "; ".join(compare(kind, n) for n in N_ENVS)
        + "."
        for kind, label in (("tabular", "Tabular centroid"), ("learned", "Learned centroid"))
    ) + (
        "\n\nThe VecEnv wrapper pays a fixed cost per `VecEnv.step` (a few numpy calls: the checks, "
        "one gather or one network call), the per-env wrapper a cost per environment (one Python "
        "lookup, or one network call on one row): so the per-env wrapper is the cheaper for few "
        "environments, and the batched one wins as their number grows, by far the most for the "
        "learned centroid, whose network call costs about the same for 1 row as for 64. A cost "
        "within the noise of the raw time (a shared machine) can come out slightly negative."
    )
    name = "vec_env_quick" if args.quick else "vec_env"
    write_markdown(
        Path(args.out) / f"{name}.md",
        [
            ("Cost per environment-step", table),
            ("What it shows", prose),
            ("How it is measured", (
                f"Each figure is the median over {repeats} repeats of {env_steps:,} environment-steps "
                "(the same pre-drawn actions for the three ways, from a seeded reset), divided by the "
                "number of environment-steps; the three ways are timed alternately within each repeat. "
                "'cost' is the time minus the raw VecEnv's (Monitor inside every copy in all three). "
                "One torch thread. "
                f"Run time {total:.0f} s on a shared, loaded 2-core machine: read the ratios, not the "
                "absolute times."
            )),
        ],
        title="VecEnv reward wrappers: cost per step",
    )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, kind, title in ((axes[0], "tabular", "tabular centroid (FrozenLake 8x8)"),
                            (axes[1], "learned", "learned centroid, MLP 64x64 (CartPole)")):
        for way, colour, style in (("raw", "0.4", "s--"), ("per-env wrapper", "tab:orange", "o-"),
                                   ("VecEnv wrapper", "tab:blue", "o-")):
            label = "raw VecEnv (no reward wrapper)" if way == "raw" else way
            ax.plot(N_ENVS, [results[kind][n][way] * 1e6 for n in N_ENVS], style, color=colour, label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(N_ENVS, [str(n) for n in N_ENVS])
        ax.set_xlabel("environments in the VecEnv")
        ax.set_ylabel("time per environment-step (us)")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle("Stepping a VecEnv with the reward replaced (median, lower is better)", fontsize=11)
    fig.tight_layout()
    save_figure(fig, Path(args.out) / f"{name}.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
