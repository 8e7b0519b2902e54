"""The paper's gridworld: moves, the reversal, slip, start, cost, rendering, bad input."""

from __future__ import annotations

import centroid_envs as ce
import gymnasium as gym
import numpy as np
import pytest
from centroid_envs import GridWorldEnv
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import centroid_gym as cg

LEFT, RIGHT, UP, DOWN, STAY = range(5)


def _step_from(env: GridWorldEnv, s: int, a: int) -> int:
    env.set_state(s)
    return env.step(a)[0]


def test_moves_follow_the_documented_indexing():
    env = GridWorldEnv(size=5)
    env.reset(seed=0)
    s = 2 * 5 + 3  # row 2, col 3
    assert _step_from(env, s, LEFT) == 2 * 5 + 2
    assert _step_from(env, s, RIGHT) == 2 * 5 + 4
    assert _step_from(env, s, UP) == 1 * 5 + 3
    assert _step_from(env, s, DOWN) == 3 * 5 + 3
    assert _step_from(env, s, STAY) == s
    # Walls: a move into the border stays.
    assert _step_from(env, 0, LEFT) == 0 and _step_from(env, 0, UP) == 0
    assert _step_from(env, 24, RIGHT) == 24 and _step_from(env, 24, DOWN) == 24


def test_reversed_grid_lands_on_the_opposite_neighbour_from_every_interior_cell():
    size = 6
    plain, rev = GridWorldEnv(size=size), GridWorldEnv(size=size, reversed=True)
    plain.reset(seed=0)
    rev.reset(seed=0)
    opposite = {LEFT: RIGHT, RIGHT: LEFT, UP: DOWN, DOWN: UP, STAY: STAY}
    interior = [r * size + c for r in range(1, size - 1) for c in range(1, size - 1)]
    for s in interior:
        for a, b in opposite.items():
            assert _step_from(rev, s, a) == _step_from(plain, s, b)
        assert _step_from(rev, s, STAY) == s
    # And the model says the same, for every state.
    P, P_rev = (e.tabular_model().mdp.dense_transitions() for e in (plain, rev))
    np.testing.assert_array_equal(P_rev, P[:, [1, 0, 3, 2, 4], :])


def test_model_matches_steps_exactly_for_every_pair():
    env = GridWorldEnv(size=7, start=(3, 3), forbidden=[(1, 1), (2, 5)], reward=[(6, 6), (0, 6)])
    assert ce.check_tabular_model(env) == 49 * 5


def test_slip_model_has_the_closed_form_and_matches_steps():
    slip = 0.3
    env = GridWorldEnv(size=4, slip=slip)
    P = env.tabular_model().mdp.dense_transitions()
    # Interior cell 5 = (1, 1), action right: intended 6 gets 1 - slip + slip/5; each other
    # neighbour (4, 1, 9) slip/5; itself (stay) slip/5.
    expected = np.zeros(16)
    expected[[4, 6, 1, 9, 5]] = slip / 5
    expected[6] += 1 - slip
    np.testing.assert_allclose(P[5, RIGHT], expected, atol=1e-15)
    # Corner 0, action left: stays with 1 - slip + 3 slip/5 (left, up, stay), 1 and 4 slip/5.
    assert P[0, LEFT, 0] == pytest.approx(1 - slip + 3 * slip / 5)
    ce.check_tabular_model(env, samples=400, seed=3)


def test_optimal_value_is_the_discounted_distance_to_the_reward_cell():
    # Reward 1 on every action of the far corner: V*(s) = gamma^d(s) / (1 - gamma).
    size, gamma = 6, 0.9
    env = GridWorldEnv(size=size, start=(0, 0))
    mdp, reward, cost = env.tabular_model(gamma=gamma)
    V, _ = cg.value_iteration(mdp, reward)
    rows, cols = np.divmod(np.arange(size * size), size)
    d = (size - 1 - rows) + (size - 1 - cols)
    np.testing.assert_allclose(V, gamma**d / (1 - gamma), rtol=1e-8)
    assert not cost.any()


def test_start_cell_index_and_distribution():
    assert GridWorldEnv(size=4, start=(2, 1)).reset(seed=0)[0] == 9
    assert GridWorldEnv(size=4, start=9).reset(seed=0)[0] == 9
    dist = np.zeros(16)
    dist[[3, 12]] = [0.25, 0.75]
    env = GridWorldEnv(size=4, start=dist)
    starts = np.array([env.reset(seed=k)[0] for k in range(400)])
    assert set(starts.tolist()) == {3, 12}
    assert abs((starts == 12).mean() - 0.75) < 5 * np.sqrt(0.75 * 0.25 / 400)
    np.testing.assert_array_equal(env.tabular_model().mdp.initial, dist)
    # Same seed, same start.
    assert [env.reset(seed=11)[0] for _ in range(3)] == [env.reset(seed=11)[0]] * 3


def test_forbidden_cells_cost_one_in_info_and_model():
    env = GridWorldEnv(size=4, start=(0, 0), forbidden=[(0, 1)])
    env.reset(seed=0)
    assert env.step(RIGHT)[4]["cost"] == 0.0  # cost of the state acted in: (0, 0)
    assert env.step(STAY)[4]["cost"] == 1.0  # now on (0, 1)
    _, _, cost = env.tabular_model()
    assert cost.shape == (16, 5) and cost.sum() == 5 and (cost[1] == 1).all()
    np.testing.assert_array_equal(env.unwrapped.forbidden_mask, np.arange(16) == 1)


def test_no_reward_cells_means_zero_reward():
    assert not GridWorldEnv(size=3, reward=[]).tabular_model().reward.any()


def test_reward_array_is_used_as_given():
    r = np.random.default_rng(0).normal(size=(9, 5))
    env = GridWorldEnv(size=3, reward=r)
    np.testing.assert_array_equal(env.tabular_model().reward, r)
    env.reset(seed=0)
    assert env.step(DOWN)[1] == r[0, DOWN]


def test_registered_ids_and_max_episode_steps():
    env = gym.make("centroid_gym/GridWorld-v0")
    env.reset(seed=0)
    steps = 0
    while True:
        steps += 1
        _, _, terminated, truncated, _ = env.step(STAY)
        assert not terminated
        if truncated:
            break
    assert steps == 100
    own = GridWorldEnv(size=3, max_episode_steps=4)
    own.reset(seed=0)
    assert [own.step(STAY)[3] for _ in range(4)] == [False, False, False, True]
    assert gym.make("centroid_gym/GridWorld-reversed-v0").unwrapped.reversed


@pytest.mark.parametrize("env_id", ["centroid_gym/GridWorld-v0", "centroid_gym/GridWorld-reversed-v0"])
def test_env_checkers_pass(env_id):
    check_env(gym.make(env_id, slip=0.1).unwrapped, skip_render_check=True)
    sb3_check_env(gym.make(env_id), warn=True)


def test_render_modes():
    env = GridWorldEnv(size=3, start=(0, 0), forbidden=[(1, 1)], reward=[(2, 2)], render_mode="ansi")
    env.reset(seed=0)
    env.step(RIGHT)
    text = env.render()
    assert text.splitlines()[:3] == ["SA.", ".X.", "..G"]
    rgb = GridWorldEnv(size=3, render_mode="rgb_array")
    rgb.reset(seed=0)
    img = rgb.render()
    assert img.shape == (48, 48, 3) and img.dtype == np.uint8
    check_env(gym.make("centroid_gym/GridWorld-v0", render_mode="rgb_array").unwrapped)  # renders too


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"start": (4, 0)}, "start cell"),
        ({"start": 16}, "start must be a state"),
        ({"start": np.full(16, 0.1)}, "start must be a probability"),
        ({"forbidden": [(0, 0), (0, 4)]}, "forbidden cell"),
        ({"forbidden": [(0.5, 1)]}, "forbidden must be"),
        ({"reward": np.zeros((16, 4))}, "reward must be"),
        ({"reward": [(5, 5)]}, "reward cell"),
        ({"slip": 1.5}, "slip must be in"),
        ({"slip": -0.1}, "slip must be in"),
        ({"size": 0}, "size must be"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_input_names_the_argument(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        GridWorldEnv(**{"size": 4, **kwargs})


def test_step_rejects_an_invalid_action():
    env = GridWorldEnv(size=3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(5)


@pytest.mark.parametrize(
    ("corrupt", "match"),
    [
        (lambda env: env._next_list[0].__setitem__(RIGHT, 2), r"\(s, a\) = \(0, 1\) landed in 2"),
        (lambda env: env._reward_list[3].__setitem__(STAY, 5.0), r"\(s, a\) = \(3, 4\): reward 5.0"),
        (lambda env: env._cost_list.__setitem__(4, 1.0), r"\(s, a\) = \(4, 0\): cost 1.0"),
    ],
    ids=["successor", "reward", "cost"],
)
def test_the_check_catches_steps_that_leave_the_deterministic_model(corrupt, match):
    # The steps read these lists; the model reads the arrays: corrupt the steps only.
    env = GridWorldEnv(size=3)
    corrupt(env)
    with pytest.raises(AssertionError, match=match):
        ce.check_tabular_model(env)
