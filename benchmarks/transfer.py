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

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from centroid_gym._io import atomic_open
from centroid_gym.experiments import (
    SCENARIOS,
    SLIP_SCENARIOS,
    SLIP_SWEEP,
    apply_references,
    markdown_table,
    plot_run,
    run_from_job,
    run_job,
    summarize,
)
from centroid_gym.experiments.sweep import add_sweep_arguments, run_sweep, sweep_options
from centroid_gym.plotting import plot_curves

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
#: Budgets of the two slow baselines: MaxEnt gradient steps, PolicyWalk recorded samples
#: (after a burn-in of half as many). Taxi (500 states, 6 actions) gets smaller ones.
BASELINE_BUDGET = {"maxent_iter": 300, "policy_walk_samples": 2000}
QUICK_BUDGET = {"maxent_iter": 100, "policy_walk_samples": 500}
SLOW_BASELINES = {"taxi": {"maxent_iter": 30, "policy_walk_samples": 100}}
#: Taxi's OPT draws need one 500x500 determinant per draw (the prior's k_pi): fewer of them.
SLOW_DRAWS = {"taxi": {"n_draws": 500, "max_draws": 500}}
#: Draws of the expected optimal value: at least MIN, more (blocks of 500) until its
#: standard error is 0.2% of the criterion's scale, at most MAX.
DRAWS = {"n_draws": 1000, "max_draws": 10_000, "rel_stderr": 0.002}
QUICK_DRAWS = {"n_draws": 300, "max_draws": 1000, "rel_stderr": 0.01}
#: Convergence thresholds of the table: MaxEnt's largest reward change over the last
#: half of its steps (relative to the reward's largest entry), PolicyWalk's largest
#: change of the posterior mean between a chain of half the samples and the full one
#: (the prior box [-1, 1] has width 2).
MAXENT_TOL, POLICY_WALK_TOL = 0.01, 0.05
#: Methods of the summary table, in order; "centroid" is the scenario's own model, estimated.
SUMMARY = ("centroid", "centroid-exact", "mimic", "bc", "best-case", "maxent", "policy-walk")
#: Methods drawn in the policy panels.
PANELS = {
    "authors-opt": ("centroid", "centroid-exact", "mimic", "bc", "best-case"),
    "authors-birl": ("centroid", "centroid-exact", "mimic", "bc", "best-case"),
    "start-shift-mce": ("mimic", "centroid", "centroid-exact"),
    "start-shift-birl": ("mimic", "centroid", "centroid-exact"),
    "mce-reversed": ("mimic", "centroid", "centroid-exact"),
}
DEFAULT_PANELS = ("mimic", "centroid")


def make_jobs(names: Sequence[str], seeds: Sequence[int], *, quick: bool) -> list[dict[str, Any]]:
    """The flat job list: references first, then one run per (scenario, seed)."""
    draws = QUICK_DRAWS if quick else DRAWS
    jobs: list[dict[str, Any]] = []
    for name in names:
        for g in SCENARIOS[name].target_gammas:
            extra = {} if quick else SLOW_DRAWS.get(name, {})
            jobs.append(
                {"kind": "reference", "scenario": name, "target_gamma": g, "seed": 0, **draws, **extra}
            )
    for name in names:
        budget = (QUICK_BUDGET if quick else BASELINE_BUDGET) | SLOW_BASELINES.get(name, {})
        for seed in seeds:
            keep = seed == seeds[0] and SCENARIOS[name].grid is not None
            jobs.append({"kind": "run", "scenario": name, "seed": seed, "policies": keep, **budget})
    return jobs


def run_jobs(
    jobs: Sequence[dict[str, Any]], *, out_jobs: str | None = None, **sweep: Any
) -> tuple[list[dict], list[str]]:
    """Run the jobs through :func:`centroid_gym.run_sweep`; return the results of the jobs
    that finished, in job order, and one line per failed job. A ``run`` job whose
    scenario's reference failed cannot be normalised and is reported with it."""
    records = run_sweep(run_job, jobs, out_dir=out_jobs, **sweep)
    failed = [
        f"{r.job['kind']} {r.job['scenario']} (seed {r.job['seed']}): {r.error}" for r in records if not r.ok
    ]
    lost = {r.job["scenario"] for r in records if not r.ok and r.job["kind"] == "reference"}
    results = [r.result for r in records if r.ok and r.job["scenario"] not in lost]
    failed += [f"every job of {name}: its reference job failed" for name in sorted(lost)]
    return results, failed


# -- aggregation: a function of the job results alone ------------------------------------------
def _num(x: float, digits: int = 2) -> str:
    """``x`` rounded, with no "-0.00" for a value that rounds to zero."""
    return f"{x:.{digits}f}".replace("-0." + "0" * digits, "0." + "0" * digits)


def _cell(row: dict[str, Any] | None, key: str = "suboptimality") -> str:
    if row is None or not np.isfinite(row[key]):
        return "n/a"
    return f"{_num(row[key])} ± {row[key + '_se']:.2f}"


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
            c[k] = max(c.get(k, -np.inf), v) if "ess" not in k else min(c.get(k, np.inf), v)
    return conv


def summary_text(results: list[dict], *, figures: str, budget: dict[str, int] = BASELINE_BUDGET) -> str:
    """The summary table and the prose "where the centroid wins and loses", from the numbers.
    ``figures``: the relative path prefix of the figures (for links)."""
    rows = summarize(apply_references(results))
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
    n_groups = 0
    for name in scen:
        sc = SCENARIOS[name]
        for g in sc.target_gammas:
            own = idx.get((name, g, f"centroid-{sc.model}"))
            if own is None:
                continue
            n_groups += 1
            cells = []
            subs = {}
            for m in SUMMARY:
                row = own if m == "centroid" else idx.get((name, g, m))
                cells.append(_cell(row))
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
                if ex["expected_suboptimality"] <= best_other["expected_suboptimality"] + 1e-12:
                    exact_best += 1
            lines.append(f"| {name} | {g:g} | {sc.n_episodes} | " + " | ".join(cells) + f" | {prior} |")
            # Wins and losses by the true reward: the estimated centroid against the best
            # baseline (every method but the centroids and the oracle), within 2 standard errors.
            base = {
                m: r
                for m, r in subs.items()
                if m not in ("centroid", "centroid-exact") and r["violation"] <= 1e-9
            }
            broke = [m for m, r in subs.items() if r["violation"] > 1e-9]
            if broke:
                breakers.append(f"`{name}` ({G} {g:g}): {', '.join(broke)}")
            if own is not None and base:
                bm, br = min(base.items(), key=lambda kv: kv[1]["suboptimality"])
                diff = own["suboptimality"] - br["suboptimality"]
                tol = 2 * np.hypot(own["suboptimality_se"], br["suboptimality_se"]) + 0.005
                label = (
                    f"`{name}` ({G} {g:g}): centroid {_num(own['suboptimality'])}, best baseline {bm} "
                    f"{_num(br['suboptimality'])}"
                )
                (ties if abs(diff) <= tol else wins if diff < 0 else losses).append(label)
            if ex is not None and own is not None and own["suboptimality"] - ex["suboptimality"] > 0.05:
                estimation.append(
                    f"`{name}` ({G} {g:g}): estimated {own['suboptimality']:.2f}, "
                    f"exact {ex['suboptimality']:.2f}"
                )
    conv = _convergence(results)
    me_bad = sorted(n for n, c in conv.items() if c.get("maxent_change", 0) > MAXENT_TOL)
    pw_bad = sorted(n for n, c in conv.items() if c.get("policy_walk_change", 0) > POLICY_WALK_TOL)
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
            r = idx.get((n, SCENARIOS[n].target_gammas[0], "centroid-opt"))
            if r is not None:
                pts.append(f"{SLIP_SWEEP[SLIP_SCENARIOS.index(n)]:.2f}: {r['suboptimality']:.2f}")
        text.append(
            "- **Slip sweep** (CliffWalking, probability q of a sideways move in M'): the OPT centroid's "
            "suboptimality by q is " + ", ".join(pts) + ". The expert's shortest path runs along the "
            "cliff edge, which is its whole support; the centroid replays it, and the more the floor "
            "slips the more often that path falls. Past the point where the curve crosses 1 it is "
            "worse than random: a property of the method (it trusts the demonstrated states), not a bug."
        )
    me_dec = sorted(n for n, c in conv.items() if c.get("maxent_policy_change", 0) > 0.01)
    pw_dec = sorted(n for n, c in conv.items() if c.get("policy_walk_policy_change", 0) > 0.01)
    text.append(
        f"- **Budgets of the slow baselines** (MaxEnt {budget['maxent_iter']} gradient steps, "
        f"PolicyWalk {budget['policy_walk_samples']} samples; see the convergence table of "
        f"the full results): MaxEnt's reward still changed by more than {MAXENT_TOL:g} (relative) over "
        f"the last half of its steps in {len(me_bad)} of {len(conv)} scenarios, and PolicyWalk's "
        f"posterior mean moved by more than {POLICY_WALK_TOL:g} between chains of half and full length "
        f"in {len(pw_bad)} of {len(conv)}: "
        + (
            "they did **not converge**, and their rows are what these budgets give. "
            if me_bad or pw_bad
            else "all converged. "
        )
        + f"What they do in M' changed over the last half of the budget (total variation of the "
        f"occupancies above 0.01) in {len(me_dec)} scenarios for MaxEnt"
        + (f" ({', '.join(me_dec)})" if me_dec else "")
        + f" and {len(pw_dec)} for PolicyWalk."
    )
    text += [
        "",
        f"![slip sweep]({figures}transfer_slip_sweep.png)",
        "",
        f"![authors' setup, OPT]({figures}transfer_panels_authors-opt.png)",
        "",
        f"![authors' setup, BIRL]({figures}transfer_panels_authors-birl.png)",
        "",
        f"Full table with every metric and standard error: [transfer.md]({figures}transfer.md).",
    ]
    del refs
    return "\n".join(text) + "\n"


def report(
    results: list[dict], names: Sequence[str], *, quick: bool, failed: Sequence[str], out: Path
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
        "*E subopt. (hypercube)*: under PolicyWalk's posterior mean with the uniform "
        "hypercube prior (PolicyWalk is 0 by construction). *L1 to d_E*: occupancy distance to "
        "the expert's (MIMIC's criterion). *violation*: expected cost above the budget. *time*: "
        "the method's wall time (MaxEnt and PolicyWalk run once per seed; their time is repeated "
        "on each discount's row).",
        "",
        "Methods: `centroid-opt|mce|birl` (estimated from the demonstrations), `centroid-exact` "
        "(closed form, known expert, the scenario's model), `mimic`, `bc` (BC transfer), "
        "`best-case` (one random feasible reward), `maxent` (MaxEnt IRL), `policy-walk` (Bayesian "
        f"IRL, hypercube prior), `oracle` (plans with the true reward). Budgets: {budget}"
        + (f", Taxi {SLOW_BASELINES['taxi']}" if "taxi" in names else "")
        + ".",
        "",
        "## Scenarios",
        "",
    ]
    for name in names:
        sc = SCENARIOS[name]
        lines.append(
            f"- `{name}`: {sc.title}. Model {sc.model.upper()}"
            + (f" (temperature {sc.temperature:g})" if sc.model != "opt" else "")
            + f", gamma {sc.gamma:g}, gamma' {', '.join(f'{g:g}' for g in sc.target_gammas)}, "
            f"N = {sc.n_episodes}, H = {sc.horizon}"
            + (", hard constraint (budget 0)" if sc.budget == 0 else "")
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
        "## Convergence of the slow baselines",
        "",
        "How it was checked (worst over seeds). MaxEnt ran its budget in two halves, the second "
        "warm-started at the first's reward (the same as one run): *reward change* is the largest "
        "change of the reward over the last half of the steps, relative to its largest entry; "
        "*gap* is the final occupancy gap `||d_E - d_pi||_1` in M (its objective; 0 at the "
        "optimum). PolicyWalk ran a second chain with half the samples: *mean change* is the "
        "largest change of the posterior mean between the two (the prior box has width 2), and "
        "the median effective sample size of the full chain is shown. For both, *decision change* "
        "is the total-variation distance between the occupancies in M' of the plans on the "
        "half-budget and the full-budget reward: 0 means the last half of the budget did not "
        f"change what the method does in M'. Converged: reward change <= {MAXENT_TOL:g} (MaxEnt), "
        f"mean change <= {POLICY_WALK_TOL:g} (PolicyWalk). MaxEnt's reward cannot converge on "
        "demonstrations that leave pairs unvisited: its likelihood then has no finite maximiser "
        "(the reward of an unvisited pair drifts to minus infinity), so the decision change is "
        "the figure that tells whether its rows are stable.",
        "",
        "| scenario | MaxEnt reward change | gap | decision change | converged | "
        "PolicyWalk mean change | median ESS | decision change | converged |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in names:
        c = conv.get(name, {})
        if not c:
            continue
        lines.append(
            f"| {name} | {c['maxent_change']:.3f} | {c['maxent_gap']:.4f} | "
            f"{c.get('maxent_policy_change', float('nan')):.3f} | "
            f"{'yes' if c['maxent_change'] <= MAXENT_TOL else 'no'} | {c['policy_walk_change']:.3f} | "
            f"{c['policy_walk_ess_median']:.1f} | {c.get('policy_walk_policy_change', float('nan')):.3f} | "
            f"{'yes' if c['policy_walk_change'] <= POLICY_WALK_TOL else 'no'} |"
        )
    if failed:
        lines += ["", "## Failed jobs", "", *(f"- {line}" for line in failed)]
    lines += ["", "## Every row", "", table]
    with atomic_open(out / f"transfer{sfx}.md", "w") as fh:
        fh.write("\n".join(lines))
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
    with atomic_open(out / f"transfer{sfx}.json", "w") as fh:
        json.dump(stripped, fh, indent=1)
    summary = summary_text(results, figures="", budget=budget)
    with atomic_open(out / f"transfer_summary{sfx}.md", "w") as fh:
        fh.write("# Transfer benchmark: where the centroid wins and loses\n\n" + summary)

    # Scenario x method tables of the main scenarios, as heatmaps.
    for key, fname, label in (
        ("suboptimality", "transfer_suboptimality", "normalised suboptimality (true reward)"),
        ("expected_suboptimality", "transfer_expected", "E regret (paper prior)"),
    ):
        values: dict[str, dict[str, float]] = {}
        errors: dict[str, dict[str, float]] = {}
        broken: set[tuple[str, str]] = set()
        for r in rows:
            own = f"centroid-{SCENARIOS[r['scenario']].model}"
            estimated = r["method"] in ("centroid-opt", "centroid-mce", "centroid-birl")
            if (
                r["scenario"] in SLIP_SCENARIOS
                or r["method"] == "oracle"
                or (estimated and r["method"] != own)
            ):
                continue
            m = "centroid" if r["method"] == own else r["method"]
            group = "{} ({} {:g})".format(r["scenario"], G, r["gamma'"])
            values.setdefault(group, {})[m] = float(r[key])
            errors.setdefault(group, {})[m] = r[key + "_se"]
            if r["violation"] > 1e-9:
                broken.add((group, m))
        if values:
            plot_table_heatmap(
                values,
                errors,
                title=f"{label}: 0 = best, 1 = uniform (mean ± s.e. over seeds)",
                path=out / f"{fname}{sfx}.png",
                broken=broken,
            )

    # The slip sweep: one line per method, x = probability of a sideways move.
    sweep = [n for n in SLIP_SCENARIOS if n in names]
    if sweep:
        idx = _index(rows)
        qs = [SLIP_SWEEP[SLIP_SCENARIOS.index(n)] for n in sweep]
        curves = {}
        for m in ("centroid-opt", "mimic", "bc", "best-case", "maxent", "policy-walk"):
            ys = [idx[(n, SCENARIOS[n].target_gammas[0], m)] for n in sweep]
            curves[m] = (qs, [y["suboptimality"] for y in ys], [y["suboptimality_se"] for y in ys])
        curves["uniform policy"] = (qs, [1.0] * len(qs))
        plot_curves(
            curves,
            xlabel="probability of a sideways move in M' (0: the expert's deterministic cliff)",
            ylabel="normalised suboptimality (true reward)",
            title="CliffWalking slip sweep: 0 = oracle, 1 = uniform",
            dashed=("uniform policy",),
            path=out / f"transfer_slip_sweep{sfx}.png",
        )

    # Policy panels of each grid scenario, from the first seed's job.
    for res in results:
        if res["kind"] != "run" or not res["results"] or "policy" not in res["results"][0]:
            continue
        name = res["scenario"]
        if name in SLIP_SCENARIOS and name not in (SLIP_SCENARIOS[0], SLIP_SCENARIOS[-1]):
            continue
        run = run_from_job(res)
        plot_run(run, out / f"transfer_panels_{name}{sfx}.png", methods=PANELS.get(name, DEFAULT_PANELS))
    return table


def plot_table_heatmap(
    values: dict[str, dict[str, float]],
    errors: dict[str, dict[str, float]],
    *,
    title: str,
    path: Path,
    broken: set[tuple[str, str]] = frozenset(),
) -> None:
    """A scenario x method table drawn as a heatmap with the numbers written in (green = 0,
    the oracle; red = 1.5 and above, worse than random). Many groups read far better this
    way than as a bar chart. Cells in ``broken`` (group, method), policies that break the
    constraint, are greyed and say so."""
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
                ax.text(j, i, label, ha="center", va="center", fontsize=7)
    ax.set_xticks(range(len(methods)), methods, fontsize=8, rotation=20, ha="right")
    ax.set_yticks(range(len(groups)), groups, fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.03, pad=0.02)
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110, bbox_inches="tight")


def replace_block(path: Path, block: str) -> bool:
    """Replace the text between the transfer-summary markers of ``path``; False if it has none."""
    if not path.is_file():
        return False
    text = path.read_text()
    if BEGIN not in text or END not in text:
        return False
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    with atomic_open(path, "w") as fh:
        fh.write(head + BEGIN + "\n" + block + END + tail)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 seeds, a few small scenarios")
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 5, quick 2)")
    parser.add_argument("--scenarios", nargs="+", choices=list(SCENARIOS), default=None)
    parser.add_argument("--out", default=str(RESULTS), help="results folder")
    parser.add_argument("--save-jobs", default=None, help="also write the job results (with policies) here")
    parser.add_argument("--out-jobs", default=None, help="folder of per-job records: a rerun resumes")
    add_sweep_arguments(parser)
    parser.add_argument(
        "--from-jobs", default=None, help="aggregate the job results of an earlier --save-jobs (no runs)"
    )
    args = parser.parse_args(argv)
    names = list(args.scenarios or (QUICK if args.quick else SCENARIOS))
    seeds = list(range(args.seeds or (2 if args.quick else 5)))
    if len(seeds) < 2:
        parser.error("--seeds must be at least 2 (standard errors over seeds)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if args.from_jobs:
        with open(args.from_jobs) as fh:
            saved = json.load(fh)
        results, seconds, failed = saved["results"], saved["seconds"], saved.get("failed", [])
        names = list(dict.fromkeys(r["scenario"] for r in results))
    else:
        jobs = make_jobs(names, seeds, quick=args.quick)
        results, failed = run_jobs(jobs, out_jobs=args.out_jobs, **sweep_options(args))
        seconds = time.perf_counter() - t0
        if args.save_jobs:
            with atomic_open(Path(args.save_jobs), "w") as fh:
                json.dump({"results": results, "seconds": seconds, "failed": failed}, fh)
    table = report(results, names, quick=args.quick, failed=failed, out=out)
    times = summarize(apply_references(results))
    with atomic_open(out / f"transfer_times{'_quick' if args.quick else ''}.md", "w") as fh:
        fh.write(
            f"# Transfer benchmark: wall times\n\n{seconds:.0f} s in all ({args.backend} backend) "
            "on a shared 2-core machine; per method, mean ± standard error over seeds of its estimation and "
            "planning time (s).\n\n" + markdown_table(times, metrics=("seconds",))
        )
    print(table)
    print(f"{seconds:.0f} s in all; {len(failed)} failed job(s)" + "".join(f"\n  {f}" for f in failed))
    if not args.quick and out.resolve() == RESULTS.resolve():
        for path, prefix in (
            (ROOT / "README.md", "benchmarks/results/"),
            (ROOT / "docs" / "transfer.md", "results/"),  # served by the docs hook
        ):
            if replace_block(path, summary_text(results, figures=prefix)):
                print(f"updated the transfer summary in {path.name}")
    print(f"wrote {out / ('transfer' + ('_quick' if args.quick else '') + '.md')} and figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
