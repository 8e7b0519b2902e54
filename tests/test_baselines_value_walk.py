"""ValueWalk's pieces that need no sampling: the reward of a Q-function makes it optimal,
and the potential's analytic gradient. Its posterior mean against numerical integration
and its effective samples per second against PolicyWalk are measured in
benchmarks/bench_bayesian.py (NUTS is too slow for the suite)."""

from __future__ import annotations

import numpy as np
import pytest
from _mdps import grid

import centroid_gym as cg
from centroid_gym.baselines.value_walk import _Potential, reward_of_q, value_walk


def test_the_reward_of_an_optimal_q_is_the_reward():
    mdp = grid(3, 3, gamma=0.8, slip=0.2)
    r = np.random.default_rng(0).uniform(-1, 1, (9, 5))
    _, Q = cg.value_iteration(mdp, r, tol=1e-12)
    np.testing.assert_allclose(reward_of_q(mdp, Q), r, atol=1e-9)
    # And the other way: any Q is optimal for its reward.
    Q2 = np.random.default_rng(1).normal(size=(9, 5))
    _, Q3 = cg.value_iteration(mdp, reward_of_q(mdp, Q2), tol=1e-12)
    np.testing.assert_allclose(Q3, Q2, atol=1e-8)


@pytest.mark.parametrize("eps", [0.05, 0.3])
def test_the_potential_gradient_is_the_derivative_of_its_value(eps):
    P = np.zeros((3, 2, 3))
    P[0, 0, 1] = P[0, 1, 2] = P[1, 0, 0] = P[1, 1, 2] = 1.0
    P[2, :, 2] = 1.0
    mdp = cg.TabularMDP(P, [1.0, 0.0, 0.0], 0.8, terminal=[False, False, True])
    pot = _Potential(mdp, np.array([[3.0, 1.0], [0.0, 2.0], [5.0, 5.0]]), 0.7, eps)
    q = np.random.default_rng(2).normal(size=(2, 2))
    v, g = pot.value_and_grad(q)
    num = np.zeros_like(q)
    for i in np.ndindex(q.shape):
        d = np.zeros_like(q)
        d[i] = 1e-6
        num[i] = (pot.value_and_grad(q + d)[0] - pot.value_and_grad(q - d)[0]) / 2e-6
    np.testing.assert_allclose(g, num, rtol=1e-5, atol=1e-6)
    # The value is minus the log posterior of r(Q) (terminal states left out), up to a constant.
    r = pot.reward(q)
    z = q / 0.7
    loglik = (pot.N * (z - np.logaddexp.reduce(z, axis=1, keepdims=True))).sum()
    logprior = -(np.logaddexp(0, -(r + 1) / eps) + np.logaddexp(0, -(1 - r) / eps)).sum()
    P_pi = P[[0, 1]][np.arange(2), q.argmax(axis=1)][:, [0, 1]]
    logdet = np.linalg.slogdet(np.eye(2) - 0.8 * P_pi)[1]
    assert v == pytest.approx(-(loglik + logprior + logdet), rel=1e-12)


def test_bad_inputs():
    mdp = grid(2, 2)
    with pytest.raises(ValueError, match="smoothing must be a finite number > 0"):
        value_walk(mdp, np.ones((4, 5)), smoothing=0.0)
    with pytest.raises(ValueError, match="n_samples must be an integer >= 4"):
        value_walk(mdp, np.ones((4, 5)), n_samples=2)
    with pytest.raises(ValueError, match="non-negative with a positive total"):
        value_walk(mdp, -np.ones((4, 5)))
