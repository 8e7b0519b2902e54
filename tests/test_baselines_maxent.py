"""MaxEnt IRL: with M' = M the learned reward's soft-optimal policy matches the expert's
occupancy; the warm-started solver agrees with soft value iteration; bad inputs."""

from __future__ import annotations

import numpy as np
import pytest
from _mdps import grid

import centroid_gym as cg
from centroid_gym.baselines import maxent_irl
from centroid_gym.baselines.maxent import _SoftSolver


def test_same_mdp_matches_the_expert_occupancy():
    mdp = grid(3, 3, gamma=0.8, start=None, slip=0.1)
    r_E = np.random.default_rng(0).uniform(-1, 1, (9, 5))
    _, Q = cg.soft_value_iteration(mdp, r_E, temperature=1.0)
    pi_E = cg.boltzmann_policy(Q, temperature=1.0)
    d_E = cg.occupancy(mdp, pi_E)
    res = maxent_irl(mdp, d_E, learning_rate=1.0, n_iter=3000, tol=1e-5)
    assert res.converged and res.occupancy_gap <= 1e-5
    np.testing.assert_allclose(cg.occupancy(mdp, res.soft_policy), d_E, atol=1e-5)
    # The MCE model is identifiable up to shaping here: the policy itself is recovered.
    np.testing.assert_allclose(res.soft_policy, pi_E, atol=1e-3)
    np.testing.assert_array_equal(res.policy, cg.plan(mdp, res.reward))


def test_warm_started_solver_agrees_with_soft_value_iteration():
    mdp = grid(3, 4, gamma=0.9, start=None, slip=0.1)
    rng = np.random.default_rng(1)
    solver = _SoftSolver(mdp, 0.5, tol=1e-12)
    r = rng.uniform(-1, 1, (12, 5))
    for _ in range(5):
        got = solver.solve(r)
        _, Q = cg.soft_value_iteration(mdp, r, temperature=0.5)
        np.testing.assert_allclose(got, cg.boltzmann_policy(Q, temperature=0.5), atol=1e-9)
        r = r + 0.3 * rng.normal(size=r.shape)


def test_terminal_states_and_demonstrations():
    P = np.zeros((3, 2, 3))
    P[0, 0, 1] = P[0, 1, 2] = 1.0
    P[1, 0, 0] = P[1, 1, 2] = 1.0
    P[2, :, 2] = 1.0
    mdp = cg.TabularMDP(P, [1.0, 0.0, 0.0], 0.9, terminal=[False, False, True])
    demos = cg.Demonstrations([0, 1, 0, 1, 0, 1], [0, 0, 0, 0, 0, 1], [0, 6], 3, 2)
    # The terminal state absorbs occupancy the demonstrations never record: no exact match.
    with pytest.warns(cg.ConvergenceWarning):
        res = maxent_irl(mdp, demos, n_iter=50, tol=1e-12)
    assert res.reward[2].tolist() == [0.0, 0.0] and np.all(res.soft_policy[2] == 0.5)
    # The expert mostly loops 0 -> 1 -> 0: the learned reward prefers that.
    assert res.reward[0, 0] > res.reward[0, 1] and res.soft_policy[0, 0] > 0.5


def test_nonconvergence_warns():
    mdp = grid(2, 2, start=None, slip=0.1)
    d_E = cg.occupancy(mdp, np.eye(5)[[0, 1, 2, 3]])
    with pytest.warns(cg.ConvergenceWarning, match="maxent_irl stopped at n_iter=2"):
        res = maxent_irl(mdp, d_E, n_iter=2)
    assert not res.converged and res.n_iter == 2


def test_bad_inputs():
    mdp = grid(2, 2, start=None, slip=0.1)
    d_E = np.full((4, 5), 1 / 20)
    with pytest.raises(ValueError, match="learning_rate must be a finite number > 0"):
        maxent_irl(mdp, d_E, learning_rate=0.0)
    with pytest.raises(ValueError, match="temperature must be a finite number > 0"):
        maxent_irl(mdp, d_E, temperature=-2.0)
    with pytest.raises(ValueError, match="n_iter must be an integer >= 1"):
        maxent_irl(mdp, d_E, n_iter=0)
    with pytest.raises(ValueError, match="disagree"):
        maxent_irl(mdp, cg.Demonstrations([0], [0], [0, 1], 3, 5))
    with pytest.raises(ValueError, match="must sum to 1"):
        maxent_irl(mdp, 2 * d_E)
    with pytest.raises(ValueError, match=r"expert must have shape \(4, 5\)"):
        maxent_irl(mdp, d_E[:3])
    with pytest.raises(ValueError, match="infeasible"):
        maxent_irl(mdp, d_E, cost=np.ones((4, 5)), budget=0.5, n_iter=1)
    with pytest.raises(ValueError, match="maxent_irl got a budget without a cost"):
        maxent_irl(mdp, d_E, budget=0.5, n_iter=10**9)
