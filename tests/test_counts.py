"""Counts: the sufficient statistics of demonstrations (add exactly, save, estimate)."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym import counts as kmod


def random_demos(rng: np.random.Generator, n_episodes: int, S: int = 7, A: int = 3, tag: int = 0):
    lengths = rng.integers(0, 12, size=n_episodes)  # includes empty episodes
    T = int(lengths.sum())
    return cg.Demonstrations(
        states=rng.integers(0, S, size=T),
        actions=rng.integers(0, A, size=T),
        episode_starts=np.concatenate([[0], np.cumsum(lengths)]),
        n_states=S,
        n_actions=A,
        metadata={"shard": tag},
    )


def reference_counts(demos: cg.Demonstrations) -> tuple[np.ndarray, np.ndarray]:
    every = np.zeros((demos.n_states, demos.n_actions), dtype=np.int64)
    first = np.zeros_like(every)
    for states, actions in demos:
        seen = set()
        for s, a in zip(states.tolist(), actions.tolist(), strict=True):
            every[s, a] += 1
            if s not in seen:
                seen.add(s)
                first[s, a] += 1
    return every, first


def test_from_demonstrations_matches_a_hand_count_and_a_reference():
    # Episode 1 visits state 0 three times (actions 0, 1, 1); episode 2 once (action 1).
    demos = cg.Demonstrations(
        states=[0, 1, 0, 0, 0], actions=[0, 1, 1, 1, 1], episode_starts=[0, 4, 5], n_states=3, n_actions=2
    )
    c = cg.Counts.from_demonstrations(demos)
    np.testing.assert_array_equal(c.every_visit, [[1, 3], [0, 1], [0, 0]])
    np.testing.assert_array_equal(c.first_visit, [[1, 1], [0, 1], [0, 0]])
    assert (c.n_episodes, c.n_transitions, c.n_states, c.n_actions) == (2, 5, 3, 2)
    big = random_demos(np.random.default_rng(0), 200)
    every, first = reference_counts(big)
    c = cg.Counts.from_demonstrations(big)
    np.testing.assert_array_equal(c.every_visit, every)
    np.testing.assert_array_equal(c.first_visit, first)
    assert c.metadata == {"shard": 0} and not c.every_visit.flags.writeable


def test_kernels_agree_with_the_reference_across_blocks_and_the_fallback(monkeypatch):
    demos = random_demos(np.random.default_rng(5), 300, S=12)
    every, first = reference_counts(demos)
    monkeypatch.setattr(kmod, "_FIRST_VISIT_BLOCK", 37)  # many blocks; episodes never split
    monkeypatch.setattr(kmod, "_COUNT_BLOCK", 41)
    c = cg.Counts.from_demonstrations(demos)
    np.testing.assert_array_equal(c.every_visit, every)
    np.testing.assert_array_equal(c.first_visit, first)
    monkeypatch.setattr(kmod, "_MAX_KEY_BITS", 0)  # the lexicographic-sort path
    np.testing.assert_array_equal(cg.Counts.from_demonstrations(demos).first_visit, first)


def test_shards_add_up_to_the_concatenated_dataset_exactly():
    rng = np.random.default_rng(1)
    parts = [random_demos(rng, n, tag=i) for i, n in enumerate([5, 40, 1, 17])]
    whole = cg.Counts.from_demonstrations(cg.Demonstrations.concat(parts))
    shards = [cg.Counts.from_demonstrations(p) for p in parts]
    assert cg.Counts.total(shards) == whole  # tables, n_episodes and the merged metadata
    summed = ((shards[0] + shards[1]) + shards[2]) + shards[3]
    assert summed == whole
    assert summed.metadata == {"parts": [{"shard": i} for i in range(4)]}
    same = [cg.Counts.from_demonstrations(random_demos(rng, 3)) for _ in range(2)]
    assert (same[0] + same[1]).metadata == {"shard": 0}


@pytest.mark.parametrize("model", ["opt", "mce", "birl"])
@pytest.mark.parametrize("first_visit", [False, True])
def test_estimate_centroid_from_counts_is_identical(model, first_visit):
    demos = random_demos(np.random.default_rng(2), 60)
    a = cg.estimate_centroid(demos, model=model, first_visit=first_visit, pi_min=1e-3)
    b = cg.estimate_centroid(cg.Counts.from_demonstrations(demos), model=model, first_visit=first_visit,
                             pi_min=1e-3)
    for name in ("reward", "policy", "support", "counts"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert (a.n_episodes, a.first_visit, a.model) == (b.n_episodes, b.first_visit, b.model)


def test_save_load_round_trip_is_byte_stable_and_refuses_other_files(tmp_path):
    c = cg.Counts.from_demonstrations(random_demos(np.random.default_rng(3), 50))
    for compress in (False, True):
        p1, p2 = tmp_path / f"a{compress}.npz", tmp_path / f"b{compress}.npz"
        c.save(p1, compress=compress)
        cg.Counts.load(p1).save(p2, compress=compress)
        assert cg.Counts.load(p1) == c
        assert p1.read_bytes() == p2.read_bytes()
    with zipfile.ZipFile(tmp_path / "aFalse.npz") as zf:
        assert not any(n.endswith(".pkl") for n in zf.namelist())
    demos_file = tmp_path / "demos.npz"
    random_demos(np.random.default_rng(3), 5).save(demos_file)
    with pytest.raises(cg.DatasetError, match="not a counts file"):
        cg.Counts.load(demos_file)
    raw = bytearray((tmp_path / "aFalse.npz").read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    (tmp_path / "bad.npz").write_bytes(bytes(raw))
    with pytest.raises(cg.DatasetError):
        cg.Counts.load(tmp_path / "bad.npz")
    with pytest.raises(cg.DatasetError, match="max_bytes"):
        cg.Counts.load(tmp_path / "aFalse.npz", max_bytes=8)


def test_inconsistent_files_are_refused(tmp_path):
    from centroid_gym._archive import write_archive

    header = {"format": kmod.FORMAT_NAME, "schema_version": 1, "n_states": 2, "n_actions": 1,
              "n_episodes": 1, "n_transitions": 3, "metadata": {}}
    every = np.array([[2], [1]], dtype=np.uint8)
    write_archive(tmp_path / "x.npz", header, {"every_visit": every, "first_visit": every})
    with pytest.raises(cg.DatasetError, match="inconsistent counts"):  # state 0 first-visited twice
        cg.Counts.load(tmp_path / "x.npz")
    header["n_episodes"], header["n_transitions"] = 2, 4
    write_archive(tmp_path / "y.npz", header, {"every_visit": every, "first_visit": every})
    with pytest.raises(cg.DatasetError, match="n_transitions is 4"):
        cg.Counts.load(tmp_path / "y.npz")


def test_bad_inputs_name_the_field():
    ok = np.array([[1, 0]])
    with pytest.raises(ValueError, match="first_visit must be <= every_visit"):
        cg.Counts(every_visit=ok, first_visit=[[0, 1]], n_episodes=1)
    with pytest.raises(ValueError, match="first_visit must have the shape"):
        cg.Counts(every_visit=ok, first_visit=[[1]], n_episodes=1)
    with pytest.raises(TypeError, match="every_visit must hold integers"):
        cg.Counts(every_visit=[[1.5, 0]], first_visit=ok, n_episodes=1)
    with pytest.raises(ValueError, match="every_visit must be >= 0"):
        cg.Counts(every_visit=[[-1, 0]], first_visit=[[0, 0]], n_episodes=1)
    with pytest.raises(ValueError, match="more than n_episodes=0"):
        cg.Counts(every_visit=ok, first_visit=ok, n_episodes=0)
    with pytest.raises(ValueError, match="parts must share"):
        _ = cg.Counts(every_visit=ok, first_visit=ok, n_episodes=1) + cg.Counts(
            every_visit=[[1], [0]], first_visit=[[1], [0]], n_episodes=1
        )
    with pytest.raises(TypeError, match="demos must be a Demonstrations"):
        cg.Counts.from_demonstrations(ok)
    empty = cg.Counts(every_visit=[[0, 0]], first_visit=[[0, 0]], n_episodes=3)
    with pytest.raises(ValueError, match="at least one transition"):
        cg.estimate_centroid(empty, model="opt")
