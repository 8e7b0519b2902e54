"""PolicyWalk: the posterior mean of a one-state MDP by numerical integration, the
expert's greedy policy from many demonstrations, the chain's incremental Q* kept exact,
ArviZ's R-hat and ESS on recorded chains, several chains across processes, bad inputs."""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from functools import partial

import numpy as np
import pytest
from _mdps import grid
from arviz_stats.base import array_stats

import centroid_gym as cg
from centroid_gym.baselines import chain_diagnostics, policy_walk, policy_walk_chains
from centroid_gym.baselines.policy_walk import _Chain, chain_segment


def test_one_state_posterior_mean_matches_numerical_integration():
    gamma, beta = 0.9, 1.0
    mdp = cg.TabularMDP(np.ones((1, 2, 1)), [1.0], gamma)
    N = np.array([[3.0, 1.0]])
    res = policy_walk(mdp, N, n_samples=10_000, burn_in=2000, thinning=2, step_size=0.1,
                      temperature=beta, rng=np.random.default_rng(0))
    # The chain's target: prior uniform on the square, Boltzmann likelihood of Q* (midpoint rule).
    g = -1.0 + (np.arange(400) + 0.5) / 200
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
    # The adapted steps bring the acceptance near its target; the ESS is the chain's.
    assert 0.25 < res.acceptance_rate < 0.5 and np.all(res.ess > 500)
    assert res.draws.shape == (10_000, 1, 2) and np.all(res.step_size > 0.1)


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
    with pytest.raises(ValueError, match="step_size must be at most 2"):
        policy_walk(mdp, N, n_samples=10, step_size=3.0, rng=rng)
    with pytest.raises(ValueError, match=r"init must lie in the cube"):
        policy_walk(mdp, N, n_samples=10, init=np.full((4, 5), 1.5), rng=rng)
    with pytest.raises(ValueError, match="n_chains must be an integer >= 2"):
        policy_walk_chains(mdp, N, n_chains=1)
    with pytest.raises(ValueError, match=r"draws must have shape \(n_chains, n_draws >= 4"):
        chain_diagnostics(np.zeros((2, 3)))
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


def _ar1(rng, n_chains, m, d, phi, shift=None):
    x = np.zeros((n_chains, m, d))
    noise = rng.normal(size=(n_chains, m, d))
    for t in range(1, m):
        x[:, t] = phi * x[:, t - 1] + noise[:, t]
    return x if shift is None else x + np.asarray(shift)[:, None, None]


def test_diagnostics_are_arviz_on_recorded_chains():
    """Mixing chains (same AR(1) process) against chains stuck around different means:
    the wrapper gives ArviZ's numbers for the (chain, draw) layout, and a transposed or
    pooled layout would not."""
    rng = np.random.default_rng(4)
    m, phi = 1000, 0.8
    mixing = _ar1(rng, 4, m, 20, phi)
    stuck = _ar1(rng, 4, m, 20, phi, shift=[0.0, 1.0, 2.0, 3.0])
    for x in (mixing, stuck):
        rhat, ess = chain_diagnostics(x)
        ours = np.moveaxis(x, (0, 1), (-2, -1))  # arviz_stats' default layout (..., chain, draw)
        np.testing.assert_allclose(rhat, array_stats.rhat(ours, method="rank"), rtol=1e-12)
        np.testing.assert_allclose(ess, array_stats.ess(ours, method="bulk"), rtol=1e-12)
    rhat_mix, ess_mix = chain_diagnostics(mixing)
    rhat_stuck, _ = chain_diagnostics(stuck)
    assert np.all(rhat_mix < 1.02) and np.all(rhat_stuck > 1.1)
    # ESS of AR(1) over 4 chains: 4 m (1 - phi) / (1 + phi).
    assert abs(np.median(ess_mix) / (4 * m * (1 - phi) / (1 + phi)) - 1) < 0.15
    # A coordinate that never moves has nothing to diagnose.
    rhat, ess = chain_diagnostics(np.ones((4, 50, 2)))
    np.testing.assert_array_equal(rhat, 1.0)
    np.testing.assert_array_equal(ess, 200.0)


def test_chains_split_across_processes_give_the_same_draws():
    mdp = grid(2, 2, gamma=0.8, slip=0.1)
    N = np.array([[0, 3, 0, 1, 0], [0, 0, 0, 4, 0], [0, 2, 0, 0, 0], [0, 0, 0, 0, 5]], dtype=float)
    kw = {"n_chains": 4, "seed": 7, "n_draws": 40, "max_draws": 80, "burn_in": 400, "temperature": 0.5}
    one = policy_walk_chains(mdp, N, **kw)
    with ProcessPoolExecutor(2) as pool:
        run = partial(chain_segment, mdp, N, seed=7, temperature=0.5)
        split = policy_walk_chains(mdp, N, map_segments=lambda specs: list(pool.map(run, specs)), **kw)
    assert one.draws.tobytes() == split.draws.tobytes() and one.n_rounds == split.n_rounds == 2
    assert one.draws.shape == (4, 80, 4, 5) and one.n_draws == 80
    np.testing.assert_array_equal(one.reward, one.draws.mean(axis=(0, 1)))
    rhat, ess = chain_diagnostics(one.draws)
    np.testing.assert_array_equal(one.rhat, rhat)
    assert one.max_rhat == rhat.max() and one.converged == (rhat.max() <= 1.01 and ess.min() >= 400)
    # Over-dispersed starts: the chains begin apart.
    assert np.ptp(one.draws[:, 0], axis=0).max() > 0.5
