"""The experiments package: one registry of methods whose entries say what they report,
and the old module paths kept for one release with a warning."""

from __future__ import annotations

import importlib
import sys
import warnings

import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym import experiments
from centroid_gym.experiments import METHODS, NEEDS, Method, get_scenario, run_scenario


def test_every_registered_method_says_what_it_needs_and_is_its_own_key():
    assert list(METHODS)[:3] == ["centroid-opt", "centroid-mce", "centroid-birl"]
    for name, method in METHODS.items():
        assert isinstance(method, Method) and method.name == name
        assert method.needs and set(method.needs) <= set(NEEDS)
    # Only the oracle looks at the true reward of M'.
    assert [n for n, m in METHODS.items() if "true reward" in m.needs] == ["oracle"]
    with pytest.raises(ValueError, match="needs must be names from"):
        Method("x", "x", ("the answer",), METHODS["bc"].plan)
    with pytest.raises(ValueError, match="method must be one of"):
        experiments.get_method("nope")


def test_the_diagnostics_a_run_reports_are_the_ones_the_registry_declares():
    sc = get_scenario("opt-reversed").with_options(n_episodes=3)
    iterative = ["maxent", "maxent-state", "policy-walk"]
    run = run_scenario(sc, seed=0, methods=["centroid-opt", *iterative], n_feasible=0, maxent_iter=4,
                       policy_walk_samples=8, check_convergence=True)
    declared = {d.key for name in iterative for d in METHODS[name].diagnostics}
    assert set(run.diagnostics) == declared
    # The methods without a fit declare nothing and report nothing.
    run = run_scenario(sc, seed=0, methods=["centroid-opt", "bc"], n_feasible=0)
    assert dict(run.diagnostics) == {}
    assert all(not METHODS[m].diagnostics and METHODS[m].fit is None for m in ("centroid-opt", "bc"))


def test_a_method_of_ones_own_runs_beside_the_registered_ones_and_is_fitted_once_per_seed():
    calls = []
    maxent = METHODS["maxent"]

    def counting(ctx):
        calls.append(ctx.seed)
        return maxent.fit(ctx)

    def planned(ctx, target, cost, budget):  # a fit is kept under its method's name
        return cg.plan(target, ctx.fitted["my-maxent"].reward, cost=cost, budget=budget)

    mine = Method("my-maxent", "MaxEnt, counted", maxent.needs, planned, fit=counting)
    sc = get_scenario("opt-reversed").with_options(n_episodes=3)
    run = run_scenario(sc, seed=1, methods=["maxent", mine], n_feasible=0, maxent_iter=4)
    assert len(sc.target_gammas) == 2 and calls == [1]  # one fit for the two targets
    rows = {(r.method, r.target_gamma): r for r in run.results}
    assert set(rows) == {(m, g) for m in ("maxent", "my-maxent") for g in sc.target_gammas}
    for g in sc.target_gammas:  # the same reward planned twice: the same policy
        np.testing.assert_array_equal(rows["maxent", g].policy, rows["my-maxent", g].policy)
    with pytest.raises(ValueError, match="or Method objects, got 3"):
        run_scenario(sc, methods=["bc", 3])


@pytest.mark.parametrize(
    ("old", "new", "name"),
    [
        ("centroid_gym.scenarios", "centroid_gym.experiments.run", "run_scenario"),
        ("centroid_gym.scenarios", "centroid_gym.experiments.methods", "METHODS"),
        ("centroid_gym.sweep", "centroid_gym.experiments.sweep", "run_sweep"),
    ],
)
def test_the_old_module_paths_still_import_the_same_objects_with_a_warning(old, new, name):
    saved = sys.modules.pop(old, None)
    try:
        with pytest.warns(DeprecationWarning, match="centroid_gym.experiments"):
            module = importlib.import_module(old)
        assert getattr(module, name) is getattr(importlib.import_module(new), name)
    finally:
        if saved is not None:
            sys.modules[old] = saved


def test_the_package_names_stay_and_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        assert cg.run_sweep is experiments.run_sweep
        assert cg.JobResult is experiments.JobResult
    assert set(experiments.__all__) <= set(dir(experiments))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        experiments.nope  # noqa: B018


def test_rows_carry_the_convergence_verdict_of_their_method():
    sc = get_scenario("opt-reversed").with_options(n_episodes=3)
    hmc = {"warmup": 0, "n_draws": 4, "max_draws": 4}
    run = run_scenario(sc, seed=0, methods=["maxent", "maxent-state", "policy-walk", "birl-hmc", "bc"],
                       n_feasible=0, policy_walk_samples=8, hmc_budget=hmc)
    for r in run.results:
        method = METHODS[r.method]
        assert r.converged == (None if method.converged is None else method.converged(run.diagnostics))
    by = {r.method: r.converged for r in run.results}
    assert by["bc"] is None and by["maxent"] and by["maxent-state"]
    assert by["policy-walk"] is False and by["birl-hmc"] is False  # 8 or 4 draws per chain: ESS < 400
    assert run.diagnostics["maxent_grad_norm"] <= 1e-8 and run.diagnostics["policy_walk_max_rhat"] > 1.01
    assert run.diagnostics["birl_hmc_min_ess"] < 400 and run.diagnostics["birl_hmc_draws"] == 4
    table = experiments.markdown_table(experiments.summarize([run]))
    assert "policy-walk (not converged)" in table and "maxent (not converged)" not in table
    assert "birl-hmc (not converged)" in table


def _bench():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "transfer.py"
    spec = importlib.util.spec_from_file_location("transfer_bench_verdicts", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def _row(method, sub, seed, converged=None):
    row = {"method": method, "target_gamma": 0.7, "seed": seed, "suboptimality": sub, "prior_value": 0.0,
           "prior_uniform": 0.0, "expected_suboptimality": None, "expected_stderr": None,
           "hypercube_suboptimality": None, "occupancy_l1": 0.0, "violation": 0.0, "seconds": 0.0}
    return row if converged is None else row | {"converged": converged}


def test_the_ranking_counts_only_converged_baselines_and_lists_changed_verdicts():
    bench = _bench()

    def results(flag):
        return [{"kind": "run", "scenario": "opt-reversed", "seed": s, "n_episodes": 5, "diagnostics": {},
                 "results": [_row("centroid-opt", 0.5, s), _row("mimic", 0.6, s),
                             _row("maxent", 0.1, s, flag), _row("oracle", 0.0, s)]} for s in (0, 1)]

    old, new = results(None), results(False)  # results written before rows had a verdict count
    assert bench.verdicts(old)[("opt-reversed", 0.7)]["verdict"] == "loss"
    v = bench.verdicts(new)[("opt-reversed", 0.7)]
    assert v["verdict"] == "win" and v["best"] == "mimic" and v["dropped"] == ["maxent"]
    assert bench.verdicts(results(True))[("opt-reversed", 0.7)]["verdict"] == "loss"
    (change,) = bench.verdict_changes(old, new)
    assert "loss -> win" in change and "maxent did not converge" in change
    assert bench.verdict_changes(new, new) == []


def test_the_summary_names_the_bayesian_rows_that_did_not_converge_with_their_worst_diagnostics():
    bench = _bench()
    assert "birl-hmc" in bench.SUMMARY and "policy-walk" not in bench.SUMMARY + bench.ITERATIVE

    def results(flag):
        return [{"kind": "run", "scenario": "opt-reversed", "seed": s, "n_episodes": 5,
                 "diagnostics": {"birl_hmc_max_rhat": 1.02 + s / 100, "birl_hmc_min_ess": 350.0 - s},
                 "results": [_row("centroid-opt", 0.5, s), _row("mimic", 0.6, s),
                             _row("birl-hmc", 0.1, s, flag), _row("oracle", 0.0, s)]} for s in (0, 1)]

    text = bench.summary_text(results(False), figures="")
    # The worst over seeds: the largest R-hat, the smallest ESS.
    assert ("birl-hmc passes in 0 of 1 rows; not converged: opt-reversed (R-hat 1.03, ESS 349; "
            "0 of 2 seeds passed)") in text
    assert "best baseline mimic" in text  # left out of the ranking
    text = bench.summary_text(results(True), figures="", previous=results(False))
    assert "birl-hmc passes in 1 of 1 rows" in text and "best baseline birl-hmc" in text
    change = (f"`opt-reversed` ({bench.G} 0.7): win -> loss: the best baseline was mimic (0.60), now "
              "birl-hmc (0.10)")
    assert change in text


def test_the_benchmarks_run_jobs_take_hmcs_posterior_and_leave_policy_walk_out():
    bench = _bench()
    post = {"reward": [[0.0]], "max_rhat": 1.0, "min_ess": 500.0}
    jobs = bench.run_jobs_for(["opt-reversed"], [0, 1], {}, {("opt-reversed", 0): post}, quick=True)
    with_post, without = jobs
    assert "birl-hmc" in with_post["methods"] and "policy-walk" not in with_post["methods"]
    assert with_post["posteriors"] == {"birl-hmc": post} and "hmc_budget" not in with_post
    # No posterior (a scenario from a file): the run job samples at the benchmark's budget.
    assert without["hmc_budget"] == bench.QUICK_HMC_BUDGET and "posteriors" not in without
    assert bench.hmc_budget("taxi", quick=False) == bench.SLOW_HMC.get("taxi", bench.HMC_BUDGET)
