"""Sharded collection (serial backend): the split and the seeds depend on the number of
episodes only, so the result never depends on who collects. (Ray: test_ray_backend.py.)"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym.distributed import shard_plan


def frozen_lake():
    return gym.make("FrozenLake-v1")  # slippery: the environment's stream matters too


def test_shard_plan_splits_by_episodes_and_spawns_seeds():
    plan = shard_plan(25, seed=4, episodes_per_shard=10)
    assert [n for n, _ in plan] == [10, 10, 5]
    children = np.random.SeedSequence(4).spawn(3)
    assert [s for _, s in plan] == [int(c.generate_state(1, np.uint64)[0]) for c in children]
    # A longer collection extends the shorter one: its shards are a prefix.
    assert shard_plan(35, seed=4, episodes_per_shard=10)[:2] == plan[:2]
    with pytest.raises(ValueError, match="episodes_per_shard"):
        shard_plan(5, seed=0, episodes_per_shard=0)


def test_shards_are_independent_collects_concatenated_in_order():
    env, pi = frozen_lake(), np.full((16, 4), 0.25)
    whole = cg.collect_shards(env, pi, n_episodes=25, seed=4, episodes_per_shard=10)
    parts = [cg.collect(frozen_lake(), pi, n_episodes=n, seed=s)
             for n, s in shard_plan(25, seed=4, episodes_per_shard=10)]
    ref = cg.Demonstrations.concat(parts)
    assert len(whole) == 25
    np.testing.assert_array_equal(whole.states, ref.states)
    np.testing.assert_array_equal(whole.actions, ref.actions)
    np.testing.assert_array_equal(whole.episode_starts, ref.episode_starts)
    np.testing.assert_array_equal(whole.terminated, ref.terminated)
    assert whole.metadata["seed"] == 4 and whole.metadata["n_shards"] == 3
    assert not {"workers", "backend", "address"} & set(whole.metadata)
    # Another seed, other episodes.
    other = cg.collect_shards(env, pi, n_episodes=25, seed=5, episodes_per_shard=10)
    assert not np.array_equal(other.states, whole.states)


def test_worker_count_does_not_change_collect_and_counts_match():
    env, pi = frozen_lake(), np.full((16, 4), 0.25)
    one = cg.collect(env, pi, n_episodes=1500, seed=9, workers=1)
    assert cg.collect(env, pi, n_episodes=1500, seed=9, workers=4) == one
    assert one.metadata["n_shards"] == 2  # DEFAULT_EPISODES_PER_SHARD = 1000
    counts = cg.collect_counts(env, pi, n_episodes=1500, seed=9)
    ref = cg.Counts.from_demonstrations(one)
    np.testing.assert_array_equal(counts.every_visit, ref.every_visit)
    np.testing.assert_array_equal(counts.first_visit, ref.first_visit)
    assert counts.n_episodes == 1500 and counts.metadata == one.metadata
    # The default (no workers) keeps the single-stream collection of earlier versions.
    plain = cg.collect(env, pi, n_episodes=1500, seed=9)
    assert "n_shards" not in plain.metadata and plain.n_transitions != one.n_transitions


def test_bad_options_name_themselves():
    env, pi = frozen_lake(), np.full((16, 4), 0.25)
    with pytest.raises(ValueError, match="backend must be one of"):
        cg.collect(env, pi, n_episodes=3, backend="threads")
    with pytest.raises(ValueError, match="workers"):
        cg.collect(env, pi, n_episodes=3, workers=0)
    with pytest.raises(ValueError, match="address is for backend='ray'"):
        cg.collect(env, pi, n_episodes=3, address="auto")
    with pytest.raises(TypeError, match=r"env must be a gymnasium\.Env"):
        cg.collect_shards("FrozenLake-v1", pi, n_episodes=3)
    with pytest.raises(ValueError, match="policy"):
        cg.collect(env, np.ones((3, 4)), n_episodes=3, workers=1)


def test_cli_collect_with_workers_writes_the_sharded_dataset(tmp_path, capsys):
    from centroid_gym.cli import main

    out = tmp_path / "d.npz"
    assert main(["collect", "FrozenLake-v1", "--policy", "uniform", "--episodes", "1100", "--seed", "2",
                 "--workers", "2", "--out", str(out)]) == 0
    got = cg.Demonstrations.load(out)
    ref = cg.collect(frozen_lake(), np.full((16, 4), 0.25), n_episodes=1100, seed=2, workers=1)
    np.testing.assert_array_equal(got.states, ref.states)
    np.testing.assert_array_equal(got.episode_starts, ref.episode_starts)
    assert got.metadata["n_shards"] == 2


def test_count_shards_are_summed_as_they_arrive(monkeypatch):
    # The driver keeps one pair of tables, not every shard's: at each shard, no earlier
    # shard's Counts is still alive (they used to be kept in a list until the end).
    import gc
    import weakref

    from centroid_gym import distributed

    alive: list[int] = []
    refs: list[weakref.ref] = []
    inner = distributed._collect_one

    def tracked(*args):
        gc.collect()
        alive.append(sum(r() is not None for r in refs))
        out = inner(*args)
        refs.append(weakref.ref(out))
        return out

    monkeypatch.setattr(distributed, "_collect_one", tracked)
    env, pi = frozen_lake(), np.full((16, 4), 0.25)
    counts = cg.collect_counts(env, pi, n_episodes=12, seed=2, episodes_per_shard=2)
    assert len(alive) == 6 and max(alive) == 0
    # ... and the sum is the counts of the whole sharded dataset, metadata included.
    whole = cg.collect_shards(frozen_lake(), pi, n_episodes=12, seed=2, episodes_per_shard=2)
    ref = cg.Counts.from_demonstrations(whole)
    assert counts.n_episodes == 12 and counts.metadata == whole.metadata
    assert np.array_equal(counts.every_visit, ref.every_visit)
    assert np.array_equal(counts.first_visit, ref.first_visit)
