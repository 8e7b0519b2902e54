"""The progress-bar rule, bars on every long job that never change results, and the
Minari extra's guarantees."""

from __future__ import annotations

import io
import os
import warnings

import gymnasium as gym
import numpy as np
import pytest
from _mdps import grid

import centroid_gym as cg
from centroid_gym._progress import show_progress
from centroid_gym.baselines import maxent_irl, policy_walk


class _Stream(io.StringIO):
    def __init__(self, tty: bool) -> None:
        super().__init__()
        self.tty = tty

    def isatty(self) -> bool:
        return self.tty


@pytest.mark.parametrize(
    ("progress", "tty", "ci", "shown"),
    [
        (None, True, None, True),
        (None, True, "true", False),  # CI, even on a terminal
        (None, True, "", True),  # CI set but empty counts as unset
        (None, False, None, False),  # a pipe
        (True, False, "true", True),  # asked explicitly
        (False, True, None, False),
    ],
)
def test_the_rule(monkeypatch, progress, tty, ci, shown):
    monkeypatch.setattr("sys.stderr", _Stream(tty))
    if ci is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", ci)
    assert show_progress(progress) is shown


def test_the_rule_refuses_other_values():
    with pytest.raises(TypeError, match="progress must be True, False or None"):
        show_progress("yes")  # type: ignore[arg-type]


def _run_with(monkeypatch, progress, job):
    err = _Stream(False)
    monkeypatch.setattr("sys.stderr", err)
    result = job(progress)
    return result, err.getvalue()


def test_long_jobs_show_a_bar_only_when_asked_and_give_the_same_results(monkeypatch):
    mdp = grid(2, 2)
    demos = cg.Demonstrations([0, 1, 3, 3], [1, 3, 4, 4], [0, 4], 4, 5)
    env_reward = np.zeros((16, 4))
    jobs = {
        "q-learning": lambda p: cg.QLearning(gamma=0.9).learn(
            cg.CentroidReward(gym.make("FrozenLake-v1"), env_reward), 500, seed=0, progress=p
        ).q_,
        "policy_walk": lambda p: policy_walk(mdp, demos, n_samples=200, rng=np.random.default_rng(1),
                                             progress=p).reward,
        "maxent_irl": lambda p: maxent_irl(mdp, cg.occupancy(mdp, np.eye(5)[[1, 3, 4, 4]]), max_iter=5,
                                           gtol=1e-14, progress=p).reward,
    }
    for desc, job in jobs.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", cg.ConvergenceWarning)  # maxent_irl's 5 steps
            quiet, quiet_err = _run_with(monkeypatch, False, job)
            loud, loud_err = _run_with(monkeypatch, True, job)
        assert quiet_err == "" and desc in loud_err, (desc, loud_err)
        assert quiet.tobytes() == loud.tobytes()  # a bar never changes the random stream


def test_cli_collect_bar_follows_the_flag(tmp_path, capsys):
    from centroid_gym.cli import main

    out = tmp_path / "d.npz"
    argv = ["collect", "FrozenLake-v1", "--episodes", "3", "--out", str(out)]
    assert main([*argv, "--no-progress"]) == 0
    assert capsys.readouterr().err == f"wrote {out}\n"
    assert main([*argv, "--progress", "-q"]) == 0
    err = capsys.readouterr().err
    assert "collect" in err and "3/3" in err and "wrote" not in err  # -q: no messages, the bar stays


# -- Minari ---------------------------------------------------------------------------------
@pytest.fixture
def minari_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path / "minari"


def _demos() -> cg.Demonstrations:
    return cg.collect(gym.make("FrozenLake-v1", is_slippery=False), np.full((16, 4), 0.25), n_episodes=3,
                      seed=0)


def test_failed_to_minari_leaves_no_dataset_folder(minari_dir):
    demos = _demos()
    (minari_dir / "kept").mkdir(parents=True)
    with pytest.raises(ValueError, match="nonsense"):
        demos.to_minari("ns/fl/test-v0", data_format="nonsense")
    # Minari made ns/, ns/fl/ and ns/fl/test-v0/data before failing: all gone, the rest kept.
    assert sorted(os.listdir(minari_dir)) == ["kept"]
    # The id is free again: a good call succeeds.
    assert len(cg.Demonstrations.from_minari(demos.to_minari("ns/fl/test-v0"))) == 3


def test_arrow_format_round_trips(minari_dir):
    demos = _demos()
    back = cg.Demonstrations.from_minari(demos.to_minari("fl-arrow-v0", data_format="arrow"))
    np.testing.assert_array_equal(back.states, demos.states)
    np.testing.assert_array_equal(back.actions, demos.actions)
    np.testing.assert_array_equal(back.episode_starts, demos.episode_starts)


def test_sharded_collect_follows_the_rule(monkeypatch):
    # collect(workers=...) goes through collect_shards: one bar over shards, by the rule.
    # progress=False used to still show each shard's own bar over its episodes.
    monkeypatch.delenv("CI", raising=False)
    policy = np.full((16, 4), 0.25)
    seen = {}
    for progress, tty in ((False, True), (None, True), (None, False), (True, False)):
        err = _Stream(tty)
        monkeypatch.setattr("sys.stderr", err)
        demos = cg.collect(gym.make("FrozenLake-v1"), policy, n_episodes=2, seed=0, workers=1,
                           progress=progress)
        seen[progress, tty] = (err.getvalue(), demos.states.tobytes())
    assert seen[False, True][0] == "" and seen[None, False][0] == ""
    for shown in (seen[None, True][0], seen[True, False][0]):
        assert "shard" in shown and "episode/s" not in shown  # the shards' bar alone
    assert len({data for _, data in seen.values()}) == 1  # a bar changes nothing collected


def test_run_sweep_follows_the_rule(monkeypatch):
    # progress=None: a bar on a terminal, none under CI even on a terminal (tqdm's own
    # disable=None, used before, looked at the terminal only).
    from _sweep_jobs import square

    jobs = [{"x": 2}]
    for ci, shown in ((None, True), ("true", False)):
        if ci is None:
            monkeypatch.delenv("CI", raising=False)
        else:
            monkeypatch.setenv("CI", ci)
        err = _Stream(True)
        monkeypatch.setattr("sys.stderr", err)
        assert cg.run_sweep(square, jobs)[0].ok
        assert ("sweep" in err.getvalue()) is shown
