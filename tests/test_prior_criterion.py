"""The exact prior criterion: the closed-form mean of the feasible-set prior, the
expected value of a policy under it (against brute-force sampling), the batched optimal
values (against the planners), and the centroid's optimality for it (exact, not within noise)."""

from __future__ import annotations

import numpy as np
import pytest
from _mdps import grid

import centroid_gym as cg
from centroid_gym.baselines import bc_transfer, best_case, mimic
from centroid_gym.evaluation import control_variate_mean, normalized_regret, optimal_values
from centroid_gym.feasible import default_bounds, feasible_reward_mean, sample_feasible_rewards


def goal_expert(mdp: cg.TabularMDP, goal: int) -> np.ndarray:
    reward = np.zeros((mdp.n_states, mdp.n_actions))
    reward[goal] = 1.0
    return cg.plan(mdp, reward)


def soft_expert(mdp: cg.TabularMDP, model: str, temperature: float, seed: int = 0) -> np.ndarray:
    r = np.random.default_rng(seed).uniform(-1, 1, (mdp.n_states, mdp.n_actions))
    return cg.expert_policy(mdp, r, model=model, temperature=temperature)


def random_policies(S: int, A: int, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    det = [np.eye(A)[rng.integers(0, A, S)] for _ in range(n)]
    soft = [rng.dirichlet(np.ones(A), size=S) for _ in range(n)]
    return det + soft


def test_opt_mean_is_the_rescaled_centroid_exactly():
    # OPT: E[r] = (C2 / 2) * the library's centroid (the printed form minus 1), entry for entry.
    mdp = grid(3, 4, gamma=0.8)
    pi = goal_expert(mdp, goal=6)
    assert 1 < cg.support(mdp, pi).sum() < mdp.n_states  # a partial support
    c2 = default_bounds("opt", gamma=0.8, n_actions=5)[1]
    mean = feasible_reward_mean(mdp, pi, model="opt")
    np.testing.assert_allclose(mean, (c2 / 2) * cg.exact_centroid(mdp, pi, model="opt").reward, rtol=1e-14)


@pytest.mark.parametrize("model", ["mce", "birl"])
def test_soft_means_are_temperature_times_centroid_on_the_support(model):
    mdp = grid(2, 3)
    pi = soft_expert(mdp, model, 0.5)
    mean = feasible_reward_mean(mdp, pi, model=model, temperature=0.5)
    np.testing.assert_allclose(mean, 0.5 * cg.exact_centroid(mdp, pi, model=model).reward, rtol=1e-12)


@pytest.mark.parametrize("model", ["opt", "mce", "birl"])
def test_closed_form_mean_matches_the_sampler(model):
    """Against brute force: the mean of many draws, within 5 standard errors per entry,
    with a partial support for every model (the states 4, 5 are declared unsupported)."""
    mdp = grid(2, 3, gamma=0.7)
    pi = goal_expert(mdp, goal=2) if model == "opt" else soft_expert(mdp, model, 0.5)
    mask = cg.support(mdp, pi).copy()
    if model != "opt":
        mask[[4, 5]] = False
    mean = feasible_reward_mean(mdp, pi, model=model, temperature=0.5, support_mask=mask)
    R = sample_feasible_rewards(
        mdp, pi, model=model, n=40_000, rng=np.random.default_rng(1), temperature=0.5, support_mask=mask
    )
    se = R.std(axis=0, ddof=1) / np.sqrt(len(R))
    assert np.all(np.abs(R.mean(axis=0) - mean) <= 5 * se + 1e-12)
    # Outside the support the mean is the same on every action (no action is preferred).
    assert np.ptp(mean[~mask], axis=1).max() == 0.0


def test_expected_value_and_criterion_against_brute_force():
    """E_r[J_M'(pi; r)] = J_M'(pi; E[r]) in a shifted target, and the normalised criterion
    (E max J - J(pi)) / (E max J - J(unif)) against the per-draw Monte Carlo version, each
    within 4 standard errors."""
    source = grid(2, 3, gamma=0.7)
    target = grid(2, 3, gamma=0.9, reverse=True, slip=0.1)
    pi_E = goal_expert(source, goal=5)
    mean = feasible_reward_mean(source, pi_E, model="opt")
    R = sample_feasible_rewards(source, pi_E, model="opt", n=20_000, rng=np.random.default_rng(2))
    crit = cg.prior_criterion(target, mean, R[:4000])
    best = optimal_values(target, R)
    unif = np.full((6, 5), 0.2)
    v_unif = np.array([cg.policy_value(target, unif, r) for r in R[:2000]])
    for pi in random_policies(6, 5, 3, seed=3):
        exact = cg.policy_value(target, pi, mean)
        d = cg.occupancy(target, pi) / (1 - target.gamma)
        per_draw = np.tensordot(R, d, axes=([1, 2], [0, 1]))
        assert abs(per_draw.mean() - exact) <= 4 * per_draw.std(ddof=1) / np.sqrt(len(R))
        assert per_draw[:2000] == pytest.approx(
            [cg.policy_value(target, pi, r) for r in R[:2000]], rel=1e-9, abs=1e-9
        )
        # Brute force: ratio of the per-draw regrets' means (the draws share no code path
        # with the exact values, apart from the planners).
        brute = (best - per_draw).mean() / (best[:2000] - v_unif).mean()
        est = cg.prior_suboptimality(target, pi, crit)
        sd = np.hypot(est.stderr, (best - per_draw).std() / np.sqrt(len(R)) / (best[:2000] - v_unif).mean())
        assert abs(est.mean - brute) <= 4 * sd + 0.02


def test_centroid_is_best_for_the_prior_criterion_exactly():
    """On a small shifted target, the plan on the exact centroid has the largest expected
    value under the prior (exactly, no noise) against every baseline and 400 random policies,
    for OPT and for a full-support BIRL expert, with and without a hard constraint."""
    source = grid(3, 3, gamma=0.8)
    target = grid(3, 3, gamma=0.9, reverse=True)
    cost = np.zeros((9, 5))
    cost[4] = 1.0  # the centre is forbidden in M'
    for model, pi_E in (("opt", goal_expert(source, goal=8)), ("birl", soft_expert(source, "birl", 0.5))):
        mean = feasible_reward_mean(source, pi_E, model=model, temperature=0.5)
        centroid = cg.exact_centroid(source, pi_E, model=model)
        demos = cg.sample_demonstrations(source, pi_E, n_episodes=20, horizon=10, seed=0)
        for kw in ({}, {"cost": cost, "budget": 0.0}):
            pi_c = cg.plan(target, centroid.reward, **kw)
            best = cg.policy_value(target, pi_c, mean)
            others = [
                mimic(target, demos, gamma=0.8, **kw).policy,
                bc_transfer(target, demos).policy,
                best_case(
                    source, target, demos, model=model, temperature=0.5, rng=np.random.default_rng(0), **kw
                ).policy,
                cg.plan(target, cg.estimate_centroid(demos, model=model).reward, **kw),
                *random_policies(9, 5, 200, seed=4),
            ]
            competing = 0
            for pi in others:
                if kw and cg.constraint_violation(target, pi, cost, 0.0) > 0:
                    continue  # only the policies that meet the constraint compete
                competing += 1
                assert cg.policy_value(target, pi, mean) <= best + 1e-9 * max(1.0, abs(best))
            assert competing >= 3


def test_optimal_values_match_the_planners():
    mdp = grid(3, 3, gamma=0.95, reverse=True, slip=0.2)
    R = np.random.default_rng(5).normal(size=(6, 9, 5))
    cost = np.zeros((9, 5))
    cost[[1, 4]] = 1.0
    free = optimal_values(mdp, R)
    for i, r in enumerate(R):
        assert free[i] == pytest.approx(cg.policy_value(mdp, cg.plan(mdp, r), r), abs=1e-7)
    # With slip every state reaches the forbidden cells: budget 0 cannot be met there.
    with pytest.raises(ValueError, match="budget=0 cannot be met"):
        optimal_values(mdp, R, cost=cost, budget=0.0)


def test_optimal_values_under_a_hard_constraint_match_the_lp():
    mdp = grid(3, 4, gamma=0.9)
    R = np.random.default_rng(6).normal(size=(5, 12, 5))
    cost = np.zeros((12, 5))
    cost[[1, 5, 9]] = 1.0  # column 1 forbidden: the start (0, 0) is walled in with column 0
    hard = optimal_values(mdp, R, cost=cost, budget=0.0)
    soft = optimal_values(mdp, R, cost=cost, budget=0.5)  # the LP, draw by draw
    for i, r in enumerate(R):
        lp = cg.policy_value(mdp, cg.plan(mdp, r, cost=cost, budget=0.0), r)
        assert hard[i] == pytest.approx(lp, abs=1e-7)
        assert soft[i] >= hard[i] - 1e-9  # a looser budget never lowers the optimum
    with pytest.raises(ValueError, match="only one of cost= and budget="):
        optimal_values(mdp, R, cost=cost)
    with pytest.raises(ValueError, match=r"rewards must have shape \(n, 12, 5\)"):
        optimal_values(mdp, R[0])


def test_control_variate_and_delta_method():
    rng = np.random.default_rng(7)
    x = rng.normal(size=500)
    # y moves with x up to a constant: the control variate removes all the noise.
    est = control_variate_mean(x + 3.0, x, 0.0)
    assert est.mean == pytest.approx(3.0, abs=1e-12) and est.stderr == pytest.approx(0.0, abs=1e-12)
    y = 2 * x + rng.normal(scale=0.1, size=500)
    est = control_variate_mean(y, x, 0.0)
    assert abs(est.mean) <= 4 * est.stderr and est.stderr < 0.1 * y.std() / np.sqrt(500)
    with pytest.raises(ValueError, match="same shape"):
        control_variate_mean(y, x[:3], 0.0)
    # (M - J) / (M - U) and its error |J - U| / (M - U)^2 * se(M), by hand.
    e = normalized_regret(value=2.0, uniform_value=0.0, optimal_value=4.0, optimal_stderr=0.2)
    assert e.mean == pytest.approx(0.5) and e.stderr == pytest.approx(2.0 / 16.0 * 0.2)
    assert np.isnan(normalized_regret(1.0, 1.0, 1.0, 0.0).mean)
    with pytest.raises(TypeError, match="PriorCriterion"):
        cg.prior_suboptimality(grid(1, 2), np.full((2, 5), 0.2), (1.0, 2.0))
