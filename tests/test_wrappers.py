"""CentroidReward: the reward of the state the action was taken in, the original reward
kept, the termination convention, the environment checkers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import centroid_gym as cg


def _table(S: int = 16, A: int = 4, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(S, A))


def test_reward_is_table_of_previous_state_step_by_step():
    table = _table()
    wrapped = cg.CentroidReward(gym.make("FrozenLake-v1", is_slippery=True), table)
    raw = gym.make("FrozenLake-v1", is_slippery=True)
    rng = np.random.default_rng(1)
    obs_w, _ = wrapped.reset(seed=3)
    obs_r, _ = raw.reset(seed=3)
    n_terminated = 0
    for _ in range(400):
        a = int(rng.integers(4))
        s = int(obs_w)
        assert wrapped.state == s
        obs_w, r_w, term_w, trunc_w, info = wrapped.step(a)
        obs_r, r_r, term_r, trunc_r, _ = raw.step(a)
        assert (obs_w, term_w, trunc_w) == (obs_r, term_r, trunc_r)
        assert r_w == table[s, a] and isinstance(r_w, float)
        assert info["original_reward"] == r_r
        if term_w or trunc_w:
            n_terminated += term_w
            obs_w, _ = wrapped.reset()
            obs_r, _ = raw.reset()
    assert n_terminated > 5  # the terminating steps were exercised


def test_discounted_return_equals_policy_value_under_termination_convention():
    """On deterministic FrozenLake the planned policy's discounted return under the
    wrapper equals ``V^pi(s0; reward)`` of the model, whose terminal states earn 0."""
    env = gym.make("FrozenLake-v1", is_slippery=False)
    mdp, true_reward, _ = cg.TabularMDP.from_env(env, gamma=0.9)
    pi = cg.plan(mdp, true_reward)
    table = _table(seed=2)
    wrapped = cg.CentroidReward(env, table)
    obs, _ = wrapped.reset(seed=0)
    ret, disc, done, steps = 0.0, 1.0, False, 0
    while not done:
        obs, r, term, trunc, info = wrapped.step(int(np.argmax(pi[int(obs)])))
        ret += disc * r
        disc *= mdp.gamma
        done = term or trunc
        steps += 1
    assert term and info["original_reward"] == 1.0 and steps == 6
    V = cg.policy_evaluation(mdp, pi, table)
    assert ret == pytest.approx(V @ mdp.initial, abs=1e-12)


def test_accepts_centroid_and_passes_both_checkers():
    env = gym.make("FrozenLake-v1")
    mdp, reward, _ = cg.TabularMDP.from_env(env, gamma=0.95)
    centroid = cg.exact_centroid(mdp, cg.plan(mdp, reward), model="birl")
    wrapped = cg.CentroidReward(env, centroid)
    np.testing.assert_array_equal(wrapped.reward_table, centroid.reward)
    gym_check_env(wrapped.unwrapped)
    with pytest.warns(UserWarning, match="different from the unwrapped"):
        gym_check_env(wrapped)
    sb3_check_env(wrapped)
    # The spec records the wrapper, so the environment can be re-created from it.
    remade = gym.make(wrapped.spec)
    assert isinstance(remade, cg.CentroidReward)
    np.testing.assert_array_equal(remade.reward_table, centroid.reward)


def test_state_fn_for_non_discrete_observations():
    base = gym.make("FrozenLake-v1", is_slippery=False)
    onehot = gym.wrappers.TransformObservation(
        base, lambda s: np.eye(16, dtype=np.float32)[s], gym.spaces.Box(0.0, 1.0, (16,), np.float32)
    )
    table = _table(seed=3)
    wrapped = cg.CentroidReward(onehot, table, state_fn=lambda env, obs: int(np.argmax(obs)))
    wrapped.reset(seed=0)
    _, r, *_ = wrapped.step(2)  # right, from state 0 to state 1
    assert r == table[0, 2] and wrapped.state == 1
    _, r, *_ = wrapped.step(1)  # down, from state 1 to state 5 (a hole)
    assert r == table[1, 1]


def test_discrete_action_start_offset():
    class Shifted(gym.Env):
        observation_space = gym.spaces.Discrete(2, start=10)
        action_space = gym.spaces.Discrete(2, start=5)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self._s = 10
            return self._s, {}

        def step(self, action):
            self._s = 10 + (int(action) - 5)
            return self._s, 7.0, False, False, {}

    table = np.array([[1.0, 2.0], [3.0, 4.0]])
    w = cg.CentroidReward(Shifted(), table)
    w.reset()
    assert w.step(6)[1] == 2.0  # state 10 -> index 0, action 6 -> column 1; now in 11
    assert w.step(5)[1] == 3.0


def test_bad_input():
    env = gym.make("FrozenLake-v1")
    with pytest.raises(ValueError, match=r"shape.*\(16, 4\)"):
        cg.CentroidReward(env, np.zeros((16, 3)))
    with pytest.raises(ValueError, match=r"shape.*\(16, 4\)"):
        cg.CentroidReward(env, np.zeros(64))
    bad = np.zeros((16, 4))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="reward must be finite"):
        cg.CentroidReward(env, bad)
    with pytest.raises(TypeError, match="reward"):
        cg.CentroidReward(env, "zeros")
    with pytest.raises(TypeError, match="Discrete action space"):
        cg.CentroidReward(gym.make("Pendulum-v1"), np.zeros((2, 2)))
    with pytest.raises(TypeError, match="state_fn"):
        cg.CentroidReward(gym.make("CartPole-v1"), np.zeros((2, 2)))
    with pytest.raises(RuntimeError, match="before reset"):
        cg.CentroidReward(env, np.zeros((16, 4))).step(0)
    w = cg.CentroidReward(gym.make("FrozenLake-v1"), np.zeros((16, 4)))
    w.reset(seed=0)
    for bad in (-1, 4):  # -1 would otherwise index the last column silently
        with pytest.raises(ValueError, match=r"action must lie in .*\[0, 4\)"):
            w.step(bad)
    with pytest.raises(TypeError, match="action must be an integer"):
        w.step(1.7)  # int() would silently take action 1


def test_callers_array_is_neither_frozen_nor_shared():
    table = _table()
    w = cg.CentroidReward(gym.make("FrozenLake-v1"), table)
    assert table.flags.writeable and not w.reward_table.flags.writeable
    table[0, 0] = 99.0  # a later write by the caller does not change the wrapper's reward
    assert w.reward_table[0, 0] != 99.0
