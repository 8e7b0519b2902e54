"""Agents on the recovered reward: tabular Q-learning and the Stable-Baselines3 recipe."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from centroid_envs import GridWorldEnv
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.monitor import Monitor

import centroid_gym as cg


def _value(mdp: cg.TabularMDP, pi: np.ndarray, reward: np.ndarray) -> float:
    return float(cg.policy_evaluation(mdp, pi, reward) @ mdp.initial)


def test_qlearning_reaches_the_planned_value_on_a_deterministic_grid():
    env = TimeLimit(GridWorldEnv(size=3), max_episode_steps=30)
    mdp, reward, _ = cg.TabularMDP.from_env(env, gamma=0.9)
    agent = cg.QLearning(gamma=0.9, initial_q=1.0).learn(env, 15_000, seed=0)
    V_star = _value(mdp, cg.plan(mdp, reward), reward)
    assert _value(mdp, agent.policy(), reward) == pytest.approx(V_star, abs=1e-9)
    assert agent.n_steps_ == 15_000 and agent.n_episodes_ >= 15_000 // 30
    assert agent.visits_.sum() == 15_000


def test_qlearning_on_centroid_reward_in_the_reversed_grid():
    """Tabular Q-learning on CentroidReward(M', centroid) finds the planned policy's value."""
    source = GridWorldEnv(size=3)
    mdp, reward, _ = cg.TabularMDP.from_env(source, gamma=0.9)
    centroid = cg.exact_centroid(mdp, cg.plan(mdp, reward), model="opt")
    target_env = TimeLimit(GridWorldEnv(size=3, reversed=True), max_episode_steps=30)
    target = cg.TabularMDP.from_env(target_env, gamma=0.9).mdp
    env = cg.CentroidReward(target_env, centroid)
    agent = cg.QLearning(gamma=0.9).learn(env, 20_000, seed=1)  # 0 is optimistic: rewards <= 0
    planned = _value(target, cg.plan(target, centroid), centroid.reward)
    assert _value(target, agent.policy(), centroid.reward) == pytest.approx(planned, abs=1e-9)


class _Bandit(gym.Env):
    """One state, two actions, every step terminates, reward ``N(mean_a, 1)``."""

    observation_space = gym.spaces.Discrete(1)
    action_space = gym.spaces.Discrete(2)

    def __init__(self) -> None:
        self.log: list[tuple[int, float]] = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {}

    def step(self, action):
        r = float(self.np_random.normal([0.0, 1.0][int(action)], 1.0))
        self.log.append((int(action), r))
        return 0, r, True, False, {}


def test_visits_schedule_with_power_one_gives_sample_means():
    env = _Bandit()
    agent = cg.QLearning(gamma=0.5, learning_rate="visits", lr_power=1.0).learn(env, 500, seed=3)
    actions = np.array([a for a, _ in env.log])
    rewards = np.array([r for _, r in env.log])
    for a in (0, 1):
        assert agent.q_[0, a] == pytest.approx(rewards[actions == a].mean(), abs=1e-12)
        assert agent.visits_[0, a] == (actions == a).sum()


def test_constant_and_callable_learning_rates():
    env = _Bandit()
    const = cg.QLearning(gamma=0.0, learning_rate=0.1).learn(env, 50, seed=4)
    # Replay the logged rewards through the constant-rate update.
    q = np.zeros(2)
    for a, r in env.log:
        q[a] += 0.1 * (r - q[a])
    np.testing.assert_allclose(const.q_[0], q, atol=1e-12)
    env2 = _Bandit()
    same = cg.QLearning(gamma=0.0, learning_rate=lambda step: 0.1).learn(env2, 50, seed=4)
    np.testing.assert_array_equal(same.q_, const.q_)


def test_same_seed_same_bytes():
    make = lambda: TimeLimit(GridWorldEnv(size=3, slip=0.2), max_episode_steps=20)  # noqa: E731
    a = cg.QLearning(gamma=0.9).learn(make(), 3_000, seed=7).q_
    b = cg.QLearning(gamma=0.9).learn(make(), 3_000, seed=7).q_
    c = cg.QLearning(gamma=0.9).learn(make(), 3_000, seed=8).q_
    assert a.tobytes() == b.tobytes() and a.tobytes() != c.tobytes()


def test_qlearning_bad_input():
    with pytest.raises(ValueError, match="gamma"):
        cg.QLearning(gamma=1.0)
    with pytest.raises(ValueError, match="learning_rate"):
        cg.QLearning(learning_rate="adam")
    with pytest.raises(ValueError, match="learning_rate"):
        cg.QLearning(learning_rate=1.5)
    with pytest.raises(ValueError, match="epsilon_end"):
        cg.QLearning(epsilon_end=-0.1)
    with pytest.raises(RuntimeError, match="learn"):
        cg.QLearning().policy()
    with pytest.raises(ValueError, match="total_steps"):
        cg.QLearning().learn(GridWorldEnv(size=2), 0, seed=0)
    with pytest.raises(TypeError, match="Discrete action space"):
        cg.QLearning().learn(gym.make("Pendulum-v1"), 10, seed=0)
    with pytest.raises(ValueError, match=r"learning_rate\(0\) must return"):
        cg.QLearning(learning_rate=lambda step: float("nan")).learn(_Bandit(), 10, seed=0)


def test_qlearning_policy_ties_go_to_the_lowest_index():
    agent = cg.QLearning(gamma=0.0, learning_rate=1.0, epsilon_start=0.0, epsilon_end=0.0)
    agent.q_ = np.array([[1.0, 3.0, 3.0], [2.0, 2.0, 2.0]])
    np.testing.assert_array_equal(agent.policy(), [[0, 1, 0], [1, 0, 0]])


class _FakeModel:
    """Just enough of an SB3 model for sb3_policy_table: a fixed action per state."""

    observation_space = gym.spaces.Discrete(3)
    action_space = gym.spaces.Discrete(2, start=1)

    def __init__(self, actions):
        self.actions = np.asarray(actions)

    def predict(self, obs, deterministic=True):
        return self.actions[np.asarray(obs)], None


@pytest.fixture
def one_torch_thread():
    """Small MLPs on shared cores: one torch thread avoids oversubscription."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_sb3_recipe_monitor_inside_logs_the_true_return(one_torch_thread):
    """The documented recipe on a tiny grid: PPO on CentroidReward(Monitor(M')); Monitor
    records the environment's own return; the policy table matches predict()."""
    source = GridWorldEnv(size=2)
    mdp, reward, _ = cg.TabularMDP.from_env(source, gamma=0.9)
    centroid = cg.exact_centroid(mdp, cg.plan(mdp, reward), model="opt")
    target_env = TimeLimit(GridWorldEnv(size=2, reversed=True), max_episode_steps=10)
    target = cg.TabularMDP.from_env(target_env, gamma=0.9).mdp
    monitor = Monitor(target_env)
    env = cg.CentroidReward(monitor, centroid)
    model = cg.train_sb3(
        "ppo", env, total_timesteps=2_048, seed=0, n_steps=256, batch_size=64, n_epochs=4, gamma=0.9
    )
    pi = cg.sb3_policy_table(model, env)
    for s in range(4):
        assert pi[s, int(model.predict(s, deterministic=True)[0])] == 1.0
    probs = cg.sb3_policy_table(model, env, deterministic=False)
    np.testing.assert_allclose(probs.sum(axis=1), 1.0)
    np.testing.assert_array_equal(np.argmax(probs, axis=1), np.argmax(pi, axis=1))
    # The centroid's values are <= 0: score on the scale uniform (0) .. planned (1).
    planned = _value(target, cg.plan(target, centroid), centroid.reward)
    uniform = _value(target, np.full((4, 5), 0.2), centroid.reward)
    assert (_value(target, pi, centroid.reward) - uniform) / (planned - uniform) >= 0.9
    # Monitor (inside) saw the true reward: its returns are sums of the env's 0/1 rewards.
    returns = np.array(monitor.get_episode_rewards())
    assert returns.size > 100 and np.all(returns == np.round(returns))
    obs, _ = env.reset(seed=0)
    true_total = 0.0
    for _ in range(10):
        obs, _, _, trunc, info = env.step(int(np.argmax(pi[obs])))
        true_total += info["original_reward"]
    assert trunc and monitor.get_episode_rewards()[-1] == pytest.approx(true_total)


def test_sb3_helpers_bad_input():
    env = GridWorldEnv(size=2)
    with pytest.raises(ValueError, match="algo"):
        cg.train_sb3("sac9", env, total_timesteps=10, seed=0)
    with pytest.raises(TypeError, match="algo"):
        cg.train_sb3(42, env, total_timesteps=10, seed=0)
    with pytest.raises(ValueError, match="total_timesteps"):
        cg.train_sb3("dqn", env, total_timesteps=0, seed=0)
    # Actions are columns after the space's start; one outside the space is refused
    # (action 0 would otherwise land silently in the last column).
    np.testing.assert_array_equal(cg.sb3_policy_table(_FakeModel([2, 1, 2])), [[0, 1], [1, 0], [0, 1]])
    with pytest.raises(ValueError, match="outside"):
        cg.sb3_policy_table(_FakeModel([2, 0, 1]))
    with pytest.raises(TypeError, match="no stochastic policy"):
        cg.sb3_policy_table(_FakeModel([1, 1, 1]), deterministic=False)
