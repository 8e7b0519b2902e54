"""Expert demonstrations: the dataset the estimators count from.

:class:`Demonstrations` holds ``N`` trajectories flat, the way the paper's estimators
(Algorithms ``alg: opt``, ``alg: mce``, ``alg: birl``) consume them: one ``states`` and
one ``actions`` array of all transitions, and episode offsets. It is saved as a single
file of plain arrays and JSON metadata (no pickle: loading never executes code), and
converts to and from Minari datasets.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from centroid_gym._archive import (
    DEFAULT_MAX_BYTES,
    MAX_HEADER_VALUES,
    ArchiveReader,
    DatasetError,
    compress_level,
    library_version,
    smallest_unsigned,
    write_archive,
)
from centroid_gym._checks import check_int, check_rng, describe

__all__ = ["DatasetError", "Demonstrations"]


def _as_index_array(x: Any, *, name: str) -> np.ndarray:
    """``x`` as a 1-D int64 array; converted only when no value changes."""
    arr = np.asarray(x)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got {describe(arr)}")
    # A fresh array from astype, or a read-only one owning its data (another dataset's),
    # needs no defensive copy.
    owned = False
    if arr.dtype == np.int64:
        owned = not arr.flags.writeable and (arr.flags.owndata or isinstance(arr.base, bytes))
    elif arr.dtype.kind in "iu":
        if arr.dtype == np.uint64 and arr.size and arr.max() > np.iinfo(np.int64).max:
            raise ValueError(f"{name} must fit in int64, got the value {arr.max()}")
        arr, owned = arr.astype(np.int64), True
    elif arr.dtype.kind == "f":
        # Floats are accepted only when every value is an integer int64 holds exactly.
        if arr.size and not (np.all(np.isfinite(arr)) and np.all(arr == np.round(arr))
                             and np.abs(arr).max() < 2.0**63):
            raise TypeError(f"{name} must hold integers, got non-integer values in {describe(arr)}")
        arr, owned = arr.astype(np.int64), True
    else:
        raise TypeError(f"{name} must be an integer array, got {describe(arr)}")
    if not owned or not arr.flags.c_contiguous:
        # Copy, so later writes to the caller's array cannot change the dataset.
        arr = np.array(arr, dtype=np.int64, copy=True, order="C")
    arr.setflags(write=False)
    return arr


#: The deepest nesting of lists and dicts that metadata may have (a cycle has no end).
MAX_METADATA_DEPTH = 64


def _check_json(value: Any, path: str, depth: int = 0, seen: list[int] | None = None) -> None:
    """Refuse anything whose JSON round trip would not give back an equal value,
    nesting deeper than :data:`MAX_METADATA_DEPTH` (or a cycle), and more than
    ``MAX_HEADER_VALUES`` values in all (what a file's header may hold)."""
    if seen is None:
        seen = [0]
    seen[0] += 1
    if seen[0] > MAX_HEADER_VALUES:
        raise ValueError(
            f"metadata must hold at most {MAX_HEADER_VALUES} values (lists, dicts and scalars), "
            f"got more by {path[:80]}"
        )
    if depth > MAX_METADATA_DEPTH:
        raise ValueError(
            f"metadata must nest at most {MAX_METADATA_DEPTH} lists or dicts deep (or it contains "
            f"itself): {path[:80]}... goes deeper"
        )
    if value is None or isinstance(value, bool | str | np.bool_):
        return
    if isinstance(value, int | np.integer):
        return
    if isinstance(value, float | np.floating):
        if not math.isfinite(value):
            raise ValueError(f"metadata must be JSON: {path} is {value!r}, which JSON cannot hold")
        return
    if isinstance(value, list):
        for i, item in enumerate(value):
            _check_json(item, f"{path}[{i}]", depth + 1, seen)
        return
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise TypeError(f"metadata must be JSON: {path} has the non-string key {key!r}")
            _check_json(item, f"{path}[{key!r}]", depth + 1, seen)
        return
    raise TypeError(
        f"metadata must be JSON (dict, list, str, int, float, bool, None, or numpy scalars): {path} is "
        f"{describe(value)}"
    )


def _optional_equal(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return np.array_equal(a, b)


def _copy_json(value: Any) -> Any:
    """A deep copy, with numpy scalars as the equal Python ones (lossless)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list):
        return [_copy_json(v) for v in value]
    if isinstance(value, dict):
        return {k: _copy_json(v) for k, v in value.items()}
    return value


@dataclass(frozen=True, eq=False)
class Demonstrations:
    """``N`` expert trajectories in a tabular environment, stored flat.

    Episode ``i`` is ``states[episode_starts[i]:episode_starts[i+1]]`` with the actions
    taken there. Each transition is the state the expert was in and the action it took;
    the state an episode ends in (terminal or truncated) took no action and is not
    stored (the termination convention of :mod:`centroid_gym.mdp`). Episodes may be
    empty.

    Build one from arrays recorded anywhere::

        Demonstrations(states=s, actions=a, episode_starts=[0, 5, 9], n_states=16, n_actions=4)

    The arrays are converted to int64 (only when no value changes), checked and made
    read-only; ``metadata`` is copied. ``len(demos)`` is the number of episodes, and
    iterating yields ``(states_i, actions_i)`` per episode.

    Raises:
        ValueError, TypeError: naming the field, on a wrong shape or dtype, a state or
            action out of range, offsets that do not start at 0, end at ``T`` and
            increase, or metadata that is not JSON.
    """

    states: np.ndarray
    """``(T,)`` int64, the state of each transition, in ``[0, n_states)``."""
    actions: np.ndarray
    """``(T,)`` int64, the action taken there, in ``[0, n_actions)``."""
    episode_starts: np.ndarray
    """``(E+1,)`` int64 offsets into ``states``: first 0, last ``T``, non-decreasing."""
    n_states: int
    """Number of states ``S`` of the environment (not only the visited ones)."""
    n_actions: int
    """Number of actions ``A``."""
    metadata: dict = field(default_factory=dict)
    """JSON-able description: environment id and spec, seed, how the expert was made,
    horizon, library version. Empty by default."""
    final_states: np.ndarray | None = None
    """Optional ``(E,)`` int64: the state each episode ended in (the observation after
    its last action; the reset state of an empty episode). The recorder fills it; Minari
    export needs it, since Minari stores ``T_i + 1`` observations per episode."""
    terminated: np.ndarray | None = None
    """Optional ``(E,)`` bool: whether each episode ended by termination (else it was
    truncated, by a time limit or by stopping the recording)."""

    def __post_init__(self) -> None:
        n_states = check_int(self.n_states, name="n_states", minimum=1)
        n_actions = check_int(self.n_actions, name="n_actions", minimum=1)
        states = _as_index_array(self.states, name="states")
        actions = _as_index_array(self.actions, name="actions")
        starts = _as_index_array(self.episode_starts, name="episode_starts")
        T = states.size
        if actions.size != T:
            raise ValueError(f"actions must have the length of states ({T}), got length {actions.size}")
        if starts.size < 1 or starts[0] != 0 or starts[-1] != T:
            raise ValueError(
                f"episode_starts must run from 0 to the number of transitions ({T}), got "
                f"{describe(starts)} with first {starts[0] if starts.size else None} and last "
                f"{starts[-1] if starts.size else None}"
            )
        if starts.size > 1 and np.any(np.diff(starts) < 0):
            i = int(np.flatnonzero(np.diff(starts) < 0)[0])
            raise ValueError(
                f"episode_starts must be non-decreasing, but episode_starts[{i}] = {starts[i]} > "
                f"episode_starts[{i + 1}] = {starts[i + 1]}"
            )
        for name, arr, n in (("states", states, n_states), ("actions", actions, n_actions)):
            if T and (arr.min() < 0 or arr.max() >= n):
                i = int(np.flatnonzero((arr < 0) | (arr >= n))[0])
                raise ValueError(f"{name} must lie in [0, {n}), got {arr[i]} at transition {i}")
        E = starts.size - 1
        final_states = self.final_states
        if final_states is not None:
            final_states = _as_index_array(final_states, name="final_states")
            if final_states.size != E:
                raise ValueError(
                    f"final_states must have one entry per episode ({E}), got length {final_states.size}"
                )
            if E and (final_states.min() < 0 or final_states.max() >= n_states):
                i = int(np.flatnonzero((final_states < 0) | (final_states >= n_states))[0])
                raise ValueError(
                    f"final_states must lie in [0, {n_states}), got {final_states[i]} at episode {i}"
                )
        terminated = self.terminated
        if terminated is not None:
            terminated = np.asarray(terminated)
            if terminated.shape != (E,) or terminated.dtype != np.bool_:
                raise ValueError(
                    f"terminated must be a bool array of shape ({E},), got {describe(terminated)}"
                )
            terminated = terminated.copy()
            terminated.setflags(write=False)
        object.__setattr__(self, "final_states", final_states)
        object.__setattr__(self, "terminated", terminated)
        if not isinstance(self.metadata, dict):
            raise TypeError(f"metadata must be a dict, got {describe(self.metadata)}")
        _check_json(self.metadata, "metadata")
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "actions", actions)
        object.__setattr__(self, "episode_starts", starts)
        object.__setattr__(self, "n_states", n_states)
        object.__setattr__(self, "n_actions", n_actions)
        object.__setattr__(self, "metadata", _copy_json(self.metadata))

    # -- views -------------------------------------------------------------------------
    def __len__(self) -> int:
        """The number of episodes ``E``."""
        return self.episode_starts.size - 1

    @property
    def n_transitions(self) -> int:
        """The number of transitions ``T`` (state-action pairs) over all episodes."""
        return self.states.size

    @property
    def episode_lengths(self) -> np.ndarray:
        """``(E,)`` int64, the number of transitions of each episode."""
        return np.diff(self.episode_starts)

    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """``(states_i, actions_i)`` for each episode (read-only views)."""
        b = self.episode_starts
        for i in range(len(self)):
            yield self.states[b[i] : b[i + 1]], self.actions[b[i] : b[i + 1]]

    def episode(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """``(states_i, actions_i)`` of episode ``i`` (negative indices count from the end)."""
        i = check_int(i, name="i")
        E = len(self)
        if not -E <= i < E:
            raise IndexError(f"episode index must be in [{-E}, {E}), got {i}")
        i %= E
        lo, hi = self.episode_starts[i], self.episode_starts[i + 1]
        return self.states[lo:hi], self.actions[lo:hi]

    def episode_index(self) -> np.ndarray:
        """``(T,)`` int64: the episode of each transition."""
        return np.repeat(np.arange(len(self), dtype=np.int64), self.episode_lengths)

    def __eq__(self, other: object) -> bool:
        """Exact equality of the arrays, the sizes and the metadata."""
        if not isinstance(other, Demonstrations):
            return NotImplemented
        return (
            self.n_states == other.n_states
            and self.n_actions == other.n_actions
            and np.array_equal(self.episode_starts, other.episode_starts)
            and np.array_equal(self.states, other.states)
            and np.array_equal(self.actions, other.actions)
            and self.metadata == other.metadata
            and _optional_equal(self.final_states, other.final_states)
            and _optional_equal(self.terminated, other.terminated)
        )

    __hash__ = None  # type: ignore[assignment]  # equal datasets need not hash alike cheaply

    def __repr__(self) -> str:
        return (
            f"Demonstrations(n_episodes={len(self)}, n_transitions={self.n_transitions}, "
            f"n_states={self.n_states}, n_actions={self.n_actions}, metadata keys={sorted(self.metadata)})"
        )

    # -- combining ---------------------------------------------------------------------
    @staticmethod
    def concat(parts: Sequence[Demonstrations]) -> Demonstrations:
        """The episodes of every dataset in ``parts``, in order.

        All parts must have the same ``n_states`` and ``n_actions``. The metadata is the
        parts' common metadata when they all agree, else ``{"parts": [m_1, m_2, ...]}``.
        """
        parts = list(parts)
        if not parts:
            raise ValueError("parts must hold at least one Demonstrations, got an empty sequence")
        for i, p in enumerate(parts):
            if not isinstance(p, Demonstrations):
                raise TypeError(f"parts[{i}] must be a Demonstrations, got {describe(p)}")
            if (p.n_states, p.n_actions) != (parts[0].n_states, parts[0].n_actions):
                raise ValueError(
                    f"parts must share n_states and n_actions: parts[0] has ({parts[0].n_states}, "
                    f"{parts[0].n_actions}), parts[{i}] has ({p.n_states}, {p.n_actions})"
                )
        offsets = np.cumsum([0] + [p.n_transitions for p in parts[:-1]])
        starts = np.concatenate(
            [[0]] + [p.episode_starts[1:] + off for p, off in zip(parts, offsets, strict=True)]
        )
        same = all(p.metadata == parts[0].metadata for p in parts)
        # The optional per-episode fields are kept when every part has them.
        finals = [p.final_states for p in parts]
        terms = [p.terminated for p in parts]
        return Demonstrations(
            states=np.concatenate([p.states for p in parts]),
            actions=np.concatenate([p.actions for p in parts]),
            episode_starts=starts.astype(np.int64),
            n_states=parts[0].n_states,
            n_actions=parts[0].n_actions,
            metadata=parts[0].metadata if same else {"parts": [p.metadata for p in parts]},
            final_states=None if any(f is None for f in finals) else np.concatenate(finals),
            terminated=None if any(t is None for t in terms) else np.concatenate(terms),
        )

    def select(self, episodes: Any) -> Demonstrations:
        """The dataset of the given episodes, in the given order (repeats allowed).

        Args:
            episodes: ``(k,)`` episode indices in ``[0, E)``.
        """
        idx = _as_index_array(episodes, name="episodes")
        E = len(self)
        if idx.size and (idx.min() < 0 or idx.max() >= E):
            raise ValueError(f"episodes must be indices in [0, {E}), got {idx[(idx < 0) | (idx >= E)][0]}")
        lo, lengths = self.episode_starts[:-1][idx], self.episode_lengths[idx]
        starts = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
        # Flat positions of every selected transition, without a loop over episodes.
        pos = np.arange(starts[-1], dtype=np.int64) - np.repeat(starts[:-1] - lo, lengths)
        return Demonstrations(
            states=self.states[pos],
            actions=self.actions[pos],
            episode_starts=starts,
            n_states=self.n_states,
            n_actions=self.n_actions,
            metadata=self.metadata,
            final_states=None if self.final_states is None else self.final_states[idx],
            terminated=None if self.terminated is None else self.terminated[idx],
        )

    def subsample(self, n_episodes: int, *, rng: np.random.Generator) -> Demonstrations:
        """``n_episodes`` distinct episodes drawn uniformly without replacement, kept in
        their original order (a smaller batch ``N`` for sample-complexity studies).

        Args:
            n_episodes: how many, in ``[0, E]``.
            rng: the source of randomness.
        """
        n = check_int(n_episodes, name="n_episodes", minimum=0)
        if n > len(self):
            raise ValueError(f"n_episodes must be at most the number of episodes ({len(self)}), got {n}")
        check_rng(rng)
        return self.select(np.sort(rng.choice(len(self), size=n, replace=False)))

    # -- files -------------------------------------------------------------------------
    def save(self, path: str | os.PathLike, *, compress: bool | int = False) -> None:
        """Write the dataset to one file at ``path`` (any name; ``.npz`` is customary).

        The file is a zip archive (readable by ``numpy.load``) of ``header.json`` (format
        name, schema version, sizes, metadata) and one ``.npy`` array per field, each
        in the smallest unsigned dtype that holds it (one byte per state for
        ``S <= 256``; int64 is restored on load). No pickle anywhere. The file is
        written to a temporary file in the same folder and renamed over ``path``, so an
        interrupted save leaves the old file (or none), never half a file. The same
        dataset always gives the same bytes.

        Args:
            path: where to write: a new name in an existing folder, a regular file
                (replaced; its permission bits are kept, a new file gets ``0o666``
                minus the umask) or a symbolic link to one (its target is replaced).
                See ``docs/reliability.md``.
            compress: deflate the arrays (smaller, slower to write): ``True`` at the
                default zlib level (6, chosen by measurement), or a level 1-9.

        Raises:
            ValueError: if ``path`` is empty, or is a folder, a FIFO, a device or a
                socket (never replaced).
            FileNotFoundError: if the folder of ``path`` does not exist.
            TypeError: if ``compress`` is not a bool or a level 1-9.
        """
        header = {
            "format": FORMAT_NAME,
            "schema_version": SCHEMA_VERSION,
            "library_version": library_version(),
            "n_states": self.n_states,
            "n_actions": self.n_actions,
            "n_episodes": len(self),
            "n_transitions": self.n_transitions,
            "metadata": self.metadata,
        }
        arrays = {
            "states": self.states.astype(smallest_unsigned(self.n_states - 1)),
            "actions": self.actions.astype(smallest_unsigned(self.n_actions - 1)),
            "episode_starts": self.episode_starts.astype(smallest_unsigned(self.n_transitions)),
        }
        if self.final_states is not None:
            arrays["final_states"] = self.final_states.astype(smallest_unsigned(self.n_states - 1))
        if self.terminated is not None:
            arrays["terminated"] = self.terminated.view(np.uint8)
        write_archive(path, header, arrays, compress_level=compress_level(compress))

    @staticmethod
    def load(path: str | os.PathLike, *, max_bytes: int | None = DEFAULT_MAX_BYTES) -> Demonstrations:
        """Read a dataset written by :meth:`save`.

        Args:
            path: the file.
            max_bytes: the most bytes the file's arrays may take in memory once read
                (8 bytes an entry, as int64: 8 GiB by default, about 5 * 10^8
                transitions), and the most that its ``(n_states, n_actions)`` count
                table may take (8 bytes an entry); a file that declares more is refused
                before anything is allocated. Raise it for bigger datasets; ``None``
                removes the limit. The header may hold at most 16 MiB whatever
                ``max_bytes`` says.

        Raises:
            FileNotFoundError: if there is no file at ``path``.
            DatasetError: if the file is not a dataset of this format (another zip or
                ``.npz``, any other file, a folder or a device), is truncated or
                corrupted (checksums are verified), holds inconsistent arrays, declares
                more than ``max_bytes``, or was written with a newer schema version than
                this library reads. The message says which.
        """
        with ArchiveReader(
            path,
            format_name=FORMAT_NAME,
            schema_version=SCHEMA_VERSION,
            what="a demonstrations file",
            required=_REQUIRED,
            optional=_OPTIONAL,
            max_bytes=max_bytes,
        ) as archive:
            return _read(archive)

    # -- Minari ------------------------------------------------------------------------
    def to_minari(
        self,
        dataset_id: str,
        *,
        env: Any = None,
        rewards: Any = None,
        data_format: str | None = None,
        **minari_kwargs: Any,
    ) -> Any:
        """Write the dataset as a local Minari dataset (no network) and return it.

        It goes under ``MINARI_DATASETS_PATH`` (Minari's default folder when unset).
        Observations are the states (``Discrete(n_states)``) and actions
        ``Discrete(n_actions)``; each episode stores its ``T_i + 1`` observations, the
        last one from ``final_states``, and ends terminated or truncated as
        ``terminated`` says. :meth:`from_minari` reads it back exactly, metadata
        included (kept as JSON under the Minari metadata key ``"centroid_gym"``).

        Args:
            dataset_id: the Minari id, ``(namespace/)(env_name/)name-v(version)``.
            env: optional environment, id or ``EnvSpec`` the data came from (Minari
                records its spec; ``recover_environment`` re-creates it).
            rewards: optional ``(T,)`` rewards to store; demonstrations carry none,
                so zeros are stored by default.
            data_format: Minari storage, ``"hdf5"`` (default) or ``"arrow"`` (both
                installed by the ``minari`` extra).
            **minari_kwargs: passed to ``minari.create_dataset_from_buffers``
                (``author``, ``description``, ``algorithm_name``, ...).

        Raises:
            ValueError: if the dataset has no ``final_states``/``terminated`` (build it
                with the recorder, or pass them), has empty episodes (Minari cannot hold
                them), or ``rewards`` has the wrong shape; Minari's own error if the id
                is taken. A failed call leaves no dataset folder behind.
        """
        import minari
        from gymnasium import spaces
        from minari.data_collector import EpisodeBuffer

        from centroid_gym._checks import as_float_array

        if self.final_states is None or self.terminated is None:
            raise ValueError(
                "to_minari needs final_states and terminated (Minari stores the last observation "
                "of each episode and how it ended); record with ExpertRecorder or pass them"
            )
        lengths = self.episode_lengths
        if lengths.size and lengths.min() == 0:
            raise ValueError(
                f"to_minari cannot store empty episodes (episode {int(np.argmin(lengths))} has no "
                "transition); drop them first, e.g. with select()"
            )
        if rewards is None:
            r = np.zeros(self.n_transitions)
        else:
            r = as_float_array(rewards, name="rewards", shape=(self.n_transitions,))
        if "env" in minari_kwargs:
            raise TypeError("pass env= as a keyword of to_minari, not inside minari_kwargs")
        b = self.episode_starts
        buffers = []
        for i in range(len(self)):
            lo, hi = int(b[i]), int(b[i + 1])
            n = hi - lo
            ends = np.zeros(n, dtype=bool)
            ends[-1] = True
            buffers.append(
                EpisodeBuffer(
                    id=i,
                    observations=np.append(self.states[lo:hi], self.final_states[i]),
                    actions=self.actions[lo:hi].copy(),
                    rewards=r[lo:hi].tolist(),
                    terminations=(ends & bool(self.terminated[i])).tolist(),
                    truncations=(ends & (not self.terminated[i])).tolist(),
                    infos={},
                )
            )
        kwargs: dict[str, Any] = {"algorithm_name": "centroid-gym", "description": "expert demonstrations"}
        kwargs.update(minari_kwargs)
        if data_format is not None:
            kwargs["data_format"] = data_format
        extra = {"schema_version": SCHEMA_VERSION, "n_states": self.n_states, "n_actions": self.n_actions,
                 "metadata": self.metadata}
        # Minari creates the dataset's folder first and writes into it: on any failure,
        # remove what this call created (the topmost new folder), never an existing one.
        from minari.storage import get_dataset_path

        created = Path(get_dataset_path(dataset_id))
        if created.exists():
            created = None  # Minari refuses a taken id before writing anything
        else:
            while not created.parent.exists():
                created = created.parent
        try:
            with warnings.catch_warnings():
                # Minari nags about every optional field left unset (author, permalink, ...).
                warnings.filterwarnings("ignore", message=".*is set to None", category=UserWarning)
                warnings.filterwarnings("ignore", message="env_spec is None", category=UserWarning)
                dataset = minari.create_dataset_from_buffers(
                    dataset_id,
                    buffers,
                    env=env,
                    observation_space=spaces.Discrete(self.n_states),
                    action_space=spaces.Discrete(self.n_actions),
                    **kwargs,
                )
            dataset.storage.update_metadata({MINARI_KEY: json.dumps(extra)})
        except BaseException:
            if created is not None:
                shutil.rmtree(created, ignore_errors=True)
            raise
        return dataset

    @staticmethod
    def from_minari(
        dataset_or_id: Any,
        *,
        state_fn: Any = None,
        n_states: int | None = None,
        env: Any = None,
    ) -> Demonstrations:
        """Read a Minari dataset (a ``MinariDataset`` or a local id; no download).

        Works for any dataset with a ``Discrete`` action space whose observations are
        ``Discrete`` states, or can be mapped to states by ``state_fn(env, obs) -> int``
        (called once per observation with the ``env`` given here, ``None`` by default:
        pass ``dataset.recover_environment()`` if the function needs one; ``n_states``
        is then required). Rewards are not kept. Datasets written by :meth:`to_minari`
        come back exactly.

        Raises:
            TypeError: on a non-``Discrete`` action space, non-``Discrete``
                observations without ``state_fn`` (or with it but without ``n_states``),
                or a ``state_fn`` that returns something other than integers.
            ValueError: on a state out of range.
            FileNotFoundError: if no local dataset has this id.
        """
        import minari
        from gymnasium import spaces

        dataset = minari.load_dataset(dataset_or_id) if isinstance(dataset_or_id, str) else dataset_or_id
        if not hasattr(dataset, "iterate_episodes"):
            raise TypeError(f"dataset_or_id must be a MinariDataset or a local dataset id, got {dataset!r}")
        obs_space, act_space = dataset.observation_space, dataset.action_space
        if not isinstance(act_space, spaces.Discrete):
            raise TypeError(f"the dataset's action space must be Discrete, got {act_space!r}")
        raw = dataset.storage.metadata
        saved = json.loads(raw[MINARI_KEY]) if MINARI_KEY in raw else None
        if state_fn is None:
            if not isinstance(obs_space, spaces.Discrete):
                raise TypeError(
                    "state_fn is required when the dataset's observations are not Discrete: pass "
                    f"state_fn(env, obs) -> int and n_states; the observation space is {obs_space!r}"
                )
            S = int(obs_space.n) if saved is None else int(saved["n_states"])
            obs_start = int(obs_space.start)
        else:
            if not callable(state_fn):
                raise TypeError(
                    f"state_fn must be callable as state_fn(env, obs) -> int, got {describe(state_fn)}"
                )
            if n_states is None:
                raise TypeError("n_states is required with a state_fn when reading a Minari dataset")
            S = check_int(n_states, name="n_states", minimum=1)
        A = int(act_space.n) if saved is None else int(saved["n_actions"])
        act_start = int(act_space.start)
        states, actions, finals, terms, lengths = [], [], [], [], []
        for episode in dataset.iterate_episodes():
            n = len(episode)
            if state_fn is None:
                obs = np.asarray(episode.observations, dtype=np.int64).reshape(n + 1) - obs_start
            else:
                obs = np.asarray([state_fn(env, _index(episode.observations, t)) for t in range(n + 1)])
                # Integers only (as for the recorder's state_fn): a cast would truncate 2.7 to 2.
                if obs.dtype.kind not in "iu":
                    raise TypeError(f"state_fn must return integer states, got {describe(obs)}")
                obs = obs.astype(np.int64)
            states.append(obs[:-1])
            finals.append(obs[-1])
            actions.append(np.asarray(episode.actions, dtype=np.int64).reshape(n) - act_start)
            terms.append(bool(n and episode.terminations[-1]))
            lengths.append(n)
        if saved is not None:
            metadata = saved["metadata"]
        else:
            spec = dataset.spec.env_spec if hasattr(dataset, "spec") else None
            metadata = {
                "minari_dataset_id": dataset.id,
                "env_id": None if spec is None else spec.id,
                "env_spec": None if spec is None else spec.to_json(),
            }
        empty = np.zeros(0, dtype=np.int64)
        return Demonstrations(
            states=np.concatenate(states) if states else empty,
            actions=np.concatenate(actions) if actions else empty,
            episode_starts=np.concatenate([[0], np.cumsum(lengths, dtype=np.int64)]),
            n_states=S,
            n_actions=A,
            metadata=metadata,
            final_states=np.asarray(finals, dtype=np.int64),
            terminated=np.asarray(terms, dtype=bool),
        )


def _index(tree: Any, t: int) -> Any:
    """Observation ``t`` of an episode's observations (arrays, dicts or tuples of them)."""
    if isinstance(tree, dict):
        return {k: _index(v, t) for k, v in tree.items()}
    if isinstance(tree, tuple):
        return tuple(_index(v, t) for v in tree)
    return tree[t]


#: The Minari metadata key under which :meth:`Demonstrations.to_minari` keeps its own.
MINARI_KEY = "centroid_gym"

#: The ``format`` value of a demonstrations file's header.
FORMAT_NAME = "centroid-gym.demonstrations"
#: The schema version this library writes; it reads every version up to this one.
SCHEMA_VERSION = 1
_REQUIRED = ("states", "actions", "episode_starts")
_OPTIONAL = ("final_states", "terminated")


def _read(archive: ArchiveReader) -> Demonstrations:
    path, names = archive.path, archive.names
    T = archive.header_int("n_transitions")
    E = archive.header_int("n_episodes")
    n_states = archive.header_int("n_states", minimum=1)
    n_actions = archive.header_int("n_actions", minimum=1)
    # The spaces may be larger than what was visited, but every estimator makes an
    # (S, A) table: a forged header must not make it ask for terabytes.
    archive.check_table(n_states * n_actions, what="an (n_states, n_actions) count table")
    lengths = {"states": T, "actions": T, "episode_starts": E + 1, "final_states": E, "terminated": E}
    fields = {
        n: archive.read_array(n, (lengths[n],), kind="u")
        for n in (*_REQUIRED, *_OPTIONAL)
        if f"{n}.npy" in names
    }
    if "terminated" in fields:
        if fields["terminated"].size and fields["terminated"].max() > 1:
            raise DatasetError(f"{path!r}: member terminated.npy must hold 0 or 1 only")
        fields["terminated"] = fields["terminated"].astype(bool)
    for arr in fields.values():
        arr.setflags(write=False)  # fresh arrays of the loader's own: Demonstrations need not copy them
    try:
        return Demonstrations(
            n_states=n_states,
            n_actions=n_actions,
            metadata=archive.header.get("metadata", {}),
            **fields,
        )
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"{path!r} holds an inconsistent dataset: {exc}") from exc
