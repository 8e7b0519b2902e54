"""Speed of the environment suite.

    .venv/bin/python benchmarks/bench_envs.py           # 5 repeats, 20,000 steps a side
    .venv/bin/python benchmarks/bench_envs.py --quick   # 3 repeats, 5,000 steps a side

Writes ``benchmarks/results/envs.md`` (or ``envs_quick.md``) and the PNG beside it, and
prints the tables.

* ``MiniGridTabular``: building the exact model by exhaustive simulation, for the five
  MiniGrid layouts the suite supports. Target: FourRooms (about a thousand states) in
  under 5 s.
* Stepping ``GridWorldEnv`` against stepping FrozenLake, both unwrapped and both through
  ``gym.make`` (its default wrappers), deterministic and slippery (FrozenLake's 1/3
  success rate against the gridworld's slip 0.2), one fixed pre-drawn action sequence,
  resetting when an episode ends. Target: the gridworld at least as fast (ratio <= 1).
* ``GridWorldEnv.tabular_model()`` for growing grids (vectorised: no loop over states).

Each pair is timed alternately (FrozenLake, then the gridworld, repeated) and the ratio
is of the medians, so both sides see the same load of a shared machine.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import centroid_envs as ce
import gymnasium as gym
import minigrid  # noqa: F401  (registers the MiniGrid ids)
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import RESULTS_DIR, fmt_seconds, format_table, median_time, save_figure, write_markdown

LAYOUTS = {
    "MiniGrid-Empty-8x8-v0": None,
    "MiniGrid-DistShift1-v0": None,
    "MiniGrid-DistShift2-v0": None,
    "MiniGrid-LavaGapS7-v0": 0,
    "MiniGrid-FourRooms-v0": 0,
    "MiniGrid-DoorKey-6x6-v0": 0,
}


def bench_minigrid(repeats: int) -> tuple[list[list[str]], list[float]]:
    rows, times = [], []
    for env_id, seed in LAYOUTS.items():
        env = gym.make(env_id)
        seconds, tab = median_time(
            lambda env=env, seed=seed: ce.MiniGridTabular(env, seed=seed), repeats=repeats
        )
        target = "< 5 s: " + ("yes" if seconds < 5.0 else "NO") if "FourRooms" in env_id else ""
        rows.append([env_id, str(tab.observation_space.n), fmt_seconds(seconds), target])
        times.append(seconds)
    return rows, times


def _stepper(env: gym.Env, actions: list[int]):
    def run() -> None:
        env.reset(seed=0)
        step = env.step
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                env.reset()

    return run


def bench_steps(n_steps: int, repeats: int) -> tuple[list[list[str]], list[tuple[str, float, float]]]:
    rng = np.random.default_rng(0)
    grid_actions = rng.integers(5, size=n_steps).tolist()
    lake_actions = rng.integers(4, size=n_steps).tolist()
    pairs = {
        "deterministic, unwrapped": (
            gym.make("FrozenLake-v1", is_slippery=False).unwrapped,
            gym.make("centroid_gym/GridWorld-v0").unwrapped,
        ),
        "deterministic, gym.make": (
            gym.make("FrozenLake-v1", is_slippery=False),
            gym.make("centroid_gym/GridWorld-v0"),
        ),
        "slippery, unwrapped": (
            gym.make("FrozenLake-v1", is_slippery=True).unwrapped,
            gym.make("centroid_gym/GridWorld-v0", slip=0.2).unwrapped,
        ),
    }
    rows, plot = [], []
    for name, (lake, grid) in pairs.items():
        run_lake, run_grid = _stepper(lake, lake_actions), _stepper(grid, grid_actions)
        run_lake()  # warm up
        run_grid()
        t_lake, t_grid = [], []
        for _ in range(repeats):  # alternate, so both see the same load
            t0 = time.perf_counter()
            run_lake()
            t1 = time.perf_counter()
            run_grid()
            t2 = time.perf_counter()
            t_lake.append(t1 - t0)
            t_grid.append(t2 - t1)
        lake_us = statistics.median(t_lake) / n_steps * 1e6
        grid_us = statistics.median(t_grid) / n_steps * 1e6
        ratio = grid_us / lake_us
        rows.append(
            [name, f"{lake_us:.2f}", f"{grid_us:.2f}", f"{ratio:.2f}", "yes" if ratio <= 1.0 else "NO"]
        )
        plot.append((name, lake_us, grid_us))
    return rows, plot


def bench_model(repeats: int, sizes: tuple[int, ...]) -> list[list[str]]:
    rows = []
    for size in sizes:
        env = ce.GridWorldEnv(size=size, slip=0.1)
        seconds, model = median_time(lambda env=env: env.tabular_model(gamma=0.99), repeats=repeats)
        rows.append([f"{size}x{size}", str(model.mdp.n_states), str(model.mdp.P.nnz), fmt_seconds(seconds)])
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and steps")
    args = parser.parse_args(argv)
    repeats, n_steps = (3, 5_000) if args.quick else (5, 20_000)
    sizes = (10, 100, 300) if args.quick else (10, 100, 300, 500)

    mg, build = bench_minigrid(repeats)
    steps, plot = bench_steps(n_steps, repeats)
    model = bench_model(repeats, sizes)

    sections = [
        (
            "MiniGridTabular: building the exact model (median of repeats)",
            format_table(["environment", "states", "build time", "target"], mg),
        ),
        (
            f"Stepping: microseconds per step (median of {repeats} runs of {n_steps} steps, alternated)",
            format_table(["setting", "FrozenLake", "GridWorld", "ratio", "GridWorld as fast"], steps),
        ),
        (
            "GridWorldEnv.tabular_model() (slip 0.1: six successors a pair)",
            format_table(["grid", "states", "nonzeros", "time"], model),
        ),
    ]
    name = "envs_quick" if args.quick else "envs"
    text = write_markdown(
        RESULTS_DIR / f"{name}.md",
        sections,
        title="Environment suite: speed (a shared 2-core machine: ratios are the figure, times are rough)",
    )
    print(text)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    labels = [row[0].replace("MiniGrid-", "").replace("-v0", "") for row in mg]
    ax1.barh(labels, build, color="tab:blue")
    ax1.axvline(5.0, color="tab:red", linestyle="--", label="target 5 s (FourRooms)")
    ax1.set_xscale("log")
    ax1.set_xlabel("model build time (s)")
    ax1.legend(loc="lower right")
    x = np.arange(len(plot))
    ax2.bar(x - 0.2, [p[1] for p in plot], width=0.4, label="FrozenLake")
    ax2.bar(x + 0.2, [p[2] for p in plot], width=0.4, label="GridWorld")
    ax2.set_xticks(x, [p[0] for p in plot], fontsize=8)
    ax2.set_ylabel("microseconds per step")
    ax2.legend()
    fig.tight_layout()
    save_figure(fig, RESULTS_DIR / f"{name}.png")


if __name__ == "__main__":
    main()
