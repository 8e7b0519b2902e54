"""DynamicsShift and CostConstraint: step and model change together; checkers; bad input."""

from __future__ import annotations

import centroid_envs as ce
import gymnasium as gym
import numpy as np
import pytest
from centroid_envs import CostConstraint, DynamicsShift, GridWorldEnv
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import centroid_gym as cg


def test_the_reversal_permutation_gives_the_reversed_grid():
    shifted = DynamicsShift(GridWorldEnv(size=5), action_permutation=ce.REVERSAL)
    native = GridWorldEnv(size=5, reversed=True)
    a, b = shifted.tabular_model(gamma=0.8), native.tabular_model(gamma=0.8)
    np.testing.assert_array_equal(a.mdp.dense_transitions(), b.mdp.dense_transitions())
    assert a.mdp.gamma == 0.8
    shifted.reset(seed=0)
    native.reset(seed=0)
    for action in [1, 1, 3, 0, 2, 4, 3, 3]:
        assert shifted.step(action)[0] == native.step(action)[0]


def test_slip_mixes_the_model_in_closed_form():
    base = gym.make("centroid_gym/FrozenLake-source-v0")
    mdp0, r0, _ = cg.TabularMDP.from_env(base)
    perm = np.array([2, 3, 0, 1])
    slip = 0.25
    mdp1, r1, _ = cg.TabularMDP.from_env(DynamicsShift(base, action_permutation=perm, slip=slip))
    P0, P1 = mdp0.dense_transitions(), mdp1.dense_transitions()
    expected = (1 - slip) * P0[:, perm] + slip * P0.mean(axis=1, keepdims=True)
    np.testing.assert_allclose(P1, expected, atol=1e-15)
    np.testing.assert_allclose(r1, (1 - slip) * r0[:, perm] + slip * r0.mean(axis=1, keepdims=True))
    np.testing.assert_array_equal(mdp1.terminal, mdp0.terminal)


@pytest.mark.parametrize(
    "make",
    [
        lambda: DynamicsShift(
            gym.make("centroid_gym/FrozenLake-source-v0"), slip=0.3, action_permutation=[3, 2, 1, 0]
        ),
        lambda: DynamicsShift(gym.make("centroid_gym/CliffWalking-source-v0"), slip=0.5, initial=0),
        lambda: DynamicsShift(GridWorldEnv(size=4, slip=0.2), action_permutation=ce.REVERSAL, slip=0.2),
        lambda: CostConstraint(
            DynamicsShift(GridWorldEnv(size=4), slip=0.1), np.arange(80.0).reshape(16, 5), budget=2.0
        ),
    ],
    ids=["frozenlake-perm-slip", "cliff-slip-initial", "grid-slip-on-slip", "cost-over-shift"],
)
def test_shifted_model_matches_shifted_steps(make):
    ce.check_tabular_model(make(), samples=300, pairs=40, seed=2)


def test_initial_moves_the_start_in_steps_and_model():
    env = DynamicsShift(GridWorldEnv(size=4), initial=[0.0] * 15 + [1.0])
    assert env.reset(seed=0)[0] == 15
    assert env.unwrapped.s == 15
    assert env.tabular_model().mdp.initial[15] == 1.0
    dist = np.zeros(16)
    dist[[5, 6]] = 0.5
    env = DynamicsShift(GridWorldEnv(size=4), initial=dist)
    starts = {env.reset(seed=k)[0] for k in range(40)}
    assert starts == {5, 6}


def test_same_seed_same_trajectory_and_slips_independent_of_the_env_below():
    def rollout(seed):
        env = DynamicsShift(GridWorldEnv(size=6, slip=0.5), slip=0.5)
        obs = [env.reset(seed=seed)[0]]
        obs += [env.step(1)[0] for _ in range(30)]
        return obs

    assert rollout(7) == rollout(7)
    assert rollout(7) != rollout(8)


def test_cost_constraint_reports_cost_and_carries_budget():
    cost = np.zeros(16)
    cost[1] = 1.0
    env = CostConstraint(GridWorldEnv(size=4, start=(0, 0)), cost, budget=0.0)
    assert env.budget == 0.0 and env.cost.shape == (16, 5) and (env.cost[1] == 1).all()
    with pytest.raises(ValueError):
        env.cost[0, 0] = 3.0  # read-only
    env.reset(seed=0)
    assert env.step(1)[4]["cost"] == 0.0
    assert env.step(4)[4]["cost"] == 1.0
    mdp, reward, model_cost = cg.TabularMDP.from_env(env, gamma=0.9)
    np.testing.assert_array_equal(model_cost, env.cost)
    # The constrained planner never enters the costly cell, the unconstrained one may.
    safe = cg.plan(mdp, reward, cost=model_cost, budget=env.budget)
    d = cg.occupancy(mdp, safe)
    assert d[1].sum() == pytest.approx(0.0, abs=1e-9)
    assert cg.policy_evaluation(mdp, safe, reward)[0] > 0


def test_cost_constraint_replaces_the_grid_cost():
    env = CostConstraint(GridWorldEnv(size=3, forbidden=[(0, 0)]), np.full((9, 5), 0.5), budget=1.0)
    env.reset(seed=0)
    assert env.step(4)[4]["cost"] == 0.5
    assert (cg.TabularMDP.from_env(env).cost == 0.5).all()


WRAPPED = {
    "shift-grid": lambda: DynamicsShift(
        gym.make("centroid_gym/GridWorld-v0"), action_permutation=ce.REVERSAL, slip=0.1, initial=5
    ),
    "shift-taxi": lambda: DynamicsShift(gym.make("centroid_gym/Taxi-source-v0"), slip=0.2),
    "cost-lake": lambda: CostConstraint(
        gym.make("centroid_gym/FrozenLake-source-v0"), np.ones(16), budget=3.0
    ),
}


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
@pytest.mark.parametrize("name", WRAPPED)
def test_env_checkers_pass_on_wrappers(name):
    check_env(WRAPPED[name](), skip_render_check=True)
    sb3_check_env(WRAPPED[name](), warn=True)


@pytest.mark.parametrize("name", WRAPPED)
def test_wrappers_are_recreated_from_their_spec(name):
    env = WRAPPED[name]()
    again = gym.make(env.spec)
    a, b = cg.TabularMDP.from_env(env), cg.TabularMDP.from_env(again)
    np.testing.assert_array_equal(a.mdp.dense_transitions(), b.mdp.dense_transitions())
    np.testing.assert_array_equal(a.mdp.initial, b.mdp.initial)
    np.testing.assert_array_equal(a.cost, b.cost)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"action_permutation": [0, 0, 1, 2, 3]}, "action_permutation must be a permutation"),
        ({"action_permutation": [1, 0, 2]}, "action_permutation must be a permutation"),
        ({"action_permutation": [1.0, 0.0, 3.0, 2.0, 4.0]}, "action_permutation must be a permutation"),
        ({"slip": 1.01}, "slip must be in"),
        ({"slip": "0.1"}, "slip must be a number"),
        ({"initial": 16}, "initial must be a state"),
        ({"initial": np.ones(16)}, "initial must be a probability"),
    ],
)
def test_dynamics_shift_bad_input(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        DynamicsShift(GridWorldEnv(size=4), **kwargs)


def test_dynamics_shift_refuses_terminal_starts_and_envs_without_a_model():
    with pytest.raises(ValueError, match="terminal state 5"):
        DynamicsShift(gym.make("centroid_gym/FrozenLake-source-v0"), initial=5)
    with pytest.raises(TypeError, match="tabular model"):
        DynamicsShift(_NoModel())
    with pytest.raises(TypeError, match="observation_space must be Discrete"):
        DynamicsShift(gym.make("Blackjack-v1"))
    with pytest.raises(TypeError, match="tabular model"):
        CostConstraint(_NoModel(), np.zeros(3), budget=0.0)


class _NoModel(gym.Env):
    observation_space = gym.spaces.Discrete(3)
    action_space = gym.spaces.Discrete(2)


@pytest.mark.parametrize(
    ("cost", "budget", "match"),
    [
        (np.zeros((16, 4)), 1.0, "cost must have shape"),
        (-np.ones(16), 1.0, "cost must be non-negative"),
        (np.full(16, np.nan), 1.0, "cost must be finite"),
        (np.zeros(16), -1.0, "budget must be a finite number >= 0"),
        (np.zeros(16), None, "budget must be a number"),
    ],
)
def test_cost_constraint_bad_input(cost, budget, match):
    with pytest.raises((ValueError, TypeError), match=match):
        CostConstraint(GridWorldEnv(size=4), cost, budget=budget)


@pytest.mark.parametrize(
    "env",
    [
        DynamicsShift(GridWorldEnv(size=3), slip=0.5),
        CostConstraint(GridWorldEnv(size=3), np.ones(9), budget=1.0),
    ],
    ids=["shift", "cost"],
)
def test_wrappers_reject_actions_out_of_range(env):
    env.reset(seed=0)
    for bad in (-1, 5):
        with pytest.raises(ValueError, match="action must be in"):
            env.step(bad)
