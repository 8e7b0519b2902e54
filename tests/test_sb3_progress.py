"""SB3's training bar follows the library's rule: standard error, never standard output."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np

import centroid_gym as cg
from centroid_gym.cli import main

GRID3 = {"size": 3, "start": [0, 0], "reward": [[2, 2]]}


def test_train_sb3_bar_goes_to_stderr(capsys):
    from stable_baselines3.common.callbacks import BaseCallback

    class Count(BaseCallback):
        n = 0

        def _on_step(self) -> bool:
            Count.n += 1
            return True

    env = cg.CentroidReward(gym.make("FrozenLake-v1", is_slippery=False), np.zeros((16, 4)))
    cg.train_sb3("ppo", env, total_timesteps=64, seed=0, n_steps=64, batch_size=32, n_epochs=1,
                 progress_bar=True, callback=[Count()])
    captured = capsys.readouterr()
    assert captured.out == ""
    # rich's final frame, on standard error: 64 of 64 steps.
    assert "100%" in captured.err and "64/64" in captured.err
    assert Count.n == 64  # the user's callbacks still run beside the bar


def test_cli_transfer_ppo_progress_keeps_stdout_for_results(tmp_path, capsys):
    data, cent = tmp_path / "d.npz", tmp_path / "c.npz"
    kw = json.dumps(GRID3)
    assert main(["collect", "centroid_gym/GridWorld-v0", "--env-kwargs", kw, "--episodes", "2",
                 "--horizon", "6", "--out", str(data)]) == 0
    assert main(["estimate", str(data), "--model", "opt", "--out", str(cent)]) == 0
    capsys.readouterr()
    assert main(["transfer", "--centroid", str(cent), "--target", "centroid_gym/GridWorld-v0",
                 "--target-kwargs", kw, "--agent", "dqn", "--steps", "100", "--progress"]) == 0
    captured = capsys.readouterr()
    assert "100/100" in captured.err
    # Standard output holds the report alone: it starts with the centroid's line.
    assert captured.out.startswith("Centroid(")
    assert "100/100" not in captured.out and "\x1b[" not in captured.out
