"""The transfer benchmark: every built-in scenario, every method, several seeds.

    .venv/bin/python benchmarks/transfer.py            # 5 seeds, all scenarios
    .venv/bin/python benchmarks/transfer.py --quick    # 2 seeds, three small scenarios

Writes under benchmarks/results/: transfer.md (the table, mean ± std over seeds),
transfer.json (every per-seed score), transfer_suboptimality.png and
transfer_expected.png (bar charts), and transfer_panels_<scenario>.png (the policy
panels of each grid scenario, seed 0, in the style of the paper's figures).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from centroid_gym.plotting import plot_bars
from centroid_gym.scenarios import METHODS, SCENARIOS, markdown_table, plot_run, run_scenario, summarize

RESULTS = Path(__file__).resolve().parent / "results"
QUICK = ("opt-reversed", "birl-reversed", "frozenlake")
#: Budgets of the two slow baselines: MaxEnt gradient steps, PolicyWalk recorded samples
#: (after a burn-in of half as many). Taxi (500 states, 6 actions) gets smaller ones.
BASELINE_BUDGET = {"maxent_iter": 100, "policy_walk_samples": 2000}
SLOW_BASELINES = {"taxi": {"maxent_iter": 20, "policy_walk_samples": 400}}


def _write(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 seeds, three small scenarios")
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 5, quick 2)")
    parser.add_argument("--scenarios", nargs="+", choices=list(SCENARIOS), default=None)
    parser.add_argument("--n-feasible", type=int, default=None, help="feasible reward draws (default 1000)")
    parser.add_argument("--out", default=str(RESULTS), help="results folder")
    args = parser.parse_args(argv)
    names = args.scenarios or (list(QUICK) if args.quick else list(SCENARIOS))
    seeds = range(args.seeds or (2 if args.quick else 5))
    n_feasible = args.n_feasible or (300 if args.quick else 1000)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    runs, raw = [], []
    t_start = time.perf_counter()
    done: list[str] = []
    for name in names:
        sc = SCENARIOS[name]
        options = BASELINE_BUDGET | SLOW_BASELINES.get(name, {})
        for seed in tqdm(seeds, desc=name, file=sys.stderr):
            run = run_scenario(sc, seed=seed, n_feasible=n_feasible, **options)
            runs.append(run)
            raw.extend(
                {k: getattr(r, k) for k in r.__dataclass_fields__ if k != "policy"} | {"scenario": name}
                for r in run.results
            )
            if seed == 0 and sc.grid is not None:
                plot_run(run, out / f"transfer_panels_{name}.png", methods=("mimic", "centroid"))
        done.append(name)
        # Rewritten after every scenario, so a long run leaves usable results as it goes.
        table = report(runs, raw, done, seeds, n_feasible, time.perf_counter() - t_start, out)
    print(table)
    print(f"wrote {out / 'transfer.md'} and figures; methods: {', '.join(METHODS)}")
    return 0


def report(
    runs: list, raw: list[dict], names: list[str], seeds: range, n_feasible: int, seconds: float, out: Path
) -> str:
    """Write transfer.md, transfer.json and the bar charts for the runs so far."""
    rows = summarize(runs)
    table = markdown_table(rows)
    lines = [
        "# Transfer benchmark",
        "",
        f"{len(seeds)} seeds per scenario; {n_feasible} feasible-set reward draws per seed; "
        f"{seconds:.0f} s in all (a shared 2-core machine: times are rough, "
        "compare them within a row of scenarios only). MaxEnt and PolicyWalk ran with "
        f"{BASELINE_BUDGET}.",
        "",
        "Columns: *subopt. (true r)*: normalised suboptimality under the true reward in M' "
        "(0 = oracle, 1 = uniform random policy); *E subopt. (paper prior)*: the same scale under "
        "the mean of rewards drawn from the expert's feasible set under the paper's prior (the "
        "criterion the centroid minimises; `centroid-exact` is the closed form for the known "
        "expert and must be 0 up to sampling error); *E subopt. (hypercube)*: under PolicyWalk's "
        "posterior mean with the uniform hypercube prior (PolicyWalk is 0 by construction); "
        "*L1 to d_E*: occupancy distance to the expert's (MIMIC's criterion); *violation*: expected "
        "cost above the budget; *time*: the method's wall time.",
        "",
        "Methods: `centroid-opt|mce|birl` (estimated from the demonstrations), `centroid-exact` "
        "(closed form, known expert, the scenario's model), `mimic`, `bc` (BC transfer), "
        "`best-case` (one random feasible reward), `maxent` (MaxEnt IRL), `policy-walk` (Bayesian "
        "IRL, hypercube prior), `oracle` (plans with the true reward).",
        "",
        "Scenarios:",
        "",
    ]
    for name in names:
        sc = SCENARIOS[name]
        extra = f" Slow baselines ran with {SLOW_BASELINES[name]}." if name in SLOW_BASELINES else ""
        lines.append(
            f"- `{name}`: {sc.title}. Model {sc.model.upper()}"
            + (f" (temperature {sc.temperature:g})" if sc.model != "opt" else "")
            + f", gamma {sc.gamma:g}, gamma' {', '.join(f'{g:g}' for g in sc.target_gammas)}, "
            f"N = {sc.n_episodes}, H = {sc.horizon}.{' ' + sc.note if sc.note else ''}{extra}"
        )
    lines += ["", table]
    _write(out / "transfer.md", "\n".join(lines))
    _write(out / "transfer.json", json.dumps(raw, indent=1, default=float))

    for key, fname, label in (
        ("suboptimality", "transfer_suboptimality.png", "normalised suboptimality (true reward)"),
        ("expected_suboptimality", "transfer_expected.png", "E suboptimality (paper prior)"),
    ):
        values: dict[str, dict[str, float]] = {}
        errors: dict[str, dict[str, float]] = {}
        for r in rows:
            group = "{} g'={:g}".format(r["scenario"], r["gamma'"])
            values.setdefault(group, {})[r["method"]] = float(np.clip(r[key], -0.5, 2.5))
            errors.setdefault(group, {})[r["method"]] = r[key + "_std"]
        title = f"{label}: 0 = best, 1 = uniform"
        plot_bars(values, errors=errors, ylabel=label, title=title, path=out / fname)
    return table


if __name__ == "__main__":
    sys.exit(main())
