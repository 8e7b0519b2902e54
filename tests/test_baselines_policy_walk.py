"""PolicyWalk: the analytic posterior mean of a one-state MDP, the expert's greedy policy
from many demonstrations, the chain's incremental Q* kept exact, and bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _mdps import grid

import centroid_gym as cg
from centroid_gym.baselines import policy_walk
from centroid_gym.baselines.policy_walk import _Chain, geyer_ess


def test_one_state_posterior_mean_matches_numerical_integration():
    gamma, beta, delta = 0.9, 1.0, 0.1
    mdp = cg.TabularMDP(np.ones((1, 2, 1)), [1.0], gamma)
    N = np.array([[3.0, 1.0]])
    res = policy_walk(mdp, N, n_samples=60_000, burn_in=2000, step_size=delta, temperature=beta,
                      rng=np.random.default_rng(0))
    # The chain's target: the grid posterior, prior uniform, Boltzmann likelihood of Q*.
    g = -1.0 + delta * np.arange(21)
    r1, r2 = np.meshgrid(g, g, indexing="ij")
    v = np.maximum(r1, r2) / (1 - gamma)
    q1, q2 = r1 + gamma * v, r2 + gamma * v
    loglik = (3 * q1 + q2) / beta - 4 * np.logaddexp(q1 / beta, q2 / beta)
    w = np.exp(loglik - loglik.max())
    w /= w.sum()
    exact = np.array([(w * r1).sum(), (w * r2).sum()])
    sd = np.sqrt([(w * r1**2).sum() - exact[0] ** 2, (w * r2**2).sum() - exact[1] ** 2])
    mc_error = sd / np.sqrt(res.ess[0])
    assert np.all(np.abs(res.reward[0] - exact) <= 4 * mc_error), (res.reward, exact, mc_error)
    assert exact[0] > 0.1 and exact[1] < -0.1  # a posterior that is not the prior's mean
    assert 0.3 < res.acceptance_rate < 1.0 and np.all(res.ess > 50)


def test_many_demonstrations_give_the_expert_greedy_policy():
    mdp = grid(3, 3, gamma=0.8)
    rng = np.random.default_rng(1)
    r_E = rng.uniform(-1, 1, (9, 5))
    _, Q = cg.value_iteration(mdp, r_E)
    pi_E = cg.boltzmann_policy(Q, temperature=0.2)
    N = np.round(5000 * pi_E)  # 5000 visits of each state
    res = policy_walk(mdp, N, n_samples=4000, burn_in=4000, thinning=5, step_size=0.05,
                      temperature=0.2, rng=rng)
    np.testing.assert_array_equal(res.policy.argmax(axis=1), pi_E.argmax(axis=1))
    assert res.n_replans > 0


def test_chain_keeps_q_star_exact():
    mdp = grid(3, 3, gamma=0.9, slip=0.2)
    rng = np.random.default_rng(2)
    N = rng.integers(0, 5, (9, 5)).astype(float)
    chain = _Chain(mdp, N, 0.7, np.zeros((9, 5)))
    for s, a, up, u in zip(rng.integers(0, 9, 3000), rng.integers(0, 5, 3000), rng.random(3000) < 0.5,
                           np.log(rng.random(3000)), strict=True):
        if abs(chain.r[s, a] + (0.1 if up else -0.1)) <= 1.0:
            chain.step(int(s), int(a), 0.1 if up else -0.1, float(u))
    V, Q = cg.value_iteration(mdp, chain.r)
    np.testing.assert_allclose(chain.Q, Q, atol=1e-8)
    np.testing.assert_allclose(chain.V, V, atol=1e-8)
    z = Q / 0.7
    expected = (N * z).sum() - (N.sum(axis=1) * np.logaddexp.reduce(z, axis=1)).sum()
    assert chain.loglik == pytest.approx(expected, abs=1e-6)
    P_pi = mdp.dense_transitions()[np.arange(9), chain.pol]
    np.testing.assert_allclose(chain.H.T, np.linalg.inv(np.eye(9) - 0.9 * P_pi), atol=1e-9)


def test_same_seed_same_chain_and_demonstrations_input():
    mdp = grid(2, 2)
    demos = cg.Demonstrations([0, 1, 3, 3], [1, 3, 4, 4], [0, 4], 4, 5)
    a = policy_walk(mdp, demos, n_samples=300, rng=np.random.default_rng(3))
    b = policy_walk(mdp, demos, n_samples=300, rng=np.random.default_rng(3))
    assert a.reward.tobytes() == b.reward.tobytes() and a.acceptance_rate == b.acceptance_rate
    c = policy_walk(mdp, np.bincount([1, 8, 19, 19], minlength=20).reshape(4, 5).astype(float),
                    n_samples=300, rng=np.random.default_rng(3))
    assert c.reward.tobytes() == a.reward.tobytes()
    assert a.n_steps == 300 and math.isfinite(a.acceptance_rate)


def test_bad_inputs():
    mdp = grid(2, 2)
    N = np.ones((4, 5))
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="n_samples must be an integer >= 1, got 0"):
        policy_walk(mdp, N, n_samples=0, rng=rng)
    with pytest.raises(ValueError, match="step_size must be a finite number > 0"):
        policy_walk(mdp, N, n_samples=10, step_size=0.0, rng=rng)
    with pytest.raises(ValueError, match="temperature must be a finite number > 0"):
        policy_walk(mdp, N, n_samples=10, temperature=-1.0, rng=rng)
    with pytest.raises(ValueError, match="disagree"):
        policy_walk(mdp, cg.Demonstrations([0], [0], [0, 1], 4, 2), n_samples=10, rng=rng)
    with pytest.raises(ValueError, match="non-negative with a positive total"):
        policy_walk(mdp, -N, n_samples=10, rng=rng)
    with pytest.raises(TypeError, match=r"rng must be a numpy\.random\.Generator"):
        policy_walk(mdp, N, n_samples=10, rng=42)
    # A bad constraint fails before the chain runs (a billion steps would not finish).
    with pytest.raises(ValueError, match="policy_walk got a cost without a budget"):
        policy_walk(mdp, N, n_samples=10**9, rng=rng, cost=np.zeros((4, 5)))
    with pytest.raises(ValueError, match="cost must be non-negative"):
        policy_walk(mdp, N, n_samples=10**9, rng=rng, cost=-np.ones((4, 5)), budget=1.0)


def test_effective_sample_size_of_ar1_chains():
    """ESS of an AR(1) chain with coefficient phi is m (1 - phi) / (1 + phi)."""
    rng = np.random.default_rng(4)
    m, phi = 4000, 0.8
    x = np.zeros((m, 40))
    noise = rng.normal(size=(m, 40))
    for t in range(1, m):
        x[t] = phi * x[t - 1] + noise[t]
    ess = geyer_ess(x)
    assert abs(np.median(ess) / (m * (1 - phi) / (1 + phi)) - 1) < 0.15
    np.testing.assert_array_equal(geyer_ess(np.ones((100, 3))), 1.0)
