"""Demonstrations: validation, views, combining, the file format and Minari interop."""

import json
import os
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import centroid_gym as cg
from centroid_gym import data as data_mod

INT64_MAX = np.iinfo(np.int64).max


def demos(**overrides):
    fields = {
        "states": [0, 1, 2, 3, 3],
        "actions": [1, 0, 1, 1, 0],
        "episode_starts": [0, 2, 2, 5],
        "n_states": 4,
        "n_actions": 2,
        "metadata": {"env_id": "Toy-v0", "seed": 3, "nested": {"a": [1, 2.5, None, True]}},
    }
    fields.update(overrides)
    return cg.Demonstrations(**fields)


# -- construction ---------------------------------------------------------------------------
def test_views_and_sizes() -> None:
    d = demos()
    assert len(d) == 3 and d.n_transitions == 5
    assert [(s.tolist(), a.tolist()) for s, a in d] == [([0, 1], [1, 0]), ([], []), ([2, 3, 3], [1, 1, 0])]
    np.testing.assert_array_equal(d.episode_index(), [0, 0, 2, 2, 2])
    np.testing.assert_array_equal(d.episode_lengths, [2, 0, 3])
    assert d.episode(-1)[0].tolist() == [2, 3, 3]
    for arr in (d.states, d.actions, d.episode_starts):
        assert arr.dtype == np.int64 and not arr.flags.writeable


def test_conversion_is_lossless_and_copies() -> None:
    source = np.array([0, 1, 2, 3, 3], dtype=np.uint8)
    d = demos(states=source, episode_starts=np.array([0.0, 2.0, 2.0, 5.0]))
    source[0] = 3  # the dataset must not see later writes
    assert d.states.tolist() == [0, 1, 2, 3, 3] and d.episode_starts.dtype == np.int64
    big = np.array([0, 2, 2, 5], dtype=np.int64)
    d2 = demos(episode_starts=big)
    big[1] = 1
    assert d2.episode_starts.tolist() == [0, 2, 2, 5]
    with pytest.raises(TypeError, match="states must hold integers"):
        demos(states=[0.0, 1.5, 2.0, 3.0, 3.0])
    with pytest.raises(TypeError, match="actions must be an integer array"):
        demos(actions=["a", "b", "c", "d", "e"])


@pytest.mark.parametrize(
    ("overrides", "error", "match"),
    [
        ({"states": [0, 1, 2, 4, 3]}, ValueError, r"states must lie in \[0, 4\), got 4 at transition 3"),
        ({"states": [0, -1, 2, 3, 3]}, ValueError, "states must lie"),
        ({"actions": [1, 0, 2, 1, 0]}, ValueError, r"actions must lie in \[0, 2\)"),
        ({"actions": [1, 0, 1]}, ValueError, "actions must have the length of states"),
        ({"episode_starts": [1, 2, 5]}, ValueError, "episode_starts must run from 0"),
        ({"episode_starts": [0, 2, 4]}, ValueError, "episode_starts must run from 0"),
        ({"episode_starts": [0, 3, 2, 5]}, ValueError, "episode_starts must be non-decreasing"),
        ({"episode_starts": []}, ValueError, "episode_starts"),
        ({"states": [[0, 1, 2, 3, 3]]}, ValueError, "states must be a 1-D array"),
        ({"n_states": 0}, ValueError, "n_states"),
        ({"n_actions": 2.0}, TypeError, "n_actions"),
        ({"metadata": {"x": (1, 2)}}, TypeError, r"metadata\['x'\]"),
        ({"metadata": {1: "a"}}, TypeError, "non-string key"),
        ({"metadata": {"x": float("nan")}}, ValueError, "JSON cannot hold"),
        ({"metadata": [1]}, TypeError, "metadata must be a dict"),
        ({"final_states": [0, 1]}, ValueError, "final_states must have one entry per episode"),
        ({"final_states": [0, 1, 4]}, ValueError, r"final_states must lie in \[0, 4\)"),
        ({"terminated": [1, 0, 1]}, ValueError, "terminated must be a bool array"),
    ],
)
def test_bad_fields_name_the_field(overrides, error, match) -> None:
    with pytest.raises(error, match=match):
        demos(**overrides)


def test_numpy_scalars_in_metadata_become_python_values() -> None:
    d = demos(metadata={"seed": np.int64(3), "t": np.float32(0.5), "ok": np.bool_(True)})
    assert d.metadata == {"seed": 3, "t": 0.5, "ok": True}
    assert type(d.metadata["seed"]) is int and type(d.metadata["ok"]) is bool


def test_equality_sees_every_field() -> None:
    d = demos(final_states=[1, 0, 2], terminated=[True, False, False])
    assert d == demos(final_states=[1, 0, 2], terminated=[True, False, False])
    assert d != demos()
    for change in (
        {"states": [0, 1, 2, 3, 2]},
        {"actions": [1, 0, 1, 1, 1]},
        {"episode_starts": [0, 1, 2, 5]},
        {"n_states": 5},
        {"n_actions": 3},
        {"metadata": {}},
        {"final_states": [1, 0, 3]},
        {"terminated": [True, False, True]},
    ):
        base = {"final_states": [1, 0, 2], "terminated": [True, False, False]}
        base.update(change)
        assert d != demos(**base), change


def test_concat_select_subsample() -> None:
    a = demos(final_states=[1, 0, 2], terminated=[True, False, False])
    b = demos(states=[3, 2], actions=[0, 0], episode_starts=[0, 2], final_states=[0], terminated=[True])
    c = cg.Demonstrations.concat([a, b])
    assert len(c) == 4 and c.n_transitions == 7
    assert c.states.tolist() == [0, 1, 2, 3, 3, 3, 2] and c.episode_starts.tolist() == [0, 2, 2, 5, 7]
    assert c.final_states.tolist() == [1, 0, 2, 0] and c.terminated.tolist() == [True, False, False, True]
    assert c.metadata == a.metadata  # both parts share it
    mixed = cg.Demonstrations.concat([a, demos(metadata={"other": 1})])
    assert mixed.metadata == {"parts": [a.metadata, {"other": 1}]} and mixed.final_states is None
    with pytest.raises(ValueError, match="share n_states"):
        cg.Demonstrations.concat([a, demos(n_states=9)])
    with pytest.raises(ValueError, match="at least one"):
        cg.Demonstrations.concat([])

    picked = c.select([3, 0, 3])
    assert picked.states.tolist() == [3, 2, 0, 1, 3, 2] and picked.episode_starts.tolist() == [0, 2, 4, 6]
    assert picked.final_states.tolist() == [0, 1, 0]
    with pytest.raises(ValueError, match="episodes must be indices"):
        c.select([4])

    s1 = c.subsample(2, rng=np.random.default_rng(5))
    assert s1 == c.subsample(2, rng=np.random.default_rng(5)) and len(s1) == 2
    episodes = [(s.tolist(), x.tolist()) for s, x in c]
    kept = [(s.tolist(), x.tolist()) for s, x in s1]
    assert all(e in episodes for e in kept)
    assert c.subsample(len(c), rng=np.random.default_rng(0)) == c  # all of them, in order
    with pytest.raises(ValueError, match="n_episodes must be at most"):
        c.subsample(5, rng=np.random.default_rng(0))
    with pytest.raises(TypeError, match="rng"):
        c.subsample(1, rng=0)


def test_subsample_is_uniform_over_episodes() -> None:
    # 10 one-step episodes, episode i in state i; draw 3 of them 3000 times.
    d = cg.Demonstrations(states=np.arange(10), actions=np.zeros(10, dtype=int),
                          episode_starts=np.arange(11), n_states=10, n_actions=1)
    rng = np.random.default_rng(0)
    counts = np.zeros(10)
    for _ in range(3000):
        counts[d.subsample(3, rng=rng).states] += 1
    # Each episode is kept with probability 0.3: 900 expected, sd ~ 25.
    assert np.all(np.abs(counts - 900) < 6 * 25)


# -- files ----------------------------------------------------------------------------------
json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False) | st.text(),
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=5), kids, max_size=3),
    max_leaves=8,
)


@st.composite
def random_demos(draw):
    n_states = draw(st.sampled_from([1, 2, 255, 256, 257, 65536, 2**32 + 1, INT64_MAX]))
    n_actions = draw(st.sampled_from([1, 3, 300, INT64_MAX]))
    lengths = draw(st.lists(st.integers(0, 6), max_size=6))  # empty episodes allowed
    T = sum(lengths)
    states = draw(st.lists(st.sampled_from([0, n_states - 1, n_states // 2]), min_size=T, max_size=T))
    actions = draw(st.lists(st.integers(0, min(n_actions - 1, 2**62)), min_size=T, max_size=T))
    E = len(lengths)
    optional = {}
    if draw(st.booleans()):
        finals = st.lists(st.integers(0, min(n_states - 1, 2**62)), min_size=E, max_size=E)
        optional["final_states"] = draw(finals)
        optional["terminated"] = np.array(draw(st.lists(st.booleans(), min_size=E, max_size=E)), dtype=bool)
    return cg.Demonstrations(
        states=np.array(states, dtype=np.int64),
        actions=np.array(actions, dtype=np.int64),
        episode_starts=np.concatenate([[0], np.cumsum(lengths, dtype=np.int64)]),
        n_states=n_states,
        n_actions=n_actions,
        metadata=draw(st.dictionaries(st.text(max_size=8), json_values, max_size=4)),
        **optional,
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(d=random_demos(), compress=st.booleans())
def test_save_load_round_trip_is_exact(tmp_path: Path, d, compress: bool) -> None:
    path = tmp_path / "demos.npz"
    d.save(path, compress=compress)
    # Spaces of up to 2^63 states exceed any memory as a count table: such files load
    # only when the caller lifts the limit.
    if d.n_states * d.n_actions * 8 > 8 * 2**30:
        with pytest.raises(cg.DatasetError, match="max_bytes"):
            cg.Demonstrations.load(path)
    back = cg.Demonstrations.load(path, max_bytes=None)
    assert back == d
    assert back.states.dtype == np.int64 and not back.states.flags.writeable
    assert [p.name for p in tmp_path.iterdir()] == ["demos.npz"]  # no temporary file left


def test_same_dataset_same_bytes_and_small_dtypes(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    T = 100_000
    d = cg.Demonstrations(states=rng.integers(0, 16, T), actions=rng.integers(0, 4, T),
                          episode_starts=np.arange(0, T + 1, 100), n_states=16, n_actions=4)
    d.save(tmp_path / "a.npz")
    d.save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert os.path.getsize(tmp_path / "a.npz") / T < 2.2  # one byte per state and per action
    # Plain arrays any numpy can read, without pickle.
    with np.load(tmp_path / "a.npz", allow_pickle=False) as z:
        assert z["states"].dtype == np.uint8 and np.array_equal(z["states"], d.states)


def test_save_replaces_atomically(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "d.npz"
    demos().save(path)
    before = path.read_bytes()

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np.lib.format, "write_array", broken)
    with pytest.raises(OSError, match="disk full"):
        demos(metadata={}).save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    path = tmp_path / "good.npz"
    demos(final_states=[1, 0, 2], terminated=[True, False, False]).save(path)
    return path


def rewrite(path: Path, *, header=None, members=None, drop=()) -> None:
    """Rewrite a saved file with a changed header or members."""
    with zipfile.ZipFile(path) as zf:
        contents = {n: zf.read(n) for n in zf.namelist()}
    if header is not None:
        h = json.loads(contents["header.json"])
        h.update(header)
        contents["header.json"] = json.dumps(h).encode()
    contents.update(members or {})
    for name in drop:
        del contents[name]
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in contents.items():
            zf.writestr(name, data)


def npy_bytes(arr: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.lib.format.write_array(buf, arr, allow_pickle=True)
    return buf.getvalue()


def test_truncated_files_raise_dataset_error(saved: Path) -> None:
    data = saved.read_bytes()
    for cut in (0, 1, 10, len(data) // 3, len(data) // 2, len(data) - 30, len(data) - 1):
        saved.write_bytes(data[:cut])
        with pytest.raises(cg.DatasetError):
            cg.Demonstrations.load(saved)


def test_every_flipped_byte_is_detected_or_harmless(saved: Path) -> None:
    # A corrupted byte anywhere either raises DatasetError or (in zip bookkeeping that
    # does not affect the content) loads the identical dataset; never another error.
    data = bytearray(saved.read_bytes())
    original = cg.Demonstrations.load(saved)
    raised = 0
    # Every other byte, and every byte of the zip directory at the end.
    for i in sorted(set(range(0, len(data), 2)) | set(range(len(data) - 500, len(data)))):
        bad = bytearray(data)
        bad[i] ^= 0xFF
        saved.write_bytes(bytes(bad))
        try:
            assert cg.Demonstrations.load(saved) == original
        except cg.DatasetError:
            raised += 1
    assert raised > len(data) // 4


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"header": {"schema_version": 99}}, "newer|schema version 99"),
        ({"header": {"schema_version": "1"}}, "schema_version must be a positive integer"),
        ({"header": {"format": "something-else"}}, "not a demonstrations file"),
        ({"header": {"n_transitions": 4}}, "length 4"),
        ({"header": {"n_states": 2}}, "inconsistent"),
        ({"header": {"n_episodes": -1}}, "n_episodes must be a non-negative integer"),
        ({"members": {"header.json": b"\xff{not json"}}, "not valid JSON"),
        ({"members": {"extra.npy": b"hello"}}, "members must be"),
        ({"drop": ["actions.npy"]}, "members must be"),
        ({"drop": ["final_states.npy"]}, "header lists"),
        ({"drop": ["header.json"]}, "no header.json"),
        ({"members": {"states.npy": npy_bytes(np.array([0, 1, 2, 3, 3], dtype=np.int64))}}, "unsigned"),
        ({"members": {"states.npy": npy_bytes(np.array([0, 1, 2, 3, 3], dtype=object))}}, "unsigned"),
        ({"members": {"states.npy": npy_bytes(np.array([0, 1, 2, 3], dtype=np.uint8))}}, "length 5"),
        ({"members": {"states.npy": npy_bytes(np.array([0, 1, 2, 3, 3], dtype=np.uint8)) + b"x"}}, "after"),
        ({"members": {"states.npy": npy_bytes(np.array([0, 1, 2, 3, 3], dtype=np.uint8))[:-2]}}, "truncated"),
        ({"members": {"states.npy": npy_bytes(np.array([0, 1, 2, 2**63, 3], dtype="<u8"))}}, "must lie"),
        ({"members": {"terminated.npy": npy_bytes(np.array([1, 2, 0], dtype=np.uint8))}}, "0 or 1"),
    ],
)
def test_foreign_or_inconsistent_contents_raise_dataset_error(saved: Path, change, match) -> None:
    rewrite(saved, **change)
    with pytest.raises(cg.DatasetError, match=match):
        cg.Demonstrations.load(saved)


def test_other_files_raise_dataset_error(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    foreign_npz = tmp_path / "other.npz"
    np.savez(foreign_npz, x=np.arange(3))
    pickled = tmp_path / "p.npy"
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    for path in (text, foreign_npz, pickled, empty):
        with pytest.raises(cg.DatasetError, match=str(path.name)):
            cg.Demonstrations.load(path)
    with pytest.raises(FileNotFoundError):
        cg.Demonstrations.load(tmp_path / "missing.npz")
    # Not regular files: a folder, a FIFO, a device. None may block or read forever.
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for path in (tmp_path, fifo, Path("/dev/zero")):
        with pytest.raises(cg.DatasetError, match="not a regular file"):
            cg.Demonstrations.load(path)


def test_duplicate_members_and_oversized_files_are_refused(saved: Path, tmp_path: Path) -> None:
    import warnings

    with zipfile.ZipFile(saved) as zf:
        contents = {n: zf.read(n) for n in zf.namelist()}
    dup = tmp_path / "dup.npz"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns of the duplicate name it writes
        with zipfile.ZipFile(dup, "w") as zf:
            for name, data in contents.items():
                zf.writestr(name, data)
            zf.writestr("states.npy", contents["states.npy"])
    with pytest.raises(cg.DatasetError, match="twice"):
        cg.Demonstrations.load(dup)
    # A header that inflates to more than the limit is refused before it is read.
    big = tmp_path / "big.npz"
    with zipfile.ZipFile(big, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("header.json", b" " * (17 * 2**20))
    with pytest.raises(cg.DatasetError, match=r"header\.json declares"):
        cg.Demonstrations.load(big)
    # A header that declares 3e8 transitions: refused by max_bytes before any allocation.
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "|u1", "fortran_order": False, "shape": (3 * 10**8,)})
    forged = buf.getvalue() + b"\0" * 5
    rewrite(saved, header={"n_transitions": 3 * 10**8}, members={"states.npy": forged, "actions.npy": forged})
    with pytest.raises(cg.DatasetError, match="max_bytes"):
        cg.Demonstrations.load(saved, max_bytes=10**6)
    with pytest.raises(cg.DatasetError, match="truncated"):  # within the limit: read, found short
        cg.Demonstrations.load(saved)
    # An absurd state space for the arrays: refused, naming the limit.
    rewrite(saved, header={"n_states": 10**12, "n_transitions": 5})
    with pytest.raises(cg.DatasetError, match="count table"):
        cg.Demonstrations.load(saved)
    with pytest.raises(ValueError, match="max_bytes"):
        cg.Demonstrations.load(saved, max_bytes=-1)
    assert issubclass(cg.DatasetError, ValueError)


# -- Minari -----------------------------------------------------------------------------------
@pytest.fixture
def minari_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path / "minari"


def test_minari_round_trip_is_exact(minari_dir: Path) -> None:
    d = demos(episode_starts=[0, 2, 3, 5], final_states=[3, 0, 2], terminated=[True, False, True])
    dataset = d.to_minari("centroid/toy-v0", env=gym.make("FrozenLake-v1"), author="tests")
    assert (minari_dir / "centroid" / "toy-v0").is_dir()
    assert dataset.total_episodes == 3 and dataset.total_steps == 5
    assert cg.Demonstrations.from_minari("centroid/toy-v0") == d
    assert cg.Demonstrations.from_minari(dataset) == d
    episode = next(dataset.iterate_episodes())
    assert episode.observations.tolist() == [0, 1, 3] and episode.terminations.tolist() == [False, True]


def test_minari_refuses_what_it_cannot_hold(minari_dir: Path) -> None:
    with pytest.raises(ValueError, match="final_states and terminated"):
        demos().to_minari("centroid/a-v0")
    with pytest.raises(ValueError, match="empty episodes"):
        demos(final_states=[1, 0, 2], terminated=[True, False, False]).to_minari("centroid/b-v0")
    d = demos(episode_starts=[0, 2, 3, 5], final_states=[3, 0, 2], terminated=[True, False, True])
    with pytest.raises(ValueError, match="rewards"):
        d.to_minari("centroid/c-v0", rewards=[1.0, 2.0])


def test_minari_foreign_datasets(minari_dir: Path) -> None:
    import minari
    from gymnasium import spaces
    from minari.data_collector import EpisodeBuffer

    # A dataset written by Minari directly: Discrete spaces with offsets.
    buffers = [
        EpisodeBuffer(observations=np.array([5, 6, 7]), actions=np.array([11, 10]), rewards=[0.0, 1.0],
                      terminations=[False, False], truncations=[False, True], infos={}),
        EpisodeBuffer(observations=np.array([7, 5]), actions=np.array([10]), rewards=[0.0],
                      terminations=[True], truncations=[False], infos={}),
    ]
    with pytest.warns(UserWarning):
        minari.create_dataset_from_buffers("foreign/discrete-v0", buffers,
                                           observation_space=spaces.Discrete(3, start=5),
                                           action_space=spaces.Discrete(2, start=10))
    d = cg.Demonstrations.from_minari("foreign/discrete-v0")
    assert d.states.tolist() == [0, 1, 2] and d.actions.tolist() == [1, 0, 0]
    assert d.episode_starts.tolist() == [0, 2, 3] and d.final_states.tolist() == [2, 0]
    assert d.terminated.tolist() == [False, True] and (d.n_states, d.n_actions) == (3, 2)
    assert d.metadata["minari_dataset_id"] == "foreign/discrete-v0"

    # One-hot Box observations, mapped by a state_fn.
    eye = np.eye(4, dtype=np.float32)
    buffers = [EpisodeBuffer(observations=eye[[0, 3, 2]], actions=np.array([1, 0]), rewards=[0.0, 0.0],
                             terminations=[False, True], truncations=[False, False], infos={})]
    with pytest.warns(UserWarning):
        minari.create_dataset_from_buffers("foreign/onehot-v0", buffers,
                                           observation_space=spaces.Box(0, 1, (4,), np.float32),
                                           action_space=spaces.Discrete(2))
    with pytest.raises(TypeError, match="state_fn"):
        cg.Demonstrations.from_minari("foreign/onehot-v0")
    d = cg.Demonstrations.from_minari("foreign/onehot-v0", state_fn=lambda env, obs: int(np.argmax(obs)),
                                      n_states=4)
    assert d.states.tolist() == [0, 3] and d.final_states.tolist() == [2] and d.terminated.tolist() == [True]
    with pytest.raises(ValueError, match="states must lie"):
        cg.Demonstrations.from_minari("foreign/onehot-v0", state_fn=lambda env, obs: 7, n_states=4)
    with pytest.raises(TypeError, match="state_fn must return integer"):  # not truncated to 0
        cg.Demonstrations.from_minari("foreign/onehot-v0", state_fn=lambda env, obs: 0.5, n_states=4)


def test_module_names_are_public() -> None:
    assert cg.Demonstrations is data_mod.Demonstrations and cg.DatasetError is data_mod.DatasetError


def test_atomic_open_leaves_the_old_file_when_the_write_fails(tmp_path):
    from centroid_gym._io import atomic_open

    target = tmp_path / "out.txt"
    with atomic_open(target, "w") as fh:
        fh.write("first")
    with pytest.raises(RuntimeError), atomic_open(target, "w") as fh:
        fh.write("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]  # no temporary left
