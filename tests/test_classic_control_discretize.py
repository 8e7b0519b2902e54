"""DiscretizeObservation: the bin arithmetic, round trips, edge bins, bad inputs, the
checkers, and the tabular tools running on it unchanged."""

from __future__ import annotations

import centroid_envs as ce
import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import centroid_gym as cg


def mountain_car(**kwargs):
    return ce.DiscretizeObservation(gym.make("MountainCar-v0"), **kwargs)


def test_uniform_bins_by_hand_with_the_inner_edge_going_up_and_outside_values_clipped():
    env = mountain_car(bins=(2, 3))  # position [-1.2, 0.6], velocity [-0.07, 0.07]
    np.testing.assert_allclose(env.edges[0], [-1.2, -0.3, 0.6])
    np.testing.assert_allclose(env.edges[1], [-0.07, -0.07 / 3, 0.07 / 3, 0.07], atol=1e-9)
    assert env.observation_space == spaces.Discrete(6) and env.shape == (2, 3)
    # (position bin, velocity bin) -> row-major 3 * i + j
    assert env.index([-0.31, 0.0]) == 0 * 3 + 1
    assert env.index([-0.3, 0.05]) == 1 * 3 + 2  # on an inner edge: the upper bin
    assert env.index([-50.0, -1.0]) == 0  # below every bound: the first bin of each dimension
    assert env.index([50.0, 1.0]) == 5  # above: the last
    batch = env.index(np.array([[-0.31, 0.0], [50.0, 1.0]]))
    assert batch.dtype == np.int64 and batch.tolist() == [1, 5]


def test_index_of_every_centre_is_its_state_and_centres_agree():
    env = mountain_car(bins=(4, 5))
    centres = env.bin_centres()
    assert centres.shape == (20, 2)
    np.testing.assert_array_equal(env.index(centres), np.arange(20))
    for s in (0, 7, 19):
        np.testing.assert_allclose(env.centre(s), centres[s])
    # centres are the midpoints of the edges: the first is low + half a bin
    np.testing.assert_allclose(centres[0], [-1.2 + 1.8 / 8, -0.07 + 0.14 / 10])
    with pytest.raises(ValueError, match="state must be a cell in"):
        env.centre(20)


def test_quantile_edges_put_equally_many_observations_in_each_bin():
    obs = np.random.default_rng(0).normal(size=(1000, 2)) * [1.0, 5.0]
    edges = ce.quantile_edges(obs, 4)
    assert [e.size for e in edges] == [5, 5]
    env = ce.DiscretizeObservation(gym.make("CartPole-v1"), edges=[*edges, *edges])
    per_dim0 = np.bincount(env.index(np.hstack([obs, obs])) // (4 * 4 * 4), minlength=4)
    assert per_dim0.tolist() == [250, 250, 250, 250]
    # a constant dimension gets one bin instead of repeated edges
    const = np.column_stack([obs[:, 0], np.full(1000, 3.0)])
    assert ce.quantile_edges(const, 4)[1].size == 2


def test_unbounded_dimensions_need_bounds_and_a_nan_bound_takes_the_space_one():
    cartpole = gym.make("CartPole-v1")  # velocities are unbounded
    with pytest.raises(ValueError, match=r"dimension 1 .*unbounded.*pass low="):
        ce.DiscretizeObservation(cartpole, bins=3)
    env = ce.DiscretizeObservation(
        cartpole, bins=3, low=[np.nan, -2.0, np.nan, -3.0], high=[np.nan, 2.0, np.nan, 3.0]
    )
    assert env.edges[0][0] == pytest.approx(-4.8) and env.edges[1][-1] == 2.0
    assert env.n_states == 81


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"bins": 0}, ValueError, "bins must be >= 1 in every dimension, got 0 in dimension 0"),
        ({"bins": (3, 0)}, ValueError, "got 0 in dimension 1"),
        ({"bins": (3, 3, 3)}, TypeError, "bins must be an int or 2 ints"),
        ({"low": [0.0, 0.0], "high": [0.0, 1.0]}, ValueError, "low must be < high"),
        ({"edges": [[0.0, 1.0], [1.0, 0.5]]}, ValueError, r"edges\[1\] must hold"),
        ({"edges": [[0.0, 1.0]]}, TypeError, "edges must be a sequence of 2 arrays"),
    ],
)
def test_bad_options_are_refused_naming_the_argument(kwargs, error, match):
    with pytest.raises(error, match=match):
        mountain_car(**kwargs)


def test_nan_observations_and_non_box_spaces_are_refused():
    env = mountain_car(bins=3)
    with pytest.raises(ValueError, match="NaN in dimension 1 of row 1"):
        env.index([[0.0, 0.0], [0.0, np.nan]])
    with pytest.raises(ValueError, match=r"shape \(2,\) or \(n, 2\)"):
        env.index([0.0, 0.0, 0.0])
    with pytest.raises(TypeError, match="1-D Box observation space"):
        ce.DiscretizeObservation(gym.make("FrozenLake-v1"), bins=3)

    class NaNEnv(gym.Env):
        observation_space = spaces.Box(-1.0, 1.0, shape=(1,))
        action_space = spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            return np.array([np.nan], dtype=np.float32), {}

    with pytest.raises(ValueError, match="must not hold NaN"):
        ce.DiscretizeObservation(NaNEnv(), bins=2).reset()


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_checkers_pass_and_the_raw_observation_is_kept():
    env = mountain_car(bins=(6, 5), terminal_state=True)
    check_env(env, skip_render_check=True)
    sb3_check_env(mountain_car(bins=4), warn=True)
    state, info = env.reset(seed=3)
    assert state == env.index(info["raw_observation"])


def test_terminating_steps_enter_the_terminal_state_and_the_tabular_tools_run_unchanged():
    # A tabular expert on the discretised car: the controller at each cell's centre.
    env = ce.DiscretizeObservation(
        gym.make("centroid_gym/MountainCar-source-v0"), bins=(12, 12), terminal_state=True
    )
    S = env.n_states
    assert env.terminal_index == S - 1 == 144
    pi = np.zeros((S, 3))
    pi[np.arange(S - 1), ce.mountain_car_controller(env.bin_centres())] = 1.0
    pi[S - 1] = 1.0 / 3
    demos = cg.collect(env, pi, n_episodes=3, seed=0)
    assert demos.terminated.all() and (demos.final_states == env.terminal_index).all()
    assert env.terminal_index not in demos.states  # no action is taken in the terminal state
    model = cg.estimate_model(demos, gamma=0.99)  # no state is entered both ways
    assert model.mdp.terminal[env.terminal_index] and model.mdp.terminal.sum() == 1

    centroid = cg.estimate_centroid(demos, model="mce")
    wrapped = cg.CentroidReward(env, centroid)
    s, _ = wrapped.reset(seed=5)
    for a in (0, 2, 2, 1):
        s_next, r, *_ = wrapped.step(a)
        assert r == centroid.reward[s, a]
        s = s_next
    agent = cg.QLearning(gamma=0.99).learn(wrapped, 300, seed=0)
    assert agent.q_.shape == (S, 3) and agent.visits_.sum() == 300
    # the same table read at the raw observation
    fn = env.reward_fn(centroid)
    raw = env.bin_centres()[[3, 40]]
    np.testing.assert_array_equal(fn(raw, np.array([0, 2])), centroid.reward[[3, 40], [0, 2]])
