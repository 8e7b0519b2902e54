"""What Gymnasium and Stable-Baselines3 users expect: SB3's options reach SB3, both returns
are visible, wrappers pickle and serialise their spec, ids work after ``import centroid_gym``."""

from __future__ import annotations

import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import centroid_gym as cg

# FrozenLake without slipping: from 0, action 2 (right) goes to 1, action 1 (down) to 4.
REWARD = np.arange(64, dtype=np.float64).reshape(16, 4) / 100.0


def frozen_lake() -> gym.Env:
    return gym.make("FrozenLake-v1", is_slippery=False)


class Scripted:
    """A 'model' with SB3's predict: down, down, right, right, down, right (reaches the goal)."""

    def __init__(self) -> None:
        self.plan = [1, 1, 2, 2, 1, 2]
        self.t = 0

    def predict(self, obs, deterministic=True):
        a = self.plan[self.t % len(self.plan)]
        self.t += 1
        return np.array(a), None


def test_centroid_episode_return_is_in_info_beside_monitor():
    from stable_baselines3.common.monitor import Monitor

    env = cg.CentroidReward(Monitor(frozen_lake()), REWARD)
    env.reset(seed=0)
    states, total = [0], 0.0
    for a in [1, 1, 2, 2, 1, 2]:
        obs, r, terminated, _, info = env.step(a)
        assert r == REWARD[states[-1], a]
        total += r
        states.append(obs)
    assert terminated and obs == 15
    assert info["centroid_episode"] == {"r": total, "l": 6}
    assert info["episode"]["r"] == 1.0 and info["episode"]["l"] == 6  # Monitor: the true return
    # A reset starts a new sum.
    env.reset()
    *_, info = env.step(0)
    assert "centroid_episode" not in info


def test_evaluate_returns_gives_both_returns():
    env = cg.CentroidReward(frozen_lake(), REWARD)
    out = cg.evaluate_returns(Scripted(), env, n_episodes=2, seed=0)
    path = [(0, 1), (4, 1), (8, 2), (9, 2), (10, 1), (14, 2)]
    expected = sum(REWARD[s, a] for s, a in path)
    np.testing.assert_allclose(out.centroid, [expected, expected])
    np.testing.assert_array_equal(out.original, [1.0, 1.0])
    np.testing.assert_array_equal(out.lengths, [6, 6])
    with pytest.raises(ValueError, match="original_reward"):
        cg.evaluate_returns(Scripted(), frozen_lake(), n_episodes=1)


def test_train_sb3_forwards_sb3_options_and_restores_torch_threads():
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    seen = {}

    class Spy(DQN):
        def learn(self, **kwargs):
            seen.update(kwargs, threads=torch.get_num_threads())
            return super().learn(**kwargs)

    class Count(BaseCallback):
        steps = 0

        def _on_step(self) -> bool:
            Count.steps += 1
            return True

    before = torch.get_num_threads()
    model = cg.train_sb3(Spy, frozen_lake(), total_timesteps=60, seed=None, callback=Count(), verbose=0,
                         progress_bar=False, log_interval=7, tb_log_name="run", learning_starts=10)
    assert seen["log_interval"] == 7 and seen["tb_log_name"] == "run" and seen["progress_bar"] is False
    assert Count.steps == 60 and seen["threads"] == 1 and torch.get_num_threads() == before
    assert model.learning_starts == 10 and model.verbose == 0
    seen.clear()
    cg.train_sb3(Spy, frozen_lake(), total_timesteps=10, seed=0, torch_threads=None, learning_starts=5)
    assert seen["threads"] == before and "log_interval" not in seen  # SB3's own defaults
    with pytest.raises(ValueError, match="torch_threads"):
        cg.train_sb3("dqn", frozen_lake(), total_timesteps=10, torch_threads=0)


def test_wrappers_pickle_with_plain_pickle():
    env = cg.CentroidReward(frozen_lake(), REWARD)
    env.reset(seed=0)
    env.step(1)
    copy = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(copy.reward_table, REWARD)
    assert not copy.reward_table.flags.writeable
    # The copy continues from the same state with the same rewards.
    assert copy.step(1)[1] == env.step(1)[1] == REWARD[4, 1]

    rec = cg.ExpertRecorder(frozen_lake())
    rec.reset(seed=0)
    rec.step(2)
    again = pickle.loads(pickle.dumps(rec))
    again.step(2)
    demos = again.demonstrations()
    np.testing.assert_array_equal(demos.states, [0, 1])
    np.testing.assert_array_equal(demos.actions, [2, 2])
    # A state_fn lambda cannot be pickled by plain pickle (documented): use a module function.
    lam = cg.ExpertRecorder(frozen_lake(), state_fn=lambda e, o: int(o), n_states=16)
    with pytest.raises((pickle.PicklingError, AttributeError, TypeError)):
        pickle.dumps(lam)


def test_spec_to_json_and_gym_make_of_the_spec():
    env = cg.CentroidReward(cg.ExpertRecorder(frozen_lake()), REWARD)
    text = env.spec.to_json()
    assert "CentroidReward" in text and "ExpertRecorder" in text
    again = gym.make(gym.envs.registration.EnvSpec.from_json(text))
    assert isinstance(again, cg.CentroidReward)
    np.testing.assert_array_equal(again.reward_table, REWARD)


def test_import_centroid_gym_alone_registers_the_suite():
    code = (
        "import gymnasium as gym, centroid_gym\n"
        "env = gym.make('centroid_gym/GridWorld-v0')\n"
        "env2 = gym.make('centroid_envs:centroid_gym/FrozenLake-source-v0')\n"
        "print(env.observation_space.n, env2.observation_space.n)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["100", "16"]


def test_minigrid_model_is_built_without_rendering():
    import minigrid  # noqa: F401
    from centroid_envs import MiniGridTabular

    env = gym.make("MiniGrid-DistShift1-v0", render_mode="human")
    calls = []
    env.unwrapped.render = lambda: calls.append(1)  # no window in tests; count the calls
    wrapped = MiniGridTabular(env)
    assert calls == [] and env.unwrapped.render_mode == "human"  # restored for the user's episodes
    wrapped.reset(seed=0)
    assert calls == [1]
