"""MaxEnt IRL: the MAP of L-BFGS is the unique stationary point of the penalised
objective (checked against an independent planner), a state reward is recovered from an
exact occupancy, the alpha of select_alpha is the brute-force argmax of the held-out
likelihood, the gradient-ascent path, warnings and bad inputs."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from _mdps import grid

import centroid_gym as cg
from centroid_gym.baselines import empirical_occupancy, maxent_irl, select_alpha
from centroid_gym.baselines.maxent import _SoftSolver


def _penalised(mdp, d_E, theta, alpha, lam, features):
    """F(theta) and the stationarity residual, from soft value iteration (not the solver's
    warm-started planner)."""
    A = mdp.n_actions
    r = theta.reshape(mdp.n_states, A) if features == "state_action" else np.repeat(theta[:, None], A, 1)
    r = np.where(mdp.terminal[:, None], 0.0, r)
    V, Q = cg.soft_value_iteration(mdp, r, temperature=lam, tol=1e-13)
    d_pi = cg.occupancy(mdp, cg.boltzmann_policy(Q, temperature=lam))
    F = -((d_E * r).sum() - (1 - mdp.gamma) * mdp.initial @ V) / lam + 0.5 * alpha * theta @ theta
    diff = np.where(mdp.terminal[:, None], 0.0, d_E - d_pi)
    diff = diff.ravel() if features == "state_action" else diff.sum(axis=1)
    return F, diff - lam * alpha * theta


def _demos(mdp, pi, n, horizon, seed):
    rng = np.random.default_rng(seed)
    S, A = pi.shape
    states, actions, starts = [], [], [0]
    P = mdp.dense_transitions()
    for _ in range(n):
        s = rng.choice(S, p=mdp.initial)
        for _ in range(horizon):
            a = rng.choice(A, p=pi[s])
            states.append(s)
            actions.append(a)
            s = rng.choice(S, p=P[s, a])
        starts.append(len(states))
    return cg.Demonstrations(states, actions, starts, S, A)


@pytest.mark.parametrize("features", ["state_action", "state"])
def test_lbfgs_reaches_the_unique_stationary_point(features):
    """On demonstrations (unvisited pairs, episodes cut at H: the plain likelihood has no
    finite maximiser) the penalised objective has one minimiser: the gradient
    d_E - d_pi - lambda alpha theta vanishes there, and F is lower than at any nearby point."""
    mdp = grid(3, 3, gamma=0.8, start=0, slip=0.1)
    rng = np.random.default_rng(0)
    pi_E = cg.boltzmann_policy(cg.value_iteration(mdp, rng.uniform(-1, 1, (9, 5)))[1], temperature=0.3)
    demos = _demos(mdp, pi_E, 8, 6, seed=1)
    d_E = empirical_occupancy(demos, gamma=mdp.gamma)
    assert (d_E == 0).sum() > 10  # unvisited pairs
    alpha, lam = 0.05, 0.7
    res = maxent_irl(mdp, demos, features=features, alpha=alpha, temperature=lam, gtol=1e-8)
    assert res.converged and res.grad_norm <= 1e-8 and res.alpha == alpha and res.features == features
    theta = res.reward.ravel() if features == "state_action" else res.reward[:, 0]
    F, residual = _penalised(mdp, d_E, theta, alpha, lam, features)
    np.testing.assert_allclose(residual, 0.0, atol=1e-8)  # lambda gtol
    for _ in range(5):  # strongly convex: any other point is worse
        other = theta + 1e-2 * rng.normal(size=theta.shape)
        assert _penalised(mdp, d_E, other, alpha, lam, features)[0] > F
    np.testing.assert_array_equal(res.policy, cg.plan(mdp, res.reward))
    if features == "state":
        assert np.all(res.reward == res.reward[:, :1])  # one reward per state
    # A stronger prior shrinks the reward.
    strong = maxent_irl(mdp, demos, features=features, alpha=10 * alpha, temperature=lam)
    assert np.linalg.norm(strong.reward) < np.linalg.norm(res.reward)


def test_state_reward_recovered_from_an_exact_occupancy():
    """A soft-optimal expert of a state reward: with a vanishing prior the MAP tends to the
    least-norm reward that explains the occupancy, the true one up to a constant (adding c
    to every state adds c / (1 - gamma) to every value and leaves the policy unchanged)."""
    mdp = grid(3, 3, gamma=0.8, start=None, slip=0.1)
    r_E = np.random.default_rng(2).uniform(-1, 1, 9)
    _, Q = cg.soft_value_iteration(mdp, np.repeat(r_E[:, None], 5, 1), temperature=1.0)
    d_E = cg.occupancy(mdp, cg.boltzmann_policy(Q, temperature=1.0))
    res = maxent_irl(mdp, d_E, features="state", alpha=1e-9, gtol=1e-8)
    assert res.converged
    np.testing.assert_allclose(res.reward[:, 0], r_E - r_E.mean(), atol=1e-4)
    assert res.occupancy_gap < 1e-6


def test_same_mdp_matches_the_expert_occupancy():
    mdp = grid(3, 3, gamma=0.8, start=None, slip=0.1)
    r_E = np.random.default_rng(0).uniform(-1, 1, (9, 5))
    _, Q = cg.soft_value_iteration(mdp, r_E, temperature=1.0)
    pi_E = cg.boltzmann_policy(Q, temperature=1.0)
    d_E = cg.occupancy(mdp, pi_E)
    ascent = {"solver": "ascent", "alpha": 0.0, "max_iter": 3000, "tol": 1e-5}
    for kw in ({"alpha": 1e-9, "gtol": 1e-8}, ascent):
        res = maxent_irl(mdp, d_E, **kw)
        assert res.converged and res.occupancy_gap <= 1e-5
        np.testing.assert_allclose(cg.occupancy(mdp, res.soft_policy), d_E, atol=1e-5)
        # The MCE model is identifiable up to shaping here: the policy itself is recovered.
        np.testing.assert_allclose(res.soft_policy, pi_E, atol=1e-3)


def test_select_alpha_is_the_brute_force_argmax():
    mdp = grid(3, 3, gamma=0.8, start=0, slip=0.1)
    rng = np.random.default_rng(3)
    pi_E = cg.boltzmann_policy(cg.value_iteration(mdp, rng.uniform(-1, 1, (9, 5)))[1], temperature=0.5)
    demos = _demos(mdp, pi_E, 12, 5, seed=4)
    alphas = [1e-3, 1e-1, 1.0, 10.0]
    sel = select_alpha(mdp, demos, alphas=alphas, n_folds=3, seed=5)
    # Brute force: the documented split, cold starts, the log-likelihood written out.
    perm = np.random.default_rng(5).permutation(len(demos))
    scores = np.zeros((3, len(alphas)))
    for k, held in enumerate(np.array_split(perm, 3)):
        train = demos.select(np.setdiff1d(np.arange(len(demos)), held))
        test = demos.select(np.sort(held))
        d = empirical_occupancy(test, gamma=mdp.gamma)
        for i, a in enumerate(alphas):
            pi = maxent_irl(mdp, train, alpha=a).soft_policy
            scores[k, i] = (d[d > 0] * np.log(pi[d > 0])).sum()
    np.testing.assert_allclose(sel.scores, scores.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(sel.standard_errors, scores.std(axis=0, ddof=1) / np.sqrt(3), rtol=1e-4)
    best = int(np.argmax(scores.mean(axis=0)))
    assert sel.alpha == alphas[best] and sel.alphas == tuple(alphas) and sel.converged
    assert 0 < best < len(alphas) - 1  # an interior optimum: the grid brackets it


def test_warm_started_solver_agrees_with_soft_value_iteration():
    mdp = grid(3, 4, gamma=0.9, start=None, slip=0.1)
    rng = np.random.default_rng(1)
    solver = _SoftSolver(mdp, 0.5, tol=1e-12)
    r = rng.uniform(-1, 1, (12, 5))
    for _ in range(5):
        got = solver.solve(r)
        V, Q = cg.soft_value_iteration(mdp, r, temperature=0.5)
        np.testing.assert_allclose(got, cg.boltzmann_policy(Q, temperature=0.5), atol=1e-9)
        np.testing.assert_allclose(solver.V, V, atol=1e-8)
        r = r + 0.3 * rng.normal(size=r.shape)


def test_terminal_states_and_demonstrations():
    P = np.zeros((3, 2, 3))
    P[0, 0, 1] = P[0, 1, 2] = 1.0
    P[1, 0, 0] = P[1, 1, 2] = 1.0
    P[2, :, 2] = 1.0
    mdp = cg.TabularMDP(P, [1.0, 0.0, 0.0], 0.9, terminal=[False, False, True])
    demos = cg.Demonstrations([0, 1, 0, 1, 0, 1], [0, 0, 0, 0, 0, 1], [0, 6], 3, 2)
    res = maxent_irl(mdp, demos, alpha=1e-2)
    assert res.converged
    assert res.reward[2].tolist() == [0.0, 0.0] and np.all(res.soft_policy[2] == 0.5)
    # The expert mostly loops 0 -> 1 -> 0: the learned reward prefers that.
    assert res.reward[0, 0] > res.reward[0, 1] and res.soft_policy[0, 0] > 0.5


def test_nonconvergence_warns():
    mdp = grid(2, 2, start=None, slip=0.1)
    d_E = cg.occupancy(mdp, np.eye(5)[[0, 1, 2, 3]])
    with pytest.warns(cg.ConvergenceWarning, match="maxent_irl stopped after 2 L-BFGS iterations"):
        res = maxent_irl(mdp, d_E, max_iter=2, alpha=1e-6)
    assert not res.converged and res.n_iter == 2 and res.grad_norm > 1e-8
    with pytest.warns(cg.ConvergenceWarning, match="max_iter=2 gradient steps"):
        res = maxent_irl(mdp, d_E, solver="ascent", max_iter=2)
    assert not res.converged and res.n_iter == 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cg.ConvergenceWarning)
        with pytest.warns(DeprecationWarning, match="n_iter"):
            old = maxent_irl(mdp, d_E, n_iter=2)
    assert old.alpha == 0.0 and old.n_iter == 2


def test_bad_inputs():
    mdp = grid(2, 2, start=None, slip=0.1)
    d_E = np.full((4, 5), 1 / 20)
    demos = cg.Demonstrations([0, 1, 2], [0, 1, 2], [0, 1, 2, 3], 4, 5)
    with pytest.raises(ValueError, match="learning_rate must be a finite number > 0"):
        maxent_irl(mdp, d_E, learning_rate=0.0)
    with pytest.raises(ValueError, match="temperature must be a finite number > 0"):
        maxent_irl(mdp, d_E, temperature=-2.0)
    with pytest.raises(ValueError, match="max_iter must be an integer >= 1"):
        maxent_irl(mdp, d_E, max_iter=0)
    with pytest.raises(ValueError, match="alpha must be a finite number >= 0, got -1"):
        maxent_irl(mdp, d_E, alpha=-1)
    with pytest.raises(ValueError, match="features must be one of"):
        maxent_irl(mdp, d_E, features="action")
    with pytest.raises(ValueError, match="solver must be one of"):
        maxent_irl(mdp, d_E, solver="newton")
    with pytest.raises(ValueError, match="disagree"):
        maxent_irl(mdp, cg.Demonstrations([0], [0], [0, 1], 3, 5))
    with pytest.raises(ValueError, match="must sum to 1"):
        maxent_irl(mdp, 2 * d_E)
    with pytest.raises(ValueError, match=r"expert must have shape \(4, 5\)"):
        maxent_irl(mdp, d_E[:3])
    with pytest.raises(ValueError, match="infeasible"):
        maxent_irl(mdp, d_E, cost=np.ones((4, 5)), budget=0.5, max_iter=1)
    with pytest.raises(ValueError, match="maxent_irl got a budget without a cost"):
        maxent_irl(mdp, d_E, budget=0.5, max_iter=10**9)
    with pytest.raises(ValueError, match="alphas must be a non-empty 1-d sequence of numbers > 0"):
        select_alpha(mdp, demos, alphas=[0.1, 0.0])
    with pytest.raises(ValueError, match="at least n_folds=5 episodes, got 3"):
        select_alpha(mdp, demos, alphas=[0.1])
    with pytest.raises(TypeError, match="demos must be a Demonstrations"):
        select_alpha(mdp, d_E, alphas=[0.1])
