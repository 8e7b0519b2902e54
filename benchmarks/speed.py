"""One place for speed: run every ``benchmarks/bench_*.py``, gather their ratios into one
table, and time estimation and planning against S from 10^2 to 10^6 (log-log plot).

    .venv/bin/python benchmarks/speed.py                  # every benchmark, S up to 10^6
    .venv/bin/python benchmarks/speed.py --quick          # their --quick runs, S up to 10^5
    .venv/bin/python benchmarks/speed.py --collect-only   # gather existing results, no re-run

Writes benchmarks/results/speed.md (the table of ratios, each with its target and
whether it is met, plus the scaling table) and speed.png (time against S).

The scaling runs use a random sparse MDP (A = 5, 4 successors per pair, gamma = 0.95)
and 10 demonstrated transitions per state; estimation is ``estimate_centroid`` (every
occurrence and first visit), planning is ``value_iteration`` (tol 1e-8). Times are
medians of back-to-back repeats (one run at the largest sizes) on a shared machine:
read the slopes and ratios, not the absolute numbers.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_text

import centroid_gym as cg
from centroid_gym.centroids import estimate_centroid
from centroid_gym.plotting import plot_curves

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
#: Column headers that hold a ratio, and those that hold its target or verdict.
RATIO_WORDS = re.compile(r"\bratio\b|speed-up|overhead| / raw|of planned|\bfaster\b|^vs\b")
CHECK_WORDS = re.compile(r"\btarget\b|\bmet\b|\bwithin\b|\bunder\b|as fast")


def random_mdp(S: int, rng: np.random.Generator, A: int = 5, k: int = 4) -> cg.TabularMDP:
    rows = np.repeat(np.arange(S * A), k)
    cols = rng.integers(0, S, size=S * A * k)
    w = rng.random((S * A, k))
    P = sp.csr_array(((w / w.sum(axis=1, keepdims=True)).ravel(), (rows, cols)), shape=(S * A, S))
    return cg.TabularMDP(P, np.full(S, 1.0 / S), 0.95)


def timed(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def scaling(sizes: list[int]) -> list[tuple[int, float, float, float]]:
    out = []
    rng = np.random.default_rng(0)
    for S in sizes:
        mdp = random_mdp(S, rng)
        T = 10 * S
        H = 10
        demos = cg.Demonstrations(
            states=rng.integers(0, S, size=T),
            actions=rng.integers(0, 5, size=T),
            episode_starts=np.arange(0, T + 1, H, dtype=np.int64),
            n_states=S,
            n_actions=5,
        )
        reward = rng.random((S, 5))
        reps = 5 if S <= 10_000 else (3 if S <= 100_000 else 1)
        t_est = timed(lambda d=demos: estimate_centroid(d, model="mce"), reps)
        t_fv = timed(lambda d=demos: estimate_centroid(d, model="mce", first_visit=True), reps)
        t_vi = timed(lambda m=mdp, r=reward: cg.value_iteration(m, r, tol=1e-8), reps)
        out.append((S, t_est, t_fv, t_vi))
        print(f"S={S:>9,}  estimate {t_est:.4f} s  first-visit {t_fv:.4f} s  value iteration {t_vi:.3f} s")
    return out


def parse_tables(text: str) -> list[tuple[str, list[str], list[list[str]]]]:
    """``(section heading, header, rows)`` of every markdown table in ``text``."""
    tables, section, block = [], "", []
    for line in [*text.splitlines(), ""]:
        if line.startswith("## "):
            section = line[3:].strip()
        if line.startswith("|"):
            block.append([c.strip() for c in line.strip().strip("|").split("|")])
            continue
        if len(block) >= 3:
            tables.append((section, block[0], [r for r in block[2:] if len(r) == len(block[0])]))
        block = []
    return tables


def ratio_rows(name: str, text: str) -> list[list[str]]:
    rows = []
    for section, header, body in parse_tables(text):
        low = [h.lower() for h in header]
        ratio_cols = [i for i, h in enumerate(low) if RATIO_WORDS.search(h)]
        check_cols = [i for i, h in enumerate(low) if CHECK_WORDS.search(h)]
        if not ratio_cols:
            continue
        for r in body:
            label = " / ".join(c for c in r[:2] if c)
            ratios = "; ".join(f"{header[i]} {r[i]}" for i in ratio_cols if r[i] not in ("", "-"))
            checks = "; ".join(f"{header[i]}: {r[i]}" for i in check_cols if r[i] not in ("", "-"))
            if ratios:
                rows.append([name, section, label, ratios, checks])
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the benchmarks' --quick runs; S up to 10^5")
    parser.add_argument("--collect-only", action="store_true", help="do not re-run the bench_*.py scripts")
    parser.add_argument("--timeout", type=float, default=3600.0, help="seconds allowed per benchmark")
    parser.add_argument("--out", default=str(RESULTS))
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scripts = sorted(HERE.glob("bench_*.py"))
    status = []
    for script in scripts:
        if args.collect_only:
            status.append((script.name, "not re-run", ""))
            continue
        cmd = [sys.executable, str(script), *(["--quick"] if args.quick else [])]
        print(f"running {' '.join(cmd[1:])}", flush=True)
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout, cwd=HERE.parent)
            verdict = "ok" if proc.returncode == 0 else f"failed (exit {proc.returncode})"
        except subprocess.TimeoutExpired:
            verdict = f"timed out after {args.timeout:.0f} s"
        status.append((script.name, verdict, f"{time.perf_counter() - t0:.0f} s"))

    suffix = "_quick" if args.quick else ""
    rows: list[list[str]] = []
    for script in scripts:
        stem = script.stem.removeprefix("bench_")
        md = RESULTS / f"{stem}{suffix}.md"
        if md.is_file():
            rows.extend(ratio_rows(md.name, md.read_text()))

    sizes = [10**k for k in range(2, 6 if args.quick else 7)]
    scale = scaling(sizes)
    S = np.array([s for s, *_ in scale], dtype=np.float64)
    plot_curves(
        {
            "estimate_centroid (every occurrence, T = 10 S)": (S, np.array([r[1] for r in scale])),
            "estimate_centroid (first visit)": (S, np.array([r[2] for r in scale])),
            "value_iteration (A = 5, 4 successors, tol 1e-8)": (S, np.array([r[3] for r in scale])),
            "linear in S (reference)": (S, scale[-1][3] * S / S[-1]),
        },
        xlabel="number of states S",
        ylabel="seconds",
        title="estimation and planning time against S",
        logx=True,
        logy=True,
        dashed=["linear in S (reference)"],
        path=out / "speed.png",
    )

    def table(head: list[str], body: list[list[str]]) -> str:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(c.replace("|", "/") for c in r) + " |" for r in body]
        return "\n".join(lines)

    text = "\n".join(
        [
            "# Speed: every benchmark's ratios in one table",
            "",
            "Gathered from the results files of `benchmarks/bench_*.py`"
            + (" (their `--quick` runs)" if args.quick else "")
            + "; each ratio was measured back to back in one run on a shared 2-core machine.",
            "",
            table(["benchmark", "status", "time"], [list(s) for s in status]),
            "",
            table(["results file", "section", "row", "ratio", "target / verdict"], rows),
            "",
            "## Estimation and planning time against S",
            "",
            "Random sparse MDP, A = 5, 4 successors per pair, gamma 0.95; T = 10 S demonstrated "
            "transitions (MCE estimator).",
            "",
            table(
                ["S", "estimate_centroid s", "first visit s", "value_iteration s", "VI s per state"],
                [[f"{s:,}", f"{a:.4f}", f"{b:.4f}", f"{c:.3f}", f"{c / s:.2e}"] for s, a, b, c in scale],
            ),
            "",
        ]
    )
    write_text(out / "speed.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
