"""Bayesian IRL samplers on the same posterior: PolicyWalk (a grid walk on the reward),
HMC in reward space (``birl_hmc``) and ValueWalk (NUTS in Q-space), against exact
quadrature on a 2-state problem, then PolicyWalk and HMC on the benchmark's scenarios.

    .venv/bin/python benchmarks/bench_bayesian.py           # full: about 10 minutes
    .venv/bin/python benchmarks/bench_bayesian.py --quick   # about 2 minutes

Part 1, 2 states and 2 actions (action 0 stays, action 1 switches), gamma 0.7, counts
N = [[3, 1], [0, 2]], Boltzmann likelihood with beta 1, the uniform prior on [-1, 1]^4.
PolicyWalk and HMC sample that posterior exactly; ValueWalk needs a gradient in Q-space
and smooths the box (each indicator replaced by ``sigma((r + 1) / eps) sigma((1 - r) /
eps)``, eps = 0.05). Each sampler's posterior mean is compared with the midpoint rule on
its own target within 4 Monte Carlo standard errors (sd / sqrt(ESS)). ESS per second: the
smallest bulk ESS over the coordinates (ArviZ, pooled over 4 chains) over the wall time of
all chains, warm-up included.

Part 2, the transfer benchmark's scenarios (seed 0's demonstrations, its temperatures):
4 chains of each sampler, HMC extended until R-hat <= 1.01 and ESS >= 400 on every
coordinate of a non-terminal state or its cap, PolicyWalk at a fixed budget. Writes
benchmarks/results/bayesian.md and .png (``--quick``: bayesian_quick.*).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS_DIR, format_table, save_figure, write_json, write_markdown

import centroid_gym as cg
from centroid_gym.baselines import policy_walk_chains
from centroid_gym.baselines._quadrature import posterior_moments
from centroid_gym.baselines.birl_hmc import birl_hmc
from centroid_gym.baselines.value_walk import value_walk_chains

GAMMA, BETA, EPS = 0.7, 1.0, 0.05
N = np.array([[3.0, 1.0], [0.0, 2.0]])
SCENARIOS = ("start-shift-birl", "start-shift-opt", "cliffwalking")


def problem() -> cg.TabularMDP:
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[1, 0, 1] = P[0, 1, 1] = P[1, 1, 0] = 1.0
    return cg.TabularMDP(P, [1.0, 0.0], GAMMA)


def smoothed_box(r: np.ndarray) -> np.ndarray:
    """ValueWalk's smoothed box, log density per grid point."""
    return -(np.logaddexp(0, -(r + 1) / EPS) + np.logaddexp(0, -(1 - r) / EPS)).sum(axis=(1, 2))


def part_one(n: int) -> tuple[str, list[tuple[str, float]], bool]:
    mdp = problem()
    exact = {
        "hard": posterior_moments(mdp, N, temperature=BETA, n_grid=36),
        "smoothed": posterior_moments(mdp, N, temperature=BETA, n_grid=48, bounds=(-1 - 8 * EPS, 1 + 8 * EPS),
                                      log_prior=smoothed_box),
    }
    runs = []
    t0 = time.perf_counter()
    pw = policy_walk_chains(mdp, N, n_chains=4, seed=0, n_draws=n, max_draws=n, thinning=4, burn_in=400,
                            temperature=BETA)
    runs.append(("PolicyWalk (box)", pw, time.perf_counter() - t0, "hard"))
    t0 = time.perf_counter()
    hmc = birl_hmc(mdp, N, n_chains=4, n_draws=n, max_draws=n, warmup=min(n, 300), seed=0, temperature=BETA)
    runs.append(("HMC in reward space (box)", hmc, time.perf_counter() - t0, "hard"))
    t0 = time.perf_counter()
    vw = value_walk_chains(mdp, N, n_chains=4, n_samples=min(n, 300), warmup=min(n, 300), seed=0,
                           temperature=BETA, smoothing=EPS)
    runs.append(("ValueWalk, NUTS (smoothed box)", vw, time.perf_counter() - t0, "smoothed"))
    rows, rates, ok_all = [], [], True
    for label, res, secs, target in runs:
        mean, sd = exact[target]
        err = sd / np.sqrt(res.ess)
        ok = bool(np.all(np.abs(res.reward - mean) <= 4 * err))
        ok_all &= ok
        rates.append((label, res.min_ess / secs))
        rows.append([label, res.draws.shape[1], f"{secs:.1f}", f"{res.max_rhat:.3f}", f"{res.min_ess:.0f}",
                     f"{res.min_ess / secs:.1f}", " ".join(f"{x:+.3f}" for x in res.reward.ravel()),
                     " ".join(f"{x:+.3f}" for x in mean.ravel()), "yes" if ok else "no"])
    table = format_table(["sampler", "draws/chain", "seconds", "max R-hat", "min ESS", "ESS/s",
                          "posterior mean r", "exact mean", "within 4 MC s.e."], rows)
    rate = dict(rates)
    prose = (
        f"HMC in reward space gave {rate['HMC in reward space (box)']:.1f} effective draws per second, "
        f"PolicyWalk {rate['PolicyWalk (box)']:.1f} and ValueWalk's NUTS "
        f"{rate['ValueWalk, NUTS (smoothed box)']:.2f} on this 4-coordinate posterior (one run). Every "
        + ("posterior mean is within 4 Monte Carlo standard errors of the exact one." if ok_all else
           "posterior mean is NOT within 4 Monte Carlo standard errors of the exact one: see the table.")
        + " On four coordinates PolicyWalk's steps cost microseconds; NUTS pays Pyro's per-step overhead."
    )
    return table + "\n\n" + prose, rates, ok_all


def part_two(names: tuple[str, ...], *, hmc_budget: dict, pw_budget: dict) -> tuple[str, list]:
    from centroid_gym.experiments.baseline_jobs import policy_walk_temperature
    from centroid_gym.experiments.scenarios import get_scenario, make_env, source_model
    from centroid_gym.recording import collect

    rows, points = [], []
    for name in names:
        sc = get_scenario(name)
        source, pi_E = source_model(sc)
        env = make_env(sc.source)
        demos = collect(env, pi_E, n_episodes=sc.n_episodes, horizon=sc.horizon, seed=0)
        env.close()
        mdp, beta = source.mdp, policy_walk_temperature(sc)
        SA = mdp.n_states * mdp.n_actions
        t0 = time.perf_counter()
        pw = policy_walk_chains(mdp, demos, n_chains=4, seed=0, n_draws=pw_budget["n_draws"],
                                max_draws=pw_budget["n_draws"], thinning=max(1, SA // 2),
                                burn_in=pw_budget["burn_in_sweeps"] * SA, temperature=beta)
        pw_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        hmc = birl_hmc(mdp, demos, n_chains=4, seed=0, temperature=beta, **hmc_budget)
        hmc_s = time.perf_counter() - t0
        live = np.repeat(~mdp.terminal[:, None], mdp.n_actions, axis=1)
        for label, res, secs in (("PolicyWalk", pw, pw_s), ("HMC", hmc, hmc_s)):
            med = float(np.median(res.ess[live]))
            rows.append([name, label, res.n_draws, f"{secs:.0f}", f"{res.max_rhat:.3f}",
                         f"{float(np.median(res.rhat[live])):.3f}", f"{res.min_ess:.0f}", f"{med:.0f}",
                         f"{med / secs:.2f}", "yes" if res.converged else "no"])
            points.append((name, label, med / secs, res.max_rhat))
    table = format_table(["scenario", "sampler", "draws/chain", "seconds", "max R-hat", "median R-hat",
                          "min ESS", "median ESS", "median ESS/s", "converged"], rows)
    conv = [f"{n} ({lab})" for n, lab, _, rh in points if rh <= 1.01]
    worst = max((p for p in points if p[1] == "HMC"), key=lambda p: p[3])
    prose = (
        "Criterion: R-hat <= 1.01 and bulk ESS >= 400 on every coordinate of a non-terminal state. "
        f"HMC's budget {hmc_budget}, PolicyWalk's {pw_budget} (sweeps of S A proposals, 2 draws per sweep). "
        f"R-hat passed for: {', '.join(conv) or 'none'}. HMC's worst R-hat: {worst[3]:.3f} ({worst[0]}). "
        "(An ESS from a few draws per chain is a poor estimate: PolicyWalk's minimum is no rate to compare.) "
        "HMC's slow coordinates are where the optimal policy changes often along a trajectory (the kinks of "
        "Q*) and the pairs the demonstrations pin down jointly (a diagonal mass cannot follow them)."
    )
    return table + "\n\n" + prose, points


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--replot", action="store_true",
                        help="redraw the figure and the markdown from the saved bayesian*.json (no sampling)")
    args = parser.parse_args(argv)
    sfx = "_quick" if args.quick else ""
    saved = RESULTS_DIR / f"bayesian{sfx}.json"
    if args.replot:
        data = json.loads(saved.read_text())
    else:
        n = 300 if args.quick else 1500
        one, rates, ok = part_one(n)
        print(one)
        names = SCENARIOS[:1] if args.quick else SCENARIOS
        hmc_budget = ({"warmup": 100, "n_draws": 100, "max_draws": 100} if args.quick
                      else {"warmup": 300, "n_draws": 500, "max_draws": 4000})
        pw_budget = ({"burn_in_sweeps": 2, "n_draws": 20} if args.quick
                     else {"burn_in_sweeps": 20, "n_draws": 200})
        two, points = part_two(names, hmc_budget=hmc_budget, pw_budget=pw_budget)
        print(two)
        data = {"one": one, "two": two, "rates": rates, "points": points, "names": list(names), "ok": ok}
        write_json(saved, data)
    save_figure(figure(data["rates"], data["points"], data["names"]), RESULTS_DIR / f"bayesian{sfx}.png")
    write_markdown(RESULTS_DIR / f"bayesian{sfx}.md",
                   [("The same posterior, three samplers", data["one"]),
                    ("PolicyWalk and HMC on the benchmark's posteriors",
                     data["two"] + f"\n\n![samplers](bayesian{sfx}.png)")],
                   title="Bayesian IRL samplers")
    return 0 if data["ok"] else 1


def figure(rates: list, points: list, names: list) -> object:
    """Left: ESS per second on the 2-state posterior; right: R-hat - 1 on the benchmark's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2), gridspec_kw={"wspace": 0.3})
    labels = [lab.split(" (")[0] for lab, _ in rates]
    vals = [v for _, v in rates]
    ax1.bar(labels, vals, color=["tab:orange", "tab:green", "tab:blue"])
    for i, v in enumerate(vals):
        ax1.text(i, v * 1.1, f"{v:.3g}", ha="center", va="bottom")
    ax1.set_yscale("log")
    ax1.set_ylim(top=max(vals) * 8)
    ax1.set_ylabel("smallest bulk ESS per second (log)")
    ax1.set_title("2 states, 2 actions: one posterior, 4 chains each")
    ax1.tick_params(axis="x", labelsize=9)
    xs = np.arange(len(names))
    for k, (lab, color) in enumerate((("PolicyWalk", "tab:orange"), ("HMC in reward space", "tab:green"))):
        ys = [p[3] - 1.0 for p in points if lab.startswith(p[1])]
        ax2.bar(xs + (k - 0.5) * 0.38, ys, width=0.38, color=color, label=lab)
        for x, y in zip(xs + (k - 0.5) * 0.38, ys, strict=True):
            ax2.text(x, y * 1.15, f"{1 + y:.3f}", ha="center", va="bottom", fontsize=8)
    ax2.axhline(0.01, color="k", lw=1, ls="--", label="R-hat = 1.01: converged below")
    ax2.set_yscale("log")
    ax2.set_ylim(top=30)
    ax2.set_xticks(xs, names, fontsize=9)
    ax2.set_ylabel("largest split R-hat minus 1 (log)")
    ax2.set_title("The benchmark's posteriors (seed 0), 4 chains each")
    ax2.legend(fontsize=8, loc="upper right")
    return fig


if __name__ == "__main__":
    sys.exit(main())
