"""Best case: the reward drawn is in the expert's feasible set (checked with the
planners) for each model, and the policy is optimal for it in the target."""

from __future__ import annotations

import numpy as np
import pytest
from _mdps import grid

import centroid_gym as cg
from centroid_gym.baselines import best_case


def test_opt_reward_is_feasible_and_planned_in_the_target():
    source, target = grid(3, 3), grid(3, 3, start=8, reverse=True)
    goal = np.zeros((9, 5))
    goal[4] = 1.0
    pi = cg.plan(source, goal)
    on = cg.support(source, pi)
    for seed in range(5):
        res = best_case(source, target, pi, model="opt", rng=np.random.default_rng(seed))
        V, Q = cg.value_iteration(source, res.reward)
        np.testing.assert_allclose(Q[on][pi[on] > 0], V[on], atol=1e-8)  # expert optimal
        # The advantage box of the appendix: within [-0.5, 0] up to the V shaping.
        assert (Q - V[:, None]).min() >= -0.5 - 1e-9
        np.testing.assert_array_equal(res.policy, cg.plan(target, res.reward))


@pytest.mark.parametrize("model", ["mce", "birl"])
def test_mce_and_birl_rewards_are_feasible(model):
    source, target = grid(2, 3), grid(2, 3, reverse=True)
    r = np.random.default_rng(0).uniform(-1, 1, (6, 5))
    _, Q = cg.value_iteration(source, r)
    pi = cg.boltzmann_policy(Q, temperature=1.0)
    res = best_case(source, target, pi, model=model, rng=np.random.default_rng(1), temperature=0.5)
    if model == "mce":
        V, Qs = cg.soft_value_iteration(source, res.reward, temperature=0.5)
        got = np.exp((Qs - V[:, None]) / 0.5)
    else:
        _, Qs = cg.value_iteration(source, res.reward)
        got = cg.boltzmann_policy(Qs, temperature=0.5)
    np.testing.assert_allclose(got, pi, atol=1e-8)


def test_from_demonstrations_and_with_a_constraint():
    source = grid(2, 3)
    target = grid(2, 3, reverse=True)
    demos = cg.Demonstrations([0, 1, 2, 2], [1, 1, 4, 4], [0, 4], 6, 5)
    res = best_case(source, target, demos, model="mce", rng=np.random.default_rng(2))
    V, Qs = cg.soft_value_iteration(source, res.reward, temperature=1.0)
    got = np.exp(Qs - V[:, None])
    # The visited states keep the clipped empirical policy: the demonstrated action ~1.
    assert got[0, 1] > 1 - 1e-5 and got[1, 1] > 1 - 1e-5 and got[2, 4] > 1 - 1e-5
    cost = np.zeros((6, 5))
    cost[1] = 1.0
    res = best_case(source, target, demos, model="opt", rng=np.random.default_rng(3), cost=cost, budget=0.0)
    assert (cg.occupancy(target, res.policy) * cost).sum() < 1e-9
    with pytest.raises(ValueError, match="infeasible"):
        best_case(source, target, demos, model="opt", rng=np.random.default_rng(3),
                  cost=np.ones((6, 5)), budget=0.1)


def test_bad_inputs():
    source = grid(2, 2)
    rng = np.random.default_rng(0)
    pi = np.full((4, 5), 0.2)
    with pytest.raises(ValueError, match="disagree"):
        best_case(source, grid(2, 3), np.full((6, 5), 0.2), model="opt", rng=rng)
    with pytest.raises(ValueError, match="disagree"):
        best_case(source, source, cg.Demonstrations([0], [0], [0, 1], 6, 5), model="opt", rng=rng)
    with pytest.raises(ValueError, match="temperature must be a finite number > 0"):
        best_case(source, source, pi, model="birl", rng=rng, temperature=-1.0)
    with pytest.raises(ValueError, match="model must be one of"):
        best_case(source, source, pi, model="best", rng=rng)
