"""MIMIC: exact reproduction when M' = M, optimality against brute force under a cost
constraint, the empirical occupancy, and bad inputs."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
from _mdps import grid

import centroid_gym as cg
from centroid_gym.baselines import counts, empirical_occupancy, empirical_policy, mimic


def boltzmann_expert(mdp: cg.TabularMDP, seed: int) -> np.ndarray:
    r = np.random.default_rng(seed).uniform(-1, 1, (mdp.n_states, mdp.n_actions))
    _, Q = cg.value_iteration(mdp, r)
    return cg.boltzmann_policy(Q, temperature=0.5)


def test_same_mdp_reproduces_the_expert():
    mdp = grid(3, 3)
    pi = boltzmann_expert(mdp, seed=0)
    d_E = cg.occupancy(mdp, pi)
    res = mimic(mdp, d_E)
    assert res.distance < 1e-8
    on = cg.support(mdp, pi)
    np.testing.assert_allclose(res.policy[on], pi[on], atol=1e-7)
    # The LP's d is the occupancy of the policy it returns.
    np.testing.assert_allclose(cg.occupancy(mdp, res.policy), res.occupancy, atol=1e-8)


def test_same_mdp_deterministic_expert_with_partial_support():
    mdp = grid(3, 4)
    goal = np.zeros((12, 5))
    goal[6] = 1.0
    pi = cg.plan(mdp, goal)
    on = cg.support(mdp, pi)
    assert on.sum() < 12
    res = mimic(mdp, cg.occupancy(mdp, pi))
    assert res.distance < 1e-8
    np.testing.assert_allclose(res.policy[on], pi[on], atol=1e-7)


def test_constrained_is_no_worse_than_any_feasible_deterministic_policy():
    source = grid(2, 3, gamma=0.8, n_actions=4)
    target = grid(2, 3, gamma=0.85, start=2, n_actions=4, reverse=True)
    pi = boltzmann_expert(source, seed=1)
    d_E = cg.occupancy(source, pi)
    cost = np.zeros((6, 4))
    cost[1] = 1.0  # the top-middle cell costs 1 on every action
    budget = 0.6
    res = mimic(target, d_E, cost=cost, budget=budget)
    # The MIMIC policy keeps the budget.
    assert (cg.occupancy(target, res.policy) * cost).sum() / (1 - 0.85) <= budget + 1e-7
    # Brute force over the 4^6 deterministic policies of the target.
    S, A, g = 6, 4, target.gamma
    P = target.dense_transitions()
    choices = np.array(list(itertools.product(range(A), repeat=S)))
    M = np.eye(S) - g * P[np.arange(S), choices]
    mu = np.broadcast_to(target.initial, (len(choices), S))[..., None]
    d_s = (1 - g) * np.linalg.solve(np.transpose(M, (0, 2, 1)), mu)[..., 0]
    d = np.zeros((len(choices), S, A))
    d[np.arange(len(choices))[:, None], np.arange(S), choices] = d_s
    feasible = (d * cost).sum(axis=(1, 2)) / (1 - g) <= budget
    assert 0 < feasible.sum() < len(choices)  # the constraint binds
    best = np.abs(d[feasible] - d_E).sum(axis=(1, 2)).min()
    assert res.distance <= best + 1e-8
    # Dropping the constraint can only bring the occupancy closer.
    assert mimic(target, d_E).distance <= res.distance + 1e-9


def test_empirical_occupancy_hand_computed():
    demos = cg.Demonstrations([0, 1, 1, 2], [1, 0, 1, 0], [0, 3, 4], 3, 2)
    g = 0.5
    w = {(0, 1): 1.0, (1, 0): g, (1, 1): g**2, (2, 0): 1.0}
    expected = np.zeros((3, 2))
    for (s, a), v in w.items():
        expected[s, a] += v
    np.testing.assert_allclose(empirical_occupancy(demos, gamma=g), expected / expected.sum())


def test_from_demonstrations_approaches_the_exact_answer():
    mdp = grid(3, 3)
    pi = boltzmann_expert(mdp, seed=2)
    demos = cg.sample_demonstrations(mdp, pi, n_episodes=3000, horizon=60, seed=3)
    d_hat = empirical_occupancy(demos, gamma=mdp.gamma)
    assert np.abs(d_hat - cg.occupancy(mdp, pi)).sum() < 0.05
    res = mimic(mdp, demos, gamma=mdp.gamma)
    np.testing.assert_allclose(res.expert_occupancy, d_hat)
    assert res.distance < 0.05


def test_terminated_episodes_put_their_tail_on_the_terminal_state():
    # One episode 0 -a1-> 1 -a0-> terminal 2 after L = 2 steps: the tail g^2 / (1 - g)
    # sits in state 2, split over its actions.
    g = 0.5
    demos = cg.Demonstrations(
        [0, 1], [1, 0], [0, 2], 3, 2, final_states=[2], terminated=np.array([True])
    )
    expected = np.array([[0.0, 1.0], [g, 0.0], [g**2 / (1 - g) / 2] * 2])
    np.testing.assert_allclose(empirical_occupancy(demos, gamma=g), expected * (1 - g))
    assert expected.sum() == pytest.approx(1 / (1 - g))


def test_recorded_frozenlake_occupancy_matches_the_model():
    # Episodes that terminate (holes, goal): without the tail the estimate misses the
    # terminal states.
    env = gym.make("FrozenLake-v1", is_slippery=True, max_episode_steps=10_000)
    mdp, reward, _ = cg.TabularMDP.from_env(env, gamma=0.9)
    pi = cg.plan(mdp, reward)
    demos = cg.collect(env, pi, n_episodes=3000, seed=0)
    assert demos.terminated.all()
    d = cg.occupancy(mdp, pi)
    d_hat = empirical_occupancy(demos, gamma=mdp.gamma)
    assert d[mdp.terminal].sum() > 0.05
    assert np.abs(d_hat.sum(1) - d.sum(1)).sum() < 0.03


def test_bad_inputs():
    mdp = grid(2, 2)
    pi = np.full((4, 5), 0.2)
    d_E = cg.occupancy(mdp, pi)
    other = cg.Demonstrations([0, 1], [0, 0], [0, 2], 9, 5)
    with pytest.raises(ValueError, match=r"disagree: .* \(n_states, n_actions\) = \(9, 5\)"):
        mimic(mdp, other, gamma=0.9)
    demos = cg.Demonstrations([0, 1], [0, 0], [0, 2], 4, 5)
    with pytest.raises(ValueError, match="gamma is required"):
        mimic(mdp, demos)
    cost = np.ones((4, 5))
    with pytest.raises(ValueError, match=r"budget 0.5 is infeasible: no policy .* below 1"):
        mimic(mdp, d_E, cost=cost, budget=0.5)
    with pytest.raises(ValueError, match="cost without a budget"):
        mimic(mdp, d_E, cost=cost)
    with pytest.raises(ValueError, match="must sum to 1"):
        mimic(mdp, 2 * d_E)
    with pytest.raises(ValueError, match=r"expert must have shape \(4, 5\)"):
        mimic(mdp, d_E[:3])


def test_readers_of_demonstrations_hand_computed_and_bad_inputs():
    demos = cg.Demonstrations([0, 1, 1, 0], [1, 0, 1, 1], [0, 3, 4], 3, 2)
    np.testing.assert_array_equal(counts(demos), [[0.0, 2.0], [1.0, 1.0], [0.0, 0.0]])
    policy, visited = empirical_policy(demos)
    np.testing.assert_array_equal(policy, [[0.0, 1.0], [0.5, 0.5], [0.5, 0.5]])
    np.testing.assert_array_equal(visited, [True, True, False])
    for reader in (counts, empirical_policy):
        with pytest.raises(TypeError, match="demos must be a Demonstrations"):
            reader(np.zeros((3, 2)))
    with pytest.raises(TypeError, match="demos must be a Demonstrations"):
        empirical_occupancy(np.zeros((3, 2)), gamma=0.9)
    with pytest.raises(ValueError, match=r"gamma must be in \[0, 1\), got 1.0"):
        empirical_occupancy(demos, gamma=1.0)
    d = np.full((4, 5), 0.05)
    d[0, 0], d[0, 1] = -0.05, 0.15
    with pytest.raises(ValueError, match=r"expert \(an occupancy measure\) must be non-negative"):
        mimic(grid(2, 2), d)
