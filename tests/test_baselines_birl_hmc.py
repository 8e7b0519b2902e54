"""Bayesian IRL by HMC in reward space: its potential, its Q*, its posterior mean against
exact quadrature, and chains that do not depend on their company."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _mdps import grid

import centroid_gym as cg
from centroid_gym.baselines._quadrature import posterior_moments
from centroid_gym.baselines.birl_hmc import _Posterior, birl_hmc, hmc_segment


def two_state_problem() -> cg.TabularMDP:
    """Action 0 stays, action 1 switches; gamma 0.7."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[1, 0, 1] = P[0, 1, 1] = P[1, 1, 0] = 1.0
    return cg.TabularMDP(P, [1.0, 0.0], 0.7)


def test_q_star_is_the_optimal_q_through_many_policy_changes():
    mdp = grid(4, 4, gamma=0.9, slip=0.2)
    post = _Posterior(mdp, np.ones((16, 5)), 1.0)
    rng = np.random.default_rng(0)
    r = rng.uniform(-1, 1, (16, 5))
    for _ in range(300):  # small moves: policy changes by Sherman-Morrison updates
        r = np.clip(r + 0.1 * rng.normal(size=r.shape), -1, 1)
        Q = post.q_star(r)
        _, Q_vi = cg.value_iteration(mdp, r, tol=1e-12)
        np.testing.assert_allclose(Q, Q_vi, atol=1e-8)
        # Its policy is optimal (ties: a corner's two wall bumps are the same move).
        assert np.all(Q_vi[np.arange(16), post.pol] >= Q_vi.max(axis=1) - 1e-9)


def test_the_gradient_is_the_derivative_of_the_potential():
    mdp = grid(3, 3, gamma=0.8, slip=0.2)
    N = np.random.default_rng(1).integers(0, 6, (9, 5)).astype(float)
    post = _Posterior(mdp, N, 0.7)
    u = np.random.default_rng(2).normal(size=(9, 5))
    _, G = post(u)
    num = np.zeros_like(u)
    for i in np.ndindex(u.shape):
        d = np.zeros_like(u)
        d[i] = 1e-6
        num[i] = (post(u + d)[0] - post(u - d)[0]) / 2e-6
    np.testing.assert_allclose(G, num, rtol=1e-5, atol=1e-5)


def test_the_potential_is_minus_the_log_posterior_of_u():
    mdp = two_state_problem()
    N = np.array([[3.0, 1.0], [0.0, 2.0]])
    post = _Posterior(mdp, N, 1.0)
    u1, u2 = np.full((2, 2), 0.3), np.array([[0.1, -0.4], [1.2, 0.0]])
    def logpost(u):
        r = np.tanh(u)
        _, Q = cg.value_iteration(mdp, r, tol=1e-13)
        ll = (N * (Q - np.logaddexp.reduce(Q, axis=1, keepdims=True))).sum()
        return ll + np.log(1 - r**2).sum()
    assert post(u1)[0] - post(u2)[0] == pytest.approx(-(logpost(u1) - logpost(u2)), abs=1e-9)


def test_the_posterior_mean_matches_exact_quadrature():
    """2 states, 2 actions, the uniform prior on [-1, 1]^4: 4 chains of 1500 draws agree
    with the midpoint rule (28^4 points) within 4 Monte Carlo standard errors."""
    mdp = two_state_problem()
    N = np.array([[3.0, 1.0], [0.0, 2.0]])
    mean, sd = posterior_moments(mdp, N, temperature=1.0, n_grid=28)
    res = birl_hmc(mdp, N, n_chains=4, n_draws=1500, max_draws=1500, warmup=300, seed=3, temperature=1.0)
    assert res.converged, (res.max_rhat, res.min_ess)
    mcse = sd / np.sqrt(res.ess)
    assert np.all(np.abs(res.reward - mean) <= 4 * mcse), (res.reward, mean, mcse)
    # And the data moved it: r(0, stay) is the most demonstrated pair, pushed up.
    assert mean[0, 0] > 0.2 and res.reward[0, 0] > 0.2


def test_a_chain_gives_the_same_draws_alone_or_among_others():
    """Chain 2's two segments run by themselves, its state carried through JSON (as between
    processes), give the draws it has among three chains extended in two rounds."""
    mdp = grid(2, 3, gamma=0.8)
    N = np.zeros((6, 5))
    N[0, 1] = N[1, 2] = 4.0
    res = birl_hmc(mdp, N, n_chains=3, n_draws=10, max_draws=20, warmup=30, seed=7, temperature=0.5)
    assert res.n_rounds == 2
    first = hmc_segment(mdp, N, {"chain": 2, "n_draws": 10, "warmup": 30, "state": None},
                        seed=7, temperature=0.5)
    state = json.loads(json.dumps(first["state"]))
    second = hmc_segment(mdp, N, {"chain": 2, "n_draws": 10, "warmup": 30, "state": state},
                         seed=7, temperature=0.5)
    np.testing.assert_array_equal(np.concatenate([first["draws"], second["draws"]]), res.draws[2])
    assert not np.array_equal(res.draws[0], res.draws[2])


def test_bad_inputs():
    mdp = grid(2, 2)
    with pytest.raises(ValueError, match="n_chains must be an integer >= 2"):
        birl_hmc(mdp, np.ones((4, 5)), n_chains=1)
    with pytest.raises(ValueError, match="max_draws must be an integer >= 50"):
        birl_hmc(mdp, np.ones((4, 5)), n_draws=50, max_draws=10)
    with pytest.raises(ValueError, match="target_accept must be in"):
        birl_hmc(mdp, np.ones((4, 5)), target_accept=1.0)
    with pytest.raises(ValueError, match="non-negative with a positive total"):
        birl_hmc(mdp, -np.ones((4, 5)))
