"""Transfer metrics on small MDPs whose answers are known by hand."""

from __future__ import annotations

import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym.evaluation import (
    constraint_violation,
    expected_cost,
    expected_suboptimality,
    normalized_suboptimality,
    occupancy_l1,
    policy_value,
)


def two_arms(gamma: float = 0.5) -> cg.TabularMDP:
    """One state, two actions, both stay: V^pi = (pi . r) / (1 - gamma)."""
    return cg.TabularMDP(np.ones((1, 2, 1)), np.array([1.0]), gamma)


def line(n: int = 4, gamma: float = 0.9) -> cg.TabularMDP:
    """States 0..n-1 on a line, actions 0 left, 1 right (walls at both ends); start 0."""
    s = np.arange(n)
    P = np.zeros((n, 2, n))
    P[s, 0, np.maximum(s - 1, 0)] = 1.0
    P[s, 1, np.minimum(s + 1, n - 1)] = 1.0
    return cg.TabularMDP(P, np.eye(n)[0], gamma)


def test_policy_value_closed_form():
    mdp = two_arms(0.5)
    r = np.array([[1.0, 3.0]])
    assert policy_value(mdp, np.array([[0.25, 0.75]]), r) == pytest.approx((0.25 + 2.25) / 0.5)


def test_normalized_suboptimality_scale():
    mdp = two_arms(0.5)
    r = np.array([[1.0, 3.0]])
    assert normalized_suboptimality(mdp, np.array([[0.0, 1.0]]), r) == pytest.approx(0.0)
    assert normalized_suboptimality(mdp, np.array([[0.5, 0.5]]), r) == pytest.approx(1.0)
    assert normalized_suboptimality(mdp, np.array([[1.0, 0.0]]), r) == pytest.approx(2.0)
    # Invariant to positive rescaling and shifting of the reward.
    assert normalized_suboptimality(mdp, np.array([[0.8, 0.2]]), 5 * r - 7) == pytest.approx(1.6)
    # Undefined scale when every policy is optimal.
    assert np.isnan(normalized_suboptimality(mdp, np.array([[1.0, 0.0]]), np.ones((1, 2))))


def test_constrained_oracle_is_the_reference():
    # Going right pays most at the end of the line, but state 2 is forbidden: the
    # constrained oracle stays home (0.5 a step), so staying has suboptimality 0 under
    # the budget; the uniform policy breaks the budget and earns 3.52 < 5.
    mdp = line(4, 0.9)
    r = np.zeros((4, 2))
    r[0], r[3] = 0.5, 1.0
    cost = np.zeros((4, 2))
    cost[2] = 1.0
    left = np.tile([1.0, 0.0], (4, 1))
    right = np.tile([0.0, 1.0], (4, 1))
    unconstrained = normalized_suboptimality(mdp, left, r)
    assert unconstrained == pytest.approx((7.79 - 5.0) / (7.79 - 3.5157563025210083))
    assert normalized_suboptimality(mdp, left, r, cost=cost, budget=0.0) == pytest.approx(0.0, abs=1e-9)
    # Breaking the constraint to reach the reward beats the constrained oracle.
    assert normalized_suboptimality(mdp, right, r, cost=cost, budget=0.0) < 0.0


def test_constraint_violation_and_cost():
    mdp = line(4, 0.9)
    cost = np.zeros((4, 2))
    cost[1] = 1.0
    right = np.tile([0.0, 1.0], (4, 1))
    # Right from 0: in state 1 at t = 1 only, so V(c) = gamma.
    assert expected_cost(mdp, right, cost) == pytest.approx(0.9)
    assert constraint_violation(mdp, right, cost, 0.5) == pytest.approx(0.4)
    assert constraint_violation(mdp, right, cost, 1.0) == 0.0
    with pytest.raises(TypeError, match="budget"):
        constraint_violation(mdp, right, cost, "1")


def test_terminal_states_earn_nothing():
    P = np.zeros((2, 1, 2))
    P[0, 0, 1] = 1.0
    P[1, 0, 1] = 1.0
    mdp = cg.TabularMDP(P, np.array([1.0, 0.0]), 0.5, terminal=np.array([False, True]))
    assert policy_value(mdp, np.ones((2, 1)), np.array([[1.0], [100.0]])) == pytest.approx(1.0)


def test_expected_suboptimality_is_zero_for_the_plan_on_the_mean():
    rng = np.random.default_rng(0)
    mdp = line(5, 0.8)
    base = rng.normal(size=(5, 2))
    draws = base + rng.normal(scale=0.3, size=(400, 5, 2))
    best = cg.plan(mdp, draws.mean(axis=0))
    est = expected_suboptimality(mdp, best, draws)
    assert est.mean == pytest.approx(0.0, abs=1e-12) and est.stderr >= 0.0
    uniform = np.full((5, 2), 0.5)
    est_u = expected_suboptimality(mdp, uniform, draws)
    assert est_u.mean == pytest.approx(1.0)
    # Equals the normalised suboptimality under the mean reward (values are linear).
    other = np.tile([0.7, 0.3], (5, 1))
    est_o = expected_suboptimality(mdp, other, draws)
    assert est_o.mean == pytest.approx(normalized_suboptimality(mdp, other, draws.mean(axis=0)))
    # The standard error is the spread of the per-draw gaps over sqrt(n).
    d_gap = cg.occupancy(mdp, best) - cg.occupancy(mdp, other)
    gaps = np.einsum("nsa,sa->n", draws, d_gap) / 0.2
    scale = float(((cg.occupancy(mdp, best) - cg.occupancy(mdp, uniform)) * draws.mean(0)).sum()) / 0.2
    assert est_o.stderr == pytest.approx(gaps.std(ddof=1) / np.sqrt(400) / scale)


def test_occupancy_l1():
    mdp = line(4, 0.5)
    right = np.tile([0.0, 1.0], (4, 1))
    left = np.tile([1.0, 0.0], (4, 1))
    assert occupancy_l1(mdp, right, mdp, right) == pytest.approx(0.0)
    # left stays in (0, left) forever; right puts 1/2 on (0, right): disjoint but for
    # state 0 under different actions, so the distance is 2.
    assert occupancy_l1(mdp, left, mdp, right) == pytest.approx(2.0)
    # Reversed actions in the target: "left" there visits the states "right" visits
    # here, but the distance is over state-action pairs, so it stays 2; replaying the
    # label "right" visits other states.
    reversed_mdp = cg.TabularMDP(mdp.dense_transitions()[:, ::-1], mdp.initial, 0.5)
    np.testing.assert_allclose(
        cg.occupancy(reversed_mdp, left).sum(1), cg.occupancy(mdp, right).sum(1), atol=1e-12
    )
    assert occupancy_l1(reversed_mdp, left, mdp, right) == pytest.approx(2.0)
    assert occupancy_l1(reversed_mdp, right, mdp, right) == pytest.approx(
        np.abs(cg.occupancy(reversed_mdp, right) - cg.occupancy(mdp, right)).sum()
    )
    assert 0.4 < occupancy_l1(reversed_mdp, right, mdp, right) < 2.0


def test_bad_input_names_the_argument():
    mdp = line(4)
    with pytest.raises(TypeError, match="mdp"):
        policy_value("mdp", np.full((4, 2), 0.5), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="reward"):
        normalized_suboptimality(mdp, np.full((4, 2), 0.5), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="rewards"):
        expected_suboptimality(mdp, np.full((4, 2), 0.5), np.zeros((1, 4, 2)))
    with pytest.raises(ValueError, match="policy"):
        expected_suboptimality(mdp, np.ones((4, 2)), np.zeros((3, 4, 2)))
    with pytest.raises(ValueError, match="same states"):
        occupancy_l1(mdp, np.full((4, 2), 0.5), line(3), np.full((3, 2), 0.5))
    # A budget without a cost (or the reverse) is refused, not ignored.
    half, r = np.full((4, 2), 0.5), np.eye(4, 2)
    with pytest.raises(ValueError, match="budget without a cost"):
        normalized_suboptimality(mdp, half, r, budget=0.0)
    with pytest.raises(ValueError, match="cost without a budget"):
        expected_suboptimality(mdp, half, np.stack([r, -r, r]), cost=np.ones((4, 2)))
    with pytest.raises(ValueError, match="oracle_policy"):
        normalized_suboptimality(mdp, half, r, oracle_policy=np.ones((4, 2)))
    # A NaN budget would otherwise report no violation.
    with pytest.raises(ValueError, match="budget must be a finite number"):
        constraint_violation(mdp, half, np.ones((4, 2)), float("nan"))


def test_oracle_policy_sets_the_reference():
    # Scored against the given "oracle" (here a non-optimal policy), not a planned one.
    mdp = two_arms(0.5)
    r = np.array([[1.0, 3.0]])
    ref = np.array([[0.25, 0.75]])  # V = 5 against V(unif) = 4
    assert normalized_suboptimality(mdp, np.array([[1.0, 0.0]]), r, oracle_policy=ref) == pytest.approx(3.0)
    assert normalized_suboptimality(mdp, np.array([[0.0, 1.0]]), r, oracle_policy=ref) == pytest.approx(-1.0)


def test_summarize_and_markdown_table():
    from centroid_gym.experiments import MethodResult, ScenarioRun, get_scenario, markdown_table, summarize

    sc = get_scenario("opt-reversed")

    def run(seed: int, subopt: float, hyper: float) -> ScenarioRun:
        res = [
            MethodResult(
                m, 0.7, seed, subopt + k, 2.0, 1.0, 0.5, 0.01, hyper, 1.0 + seed, 0.0, 0.1, np.zeros((1, 1))
            )
            for k, m in enumerate(["a", "b"])
        ]
        return ScenarioRun(sc, seed, None, np.zeros((1, 1)), {}, tuple(res))

    rows = summarize([run(0, 0.2, float("nan")), run(1, 0.4, float("nan"))])
    assert [(r["method"], r["seeds"], r["n_episodes"]) for r in rows] == [("a", 2, 5), ("b", 2, 5)]
    assert rows[0]["suboptimality"] == pytest.approx(0.3)
    # Standard error over seeds: std (ddof 1) / sqrt(seeds) = 0.1414 / 1.414.
    assert rows[0]["suboptimality_se"] == pytest.approx(0.1)
    assert rows[1]["suboptimality"] == pytest.approx(1.3)
    assert rows[0]["occupancy_l1"] == pytest.approx(1.5) and rows[0]["expected_suboptimality_se"] == 0.0
    assert rows[0]["expected_suboptimality_draws"] == pytest.approx(0.01)
    assert np.isnan(rows[0]["hypercube_suboptimality"])
    table = markdown_table(rows)
    lines = table.splitlines()
    # The hypercube column, measured by no row, is left out; the error shows when non-zero,
    # and the prior criterion carries the error of its normalisation in brackets.
    assert "hypercube" not in lines[0] and len(lines) == 4
    assert lines[2].split("|")[1:6] == [
        " opt-reversed ",
        " 0.7 ",
        " a ",
        " 0.300 ± 0.100 ",
        " 0.500 [0.010] ",
    ]
    assert lines[2].split("|")[-3:-1] == [" 2 ", " 5 "]  # seeds, N


def test_scenario_scores_end_to_end():
    """A tiny scenario: the oracle scores 0, the exact centroid is optimal for the
    criterion it minimises (0 up to sampling error), the same seed gives the same scores."""
    from centroid_gym.experiments import EnvConfig, Scenario, run_scenario

    grid = {"size": 3, "start": (0, 0), "reward": [(2, 2)]}
    sc = Scenario(
        name="tiny",
        title="tiny",
        source=EnvConfig("centroid_gym/GridWorld-v0", grid),
        target=EnvConfig("centroid_gym/GridWorld-v0", {**grid, "reversed": True}),
        model="birl",
        temperature=0.5,
        gamma=0.9,
        target_gammas=(0.8,),
        n_episodes=30,
        horizon=10,
    )
    methods = ["centroid-birl", "centroid-exact", "mimic", "bc", "best-case", "oracle"]
    run = run_scenario(sc, seed=3, methods=methods, n_feasible=400)
    by = {r.method: r for r in run.results}
    assert by["oracle"].suboptimality == pytest.approx(0.0, abs=1e-9)
    # The exact centroid is the best for the criterion it minimises, exactly: its expected
    # value is the largest (no sampling in it) and so its normalised regret the smallest.
    exact = by["centroid-exact"]
    for r in run.results:
        assert exact.prior_value >= r.prior_value - 1e-9
        assert exact.expected_suboptimality <= r.expected_suboptimality + 1e-9
        assert r.prior_uniform == exact.prior_uniform
    assert 0.0 <= exact.expected_suboptimality < 1.0 and exact.expected_stderr > 0
    assert all(r.violation == 0.0 and r.seconds >= 0 for r in run.results)
    again = run_scenario(sc, seed=3, methods=methods, n_feasible=400)
    for a, b in zip(run.results, again.results, strict=True):
        assert (a.suboptimality, a.expected_suboptimality, a.occupancy_l1) == (
            b.suboptimality,
            b.expected_suboptimality,
            b.occupancy_l1,
        )
        np.testing.assert_array_equal(a.policy, b.policy)
    with pytest.raises(ValueError, match="methods"):
        run_scenario(sc, methods=["nope"])
    with pytest.raises(TypeError, match="methods must be a sequence"):
        run_scenario(sc, methods="bc")
    with pytest.raises(ValueError, match="maxent_iter"):
        run_scenario(sc, maxent_iter=0)
    # Discounts and budget are refused when the scenario is made, before any work.
    with pytest.raises(ValueError, match=r"target_gammas\[1\] must be in \[0, 1\), got 1.0"):
        sc.with_options(target_gammas=(0.5, 1.0))
    with pytest.raises(TypeError, match="gamma must be a number"):
        sc.with_options(gamma="0.9")
    with pytest.raises(ValueError, match="budget must be a finite number >= 0"):
        sc.with_options(budget=float("nan"))
