"""Bayesian IRL on one posterior: ValueWalk (NUTS in Q-space) against PolicyWalk, and
ValueWalk's posterior mean against exact numerical integration.

    .venv/bin/python benchmarks/bench_bayesian.py           # 4 chains x 400 draws each
    .venv/bin/python benchmarks/bench_bayesian.py --quick   # 4 chains x 150 draws

The problem: 2 states, 2 actions (action 0 stays, action 1 switches), gamma 0.7, counts
N = [[3, 1], [0, 2]], Boltzmann likelihood with beta 1, the uniform prior on [-1, 1]^4.
ValueWalk needs a gradient, so its box is smoothed (each indicator replaced by
``sigma((r + 1) / eps) sigma((1 - r) / eps)``, eps = 0.05); the exact means of both the
hard and the smoothed posterior are computed on a 4-d grid (midpoint rule, the optimal
values by enumerating the four deterministic policies), and each sampler is compared
with its own target within 4 Monte Carlo standard errors (sd / sqrt(ESS)). ESS per second:
the smallest bulk ESS over the four coordinates (ArviZ, pooled over 4 chains) over the
wall time of all chains, warm-up included. Writes benchmarks/results/bayesian.md and .png.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import RESULTS_DIR, format_table, save_figure, write_markdown

import centroid_gym as cg
from centroid_gym.baselines import policy_walk_chains
from centroid_gym.baselines.value_walk import value_walk_chains

GAMMA, BETA, EPS = 0.7, 1.0, 0.05
N = np.array([[3.0, 1.0], [0.0, 2.0]])


def problem() -> cg.TabularMDP:
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[1, 0, 1] = P[0, 1, 1] = P[1, 1, 0] = 1.0
    return cg.TabularMDP(P, [1.0, 0.0], GAMMA)


def exact_means(n: int = 36) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Posterior mean and standard deviation of r (4,) under the hard and the smoothed box."""
    P = problem().dense_transitions()
    out = {}
    for label, lo, hi in (("hard", -1.0, 1.0), ("smoothed", -1.0 - 8 * EPS, 1.0 + 8 * EPS)):
        h = (hi - lo) / n
        g = lo + (np.arange(n) + 0.5) * h
        r = np.stack(np.meshgrid(g, g, g, g, indexing="ij"), axis=-1).reshape(-1, 2, 2)  # (M, s, a)
        V = np.full((r.shape[0], 2), -np.inf)
        for pol in ((0, 0), (0, 1), (1, 0), (1, 1)):
            P_pi = P[[0, 1], list(pol)]  # (2, 2)
            r_pi = r[:, [0, 1], list(pol)]  # (M, 2)
            V = np.maximum(V, np.linalg.solve(np.eye(2) - GAMMA * P_pi, r_pi.T).T)
        Q = r + GAMMA * np.einsum("sat,mt->msa", P, V)
        z = Q / BETA
        loglik = (N * (z - np.logaddexp.reduce(z, axis=2, keepdims=True))).sum(axis=(1, 2))
        logw = loglik
        if label == "smoothed":
            logw = logw - (np.logaddexp(0, -(r + 1) / EPS) + np.logaddexp(0, -(1 - r) / EPS)).sum(axis=(1, 2))
        w = np.exp(logw - logw.max())
        w /= w.sum()
        flat = r.reshape(-1, 4)
        mean = w @ flat
        out[label] = (mean, np.sqrt(np.maximum(w @ flat**2 - mean**2, 0.0)))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    n = 150 if args.quick else 400
    mdp = problem()
    exact = exact_means()
    t0 = time.perf_counter()
    vw = value_walk_chains(mdp, N, n_chains=4, n_samples=n, warmup=n, seed=0, temperature=BETA, smoothing=EPS)
    vw_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    pw = policy_walk_chains(mdp, N, n_chains=4, seed=0, n_draws=n, max_draws=n, thinning=4, burn_in=400,
                            temperature=BETA)
    pw_s = time.perf_counter() - t0
    rows, checks = [], []
    for label, res, secs, target in (("ValueWalk (NUTS, smoothed box)", vw, vw_s, "smoothed"),
                                     ("PolicyWalk (hard box)", pw, pw_s, "hard")):
        mean, sd = exact[target]
        got = res.reward.ravel()
        err = sd / np.sqrt(res.ess.ravel())
        ok = bool(np.all(np.abs(got - mean) <= 4 * err))
        checks.append((label, ok))
        rows.append([label, res.draws.shape[1], f"{secs:.1f}", f"{res.max_rhat:.3f}", f"{res.min_ess:.0f}",
                     f"{res.min_ess / secs:.2f}", " ".join(f"{x:+.3f}" for x in got),
                     " ".join(f"{x:+.3f}" for x in mean), "yes" if ok else "no"])
    headers = ["sampler", "draws/chain", "seconds", "max R-hat", "min ESS", "ESS/s", "posterior mean r",
               "exact mean", "within 4 MC s.e."]
    table = format_table(headers, rows)
    print(table)
    ratio = (vw.min_ess / vw_s) / (pw.min_ess / pw_s)
    prose = (
        f"One run on a shared 2-core machine (loaded). ValueWalk gave {vw.min_ess / vw_s:.2f} effective "
        f"draws per second against PolicyWalk's {pw.min_ess / pw_s:.2f} ({ratio:.2g}x) on the same "
        "likelihood (its box prior smoothed with eps = 0.05). "
        + "; ".join(f"{label}: posterior mean within 4 Monte Carlo standard errors of the exact one: "
                    f"{'yes' if ok else 'no'}" for label, ok in checks)
        + ". On this 4-coordinate posterior PolicyWalk's steps cost microseconds; NUTS pays Pyro's "
        "per-step overhead and the steep walls of the smoothed box (small steps, deep trees)."
    )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3))
    names = ["ValueWalk", "PolicyWalk"]
    rates = [vw.min_ess / vw_s, pw.min_ess / pw_s]
    ax.bar(names, rates, color=["tab:blue", "tab:orange"])
    for i, v in enumerate(rates):
        ax.text(i, v, f"{v:.2g}", ha="center", va="bottom")
    ax.set_yscale("log")
    ax.set_ylabel("smallest bulk ESS per second (log)")
    ax.set_title("Same posterior (2 states, 2 actions), 4 chains each")
    sfx = "_quick" if args.quick else ""
    save_figure(fig, RESULTS_DIR / f"bayesian{sfx}.png")
    write_markdown(RESULTS_DIR / f"bayesian{sfx}.md", [("ValueWalk against PolicyWalk", table + "\n\n" + prose
                   + f"\n\n![ESS per second](bayesian{sfx}.png)")], title="Bayesian IRL samplers")
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
