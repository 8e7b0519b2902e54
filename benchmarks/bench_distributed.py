"""Scale-out on Ray: a sweep serial vs on Ray, Ray's overhead per task, parallel collection.

    .venv/bin/python benchmarks/bench_distributed.py           # full (about 8 minutes here)
    .venv/bin/python benchmarks/bench_distributed.py --quick   # smaller (about 2 minutes)
    .venv/bin/python benchmarks/bench_distributed.py --address auto   # on an existing cluster

Measured (wall time, medians over repeats; the machine has 2 cores shared with other
work, so the ratios are the figure, not the seconds):

Every figure is the median of 3 runs, the runs of the compared settings interleaved.

1. Ray start-up: ``ray.init`` of a local instance with 2 CPUs.
2. Real sweeps: the job list of ``benchmarks/transfer.py --quick``, and every dataset job
   of the sample-complexity benchmark
   (``benchmarks/sample_complexity.py``: 3 models x 8 N x 20 datasets = 480 jobs; quick:
   6 N x 6 = 108), through ``run_sweep`` serially, on Ray with 2 workers, and on Ray with
   10 jobs per task (``batch=10``); the result tables are checked to be the same bytes.
3. A synthetic CPU-bound sweep: 40 jobs of a pure-Python loop (about 0.2 s each).
4. Ray's overhead per task: 400 trivial jobs through ``run_sweep`` on Ray, minus the
   same serially, per job.
5. Parallel collection: ``collect_counts`` of an MCE expert in a 10x10 slippery grid,
   episodes of exactly 100 steps, 10^7 steps (quick: 10^6) in shards of 1000 episodes,
   on Ray with 1 and with 2 workers; the counts are checked to be equal.

Writes benchmarks/results/distributed.md and distributed.png (``--quick``:
distributed_quick.*).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import centroid_envs  # noqa: E402, F401  (registers the grid ids)
import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
from _timing import RESULTS_DIR, format_table, save_figure, write_markdown  # noqa: E402

import centroid_gym as cg  # noqa: E402
from centroid_gym.experiments import sweep  # noqa: E402
from centroid_gym.experiments.sweep import run_sweep  # noqa: E402

#: Jobs per Ray task in the batched run of the sample-complexity sweep.
BATCH = 10


def spin(job: dict) -> dict:
    """A CPU-bound job: ``job["n"]`` iterations of an integer recurrence."""
    x = job["seed"]
    for _ in range(job["n"]):
        x = (x * 1103515245 + 12345) & 0x7FFFFFFF
    return {"x": x}


def noop(job: dict) -> dict:
    return {"i": job["i"]}


def interleaved(fns: dict, repeats: int) -> dict:
    """``{name: (median seconds, [seconds...], last result)}``, the runs of the ``fns``
    interleaved (a, b, a, b, ...) so that a change in the machine's load hits all alike."""
    times: dict = {k: [] for k in fns}
    out: dict = {}
    for _ in range(repeats):
        for k, fn in fns.items():
            t = time.perf_counter()
            out[k] = fn()
            times[k].append(time.perf_counter() - t)
    return {k: (statistics.median(times[k]), times[k], out[k]) for k in fns}


_SPIN = "x = 1\nfor _ in range(4_000_000):\n    x = (x * 1103515245 + 12345) & 0x7FFFFFFF\n"


def cores_available() -> float:
    """How many cores this machine gives two CPU-bound processes right now: the time of
    one process alone, times 2, over the time of two run side by side (2.0 on two idle
    cores; less when other work holds the cores). The ceiling of any speed-up here."""
    import subprocess

    def run(n: int) -> float:
        t = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", _SPIN]) for _ in range(n)]
        for p in procs:
            p.wait()
        return time.perf_counter() - t

    one = statistics.median(run(1) for _ in range(3))
    two = statistics.median(run(2) for _ in range(3))
    return 2 * one / two


def table_bytes(results) -> bytes:
    return json.dumps([[r.key, r.status, r.result] for r in results], sort_keys=True).encode()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", default=str(RESULTS_DIR))
    parser.add_argument("--backend", choices=["ray"], default="ray", help="the backend measured (Ray)")
    parser.add_argument("--address", default=None, help="Ray cluster to join (default: a local Ray, 2 CPUs)")
    parser.add_argument("--workers", type=int, default=2, help="Ray workers of the parallel runs")
    args = parser.parse_args(argv)
    out = Path(args.out)
    import ray
    import sample_complexity as sc

    repeats = 3
    workers = args.workers
    load_start = os.getloadavg()[0]
    cores_start = cores_available()

    def times(ts: list[float]) -> str:
        return ", ".join(f"{x:.2f}" for x in ts)

    # The workers import sample_complexity (by name) from this folder.
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(HERE), os.environ.get("PYTHONPATH")) if p)
    t = time.perf_counter()
    if args.address is None:
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    else:
        ray.init(address=args.address, log_to_driver=False)
    t_init = time.perf_counter() - t
    cpus = ray.cluster_resources().get("CPU", 0)
    print(f"ray.init: {t_init:.1f} s, {cpus:g} CPUs", flush=True)
    # Warm the workers (their first task imports numpy and the library).
    run_sweep(noop, [{"i": i} for i in range(2 * workers)], backend="ray", workers=workers)

    # 2. The sample-complexity sweep.
    Ns = [10, 30, 100, 300, 1000, 3000] + ([] if args.quick else [10000, 30000])
    print(f"load average {load_start:.1f}, cores available {cores_start:.2f}", flush=True)
    reps = 6 if args.quick else 20
    jobs = [{"model": m, "N": N, "rep": r} for m in sc.MODELS for N in Ns for r in range(reps)]
    sc.setting()  # the driver's serial runs start warm, like the workers after their first job
    m = interleaved({
        "serial": lambda: run_sweep(sc.dataset_job, jobs),
        "ray": lambda: run_sweep(sc.dataset_job, jobs, backend="ray", workers=workers),
        "batched": lambda: run_sweep(sc.dataset_job, jobs, backend="ray", workers=workers, batch=BATCH),
    }, repeats)
    (s_serial, t_serial, res_serial), (s_ray, t_ray, res_ray) = m["serial"], m["ray"]
    s_bat, t_bat, res_bat = m["batched"]
    same = table_bytes(res_serial) == table_bytes(res_ray) == table_bytes(res_bat)
    print(f"sample-complexity sweep ({len(jobs)} jobs): serial {s_serial:.2f} s, ray {s_ray:.2f} s, "
          f"same table: {same}", flush=True)

    # 2b. The transfer benchmark's --quick job list (its tables leave wall times out).
    import transfer as tb

    t_jobs = tb.make_jobs(list(tb.QUICK), [0, 1], quick=True)

    def transfer_table(results) -> str:
        return tb.markdown_table(tb.summarize(tb.apply_references([r.result for r in results])), times=False)

    m = interleaved({"serial": lambda: run_sweep(tb.run_job, t_jobs),
                     "ray": lambda: run_sweep(tb.run_job, t_jobs, backend="ray", workers=workers)}, repeats)
    (s_tr, t_tr, tr_serial), (s_tr_ray, t_tr_ray, tr_ray) = m["serial"], m["ray"]
    same_tr = transfer_table(tr_serial) == transfer_table(tr_ray)
    print(f"transfer --quick sweep ({len(t_jobs)} jobs): serial {s_tr:.2f} s, ray {s_tr_ray:.2f} s, "
          f"same table: {same_tr}", flush=True)

    # 3. A synthetic CPU-bound sweep.
    n_iter = 400_000 if args.quick else 1_000_000
    spin_jobs = [{"seed": i, "n": n_iter} for i in range(20 if args.quick else 40)]
    m = interleaved({"serial": lambda: run_sweep(spin, spin_jobs),
                     "ray": lambda: run_sweep(spin, spin_jobs, backend="ray", workers=workers)}, repeats)
    (s_spin, t_spin, spin_serial), (s_spin_ray, t_spin_ray, spin_ray) = m["serial"], m["ray"]
    same_spin = table_bytes(spin_serial) == table_bytes(spin_ray)
    print(f"synthetic sweep ({len(spin_jobs)} jobs): serial {s_spin:.2f} s, ray {s_spin_ray:.2f} s",
          flush=True)

    # 4. Overhead per task.
    n_noop = 400
    noop_jobs = [{"i": i} for i in range(n_noop)]
    m = interleaved({"serial": lambda: run_sweep(noop, noop_jobs),
                     "ray": lambda: run_sweep(noop, noop_jobs, backend="ray", workers=workers)}, repeats)
    s_noop, s_noop_ray = m["serial"][0], m["ray"][0]
    overhead = (s_noop_ray - s_noop) / n_noop
    print(f"overhead: {overhead * 1e3:.2f} ms per task", flush=True)

    # 5. Parallel collection.
    env = gym.make("centroid_gym/GridWorld-v0", size=10, slip=0.1)
    model = cg.TabularMDP.from_env(env, gamma=0.95)
    expert = cg.expert_policy(model.mdp, model.reward, model="mce", temperature=0.1)
    horizon = 100
    steps = 10**6 if args.quick else 10**7
    n_episodes = steps // horizon
    runs = {
        w: (lambda w=w: cg.collect_counts(env, expert, n_episodes=n_episodes, horizon=horizon, seed=0,
                                          backend="ray", workers=w))
        for w in (1, workers)
    }
    m = interleaved(runs, repeats)
    collect_rows, rates, counts = [], {}, {}
    for w, (med, ts, c) in m.items():
        counts[w] = c
        rates[w] = c.n_transitions / med
        collect_rows.append([f"{w}", f"{c.n_transitions:,}", f"{med:.1f} s", times(ts), f"{rates[w]:,.0f}"])
        print(f"collect {c.n_transitions:,} steps with {w} worker(s): median {med:.1f} s", flush=True)
    same_counts = counts[1] == counts[workers]
    ray.shutdown()
    load_end = os.getloadavg()[0]
    cores_end = cores_available()

    def busy(results, wall: list[float]) -> str:
        """Jobs running at once in the last run: the jobs' own seconds over its wall time."""
        return f"{sum(r.seconds for r in results) / wall[-1]:.2f}"

    sweep_rows = [
        [f"transfer --quick ({len(t_jobs)} jobs)", f"{s_tr:.2f} s", f"{s_tr_ray:.2f} s",
         f"{s_tr / s_tr_ray:.2f}x", busy(tr_ray, t_tr_ray), "yes" if same_tr else "NO",
         f"{times(t_tr)} / {times(t_tr_ray)}"],
        [f"sample-complexity datasets ({len(jobs)} jobs)", f"{s_serial:.2f} s", f"{s_ray:.2f} s",
         f"{s_serial / s_ray:.2f}x", busy(res_ray, t_ray), "yes" if same else "NO",
         f"{times(t_serial)} / {times(t_ray)}"],
        [f"sample-complexity datasets, {BATCH} jobs a Ray task", f"{s_serial:.2f} s", f"{s_bat:.2f} s",
         f"{s_serial / s_bat:.2f}x", busy(res_bat, t_bat), "yes" if same else "NO",
         f"{times(t_serial)} / {times(t_bat)}"],
        [f"synthetic CPU-bound ({len(spin_jobs)} jobs of ~{s_spin / len(spin_jobs):.2f} s)",
         f"{s_spin:.2f} s", f"{s_spin_ray:.2f} s", f"{s_spin / s_spin_ray:.2f}x", busy(spin_ray, t_spin_ray),
         "yes" if same_spin else "NO", f"{times(t_spin)} / {times(t_spin_ray)}"],
    ]
    sweep_table = format_table(
        ["sweep", "serial (median)", f"Ray, {workers} workers (median)", "speed-up", "jobs at once (Ray)",
         "same table", "all runs (s): serial / Ray"], sweep_rows)
    collect_table = format_table(["workers", "steps", "wall time (median)", "all runs (s)", "steps / s"],
                                 collect_rows)
    collect_ratio = rates[workers] / rates[1]
    name = "distributed_quick" if args.quick else "distributed"
    text = write_markdown(
        out / f"{name}.md",
        [
            ("Setting", f"Local Ray, {cpus:g} CPUs, on a 2-core machine shared with other work while "
             f"this ran (load average {load_start:.1f} at the start, {load_end:.1f} at the end). "
             "**Cores available**: two plain CPU-bound processes side by side ran "
             f"{cores_start:.2f}x (start) and {cores_end:.2f}x (end) as fast as one alone, so that is "
             "the ceiling of any speed-up here at that time (2.0 on two idle cores). The seconds are "
             "indicative, the ratios are the figure. Every figure is the median of "
             f"{repeats} runs, the runs of the compared settings interleaved. `ray.init` took "
             f"{t_init:.1f} s (excluded below; workers were warmed with one trivial task each)."),
            ("Sweeps: serial vs Ray", sweep_table + "\n\n" + (
                "The transfer sweep is the job list of `benchmarks/transfer.py --quick` (references "
                "and runs of its quick scenarios, 2 seeds; *same table* compares its written table); "
                "the sample-complexity sweep is the job list of `benchmarks/sample_complexity.py`. "
                "*Jobs at once*: the sum of the "
                "jobs' own wall times (measured on the workers) over the sweep's wall time, in the "
                f"last Ray run: how many of the {workers} workers the runner kept busy. It does not "
                "depend on how much of the cores the machine's other work leaves (every job is "
                "slowed alike), so it separates the runner's parallelism from the load: the "
                "speed-up is what this machine gave at that moment. *Same table*: the serial and "
                "the Ray results, serialised, are the same bytes.")),
            ("Ray's overhead per task", (
                f"{n_noop} trivial jobs through `run_sweep`: {s_noop:.3f} s serially, {s_noop_ray:.3f} s "
                f"on Ray with {workers} workers, so about **{overhead * 1e3:.2f} ms per task** "
                "(submission, scheduling, the result's round trip, bookkeeping; the driver keeps "
                f"{max(sweep._MIN_WINDOW, sweep._WINDOW_PER_CPU * workers)} tasks submitted ahead), "
                "paid once per job. "
                "Jobs of a second or more amortise it to under 1%; the sample-complexity jobs, about "
                f"{s_serial / len(jobs) * 1e3:.0f} ms each, do not: "
                + (f"`batch={BATCH}` (that many jobs per task) cut that sweep from {s_ray:.2f} s to "
                   f"{s_bat:.2f} s." if s_bat < s_ray else
                   f"in this run `batch={BATCH}` (that many jobs per task) did not help ({s_bat:.2f} s "
                   f"against {s_ray:.2f} s): with so few tasks in flight the per-run spread on this "
                   "shared machine (see *all runs*) is larger than the overhead it saves."))),
            ("Parallel collection", collect_table + "\n\n" + (
                f"`collect_counts` of an MCE expert (temperature 0.1) in the 10x10 grid with slip 0.1, "
                f"{n_episodes:,} episodes of exactly {horizon} steps (the grid never terminates), "
                f"{n_episodes // 1000} shards of 1000 episodes, each worker sending back only its "
                f"(S, A) counts. {workers} workers collect {collect_ratio:.2f}x the steps per second of "
                f"one; the counts are {'identical' if same_counts else 'NOT identical'} for 1 and "
                f"{workers} workers.")),
        ],
        title="Scale-out on Ray",
    )
    print(text)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), width_ratios=(3, 2))
    labels = ["transfer --quick\nsweep", "sample-complexity\nsweep", "synthetic\nCPU-bound sweep"]
    x = np.arange(3)
    axes[0].bar(x - 0.27, [s_tr, s_serial, s_spin], 0.27, label="serial")
    axes[0].bar(x, [s_tr_ray, s_ray, s_spin_ray], 0.27, label=f"Ray, {workers} workers, 1 job a task")
    axes[0].bar([1.27], [s_bat], 0.27, label=f"Ray, {workers} workers, {BATCH} jobs a task")
    bars = ((0, s_tr, s_tr_ray), (1, s_serial, s_ray), (1.27, s_serial, s_bat), (2, s_spin, s_spin_ray))
    for xi, a, b in bars:
        axes[0].text(xi, b, f"{a / b:.2f}x", ha="center", va="bottom", fontsize=8)
    axes[0].set(xticks=x, xticklabels=labels, ylabel="wall time (s, median)",
                title=f"Sweeps: serial vs Ray ({repeats} runs each; speed-up above the bars)")
    axes[0].legend(loc="upper center", bbox_to_anchor=(0.5, -0.22), ncols=3, fontsize=8, frameon=False)
    axes[1].bar([f"{w} worker{'s' if w > 1 else ''}" for w in rates], [r / 1e3 for r in rates.values()],
                color="tab:green")
    axes[1].set(ylabel="thousand steps / s",
                title=f"Parallel collection, {steps:.0e} steps ({collect_ratio:.2f}x)")
    for ax in axes:
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle("2-core machine, shared: ratios are the figure", fontsize=9)
    fig.tight_layout()
    save_figure(fig, out / f"{name}.png")
    return 0 if same and same_spin and same_counts else 1


if __name__ == "__main__":
    raise SystemExit(main())
