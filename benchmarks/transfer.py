"""The transfer benchmark: every built-in scenario, every method, several seeds.

    .venv/bin/python benchmarks/transfer.py            # 5 seeds, all scenarios
    .venv/bin/python benchmarks/transfer.py --quick    # 2 seeds, a few small scenarios

The work is a flat list of independent jobs (plain JSON dicts), each computed by
``centroid_gym.experiments.run_job``: one ``reference`` job per (scenario, target discount)
estimates the expected optimal value under the paper's prior (the only sampled part of
the prior criterion, shared by every method and seed), and one ``run`` job per
(scenario, seed) runs every method. :func:`centroid_gym.run_sweep` runs them, here
(``--backend serial``, the default) or on Ray (``--backend ray [--address ...] [--workers
N]``); the tables depend only on the list of job results, so both backends write the same
bytes. Wall times are the one thing that differs between runs: they are printed and
written to transfer_times.md only. ``--out-jobs DIR`` keeps each finished job's record
there, so a killed run resumes where it stopped.

Writes under benchmarks/results/: transfer.md (every row, mean ± standard error over
seeds), transfer_summary.md (the summary table and the prose "where the centroid wins and
loses", generated from the numbers), transfer.json (every job result), transfer_times.md
(wall times), heatmaps,
transfer_slip_sweep.png and transfer_panels_<scenario>.png; the full run also replaces
the block between the transfer-summary markers in README.md and docs/transfer.md.
``--quick`` writes *_quick files and touches neither.
"""

# ruff: noqa: E402  (the BLAS thread count is set before numpy loads)
from __future__ import annotations

import os

# One BLAS thread per process (the Ray workers inherit it): the sweep runs one job per core.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import functools
import hashlib
import inspect
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import save_figure, write_json, write_text

from centroid_gym.baselines.birl_hmc import hmc_segment
from centroid_gym.experiments import (
    SCENARIOS,
    SLIP_SCENARIOS,
    SLIP_SWEEP,
    Scenario,
    ScenarioFileError,
    apply_references,
    load_scenario,
    markdown_table,
    plot_run,
    run_from_job,
    run_job,
    scenario_from_dict,
    scenario_methods,
    scenario_to_dict,
    scenario_to_toml,
    summarize,
)
from centroid_gym.experiments.baseline_jobs import (
    HMC_CHAINS,
    HMC_ESS_MIN,
    HMC_RHAT_MAX,
    MAXENT_ALPHAS,
    MAXENT_FEATURES,
    MAXENT_FOLDS,
    alpha_jobs,
    choose_alphas,
    run_hmc_chains,
)
from centroid_gym.experiments.sweep import add_sweep_arguments, run_sweep, sweep_options
from centroid_gym.plotting import contrast_text_color, plot_curves

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).resolve().parent / "results"
#: gamma' as the tables print it.
G = "\N{GREEK SMALL LETTER GAMMA}'"
BEGIN, END = "<!-- BEGIN transfer-summary -->", "<!-- END transfer-summary -->"
MAIN = tuple(n for n in SCENARIOS if n not in SLIP_SCENARIOS)
QUICK = (
    "opt-reversed",
    "authors-birl",
    "start-shift-opt",
    "cliff-slip-0.00",
    "cliff-slip-0.20",
    "cliff-slip-0.67",
)
#: Budgets of the slow baselines. MaxEnt: the most L-BFGS iterations. Bayesian IRL by HMC
#: (``birl-hmc``, 4 chains per posterior): warm-up transitions per chain (step size and mass
#: matrix adapted), draws per chain in the first round, and the cap on draws per chain
#: (each later round adds ``n_draws`` to the chains of a posterior that has not converged).
#: Most posteriors measured converged at 1,500 draws per chain and none at 1,000, so the
#: first round is 1,500 (fewer rounds: each costs a job per chain). ``SLOW_HMC`` caps
#: the posteriors measured not to converge within ``HMC_BUDGET`` (seed 0: MiniGrid R-hat
#: 1.16 and ESS 17 at 4,000 draws, its leapfrog step 0.002; the BIRL expert at temperature
#: 0.05 of discount-shift-birl, R-hat 2.3 with 3,000 divergent transitions; Taxi's step
#: below 0.001 at 0.9 ms a leapfrog): their rows report the diagnostic and count as not
#: converged, at a cost the 30-minute budget of the full run allows.
BASELINE_BUDGET = {"maxent_iter": 3000}
QUICK_BUDGET = {"maxent_iter": 3000}
HMC_BUDGET = {"warmup": 300, "n_draws": 1500, "max_draws": 4500}
QUICK_HMC_BUDGET = {"warmup": 100, "n_draws": 100, "max_draws": 100}
#: The acceptance HMC's step adapts towards (the chain jobs use ``hmc_segment``'s default).
HMC_TARGET_ACCEPT = inspect.signature(hmc_segment).parameters["target_accept"].default
SLOW_HMC: dict[str, dict[str, int]] = {
    "minigrid-distshift": {"warmup": 100, "n_draws": 200, "max_draws": 200},
    "discount-shift-birl": {"warmup": 150, "n_draws": 250, "max_draws": 250},
    "taxi": {"warmup": 10, "n_draws": 10, "max_draws": 10},
}
#: Why each posterior of ``SLOW_HMC`` is capped (the prose names it with the diagnostic).
SLOW_HMC_REASONS = {
    "minigrid-distshift": "an OPT expert at temperature 0.1, and four of its seven actions leave "
                          "the agent in place: the leapfrog step collapses",
    "discount-shift-birl": "a BIRL expert at temperature 0.05, a likelihood so sharp that "
                           "trajectories diverge",
    "taxi": "500 states at temperature 0.1: the step collapses and a leapfrog costs about a millisecond",
}
SLOW_BASELINES: dict[str, dict[str, int]] = {}
#: Registered methods the benchmark does not run (PolicyWalk samples the same posterior as
#: birl-hmc and does not converge within any budget here: benchmarks/bench_bayesian.py
#: compares the two).
LEFT_OUT = ("policy-walk",)
#: Taxi's OPT draws need one 500x500 determinant per draw (the prior's k_pi): fewer of them.
SLOW_DRAWS = {"taxi": {"n_draws": 500, "max_draws": 500}}
#: Draws of the expected optimal value: at least MIN, more (blocks of 500) until its
#: standard error is 0.2% of the criterion's scale, at most MAX.
DRAWS = {"n_draws": 1000, "max_draws": 10_000, "rel_stderr": 0.002}
QUICK_DRAWS = {"n_draws": 300, "max_draws": 1000, "rel_stderr": 0.01}
#: Methods of the summary table, in order; "centroid" is the scenario's own model, estimated.
SUMMARY = ("centroid", "centroid-exact", "mimic", "bc", "best-case", "maxent", "maxent-state", "birl-hmc")
#: Methods with a convergence criterion (their rows count only when it passes).
ITERATIVE = ("maxent", "maxent-state", "birl-hmc")
#: Methods drawn in the policy panels.
PANELS = {
    "authors-opt": ("centroid", "centroid-exact", "mimic", "bc", "best-case"),
    "authors-birl": ("centroid", "centroid-exact", "mimic", "bc", "best-case"),
    "start-shift-mce": ("mimic", "centroid", "centroid-exact"),
    "start-shift-birl": ("mimic", "centroid", "centroid-exact"),
    "mce-reversed": ("mimic", "centroid", "centroid-exact"),
}
DEFAULT_PANELS = ("mimic", "centroid")
#: Every scenario this run knows by name: the built-in ones, and those of --scenario-file.
CATALOG: dict[str, Scenario] = dict(SCENARIOS)
#: The names of the scenarios read from files (their jobs carry the whole scenario).
FROM_FILES: set[str] = set()


def add_scenarios(scenarios: Sequence[Scenario]) -> list[str]:
    """Add scenarios read from files to :data:`CATALOG`; return their names. A name taken by a
    built-in scenario or another file is refused (the tables and files are named by it)."""
    names: list[str] = []
    for sc in scenarios:
        if sc.name in SCENARIOS or sc.name in names:
            what = "a built-in scenario" if sc.name in SCENARIOS else "another scenario file"
            raise ValueError(f"scenario name {sc.name!r} is already used by {what}: rename it in its file")
        CATALOG[sc.name] = sc
        FROM_FILES.add(sc.name)
        names.append(sc.name)
    return names


def _spec(name: str) -> dict[str, Any]:
    """What a job of a file scenario carries: the scenario itself, and the checksum of its
    expert dataset (so that resumed records of another dataset are not reused)."""
    if name not in FROM_FILES:
        return {}
    sc = CATALOG[name]
    extra: dict[str, Any] = {"spec": scenario_to_dict(sc)}
    if sc.expert_dataset is not None and Path(sc.expert_dataset).is_file():
        extra["dataset_sha256"] = _sha256(sc.expert_dataset)
    return extra


@functools.cache
def _sha256(path: str) -> str:
    """The SHA-256 of a file, read once per run."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _runs_hmc(name: str) -> bool:
    """Whether the run jobs of ``name`` run ``birl-hmc`` (so need its chains)."""
    return any(m.name == "birl-hmc" for m in scenario_methods(CATALOG[name]))


def _panel_methods(name: str) -> tuple[str, ...]:
    """The methods drawn in the panels of ``name``: those of :data:`PANELS` that it ran."""
    sc = CATALOG[name]
    ran = [m.name for m in scenario_methods(sc)]
    wanted = PANELS.get(name, DEFAULT_PANELS)
    return tuple(m for m in wanted if (f"centroid-{sc.model}" if m == "centroid" else m) in ran)


def make_jobs(names: Sequence[str], seeds: Sequence[int], *, quick: bool) -> list[dict[str, Any]]:
    """The first stage: one reference job per (scenario, target discount) and MaxEnt's
    cross-validation folds (seed 0's demonstrations)."""
    draws = QUICK_DRAWS if quick else DRAWS
    jobs: list[dict[str, Any]] = []
    for name in names:
        for g in CATALOG[name].target_gammas:
            extra = {} if quick else SLOW_DRAWS.get(name, {})
            jobs.append(
                {"kind": "reference", "scenario": name, "target_gamma": g, "seed": 0, **draws, **extra,
                 **_spec(name)}
            )
    # Built-in scenarios only: a file's scenario runs MaxEnt at DEFAULT_ALPHA and HMC's chains
    # inside its run jobs (the fold and chain jobs name their scenario, not carry it).
    return jobs + alpha_jobs([n for n in names if n not in FROM_FILES], seed=seeds[0])


def run_jobs_for(
    names: Sequence[str],
    seeds: Sequence[int],
    alphas: dict[str, dict[str, Any]],
    posteriors: dict[tuple[str, int], dict[str, Any]],
    *,
    quick: bool,
) -> list[dict[str, Any]]:
    """The last stage: one run per (scenario, seed), with MaxEnt's chosen alphas and HMC's
    posterior from its chain jobs (a scenario without one, from a file, runs HMC's chains
    inside its run jobs at :func:`hmc_budget`). A scenario that does not choose its own
    methods runs every registered one but :data:`LEFT_OUT`."""
    jobs = []
    for name in names:
        budget = (QUICK_BUDGET if quick else BASELINE_BUDGET) | SLOW_BASELINES.get(name, {})
        chosen = {f: a["alpha"] for f, a in alphas.get(name, {}).items()}
        methods = {}
        if CATALOG[name].methods is None:
            methods = {"methods": [m.name for m in scenario_methods(CATALOG[name]) if m.name not in LEFT_OUT]}
        for seed in seeds:
            keep = seed == seeds[0] and CATALOG[name].grid is not None
            job = {"kind": "run", "scenario": name, "seed": seed, "policies": keep, **budget,
                   "maxent_alpha": chosen, **methods, **_spec(name)}
            if (name, seed) in posteriors:
                job["posteriors"] = {"birl-hmc": posteriors[(name, seed)]}
            else:
                job["hmc_budget"] = hmc_budget(name, quick=quick)
            jobs.append(job)
    return jobs


def hmc_budget(name: str, *, quick: bool) -> dict[str, int]:
    """HMC's budget for scenario ``name``: :data:`QUICK_HMC_BUDGET` with ``--quick``, else
    :data:`HMC_BUDGET` or its :data:`SLOW_HMC` entry."""
    return dict(QUICK_HMC_BUDGET) if quick else dict(SLOW_HMC.get(name, HMC_BUDGET))


def _records(
    jobs: Sequence[dict[str, Any]], failed: list[str], out_jobs: str | None, planner: str = "auto",
    **sweep: Any,
) -> list:
    if planner != "auto":  # every job plans with it, wherever it runs (auto leaves the jobs as they were)
        jobs = [{**job, "planner": planner} for job in jobs]
    records = run_sweep(run_job, list(jobs), out_dir=out_jobs, **sweep)
    for r in records:
        if not r.ok:
            failed.append(f"{r.job['kind']} {r.job['scenario']} (seed {r.job.get('seed')}): {r.error}")
    return [r.result if r.ok else None for r in records]


def run_jobs(
    names: Sequence[str],
    seeds: Sequence[int],
    *,
    quick: bool,
    out_jobs: str | None = None,
    planner: str = "auto",
    **sweep: Any,
) -> tuple[list[dict], list[str]]:
    """Every stage through :func:`centroid_gym.run_sweep`: the references and MaxEnt's folds,
    then HMC's chains round by round (one set per distinct posterior), then the runs. Returns the results that
    finished (references, folds and runs; the chains' draws are summarised into the
    runs' diagnostics), in job order, and one line per failed job. A ``run`` job whose
    scenario's reference failed cannot be normalised and is reported with it."""
    failed: list[str] = []
    records = functools.partial(_records, failed=failed, out_jobs=out_jobs, planner=planner, **sweep)
    first = [r for r in records(make_jobs(names, seeds, quick=quick)) if r]
    alphas = choose_alphas(first)
    bayes = [n for n in names if n not in FROM_FILES and _runs_hmc(n)]
    posteriors = run_hmc_chains(
        [(n, s) for n in bayes for s in seeds], records, budget=lambda name: hmc_budget(name, quick=quick)
    )
    runs = records(run_jobs_for(names, seeds, alphas, posteriors, quick=quick))
    results = first + [r for r in runs if r]
    lost = set(names) - {r["scenario"] for r in first if r["kind"] == "reference"}
    results = [r for r in results if r["scenario"] not in lost]
    failed += [f"every job of {name}: its reference job failed" for name in sorted(lost)]
    return results, failed


# -- aggregation: a function of the job results alone ------------------------------------------
def _num(x: float, digits: int = 2) -> str:
    """``x`` rounded, with no "-0.00" for a value that rounds to zero."""
    return f"{x:.{digits}f}".replace("-0." + "0" * digits, "0." + "0" * digits)


#: Marks a summary cell scored by the target environment's reward (an expert from a dataset).
DAGGER = "\N{DAGGER}"


def _cell(row: dict[str, Any] | None, key: str = "suboptimality", alpha: float | None = None) -> str:
    if row is not None and key == "suboptimality" and row.get("expert") == "dataset":
        return _cell(row, "env_suboptimality", alpha) + " " + DAGGER  # no true reward: the env's own
    if row is None or not np.isfinite(row[key]):
        return "n/a"
    text = f"{_num(row[key])} ± {row[key + '_se']:.2f}"
    if alpha is not None:
        text += f" (alpha {alpha:g})"
    if row.get("converged") is False:
        text += " **not converged**"
    return text


def _alpha_of(alphas: dict[str, dict[str, Any]], name: str, method: str) -> float | None:
    features = MAXENT_FEATURES.get(method)
    return None if features is None else alphas.get(name, {}).get(features, {}).get("alpha")


def verdicts(results: list[dict]) -> dict[tuple[str, float], dict[str, Any]]:
    """Per (scenario, target discount): the estimated centroid against the best baseline
    that meets the constraint and whose diagnostics pass (rows without a convergence
    record, as in results written before there was one, count): ``verdict`` (win, tie or
    loss within two standard errors plus 0.005), ``best``, the values, and the baselines
    left out as not converged."""
    rows = summarize(apply_references(results))
    idx = _index(rows)
    out = {}
    for (name, g, m), own in idx.items():
        sc = CATALOG.get(name)
        # An expert from a dataset has no true reward: its rows get no verdict.
        if sc is None or sc.expert_dataset is not None or m != f"centroid-{sc.model}":
            continue
        base, dropped = {}, []
        for (n2, g2, m2), r in idx.items():
            if n2 != name or g2 != g or m2 == "oracle" or m2.startswith("centroid"):
                continue
            if not np.isfinite(r["suboptimality"]) or r["violation"] > 1e-9:
                continue
            if r.get("converged") is False:
                dropped.append(m2)
                continue
            base[m2] = r
        if not base:
            continue
        bm, br = min(base.items(), key=lambda kv: kv[1]["suboptimality"])
        diff = own["suboptimality"] - br["suboptimality"]
        tol = 2 * np.hypot(own["suboptimality_se"], br["suboptimality_se"]) + 0.005
        out[(name, g)] = {
            "verdict": "tie" if abs(diff) <= tol else "win" if diff < 0 else "loss",
            "best": bm, "best_value": br["suboptimality"], "own": own["suboptimality"], "dropped": dropped,
        }
    return out


def verdict_changes(old: list[dict], new: list[dict]) -> list[str]:
    """The rows whose verdict differs between two result lists, with the reason."""
    a, b = verdicts(old), verdicts(new)
    lines = []
    for key in b:
        if key not in a or a[key]["verdict"] == b[key]["verdict"]:
            continue
        (name, g), va, vb = key, a[key], b[key]
        why = []
        if va["best"] != vb["best"]:
            why.append(f"the best baseline was {va['best']} ({_num(va['best_value'])}), now {vb['best']} "
                       f"({_num(vb['best_value'])})")
            if va["best"] in vb["dropped"]:
                why.append(f"{va['best']} did not converge")
        else:
            why.append(f"{vb['best']} moved from {_num(va['best_value'])} to {_num(vb['best_value'])}")
        if abs(va["own"] - vb["own"]) > 0.005:
            why.append(f"the centroid moved from {_num(va['own'])} to {_num(vb['own'])}")
        lines.append(f"`{name}` ({G} {g:g}): {va['verdict']} -> {vb['verdict']}: " + "; ".join(why))
    return lines


def _diag(d: dict, key: str, default: float) -> float:
    """A run's diagnostic ``key``, ``default`` when missing (JSON writes infinity as None)."""
    v = d.get(key)
    return default if v is None else float(v)


def _failure_reasons(results: list[dict], method: str, names: Sequence[str]) -> str:
    """``name (worst diagnostic over seeds; why)`` for each scenario where ``method`` failed."""
    conv = _convergence(results)
    out = []
    for n in names:
        c = conv.get(n, {})
        if method in ("birl-hmc", "policy-walk"):
            prefix = method.replace("-", "_")
            text = (f"{n} (R-hat {c.get(prefix + '_max_rhat', float('nan')):.2f}, "
                    f"ESS {c.get(prefix + '_min_ess', float('nan')):.0f}")
            if method == "birl-hmc":
                seeds = [r["diagnostics"] for r in results if r.get("kind") == "run" and r["scenario"] == n]
                ok = sum(_diag(d, "birl_hmc_max_rhat", math.inf) <= HMC_RHAT_MAX
                         and _diag(d, "birl_hmc_min_ess", 0.0) >= HMC_ESS_MIN for d in seeds)
                draws = max((_diag(d, "birl_hmc_draws", 0.0) for d in seeds), default=0.0)
                if n in SLOW_HMC_REASONS:
                    text += f"; capped at {draws:.0f} draws per chain: {SLOW_HMC_REASONS[n]}"
                elif draws:
                    text += f"; {ok} of {len(seeds)} seeds passed, at most {draws:.0f} draws per chain"
                else:
                    text += f"; {ok} of {len(seeds)} seeds passed"
            out.append(text + ")")
        else:
            key = method.replace("-", "_") + "_grad_norm"
            out.append(f"{n} (gradient {c.get(key, float('nan')):.1e})")
    return ", ".join(out)


def _index(rows: list[dict[str, Any]]) -> dict[tuple[str, float, str], dict[str, Any]]:
    return {(r["scenario"], r["gamma'"], r["method"]): r for r in rows}


def _convergence(results: list[dict]) -> dict[str, dict[str, float]]:
    """Per scenario: the worst (largest) convergence measure over seeds."""
    conv: dict[str, dict[str, float]] = {}
    for res in results:
        if res["kind"] != "run":
            continue
        c = conv.setdefault(res["scenario"], {})
        for k, v in res["diagnostics"].items():
            v = np.inf if v is None else v  # not finite (an R-hat of a stuck chain): the worst
            c[k] = max(c.get(k, -np.inf), v) if "ess" not in k else min(c.get(k, np.inf), v)
    return conv


def summary_text(
    results: list[dict], *, figures: str, previous: list[dict] | None = None, chains: dict | None = None
) -> str:
    """The summary table and the prose "where the centroid wins and loses", from the numbers.
    ``figures``: the relative path prefix of the figures (for links); ``previous``: the
    results of the last committed run, to list the rows whose verdict changed."""
    chains = HMC_BUDGET if chains is None else chains
    rows = summarize(apply_references(results))
    alphas = choose_alphas(results)
    ver = verdicts(results)
    idx = _index(rows)
    refs = [r for r in results if r["kind"] == "reference"]
    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    seeds = max(r["seeds"] for r in rows)
    lines = [
        f"| scenario | {G} | N | "
        + " | ".join(SUMMARY)
        + " | E regret (prior): centroid-exact / best other |",
        "|" + "---|" * (len(SUMMARY) + 4),
    ]
    wins, losses, ties, exact_best, estimation, breakers = [], [], [], 0, [], []
    datasets: list[tuple[str, float]] = []
    n_groups = 0
    for name in scen:
        sc = CATALOG[name]
        for g in sc.target_gammas:
            own = idx.get((name, g, f"centroid-{sc.model}"))
            if own is None:
                continue
            if sc.expert_dataset is not None:
                datasets.append((name, g))
            cells = []
            subs = {}
            for m in SUMMARY:
                row = own if m == "centroid" else idx.get((name, g, m))
                cells.append(_cell(row, alpha=_alpha_of(alphas, name, m)))
                if row is not None and np.isfinite(row["suboptimality"]):
                    subs[m] = row
            # Prior criterion: the exact centroid against the best other method.
            ex = idx.get((name, g, "centroid-exact"))
            # Only policies that meet the constraint compete (the criterion is over them).
            others = [
                r
                for (n2, g2, m), r in idx.items()
                if n2 == name
                and g2 == g
                and m != "oracle"
                and not m.startswith("centroid")
                and r["violation"] <= 1e-9
            ]
            prior = "n/a"
            if ex is not None and others and np.isfinite(ex["expected_suboptimality"]):
                best_other = min(others, key=lambda r: r["expected_suboptimality"])
                prior = (
                    f"{_num(ex['expected_suboptimality'], 3)} / "
                    f"{_num(best_other['expected_suboptimality'], 3)} "
                    f"({best_other['method']}) [{ex['expected_suboptimality_draws']:.3f}]"
                )
                n_groups += 1
                if ex["expected_suboptimality"] <= best_other["expected_suboptimality"] + 1e-12:
                    exact_best += 1
            lines.append(f"| {name} | {g:g} | {sc.n_episodes} | " + " | ".join(cells) + f" | {prior} |")
            # Wins and losses by the true reward: the estimated centroid against the best
            # baseline (every method but the centroids and the oracle) that meets the
            # constraint and converged, within 2 standard errors.
            broke = [m for m, r in subs.items() if r["violation"] > 1e-9]
            if broke:
                breakers.append(f"`{name}` ({G} {g:g}): {', '.join(broke)}")
            v = ver.get((name, g))
            if v is not None:
                label = (
                    f"`{name}` ({G} {g:g}): centroid {_num(v['own'])}, best baseline {v['best']} "
                    f"{_num(v['best_value'])}"
                )
                {"tie": ties, "win": wins, "loss": losses}[v["verdict"]].append(label)
            if ex is not None and own is not None and own["suboptimality"] - ex["suboptimality"] > 0.05:
                estimation.append(
                    f"`{name}` ({G} {g:g}): estimated {own['suboptimality']:.2f}, "
                    f"exact {ex['suboptimality']:.2f}"
                )
    sweep = [n for n in SLIP_SCENARIOS if n in scen]
    text = [
        f"Normalised suboptimality under the expert's true reward in M' (0 = the oracle that plans "
        f"with it, 1 = the uniform random policy), mean ± standard error over {seeds} seeds (the "
        "standard deviation of the seeds over the square root of their number). *centroid* is the "
        "centroid of the scenario's own model estimated from the N demonstrations, *centroid-exact* "
        "the closed form for the known expert. The last column is the criterion the centroid "
        "minimises: the expected regret under the paper's prior over the feasible set, for the exact "
        "centroid and the best other method (each policy's expected value is exact; the bracket is "
        "the standard error that the sampled normalisation adds, the same for both, so it never "
        "changes their order).",
        "",
        *lines,
        "",
        "Where the centroid wins and loses (generated from the table above; the estimated centroid "
        "against the best baseline that meets the constraint, a difference within two standard errors "
        "plus 0.005 counting as a tie):",
        "",
        f"- **By its own criterion** (expected regret under the paper's prior), the exact centroid is "
        f"the best method in {exact_best} of {n_groups} scenario rows, as the theory says: each "
        "method's expected value is computed exactly, so this ranking carries no sampling noise.",
        f"- **Wins** by the true reward ({len(wins)} rows): " + ("; ".join(wins) or "none") + ".",
        f"- **Ties** ({len(ties)} rows): " + ("; ".join(ties) or "none") + ".",
        f"- **Losses** ({len(losses)} rows): " + ("; ".join(losses) or "none") + ".",
    ]
    if breakers:
        text.append(
            "- **Left out of the comparisons because they break the hard constraint** (a negative "
            "suboptimality there means a reward the constrained oracle may not take): "
            + "; ".join(breakers)
            + "."
        )
    if estimation:
        text.append(
            "- **Due to estimation, not to the method** (the estimated centroid more than 0.05 behind "
            "the exact one): " + "; ".join(estimation) + "."
        )
    if sweep:
        pts = []
        for n in sweep:
            r = idx.get((n, CATALOG[n].target_gammas[0], "centroid-opt"))
            if r is not None:
                pts.append(f"{SLIP_SWEEP[SLIP_SCENARIOS.index(n)]:.2f}: {r['suboptimality']:.2f}")
        text.append(
            "- **Slip sweep** (CliffWalking, probability q of a sideways move in M'): the OPT centroid's "
            "suboptimality by q is " + ", ".join(pts) + ". The expert's shortest path runs along the "
            "cliff edge, which is its whole support; the centroid replays it, and the more the floor "
            "slips the more often that path falls. Past the point where the curve crosses 1 it is "
            "worse than random: a property of the method (it trusts the demonstrated states), not a bug."
        )
    # Convergence: per iterative method, the rows (scenario, discount) that pass, and why others fail.
    conv_lines = []
    for m in ITERATIVE:
        mine = [r for r in rows if r["method"] == m and r["scenario"] in scen]
        bad = sorted({r["scenario"] for r in mine if r.get("converged") is False})
        good = sum(1 for r in mine if r.get("converged") is True)
        reason = _failure_reasons(results, m, bad)
        conv_lines.append(
            f"{m} passes in {good} of {len(mine)} rows" + (f"; not converged: {reason}" if bad else "")
        )
    text.append(
        "- **Convergence of the iterative baselines** (their criteria: MaxEnt, the gradient's sup-norm "
        "<= 1e-8 at the MAP under its Gaussian prior, the prior's strength chosen per scenario by "
        f"{MAXENT_FOLDS}-fold held-out likelihood on seed 0's demonstrations over alpha in "
        + ", ".join(f"{a:g}" for a in MAXENT_ALPHAS)
        + f"; Bayesian IRL by HMC (birl-hmc), split rank-normalised R-hat <= {HMC_RHAT_MAX:g} and bulk ESS "
        f">= {HMC_ESS_MIN:g} on every coordinate of a non-terminal state over {HMC_CHAINS} chains, after "
        f"{chains['warmup']} warm-up transitions, {chains['n_draws']} draws per chain per round, capped at "
        f"{chains['max_draws']} draws per chain): "
        + "; ".join(conv_lines)
        + ". Rows that did not converge are marked in the tables and left out of the wins, ties and "
        "losses above."
    )
    if previous is not None:
        changes = verdict_changes(previous, results)
        text.append(
            f"- **Verdicts changed against the previous committed results** ({len(changes)} rows): "
            + ("; ".join(changes) or "none")
            + "."
        )
    if datasets:
        rows_d = []
        for name, g in datasets:
            sc = CATALOG[name]
            own = idx[(name, g, f"centroid-{sc.model}")]
            others = [r for (n2, g2, m), r in idx.items()
                      if n2 == name and g2 == g and m != "oracle" and not m.startswith("centroid")
                      and r["violation"] <= 1e-9 and np.isfinite(r["expected_suboptimality"])]
            best = min(others, key=lambda r: r["expected_suboptimality"]) if others else None
            rows_d.append(
                f"`{name}` ({G} {g:g}): E regret (prior) centroid {_num(own['expected_suboptimality'], 3)}"
                + (f", best other {best['method']} {_num(best['expected_suboptimality'], 3)}" if best else "")
                + f"; target env reward: centroid {_cell(own, 'env_suboptimality')}"
            )
        text.append(
            f"- **Experts from datasets** ({len(datasets)} rows, {DAGGER} in the table): there is no true "
            "reward, so these rows are left out of the wins and losses; they are scored by the prior "
            "criterion over the feasible set of the dataset's empirical policy (on the states it visits) "
            "and by the target environment's own reward: " + "; ".join(rows_d) + "."
        )
    names = set(scen)
    figs = [
        ("slip sweep", "transfer_slip_sweep.png", bool(sweep)),
        ("authors' setup, OPT", "transfer_panels_authors-opt.png", "authors-opt" in names),
        ("authors' setup, BIRL", "transfer_panels_authors-birl.png", "authors-birl" in names),
        *((name, f"transfer_panels_{name}.png", CATALOG[name].grid is not None)
          for name in scen if name in FROM_FILES),
    ]
    for label, fname, shown in figs:
        if shown:
            text += ["", f"![{label}]({figures}{fname})"]
    text += [
        "",
        f"Full table with every metric and standard error: [transfer.md]({figures}transfer.md).",
    ]
    del refs
    return "\n".join(text) + "\n"


def load_previous(path: Path) -> list[dict] | None:
    """The job results of a results file written earlier (``transfer.json``), ready for
    :func:`verdict_changes`; ``None`` when there is none."""
    if not path.exists():
        return None
    with open(path) as fh:
        old = json.load(fh)
    for r in old:  # the results file leaves the wall times out
        for row in r.get("results", []) if r.get("kind") == "run" else []:
            row.setdefault("seconds", None)
    return old


def report(
    results: list[dict],
    names: Sequence[str],
    *,
    quick: bool,
    failed: Sequence[str],
    out: Path,
    previous: list[dict] | None = None,
) -> str:
    """Write the tables, the summary and the figures; return the full table. Nothing
    written here depends on wall times, so every backend writes the same bytes."""
    sfx = "_quick" if quick else ""
    flat = apply_references(results)
    rows = summarize(flat)
    table = markdown_table(rows, times=False)
    refs = [r for r in results if r["kind"] == "reference"]
    conv = _convergence(results)
    budget = QUICK_BUDGET if quick else BASELINE_BUDGET
    chains = QUICK_HMC_BUDGET if quick else HMC_BUDGET
    slow = {n: SLOW_HMC[n] for n in names if n in SLOW_HMC and not quick}
    draws = QUICK_DRAWS if quick else DRAWS
    lines = [
        "# Transfer benchmark" + (" (quick run)" if quick else ""),
        "",
        f"{max(r['seeds'] for r in rows)} seeds per scenario (wall times: transfer_times{sfx}.md). "
        "Every cell is the mean ± the standard error over seeds.",
        "",
        "Columns: *subopt. (true r)*: normalised suboptimality under the true reward in M' "
        "(0 = oracle, 1 = uniform random policy). *E regret (paper prior)*: the expected regret "
        "under the paper's prior over the expert's feasible set, `(E max J - J(pi; E[r])) / "
        "(E max J - J(unif; E[r]))`: each policy's expected value is exact (`E[r]` is closed "
        "form, a rescaling of the exact centroid), only the expected optimal value `E max J` is "
        "estimated, once per scenario and discount from the draws listed below and shared by every "
        "method and seed; the bracket is the standard error that estimate adds (the same draws "
        "for every method, so it shifts all methods of a row group together and never changes "
        "their order). No method reaches 0 unless one policy is optimal for every reward of the "
        "set; `centroid-exact` (the closed form for the known expert) is the best possible "
        "for OPT experts and for MCE/BIRL experts whose support is every state. "
        "*E subopt. (hypercube)*: under the posterior mean of Bayesian IRL with the uniform "
        "hypercube prior, as HMC estimates it (birl-hmc is 0 by construction). *L1 to d_E*: "
        "occupancy distance to the expert's (MIMIC's criterion). *violation*: expected cost above "
        "the budget. *time*: the method's wall time (MaxEnt and HMC run once per seed; their time "
        "is repeated on each discount's row, and HMC's counts its chains on one core, shared by the "
        "scenarios of one posterior).",
        "",
        "Methods: `centroid-opt|mce|birl` (estimated from the demonstrations), `centroid-exact` "
        "(closed form, known expert, the scenario's model), `mimic`, `bc` (BC transfer), "
        "`best-case` (one random feasible reward), `maxent` and `maxent-state` (MaxEnt IRL, "
        "state-action and state-only rewards, MAP under a Gaussian prior), `birl-hmc` (Bayesian "
        f"IRL, hypercube prior, its posterior sampled by HMC, {HMC_CHAINS} chains; PolicyWalk samples "
        "the same posterior and is compared with it in bench_bayesian.md), `oracle` (plans with the "
        f"true reward). Budgets: {budget}; HMC's chains {chains}"
        + "".join(f", {n} {b}" for n, b in slow.items())
        + ". A method whose convergence criterion failed on any seed is marked *(not converged)*.",
        "",
        "## Scenarios",
        "",
    ]
    for name in names:
        sc = CATALOG[name]
        lines.append(
            f"- `{name}`: {sc.title}. Model {sc.model.upper()}"
            + (f" (temperature {sc.temperature:g})" if sc.model != "opt" else "")
            + f", gamma {sc.gamma:g}, gamma' {', '.join(f'{g:g}' for g in sc.target_gammas)}, "
            f"N = {sc.n_episodes}, H = {sc.horizon}"
            + (", hard constraint (budget 0)" if sc.budget == 0 else "")
            + (
                f", expert from the dataset `{Path(sc.expert_dataset).name}` (no true reward)"
                if sc.expert_dataset is not None
                else ""
            )
            + f".{' ' + sc.note if sc.note else ''}"
        )
    lines += [
        "",
        "## Expected optimal value under the prior (the normalisation)",
        "",
        f"At least {draws['n_draws']} draws, more in blocks of 500 until the standard error is "
        f"{draws['rel_stderr']:g} of the scale, at most {draws['max_draws']}.",
        "",
        "| scenario | gamma' | E max J | standard error | draws |",
        "|---|---|---|---|---|",
        *(
            f"| {r['scenario']} | {r['target_gamma']:g} | {_num(r['optimal_value'], 4)} | "
            f"{r['optimal_stderr']:.4f} | {r['n_draws']} |"
            for r in refs
        ),
        "",
        "## Convergence of the iterative baselines",
        "",
        "Worst over seeds. **MaxEnt** (`maxent`: state-action rewards, `maxent-state`: state-only) "
        "is the MAP under a Gaussian prior of precision alpha, by L-BFGS: converged when the "
        "sup-norm of the objective's gradient is at most 1e-8. alpha is chosen per scenario and "
        f"feature set by {MAXENT_FOLDS}-fold cross-validation over the episodes of seed 0's "
        "demonstrations (the held-out episodes' discounted log-likelihood under the fitted soft "
        "policy; never the target), on the grid " + ", ".join(f"{a:g}" for a in MAXENT_ALPHAS)
        + ". **Bayesian IRL by HMC** (`birl-hmc`): split rank-normalised R-hat and bulk ESS "
        f"(ArviZ) over {HMC_CHAINS} chains, on every coordinate of a non-terminal state; converged "
        f"when R-hat <= {HMC_RHAT_MAX:g} and ESS >= {HMC_ESS_MIN:g} everywhere. Each chain starts "
        "at its own point of the box, adapts its leapfrog step (towards an acceptance of "
        f"{HMC_TARGET_ACCEPT:g}) and "
        f"its diagonal mass matrix during {chains['warmup']} warm-up transitions, and draws "
        f"{chains['n_draws']} per round until it converges or reaches {chains['max_draws']} draws; "
        "scenarios with the same posterior (same source, demonstrations and temperature: the "
        "CliffWalking slip sweep and `cliffwalking`) share one set of chains. *divergent*: "
        "trajectories whose energy error exceeded 1000, after warm-up, all chains.",
        "",
        "| scenario | maxent alpha | gradient | converged | maxent-state alpha | gradient | converged | "
        "HMC max R-hat | min ESS | draws/chain | acceptance | divergent | converged |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    alphas = choose_alphas(results)
    ok = {(r["scenario"], r["method"]): r.get("converged") for r in rows}
    yes = {True: "yes", False: "**no**", None: "n/a"}
    for name in names:
        c = conv.get(name, {})
        if not c:
            continue
        a = alphas.get(name, {})
        nan = float("nan")
        lines.append(
            f"| {name} | {a.get('state_action', {}).get('alpha', nan):g} | "
            f"{c.get('maxent_grad_norm', nan):.1e} | "
            f"{yes[ok.get((name, 'maxent'))]} | {a.get('state', {}).get('alpha', nan):g} | "
            f"{c.get('maxent_state_grad_norm', nan):.1e} | {yes[ok.get((name, 'maxent-state'))]} | "
            f"{c.get('birl_hmc_max_rhat', nan):.3f} | {c.get('birl_hmc_min_ess', nan):.0f} | "
            f"{c.get('birl_hmc_draws', nan):.0f} | {c.get('birl_hmc_acceptance', nan):.2f} | "
            f"{c.get('birl_hmc_divergent', nan):.0f} | {yes[ok.get((name, 'birl-hmc'))]} |"
        )
    lines += [
        "",
        "Held-out log-likelihood per alpha (mean ± standard error over folds), seed 0:",
        "",
        "| scenario | features | " + " | ".join(f"alpha {a:g}" for a in MAXENT_ALPHAS) + " |",
        "|---|---|" + "---|" * len(MAXENT_ALPHAS),
    ]
    for name in names:
        for features, sel in alphas.get(name, {}).items():
            pairs = zip(sel["scores"], sel["standard_errors"], strict=True)
            cells = " | ".join(f"{m:.4f} ± {e:.4f}" for m, e in pairs)
            lines.append(f"| {name} | {features} | {cells} |")
    if failed:
        lines += ["", "## Failed jobs", "", *(f"- {line}" for line in failed)]
    lines += ["", "## Every row", "", table]
    write_text(out / f"transfer{sfx}.md", "\n".join(lines))
    stripped = [
        {
            **r,
            "results": [
                {k: v for k, v in row.items() if k not in ("policy", "seconds")} for row in r["results"]
            ],
        }
        if r["kind"] == "run"
        else r
        for r in results
    ]
    write_json(out / f"transfer{sfx}.json", stripped, indent=1)
    summary = summary_text(results, figures="", previous=previous, chains=chains)
    title = "# Transfer benchmark: where the centroid wins and loses\n\n"
    write_text(out / f"transfer_summary{sfx}.md", title + summary)

    # Scenario x method tables of the main scenarios, as heatmaps.
    for key, fname, label in (
        ("suboptimality", "transfer_suboptimality", "normalised suboptimality (true reward)"),
        ("expected_suboptimality", "transfer_expected", "E regret (paper prior)"),
    ):
        values: dict[str, dict[str, float]] = {}
        errors: dict[str, dict[str, float]] = {}
        broken: set[tuple[str, str]] = set()
        unconverged: set[tuple[str, str]] = set()
        for r in rows:
            own = f"centroid-{CATALOG[r['scenario']].model}"
            estimated = r["method"] in ("centroid-opt", "centroid-mce", "centroid-birl")
            if (
                r["scenario"] in SLIP_SCENARIOS
                or r["method"] == "oracle"
                or (estimated and r["method"] != own)
            ):
                continue
            m = "centroid" if r["method"] == own else r["method"]
            group = "{} ({} {:g})".format(r["scenario"], G, r["gamma'"])
            k = key
            if key == "suboptimality" and r.get("expert") == "dataset":
                k, group = "env_suboptimality", group + " [target env r]"  # no true reward
            values.setdefault(group, {})[m] = float(r[k])
            errors.setdefault(group, {})[m] = r[k + "_se"]
            if r["violation"] > 1e-9:
                broken.add((group, m))
            if r.get("converged") is False:
                unconverged.add((group, m))
        if values:
            plot_table_heatmap(
                values,
                errors,
                title=f"{label}: 0 = best, 1 = uniform (mean ± s.e. over seeds); n.c. = not converged",
                path=out / f"{fname}{sfx}.png",
                broken=broken,
                unconverged=unconverged,
            )

    # The slip sweep: one line per method, x = probability of a sideways move.
    sweep = [n for n in SLIP_SCENARIOS if n in names]
    if sweep:
        idx = _index(rows)
        qs = [SLIP_SWEEP[SLIP_SCENARIOS.index(n)] for n in sweep]
        curves = {}
        for m in ("centroid-opt", "mimic", "bc", "best-case", "maxent", "maxent-state", "birl-hmc"):
            ys = [idx[(n, CATALOG[n].target_gammas[0], m)] for n in sweep]
            label = m + (" (not converged)" if any(y.get("converged") is False for y in ys) else "")
            curves[label] = (qs, [y["suboptimality"] for y in ys], [y["suboptimality_se"] for y in ys])
        curves["uniform policy"] = (qs, [1.0] * len(qs))
        plot_curves(
            curves,
            xlabel="probability of a sideways move in M' (0: the expert's deterministic cliff)",
            ylabel="normalised suboptimality (true reward)",
            title="CliffWalking slip sweep: 0 = oracle, 1 = uniform",
            dashed=("uniform policy",),
            legend_outside=True,
            path=out / f"transfer_slip_sweep{sfx}.png",
        )

    # Policy panels of each grid scenario, from the first seed's job.
    for res in results:
        if res["kind"] != "run" or not res["results"] or "policy" not in res["results"][0]:
            continue
        name = res["scenario"]
        if name in SLIP_SCENARIOS and name not in (SLIP_SCENARIOS[0], SLIP_SCENARIOS[-1]):
            continue
        run = run_from_job(res, CATALOG[name])
        plot_run(run, out / f"transfer_panels_{name}{sfx}.png", methods=_panel_methods(name))
    return table


def plot_table_heatmap(
    values: dict[str, dict[str, float]],
    errors: dict[str, dict[str, float]],
    *,
    title: str,
    path: Path,
    broken: set[tuple[str, str]] = frozenset(),
    unconverged: set[tuple[str, str]] = frozenset(),
) -> None:
    """A scenario x method table drawn as a heatmap with the numbers written in (green = 0,
    the oracle; red = 1.5 and above, worse than random). Many groups read far better this
    way than as a bar chart. Cells in ``broken`` (group, method), policies that break the
    constraint, are greyed and say so; cells in ``unconverged`` (a baseline whose
    diagnostics failed) are hatched and marked "n.c." (not converged)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    groups = list(values)
    methods = list(dict.fromkeys(m for g in groups for m in values[g]))
    grid = np.array([[values[g].get(m, np.nan) for m in methods] for g in groups])
    fig = Figure(figsize=(1.25 * len(methods) + 3.2, 0.36 * len(groups) + 1.4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    im = ax.imshow(np.clip(grid, 0.0, 1.5), cmap="RdYlGn_r", vmin=0.0, vmax=1.5, aspect="auto")
    for i, g in enumerate(groups):
        for j, m in enumerate(methods):
            v = grid[i, j]
            if np.isfinite(v):
                e = errors[g].get(m, 0.0)
                label = _num(v) + (f"±{e:.2f}" if e >= 0.005 else "")
                if (g, m) in broken:
                    ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, color="0.75"))
                    label += " breaks c."
                if (g, m) in unconverged:
                    ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///",
                                           edgecolor="0.35", linewidth=0))
                    label += " n.c."
                # The text colour that reads on the cell's colour (white on dark green or red).
                cell = "0.75" if (g, m) in broken else im.cmap(im.norm(np.clip(v, 0.0, 1.5)))
                ax.text(j, i, label, ha="center", va="center", fontsize=7, color=contrast_text_color(cell))
    ax.set_xticks(range(len(methods)), methods, fontsize=8, rotation=20, ha="right")
    ax.set_yticks(range(len(groups)), groups, fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.03, pad=0.02)
    save_figure(fig, path, dpi=110)


def replace_block(path: Path, block: str) -> bool:
    """Replace the text between the transfer-summary markers of ``path``; False if it has none."""
    if not path.is_file():
        return False
    text = path.read_text()
    if BEGIN not in text or END not in text:
        return False
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    write_text(path, head + BEGIN + "\n" + block + END + tail)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 seeds, a few small scenarios")
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 5, quick 2)")
    parser.add_argument("--scenarios", nargs="+", choices=list(SCENARIOS), default=None,
                        help="built-in scenarios to run (default: all, --quick a few; with --scenario-file: "
                             "none)")
    parser.add_argument("--scenario-file", action="append", default=[], metavar="FILE",
                        help="a scenario file (TOML) to run, repeatable; with --scenarios, both run")
    parser.add_argument("--print-scenario", default=None, choices=list(SCENARIOS), metavar="NAME",
                        help="print the built-in scenario NAME as a scenario file (a template) and exit")
    parser.add_argument("--out", default=None,
                        help="results folder (default benchmarks/results; required with --scenario-file)")
    parser.add_argument("--save-jobs", default=None, help="also write the job results (with policies) here")
    parser.add_argument("--out-jobs", default=None, help="folder of per-job records: a rerun resumes")
    add_sweep_arguments(parser)
    parser.add_argument("--planner", choices=["auto", "vi"], default="auto",
                        help="the planning method of every job, serial or on Ray workers (default auto; vi: "
                             "plain value iteration, to time a run against the planner before modified "
                             "policy iteration)")
    parser.add_argument(
        "--from-jobs", default=None, help="aggregate the job results of an earlier --save-jobs (no runs)"
    )
    args = parser.parse_args(argv)
    if args.print_scenario:
        sys.stdout.write(scenario_to_toml(SCENARIOS[args.print_scenario]))
        return 0
    try:
        own = add_scenarios([load_scenario(f) for f in args.scenario_file])
    except (ScenarioFileError, ValueError) as exc:
        parser.error(str(exc))
    if own:
        names = [*(args.scenarios or ()), *own]
    else:
        names = list(args.scenarios or (QUICK if args.quick else SCENARIOS))
    seeds = list(range(args.seeds or (2 if args.quick else 5)))
    if len(seeds) < 2:
        parser.error("--seeds must be at least 2 (standard errors over seeds)")
    out = Path(args.out) if args.out is not None else RESULTS
    if own and out.resolve().is_relative_to(RESULTS.resolve()):
        # The committed results are the built-in run's: a run of your own goes elsewhere.
        parser.error(f"--out: give a folder of your own for scenario files, not the committed results "
                     f"folder {RESULTS}")
    out.mkdir(parents=True, exist_ok=True)
    # The committed results, read before they are replaced: the verdicts that changed are listed.
    previous = load_previous(out / f"transfer{'_quick' if args.quick else ''}.json")
    t0 = time.perf_counter()
    if args.from_jobs:
        with open(args.from_jobs) as fh:
            saved = json.load(fh)
        results, seconds, failed = saved["results"], saved["seconds"], saved.get("failed", [])
        backend = saved.get("backend", "unrecorded")  # the run's, not this aggregation's
        add_scenarios([scenario_from_dict(spec, origin=f"{args.from_jobs} ({name})")
                       for name, spec in saved.get("specs", {}).items() if name not in CATALOG])
        names = list(dict.fromkeys(r["scenario"] for r in results))
    else:
        results, failed = run_jobs(
            names, seeds, quick=args.quick, out_jobs=args.out_jobs, planner=args.planner,
            **sweep_options(args),
        )
        seconds = time.perf_counter() - t0
        backend = args.backend
        if args.save_jobs:
            specs = {n: scenario_to_dict(CATALOG[n]) for n in names if n in FROM_FILES}
            write_json(Path(args.save_jobs), {"results": results, "seconds": seconds, "failed": failed,
                                              "backend": backend}
                       | ({"specs": specs} if specs else {}))
    table = report(results, names, quick=args.quick, failed=failed, out=out, previous=previous)
    times = summarize(apply_references(results))
    planned = "" if args.from_jobs or args.planner == "auto" else f", planner {args.planner}"
    write_text(
        out / f"transfer_times{'_quick' if args.quick else ''}.md",
        f"# Transfer benchmark: wall times\n\n{seconds:.0f} s in all ({backend} backend{planned}) "
        "on a shared 2-core machine; per method, mean ± standard error over seeds of its estimation and "
        "planning time (s).\n\n" + markdown_table(times, metrics=("seconds",)),
    )
    print(table)
    print(f"{seconds:.0f} s in all; {len(failed)} failed job(s)" + "".join(f"\n  {f}" for f in failed))
    if not args.quick and out.resolve() == RESULTS.resolve():
        for path, prefix in (
            (ROOT / "README.md", "benchmarks/results/"),
            (ROOT / "docs" / "transfer.md", "results/"),  # served by the docs hook
        ):
            if replace_block(path, summary_text(results, figures=prefix, previous=previous)):
                print(f"updated the transfer summary in {path.name}")
    print(f"wrote {out / ('transfer' + ('_quick' if args.quick else '') + '.md')} and figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
