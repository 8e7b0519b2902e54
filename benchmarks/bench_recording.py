"""Speed of recording and of the dataset file.

    .venv/bin/python benchmarks/bench_recording.py           # 10^5 steps, 10^7 transitions
    .venv/bin/python benchmarks/bench_recording.py --quick   # 10^4 steps, 10^6 transitions

Writes ``benchmarks/results/recording.md`` (or ``recording_quick.md``) and the PNG
beside it, and prints the tables.

* Recorder overhead: stepping ``gym.make("FrozenLake-v1")`` (its default wrappers
  included) with one fixed, pre-drawn action sequence, resetting when an episode ends,
  with and without :class:`ExpertRecorder` around it. The two are timed alternately
  (ABBA) in process CPU time; the ratio of the minima is the least-disturbed estimate.
* ``collect``: wall time of collecting about 10^6 (quick: 10^5) steps from FrozenLake
  with a stochastic (MCE) expert, per step against raw stepping of as many steps with
  uniformly random actions (shorter episodes, so more resets: a rough yardstick).
* The file: ``save`` and ``load`` of 10^7 transitions (episodes of 100 steps) for
  FrozenLake's sizes (S = 16, A = 4) and for the worst case of the format, state and
  action indices that need 64 bits; seconds (median) and bytes per transition.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS_DIR, ResultFiles, format_table
from _timing import median_time, step_loop

import centroid_gym as cg


def recorder_overhead(n_steps: int, repeats: int) -> tuple[float, float, float]:
    """CPU seconds of ``n_steps`` raw and recorded steps (minimum over ``repeats``
    alternating runs, in ABBA order) and the median of the paired ratios."""
    actions = np.random.default_rng(0).integers(0, 4, n_steps).tolist()

    def run(recorded: bool) -> float:
        env = gym.make("FrozenLake-v1")
        env = cg.ExpertRecorder(env) if recorded else env
        start = time.process_time()
        step_loop(env, actions)
        seconds = time.process_time() - start
        assert not recorded or env.n_transitions == n_steps
        return seconds

    raw_times, rec_times = [], []
    for i in range(repeats):
        order = (False, True) if i % 2 == 0 else (True, False)
        for recorded in order:
            (rec_times if recorded else raw_times).append(run(recorded))
    ratios = [r / w for r, w in zip(rec_times, raw_times, strict=True)]
    return min(raw_times), min(rec_times), float(np.median(ratios))


def collect_speed(n_episodes: int) -> tuple[float, int, float]:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    mdp, reward, _ = cg.TabularMDP.from_env(env, gamma=0.95)
    pi = cg.expert_policy(mdp, reward, model="mce", temperature=0.1)
    start = time.perf_counter()
    d = cg.collect(env, pi, n_episodes=n_episodes, seed=0)
    seconds = time.perf_counter() - start
    # Raw stepping of the same number of steps, right after, for the per-step ratio.
    actions = np.random.default_rng(1).integers(0, 4, d.n_transitions).tolist()
    raw, _ = median_time(lambda: step_loop(gym.make("FrozenLake-v1", is_slippery=True), actions), repeats=1)
    return seconds, d.n_transitions, raw


def file_speed(T: int, n_states: int, n_actions: int, repeats: int) -> tuple[float, float, float]:
    rng = np.random.default_rng(0)
    d = cg.Demonstrations(
        states=rng.integers(0, n_states, T, dtype=np.int64),
        actions=rng.integers(0, n_actions, T, dtype=np.int64),
        episode_starts=np.arange(0, T + 1, 100, dtype=np.int64),
        n_states=n_states,
        n_actions=n_actions,
        metadata={"benchmark": "bench_recording"},
    )
    with tempfile.TemporaryDirectory(dir=RESULTS_DIR.parent) as tmp:
        path = os.path.join(tmp, "demos.npz")
        save_s, _ = median_time(lambda: d.save(path), repeats=repeats)
        load_s, back = median_time(lambda: cg.Demonstrations.load(path), repeats=repeats)
        size = os.path.getsize(path)
    assert back == d
    return save_s, load_s, size / T


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, a few seconds")
    args = parser.parse_args()
    n_steps = 10_000 if args.quick else 100_000
    T = 1_000_000 if args.quick else 10_000_000
    n_collect = 4_000 if args.quick else 40_000  # about 25 steps per FrozenLake episode
    repeats = 3 if args.quick else 5

    raw, rec, median_ratio = recorder_overhead(n_steps, 4 * repeats)
    overhead = rec / raw - 1.0
    rows_rec = [[f"{n_steps:,}", f"{raw:.3f}", f"{rec:.3f}", f"{100 * overhead:+.1f}%",
                 f"{100 * (median_ratio - 1):+.1f}%", "<= +10%", "yes" if overhead <= 0.10 else "NO"]]
    coll_s, coll_T, coll_raw = collect_speed(n_collect)
    rows_coll = [[f"{coll_T:,}", f"{coll_s:.2f}", f"{1e6 * coll_s / coll_T:.2f}",
                  f"{1e6 * coll_raw / coll_T:.2f}", f"{coll_s / coll_raw:.2f}"]]
    rows_file = []
    results = {}
    cases = (("S = 16, A = 4 (FrozenLake)", 16, 4), ("S, A >= 2^32 (64-bit indices)", 2**40, 2**33))
    for label, S, A in cases:
        save_s, load_s, bpt = file_speed(T, S, A, repeats)
        results[label] = (save_s, load_s, bpt)
        ok = save_s < 2 and load_s < 2 and bpt <= 17
        rows_file.append([label, f"{T:,}", f"{save_s:.3f}", f"{load_s:.3f}", f"{bpt:.2f}",
                          "< 2 s each, <= 17 B", "yes" if ok else "NO"])

    t_rec = format_table(["steps", "raw CPU s (min)", "recorded CPU s (min)", "overhead (min/min)",
                          "overhead (median of pairs)", "target", "met"], rows_rec)
    t_coll = format_table(["steps", "collect s", "us/step", "raw us/step", "collect / raw"], rows_coll)
    t_file = format_table(["dataset", "transitions", "save s", "load s", "bytes/transition", "target", "met"],
                          rows_file)
    notes = (
        "Measured on a shared 2-core machine while other work ran: absolute times are noisy. The "
        f"recorder overhead is measured in process CPU time over {4 * repeats} alternating runs "
        "(ABBA order); the headline is the ratio of the least-disturbed (minimum) run of each side, "
        "the median of the paired ratios is shown beside it. The file timings are wall-clock medians."
    )
    out = ResultFiles("recording", quick=args.quick)
    text = out.write_markdown(
        [
            ("ExpertRecorder overhead on FrozenLake-v1 (fixed action sequence)", t_rec),
            ("collect from FrozenLake-v1 with an MCE expert", t_coll),
            ("Demonstrations.save / load", t_file),
            ("Notes", notes),
        ],
        title="Recording and dataset speed",
    )
    print(text)

    fig, (ax1, ax2) = out.subplots(1, 2, figsize=(10, 3.8))
    ax1.bar(["raw", "recorded"], [1e6 * raw / n_steps, 1e6 * rec / n_steps], color=["#888", "#3a7"])
    ax1.set_ylabel("CPU microseconds per step (min)")
    ax1.set_title(f"FrozenLake, {n_steps:,} steps: overhead {100 * overhead:+.1f}%")
    labels = list(results)
    x = np.arange(len(labels))
    ax2.bar(x - 0.2, [results[k][0] for k in labels], 0.4, label="save")
    ax2.bar(x + 0.2, [results[k][1] for k in labels], 0.4, label="load")
    ax2.axhline(2.0, color="red", lw=1, ls="--", label="2 s target")
    ax2.set_xticks(x, [f"{k}\n{results[k][2]:.1f} B/transition" for k in labels], fontsize=8)
    ax2.set_ylabel("seconds")
    ax2.set_title(f"{T:,} transitions")
    ax2.legend()
    fig.tight_layout()
    out.save_figure(fig)


if __name__ == "__main__":
    main()
