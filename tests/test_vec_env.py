"""The VecEnv reward wrappers give, step for step, the rewards of the per-env wrappers, and
``evaluate_returns`` runs on a VecEnv as SB3's ``evaluate_policy`` does."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import centroid_gym as cg
from centroid_gym.vec_env import VecCentroidReward, VecLearnedCentroidReward

N_ENVS, SEED, STEPS = 3, 5, 400


def slippery_lake(max_steps: int = 12) -> gym.Env:
    # Slippery, with terminations (holes, goal) and truncations (the short time limit).
    return gym.make("FrozenLake-v1", is_slippery=True, max_episode_steps=max_steps)


def short_cartpole() -> gym.Env:
    return gym.make("CartPole-v1", max_episode_steps=15)


def replay_per_env(make_wrapped, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, list, list]:
    """Step ``N_ENVS`` per-env wrappers by hand with DummyVecEnv's seeding and automatic
    resets: rewards ``(T, n)``, true rewards ``(T, n)``, per env the Monitor's and the
    centroid's episode records."""
    envs = [make_wrapped() for _ in range(N_ENVS)]
    for i, env in enumerate(envs):
        env.reset(seed=SEED + i)
    rewards, original = np.zeros(actions.shape), np.zeros(actions.shape)
    monitor_eps: list = [[] for _ in envs]
    centroid_eps: list = [[] for _ in envs]
    running = [[0.0, 0] for _ in envs]
    for t, row in enumerate(actions):
        for i, env in enumerate(envs):
            _, r, terminated, truncated, info = env.step(int(row[i]))
            rewards[t, i], original[t, i] = r, info["original_reward"]
            running[i][0] += r
            running[i][1] += 1
            if terminated or truncated:
                monitor_eps[i].append(info["episode"]["r"])
                centroid_eps[i].append({"r": running[i][0], "l": running[i][1]})
                # CentroidReward reports it too (LearnedCentroidReward does not).
                assert info.get("centroid_episode", centroid_eps[i][-1]) == centroid_eps[i][-1]
                running[i] = [0.0, 0]
                env.reset()
    return rewards, original, monitor_eps, centroid_eps


def replay_vec(venv, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, list, list]:
    venv.seed(SEED)
    venv.reset()
    rewards, original = np.zeros(actions.shape), np.zeros(actions.shape)
    monitor_eps: list = [[] for _ in range(N_ENVS)]
    centroid_eps: list = [[] for _ in range(N_ENVS)]
    for t, row in enumerate(actions):
        _, r, dones, infos = venv.step(row)
        assert r.dtype == np.float64 and r.shape == (N_ENVS,)
        rewards[t] = r
        original[t] = [info["original_reward"] for info in infos]
        for i in np.flatnonzero(dones):
            monitor_eps[i].append(infos[i]["episode"]["r"])
            centroid_eps[i].append(infos[i]["centroid_episode"])
    return rewards, original, monitor_eps, centroid_eps


def test_vec_centroid_reward_matches_the_per_env_wrapper():
    reward = np.random.default_rng(0).normal(size=(16, 4))
    actions = np.random.default_rng(1).integers(4, size=(STEPS, N_ENVS))
    expected = replay_per_env(lambda: cg.CentroidReward(Monitor(slippery_lake()), reward), actions)
    # make_vec_env puts the Monitor inside each copy; the wrapper goes around the VecEnv.
    venv = VecCentroidReward(make_vec_env(slippery_lake, n_envs=N_ENVS), reward)
    got = replay_vec(venv, actions)
    np.testing.assert_array_equal(got[0], expected[0])  # the same table entries, bit for bit
    np.testing.assert_array_equal(got[1], expected[1])
    assert got[2] == expected[2] and got[3] == expected[3]
    assert sum(map(len, got[3])) > 20  # many episodes ended, through both terminations and truncations
    assert not venv.reward_table.flags.writeable and reward.flags.writeable  # a read-only copy


def test_vec_centroid_reward_takes_a_centroid_and_refuses_bad_input():
    env = gym.make("FrozenLake-v1", is_slippery=False)
    mdp, true_reward, _ = cg.TabularMDP.from_env(env, gamma=0.9)
    centroid = cg.exact_centroid(mdp, cg.expert_policy(mdp, true_reward, model="opt"), model="opt")
    lake = DummyVecEnv([lambda: gym.make("FrozenLake-v1", is_slippery=False)] * 2)
    venv = VecCentroidReward(lake, centroid)
    np.testing.assert_array_equal(venv.reward_table, centroid.reward)
    with pytest.raises(RuntimeError, match="before reset"):
        venv.step(np.array([0, 1]))
    venv.reset()
    with pytest.raises(TypeError, match="integers"):
        venv.step(np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match=r"\[0, 4\)"):
        venv.step(np.array([0, 4]))
    with pytest.raises(TypeError, match="VecEnv"):
        VecCentroidReward(env, centroid)
    with pytest.raises(ValueError, match=r"\(16, 4\)"):
        VecCentroidReward(DummyVecEnv([lambda: env]), np.zeros((16, 3)))
    with pytest.raises(TypeError, match="VecLearnedCentroidReward"):
        VecCentroidReward(DummyVecEnv([short_cartpole]), np.zeros((2, 2)))


def cart_reward(obs: np.ndarray, action: np.ndarray) -> np.ndarray:
    """A batched reward of (obs, action), as a LearnedCentroid's reward is."""
    return np.tanh(obs @ np.array([0.3, -0.2, 1.1, 0.4])) - 0.25 * action


def test_vec_learned_centroid_reward_matches_the_per_env_wrapper():
    actions = np.random.default_rng(2).integers(2, size=(STEPS, N_ENVS))
    expected = replay_per_env(
        lambda: cg.LearnedCentroidReward(Monitor(short_cartpole()), cart_reward, termination_reward=-3.0),
        actions,
    )
    venv = VecLearnedCentroidReward(make_vec_env(short_cartpole, n_envs=N_ENVS), cart_reward,
                                    termination_reward=-3.0)
    got = replay_vec(venv, actions)
    # One batched call against one call per row: the same numpy operations, up to rounding.
    np.testing.assert_allclose(got[0], expected[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(got[1], expected[1])
    assert got[2] == expected[2]
    for got_eps, want_eps in zip(got[3], expected[3], strict=True):
        assert [e["l"] for e in got_eps] == [e["l"] for e in want_eps]
        np.testing.assert_allclose([e["r"] for e in got_eps], [e["r"] for e in want_eps], rtol=1e-12)
    # -3 on terminations only: episodes cut by the 15-step limit are not penalised.
    assert np.any(got[0] < -2.0) and np.any(np.isclose(got[1], 1.0))
    lengths = [ep["l"] for eps in got[3] for ep in eps]
    assert 15 in lengths and min(lengths) < 15


def test_vec_learned_centroid_reward_of_a_fitted_classifier():
    rng = np.random.default_rng(3)
    obs = rng.normal(size=(300, 4))
    learned = cg.LearnedCentroid(hidden=(8,), max_epochs=5, seed=0).fit(obs, (obs[:, 2] > 0).astype(np.int64))
    actions = rng.integers(2, size=(60, N_ENVS))
    expected = replay_per_env(lambda: cg.LearnedCentroidReward(Monitor(short_cartpole()), learned), actions)
    got = replay_vec(VecLearnedCentroidReward(make_vec_env(short_cartpole, n_envs=N_ENVS), learned), actions)
    # A float32 network on a batch of 3 and on a batch of 1: equal up to the GEMM's rounding.
    np.testing.assert_allclose(got[0], expected[0], rtol=1e-5, atol=1e-6)
    with pytest.raises(TypeError, match="callable"):
        VecLearnedCentroidReward(make_vec_env(short_cartpole, n_envs=1), "reward")


class BatchScripted:
    """SB3's predict on a batch: each env follows down, down, right, right, down, right."""

    plan = (1, 1, 2, 2, 1, 2)

    def __init__(self, n: int) -> None:
        self.t = np.zeros(n, dtype=np.int64)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        if episode_start is not None:
            self.t[np.asarray(episode_start, dtype=bool)] = 0
        a = np.array([self.plan[t % 6] for t in self.t])
        self.t += 1
        return a, state


def test_evaluate_returns_on_a_vec_env_gives_both_returns():
    reward = np.arange(64, dtype=np.float64).reshape(16, 4) / 100.0
    path = [(0, 1), (4, 1), (8, 2), (9, 2), (10, 1), (14, 2)]
    expected = sum(reward[s, a] for s, a in path)
    lake = lambda: gym.make("FrozenLake-v1", is_slippery=False)  # noqa: E731
    for venv in (
        VecCentroidReward(make_vec_env(lake, n_envs=2), reward),
        DummyVecEnv([lambda: cg.CentroidReward(lake(), reward)] * 2),  # per-env wrappers inside
    ):
        out = cg.evaluate_returns(BatchScripted(2), venv, n_episodes=3, seed=0)
        np.testing.assert_allclose(out.centroid, [expected] * 3)
        np.testing.assert_array_equal(out.original, [1.0] * 3)
        np.testing.assert_array_equal(out.lengths, [6] * 3)
    with pytest.raises(ValueError, match="original_reward"):
        cg.evaluate_returns(BatchScripted(2), make_vec_env(lake, n_envs=2), n_episodes=2)
    with pytest.raises(ValueError, match="max_steps"):
        stay = BatchScripted(2)
        stay.plan = (0,) * 6  # left into the wall forever: no time limit on this env
        cg.evaluate_returns(stay, VecCentroidReward(make_vec_env(lake, n_envs=2), reward), n_episodes=2,
                            max_steps=50)


class Greedy:
    """A deterministic table policy with SB3's predict (what sb3_policy_table reads back)."""

    def __init__(self, actions: np.ndarray) -> None:
        self.actions = actions

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.actions[np.asarray(obs)], state


def test_evaluate_returns_on_a_vec_env_agrees_with_sb3_evaluate_policy():
    from stable_baselines3.common.evaluation import evaluate_policy

    reward = np.random.default_rng(4).normal(size=(16, 4))
    venv = VecCentroidReward(make_vec_env(lambda: slippery_lake(30), n_envs=3), reward)
    model = Greedy(np.random.default_rng(5).integers(4, size=16))
    out = cg.evaluate_returns(model, venv, n_episodes=7, seed=11)
    venv.seed(11)
    true, lengths = evaluate_policy(model, venv, n_eval_episodes=7, return_episode_rewards=True)
    # The same episodes, in the same order: the Monitor inside reports the true return.
    np.testing.assert_array_equal(out.original, true)
    np.testing.assert_array_equal(out.lengths, lengths)
    assert len(out.centroid) == 7 and len(set(out.lengths.tolist())) > 1
