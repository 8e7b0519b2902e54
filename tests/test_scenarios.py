"""The built-in scenarios say what they claim, and the benchmark's jobs are plain data
whose results do not depend on who runs them."""

from __future__ import annotations

import json

import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym.experiments import (
    SCENARIOS,
    SLIP_SCENARIOS,
    SLIP_SWEEP,
    apply_references,
    get_scenario,
    make_env,
    prior_reference,
    run_job,
    run_scenario,
    summarize,
    target_model,
)


def test_authors_setup_is_the_released_one():
    for name, model in (("authors-opt", "opt"), ("authors-birl", "birl")):
        sc = get_scenario(name)
        assert (sc.model, sc.gamma, sc.target_gammas, sc.budget) == (model, 0.8, (0.8,), 0.0)
        if model == "birl":
            assert sc.temperature == 0.5
        target = target_model(sc, 0.8)
        # Start (4, 3) and goal (3, 6) as (row, col); forbidden: column 5, rows 0-5.
        assert target.mdp.initial[4 * 10 + 3] == 1.0
        assert set(np.flatnonzero(target.reward.max(axis=1) > 0)) == {3 * 10 + 6}
        assert set(np.flatnonzero(target.cost.max(axis=1) > 0)) == {r * 10 + 5 for r in range(6)}
        # Same dynamics in M' as in M.
        source = cg.TabularMDP.from_env(make_env(sc.source), gamma=0.8)
        assert (target.mdp.sparse_transitions() != source.mdp.sparse_transitions()).nnz == 0


def test_pure_shifts_change_one_thing():
    for model in ("opt", "mce", "birl"):
        sc = get_scenario(f"start-shift-{model}")
        assert sc.target_gammas == (sc.gamma,) and sc.budget is None
        src = cg.TabularMDP.from_env(make_env(sc.source), gamma=sc.gamma)
        tgt = target_model(sc, sc.gamma)
        assert (tgt.mdp.sparse_transitions() != src.mdp.sparse_transitions()).nnz == 0
        np.testing.assert_array_equal(tgt.reward, src.reward)
        # The new start lies outside what the exact OPT expert ever visits.
        expert = cg.expert_policy(src.mdp, src.reward, model="opt")
        assert not cg.support(src.mdp, expert)[np.argmax(tgt.mdp.initial)]
    sc = get_scenario("discount-shift-birl")
    src = cg.TabularMDP.from_env(make_env(sc.source), gamma=sc.gamma)
    tgt = target_model(sc, 0.95)
    assert (tgt.mdp.sparse_transitions() != src.mdp.sparse_transitions()).nnz == 0
    np.testing.assert_array_equal(tgt.mdp.initial, src.mdp.initial)
    # The discount shift changes the optimum: the expert's goal is not the target's.
    near = cg.plan(src.mdp, src.reward)
    far = cg.plan(tgt.mdp, tgt.reward)
    assert cg.policy_value(tgt.mdp, near, tgt.reward) < cg.policy_value(tgt.mdp, far, tgt.reward) - 0.1


def test_slip_sweep_moves_sideways_with_probability_q():
    assert len(SLIP_SCENARIOS) == len(SLIP_SWEEP) >= 6 and SLIP_SWEEP[0] == 0 and SLIP_SWEEP[-1] == 2 / 3
    right, s = 1, 1 * 12 + 5  # CliffWalking: action 1 moves right; (1, 5) is inside the grid
    for name, q in zip(SLIP_SCENARIOS, SLIP_SWEEP, strict=True):
        P = target_model(SCENARIOS[name], 0.95).mdp.dense_transitions()
        row = P[s, right]
        assert row[s + 1] == pytest.approx(1 - q)  # the intended move
        assert row[s - 12] == pytest.approx(q / 2) and row[s + 12] == pytest.approx(q / 2)  # sideways
    with pytest.raises(ValueError, match="target_mix"):
        SCENARIOS[SLIP_SCENARIOS[0]].with_options(target_mix=1.5)


def test_references_are_exact_without_a_dynamics_shift():
    """Same dynamics and discount (the authors' setup, BIRL expert on every state): every
    reward of the feasible set has the same optimal policy in M', so the sampled part of
    the criterion has no spread at all and the exact centroid's regret is 0."""
    sc = get_scenario("authors-birl")
    ref = prior_reference(sc, 0.8, n_draws=20, seed=0)
    assert ref.optimal_stderr == pytest.approx(0.0, abs=1e-9) and ref.n_draws == 20
    run = run_scenario(sc, seed=0, methods=["centroid-exact", "bc", "oracle"], references={0.8: ref})
    by = {r.method: r for r in run.results}
    assert by["centroid-exact"].expected_suboptimality == pytest.approx(0.0, abs=1e-6)
    assert by["bc"].violation > 0  # BC keeps the expert's path through the forbidden column


def test_jobs_are_plain_data_and_aggregate_like_direct_runs():
    name, methods = "authors-opt", ["centroid-opt", "centroid-exact", "mimic", "oracle"]
    jobs = [
        {"kind": "reference", "scenario": name, "target_gamma": 0.8, "n_draws": 30, "seed": 0},
        *(
            {"kind": "run", "scenario": name, "seed": s, "methods": methods, "policies": s == 0}
            for s in (0, 1)
        ),
    ]
    results = [run_job(json.loads(json.dumps(j))) for j in jobs]
    again = json.loads(json.dumps(results, allow_nan=False))  # strict JSON round trip: nothing is lost
    assert again == results

    # The same job gives the same result (apart from wall times), whoever runs it.
    def untimed(res: dict) -> dict:
        return {**res, "results": [{k: v for k, v in r.items() if k != "seconds"} for r in res["results"]]}

    assert [run_job(j) for j in jobs[:1]] == results[:1]
    assert untimed(run_job(jobs[2])) == untimed(results[2])
    rows = apply_references(results)
    ref = prior_reference(get_scenario(name), 0.8, n_draws=30, seed=0)
    direct = [
        run_scenario(get_scenario(name), seed=s, methods=methods, references={0.8: ref}) for s in (0, 1)
    ]
    flat = [(r.method, r.expected_suboptimality, r.suboptimality) for d in direct for r in d.results]
    assert [(r["method"], r["expected_suboptimality"], r["suboptimality"]) for r in rows] == flat
    table = summarize(rows)
    assert [r["seeds"] for r in table] == [2] * len(methods)
    assert "policy" in results[1]["results"][0] and "policy" not in results[2]["results"][0]
    with pytest.raises(ValueError, match="kind"):
        run_job({"kind": "nope", "scenario": name})
