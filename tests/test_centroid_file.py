"""Centroid files: Centroid.save / Centroid.load in the archive format of datasets."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym._archive import write_archive

DEMOS = cg.Demonstrations(
    states=[0, 1, 2, 0, 1, 0], actions=[1, 0, 1, 1, 1, 2], episode_starts=[0, 3, 5, 6], n_states=4,
    n_actions=3,
)


def _same(a: cg.Centroid, b: cg.Centroid) -> None:
    for name in ("reward", "support", "policy", "counts"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(x, y)
    for name in ("model", "pi_min", "first_visit", "exact", "n_episodes"):
        assert getattr(a, name) == getattr(b, name)


@pytest.mark.parametrize("model", ["opt", "mce", "birl"])
@pytest.mark.parametrize("first_visit", [False, True])
def test_estimates_round_trip_exactly(tmp_path, model, first_visit):
    c = cg.estimate_centroid(DEMOS, model=model, pi_min=1e-3, first_visit=first_visit)
    c.save(tmp_path / "c.npz")
    back = cg.Centroid.load(tmp_path / "c.npz")
    _same(c, back)
    assert not back.reward.flags.writeable  # the loaded centroid is as read-only as any other


def test_exact_centroid_round_trips_and_same_object_same_bytes(tmp_path):
    P = np.zeros((3, 2, 3))
    P[:, 0, 1] = 1.0
    P[:, 1, 2] = 1.0
    mdp = cg.TabularMDP(P, [1.0, 0.0, 0.0], 0.9)
    pi = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    c = cg.exact_centroid(mdp, pi, model="opt")
    c.save(tmp_path / "a.npz")
    c.save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    back = cg.Centroid.load(tmp_path / "a.npz")
    _same(c, back)
    assert back.exact and back.n_episodes == 0
    # Compressed files hold the same centroid.
    big = cg.estimate_centroid(cg.sample_demonstrations(mdp, pi, n_episodes=50, horizon=5,
                                                        seed=0), model="mce")
    big.save(tmp_path / "z.npz", compress=True)
    _same(big, cg.Centroid.load(tmp_path / "z.npz"))


def test_file_is_a_plain_archive_without_pickles(tmp_path):
    c = cg.estimate_centroid(DEMOS, model="birl")
    c.save(tmp_path / "c.npz")
    with zipfile.ZipFile(tmp_path / "c.npz") as zf:
        header = json.loads(zf.read("header.json"))
        names = sorted(zf.namelist())
    assert names == ["counts.npy", "header.json", "policy.npy", "reward.npy", "support.npy"]
    assert header["format"] == "centroid-gym.centroid" and header["schema_version"] == 2
    assert header["source"] == {}  # DEMOS name no environment
    assert (header["n_states"], header["n_actions"], header["model"]) == (4, 3, "birl")
    with np.load(tmp_path / "c.npz", allow_pickle=False) as z:  # numpy reads it without pickle
        np.testing.assert_array_equal(z["reward"], c.reward)
        assert z["counts"].dtype == np.uint8  # counts in the narrowest unsigned dtype


def _header(**changes):
    h = {"format": "centroid-gym.centroid", "schema_version": 1, "library_version": "x", "n_states": 2,
         "n_actions": 2, "model": "opt", "pi_min": 1e-6, "first_visit": False, "exact": False,
         "n_episodes": 1}
    h.update(changes)
    return h


def _arrays(**changes):
    a = {"reward": np.array([[0.0, -1.0], [-0.5, -0.5]]), "policy": np.array([[1.0, 0.0], [0.5, 0.5]]),
         "support": np.array([1, 0], np.uint8), "counts": np.array([[1, 0], [0, 0]], np.uint8)}
    a.update(changes)
    return a


@pytest.mark.parametrize(
    ("header", "arrays", "fragment"),
    [
        (_header(format="centroid-gym.demonstrations"), _arrays(), "is not a centroid file"),
        (_header(schema_version=3), _arrays(), "schema version 3"),
        (_header(n_states=3), _arrays(), "must be a float64 array of shape (3, 2)"),
        (_header(n_states=10**12, n_actions=10**6), _arrays(), "max_bytes"),
        (_header(), _arrays(support=np.array([2, 0], np.uint8)), "must hold 0 or 1 only"),
        (_header(first_visit="no"), _arrays(), "first_visit must be true or false"),
        (_header(model="maxent"), _arrays(), "holds an invalid centroid"),
        (_header(), _arrays(reward=np.array([[0.0, np.nan], [0.0, 0.0]])), "holds an invalid centroid"),
    ],
)
def test_bad_files_are_refused_with_dataset_error(tmp_path, header, arrays, fragment):
    write_archive(tmp_path / "bad.npz", header, arrays)
    with pytest.raises(cg.DatasetError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        cg.Centroid.load(tmp_path / "bad.npz")


def test_corruption_and_truncation_are_detected(tmp_path):
    cg.estimate_centroid(DEMOS, model="mce").save(tmp_path / "c.npz")
    data = bytearray((tmp_path / "c.npz").read_bytes())
    (tmp_path / "cut.npz").write_bytes(bytes(data[: len(data) // 2]))
    with pytest.raises(cg.DatasetError, match="not a centroid file"):
        cg.Centroid.load(tmp_path / "cut.npz")
    # Flip one byte inside the reward member's data: the CRC check catches it.
    with zipfile.ZipFile(tmp_path / "c.npz") as zf:
        info = zf.getinfo("reward.npy")
    at = info.header_offset + 30 + len(info.filename) + len(info.extra) + 200
    data[at] ^= 0xFF
    (tmp_path / "flip.npz").write_bytes(bytes(data))
    with pytest.raises(cg.DatasetError, match="corrupted"):
        cg.Centroid.load(tmp_path / "flip.npz")
    with pytest.raises(FileNotFoundError, match="no centroid file"):
        cg.Centroid.load(tmp_path / "missing.npz")


def test_failed_save_leaves_the_old_file(tmp_path, monkeypatch):
    good = cg.estimate_centroid(DEMOS, model="opt")
    good.save(tmp_path / "c.npz")
    before = (tmp_path / "c.npz").read_bytes()

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np.lib.format, "write_array", broken)
    with pytest.raises(OSError, match="disk full"):
        cg.estimate_centroid(DEMOS, model="mce").save(tmp_path / "c.npz")
    assert (tmp_path / "c.npz").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.npz"]  # no temporary file left
