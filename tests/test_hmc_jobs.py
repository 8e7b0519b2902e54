"""HMC's chains as jobs (the transfer benchmark's Bayesian baseline): the same draws as
``birl_hmc`` in one process, one set of chains per posterior, and the registered method's
convergence rule and use of a posterior computed beforehand."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from centroid_gym.baselines._empirical import counts
from centroid_gym.baselines.birl_hmc import birl_hmc
from centroid_gym.experiments import METHODS, get_scenario, run_job, run_scenario, run_sweep
from centroid_gym.experiments.baseline_jobs import (
    HMC_CHAINS,
    _data,
    birl_temperature,
    pack_array,
    posterior_key,
    run_hmc_chains,
)

TINY = {"warmup": 6, "n_draws": 4, "max_draws": 8}


def _serial(jobs):
    """The benchmark's map: run_sweep of run_job (JSON jobs, results in job order)."""
    return [r.result if r.ok else None for r in run_sweep(run_job, jobs, progress=False)]


def test_chains_as_jobs_give_the_draws_of_birl_hmc_in_one_process():
    name, seed = "frozenlake", 1
    out = run_hmc_chains([(name, seed)], _serial, budget=lambda _: TINY)[(name, seed)]
    sc, source, demos = _data(name, seed)
    ref = birl_hmc(source.mdp, counts(demos), n_chains=HMC_CHAINS, seed=seed,
                   temperature=birl_temperature(sc), **TINY)
    # Two rounds (4 draws, then 4 more: 8 draws cannot reach an ESS of 400), as birl_hmc's.
    got = (out["n_draws"], out["n_rounds"], out["converged"])
    assert got == (ref.n_draws, ref.n_rounds, ref.converged) == (8, 2, False)
    np.testing.assert_allclose(out["reward"], ref.reward, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose([out["max_rhat"], out["min_ess"]], [ref.max_rhat, ref.min_ess], rtol=1e-12)
    np.testing.assert_allclose(out["acceptance_rate"], ref.acceptance_rate, rtol=1e-12)
    assert out["n_divergent"] == ref.n_divergent and out["leapfrogs"] == ref.gradient_evaluations
    assert out["seconds"] > 0 and np.asarray(out["reward"])[source.mdp.terminal].tolist() == [[0.0] * 4] * 5


def _fake_map(calls):
    """A map that records its jobs and answers each with fixed draws of the chain's shape."""

    def run(jobs):
        calls.append(jobs)
        out = []
        for j in jobs:
            S, A = _shape(j["scenario"])
            c, n = j["segment"]["chain"], j["segment"]["n_draws"]
            draws = np.random.default_rng([j["seed"], c, j["round"]]).uniform(-1, 1, (n, S, A))
            out.append({"draws": pack_array(draws), "state": {"round": j["round"]}, "acceptance_rate": 0.8,
                        "step_size": 0.1, "n_divergent": 0, "leapfrogs": 10, "seconds": 0.0})
        return out

    return run


@functools.cache
def _shape(name):
    _, source, _ = _data(name, 0)
    return source.mdp.n_states, source.mdp.n_actions


def test_scenarios_with_one_posterior_share_one_set_of_chains():
    keys = {}
    pairs = [("cliffwalking", 0), ("cliff-slip-0.10", 0), ("cliff-slip-0.67", 0), ("cliffwalking", 1),
             ("frozenlake", 0)]
    for name, seed in pairs:
        sc, source, demos = _data(name, seed)
        keys[(name, seed)] = posterior_key(source.mdp, counts(demos), birl_temperature(sc), seed=seed,
                                           budget=TINY)
    # The slip sweep changes only the target: the same source, demonstrations and temperature.
    assert keys[("cliffwalking", 0)] == keys[("cliff-slip-0.10", 0)] == keys[("cliff-slip-0.67", 0)]
    assert len({keys[("cliffwalking", 0)], keys[("cliffwalking", 1)], keys[("frozenlake", 0)]}) == 3
    sc, source, demos = _data("cliffwalking", 0)
    N = counts(demos)
    base = keys[("cliffwalking", 0)]
    assert posterior_key(source.mdp, N, birl_temperature(sc) * 2, seed=0, budget=TINY) != base
    N2 = N.copy()
    N2[np.unravel_index(np.argmax(N), N.shape)] += 1
    assert posterior_key(source.mdp, N2, birl_temperature(sc), seed=0, budget=TINY) != base
    assert posterior_key(source.mdp.with_gamma(0.5), N, birl_temperature(sc), seed=0, budget=TINY) != base

    calls = []
    pairs = [("cliffwalking", 0), ("cliff-slip-0.10", 0), ("frozenlake", 0)]
    out = run_hmc_chains(pairs, _fake_map(calls), budget=lambda _: TINY)
    # Two posteriors, 4 chains each, two rounds (fake draws never converge): 8 jobs a round.
    assert [len(jobs) for jobs in calls] == [2 * HMC_CHAINS, 2 * HMC_CHAINS]
    assert {j["scenario"] for j in calls[0]} == {"cliffwalking", "frozenlake"}
    assert all(j["segment"]["state"] == {"round": 0} for j in calls[1])  # each chain continues
    assert out[("cliffwalking", 0)] == out[("cliff-slip-0.10", 0)]
    assert out[("frozenlake", 0)]["key"] != out[("cliffwalking", 0)]["key"]
    assert out[("frozenlake", 0)]["n_draws"] == 8 and out[("frozenlake", 0)]["n_rounds"] == 2


def test_a_failed_chain_job_fails_every_scenario_of_its_posterior_only():
    calls = []
    fake = _fake_map(calls)

    def failing(jobs):
        res = fake(jobs)
        return [None if j["scenario"] == "cliffwalking" else r for j, r in zip(jobs, res, strict=True)]

    out = run_hmc_chains([("cliffwalking", 0), ("cliff-slip-0.10", 0), ("frozenlake", 0)], failing,
                         budget=lambda _: TINY)
    assert "error" in out[("cliffwalking", 0)] and "error" in out[("cliff-slip-0.10", 0)]
    assert "error" not in out[("frozenlake", 0)]
    with pytest.raises(ValueError, match=r"budget\('frozenlake'\) must give warmup"):
        run_hmc_chains([("frozenlake", 0)], failing, budget=lambda _: {"n_draws": 4, "max_draws": 8})


def test_the_methods_rule_is_rhat_at_most_1_01_and_ess_at_least_400():
    ok = METHODS["birl-hmc"].converged
    assert ok({"birl_hmc_max_rhat": 1.01, "birl_hmc_min_ess": 400.0})
    assert not ok({"birl_hmc_max_rhat": 1.0101, "birl_hmc_min_ess": 5000.0})
    assert not ok({"birl_hmc_max_rhat": 1.001, "birl_hmc_min_ess": 399.9})
    assert not ok({"birl_hmc_max_rhat": float("inf"), "birl_hmc_min_ess": 1e6})
    assert not ok({"birl_hmc_min_ess": 1e6}) and not ok({})
    assert "policy-walk" in METHODS  # kept beside it


def test_a_posterior_given_beforehand_is_planned_and_scores_itself_zero_by_the_hypercube_criterion():
    sc = get_scenario("frozenlake").with_options(n_episodes=3)
    _, source, _ = _data("frozenlake", 0)
    S, A = source.mdp.n_states, source.mdp.n_actions
    reward = np.random.default_rng(3).uniform(-1, 1, (S, A))
    post = {"reward": reward.tolist(), "max_rhat": 1.004, "min_ess": 812.0, "acceptance_rate": 0.81,
            "n_draws": 500, "n_divergent": 2, "seconds": 12.5}
    run = run_scenario(sc, seed=0, methods=["birl-hmc", "policy-walk", "bc"], n_feasible=0,
                       posteriors={"birl-hmc": post}, policy_walk_samples=4)
    d = run.diagnostics
    assert (d["birl_hmc_max_rhat"], d["birl_hmc_min_ess"], d["birl_hmc_draws"], d["birl_hmc_divergent"]) == (
        1.004, 812.0, 500.0, 2.0)
    from centroid_gym.planner import plan

    for r in run.results:
        if r.method == "birl-hmc":
            assert r.converged is True and r.seconds >= 12.5  # the chains' time counts
            np.testing.assert_array_equal(r.policy, plan(run.targets[r.target_gamma].mdp, reward))
            assert r.hypercube_suboptimality == 0.0  # the criterion is HMC's posterior mean
        elif r.method == "policy-walk":
            assert r.converged is False and r.hypercube_suboptimality > 0.0
    with pytest.raises(ValueError, match="hmc_budget must be a mapping with the keys warmup"):
        run_scenario(sc, methods=["birl-hmc"], hmc_budget={"n_draws": 4})


def test_without_a_posterior_the_method_samples_here_at_the_budget_it_is_given():
    sc = get_scenario("frozenlake").with_options(n_episodes=3)
    run = run_scenario(sc, seed=2, methods=["birl-hmc"], n_feasible=0, hmc_budget=TINY)
    assert set(run.diagnostics) == {d.key for d in METHODS["birl-hmc"].diagnostics}
    assert run.diagnostics["birl_hmc_draws"] == 8.0  # two rounds of 4, the cap
    assert all(r.converged is False for r in run.results)
