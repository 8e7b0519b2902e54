"""Sufficient statistics of demonstrations: the counts every estimator starts from.

The estimators of Algorithms ``alg: opt``, ``alg: mce`` and ``alg: birl`` read a dataset
only through its counts ``N(s, a)``: over every occurrence (the paper's practice) or over
the first visit of each state in each trajectory (equation ``eq: def N sa``, what the
theorems analyse). :class:`Counts` holds both, with the number of episodes, so a dataset
of 10^9 steps shrinks to two ``(S, A)`` tables that

* add exactly: ``Counts.from_demonstrations(a) + Counts.from_demonstrations(b)`` equals
  ``Counts.from_demonstrations(Demonstrations.concat([a, b]))`` (first visits are counted
  per episode, and no episode spans two datasets), so shards collected on many machines
  are summed on the driver;
* save and load like datasets (the library's archive format: no pickle, written
  atomically, checksummed, bounded on load);
* go to :func:`~centroid_gym.estimate_centroid` in place of the demonstrations, with
  identical results.

The counting kernels live here, written once; :mod:`centroid_gym.centroids` imports them.
"""

from __future__ import annotations

import contextvars
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from centroid_gym._archive import (
    DEFAULT_MAX_BYTES,
    ArchiveReader,
    DatasetError,
    compress_level,
    library_version,
    smallest_unsigned,
    write_archive,
)
from centroid_gym._checks import check_bool, check_int, describe
from centroid_gym.data import Demonstrations, _check_json, _copy_json

__all__ = ["Counts"]

#: Transitions per block of the first-visit count (whole episodes; cache-sized).
_FIRST_VISIT_BLOCK = 1 << 16
#: Widest packed sort key of the first-visit count; wider keys take a lexicographic sort.
_MAX_KEY_BITS = 63
#: Transitions per block of the every-visit count.
_COUNT_BLOCK = 1 << 16

#: The ``format`` value of a counts file's header.
FORMAT_NAME = "centroid-gym.counts"
#: The schema version this library writes; it reads every version up to this one.
SCHEMA_VERSION = 1


# -- the kernels --------------------------------------------------------------------------
def _every_visit_counts(demos: Demonstrations) -> np.ndarray:
    """``N(s, a)`` over every occurrence: one bincount of ``s * A + a``, built in
    cache-sized blocks so no index array of the dataset's size is ever allocated."""
    S, A, T = demos.n_states, demos.n_actions, demos.n_transitions
    states, actions = demos.states, demos.actions
    counts = np.zeros(S * A, dtype=np.int64)
    # Each block costs O(S * A) on top of its transitions: blocks of at least 4 S A.
    block = max(_COUNT_BLOCK, 4 * S * A)
    buf = np.empty(min(T, block), dtype=np.int64)
    for i in range(0, T, block):
        j = min(T, i + block)
        idx = buf[: j - i]
        np.multiply(states[i:j], A, out=idx)
        idx += actions[i:j]
        counts += np.bincount(idx, minlength=S * A)
    return counts.reshape(S, A)


def _bits(n: int) -> int:
    """Bits needed to hold the integers ``0 .. n-1``."""
    return max(1, (int(n) - 1).bit_length())


def _first_visit_counts(demos: Demonstrations) -> np.ndarray:
    """``N(s, a)`` of equation ``eq: def N sa``: per trajectory, only the action at the
    first visit of each state.

    Whole episodes are processed in cache-sized blocks. In a block, each transition is
    packed into one int64 key ``(episode, state, time, action)``; after sorting, the
    first key of each ``(episode, state)`` run is the first visit, and its low bits hold
    the action. No Python loop over transitions or episodes, no random gathers.
    """
    S, A = demos.n_states, demos.n_actions
    starts, lengths = demos.episode_starts, demos.episode_lengths
    states, actions = demos.states, demos.actions
    E = len(demos)
    # Block boundaries on episode starts, about _FIRST_VISIT_BLOCK transitions apart.
    cuts = np.unique(
        np.concatenate([np.searchsorted(starts, np.arange(0, starts[-1], _FIRST_VISIT_BLOCK)), [E]])
    )
    ba, bs = _bits(A), _bits(S)
    sa_index = np.empty(demos.n_transitions, dtype=np.int64)
    n_first = 0
    for e0, e1 in zip(cuts[:-1].tolist(), cuts[1:].tolist(), strict=True):
        i, j = int(starts[e0]), int(starts[e1])
        n = j - i
        if n == 0:
            continue
        be, bt = _bits(e1 - e0), _bits(n)
        s_blk, a_blk = states[i:j], actions[i:j]
        if be + bs + bt + ba <= _MAX_KEY_BITS:
            key = np.repeat(np.arange(e1 - e0, dtype=np.int64), lengths[e0:e1])
            key <<= bs
            key |= s_blk
            key <<= bt
            key |= np.arange(n, dtype=np.int64)
            key <<= ba
            key |= a_blk
            key.sort()
            group = key >> (bt + ba)  # (episode, state)
            first = np.empty(n, dtype=bool)
            first[0] = True
            np.not_equal(group[1:], group[:-1], out=first[1:])
            sel = key[first]
            s_first = (sel >> (bt + ba)) & ((1 << bs) - 1)
            a_first = sel & ((1 << ba) - 1)
        else:  # keys too wide to pack (huge S or A): a stable lexicographic sort
            ep = np.repeat(np.arange(e1 - e0, dtype=np.int64), lengths[e0:e1])
            order = np.lexsort((np.arange(n), s_blk, ep))
            ep_o, s_o = ep[order], s_blk[order]
            first = np.empty(n, dtype=bool)
            first[0] = True
            first[1:] = (ep_o[1:] != ep_o[:-1]) | (s_o[1:] != s_o[:-1])
            s_first, a_first = s_o[first], a_blk[order][first]
        k = s_first.size
        out = sa_index[n_first : n_first + k]
        np.multiply(s_first, A, out=out)
        out += a_first
        n_first += k
    return np.bincount(sa_index[:n_first], minlength=S * A).reshape(S, A)


# -- the type -----------------------------------------------------------------------------
_INT64_MAX = int(np.iinfo(np.int64).max)


def _exact_sum(table: np.ndarray) -> int:
    """The exact sum of a non-negative int64 table, as a Python int (numpy's would wrap)."""
    if table.size == 0:
        return 0
    if int(table.max()) <= _INT64_MAX // table.size:  # no partial sum can overflow
        return int(table.sum())
    return sum(int(v) for v in table.sum(axis=1, dtype=object))


def _add_tables(tables: Sequence[np.ndarray], *, name: str) -> np.ndarray:
    """The entrywise sum of non-negative int64 tables, refused where it overflows int64."""
    total = np.zeros(tables[0].shape, dtype=np.int64)
    for t in tables:
        room = _INT64_MAX - total  # >= 0 everywhere
        over = t > room
        if over.any():
            s, a = np.argwhere(over)[0]
            raise ValueError(
                f"the {name} counts of (s, a) = ({s}, {a}) overflow int64 when added "
                f"({int(total[s, a])} + {int(t[s, a])} > {_INT64_MAX})"
            )
        total += t
    return total


def _count_table(x: Any, *, name: str, copy: bool = True) -> np.ndarray:
    arr = np.asarray(x)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(f"{name} must be an (n_states, n_actions) array, got shape {arr.shape}")
    if arr.dtype == bool or arr.dtype.kind not in "iu":
        raise TypeError(f"{name} must hold integers, got dtype {arr.dtype}")
    if arr.size and int(arr.min()) < 0:
        raise ValueError(f"{name} must be >= 0, got a minimum of {int(arr.min())}")
    if arr.dtype.kind == "u" and arr.size and int(arr.max()) > np.iinfo(np.int64).max:
        raise ValueError(f"{name} holds counts beyond int64, got a maximum of {int(arr.max())}")
    out = arr.astype(np.int64, copy=copy)
    out.flags.writeable = False
    return out


#: True while :meth:`Counts.load` builds its result from arrays it owns (no second copy).
_OWNED: contextvars.ContextVar[bool] = contextvars.ContextVar("_OWNED", default=False)
#: Entries per block of the consistency checks.
_CHECK_BLOCK = 1 << 16


@dataclass(frozen=True, eq=False)
class Counts:
    """The counts of a set of demonstrations: all that the centroid estimators read
    (``N(s, a)`` of Algorithms ``alg: opt``, ``alg: mce``, ``alg: birl``, over every visit
    or, as in equation ``eq: def N sa``, over first visits).

    Make one with :meth:`from_demonstrations`; add shards with ``+`` (or
    :meth:`total`); pass it to :func:`~centroid_gym.estimate_centroid` instead of the
    demonstrations. The tables are copied to int64 and made read-only.

    Raises:
        ValueError, TypeError: naming the field, on tables that are not non-negative
            integer ``(S, A)`` arrays of one shape, first-visit counts above the
            every-visit ones, a state first visited in more episodes than there are, a
            state visited without a first visit, totals (or sums of parts) beyond int64,
            or metadata that is not JSON (or of more than ``MAX_HEADER_VALUES`` values).
    """

    every_visit: np.ndarray
    """``(S, A)`` int64: ``N(s, a)`` over every occurrence of ``(s, a)``."""
    first_visit: np.ndarray
    """``(S, A)`` int64: ``N(s, a)`` counting, in each episode, only the action taken at
    the first visit of each state (equation ``eq: def N sa``)."""
    n_episodes: int
    """The number of episodes ``N`` counted (empty episodes included)."""
    metadata: dict = field(default_factory=dict)
    """JSON-able description (the dataset's metadata, or how the counts were collected)."""

    def __post_init__(self) -> None:
        owned = _OWNED.get()
        every = _count_table(self.every_visit, name="every_visit", copy=not owned)
        first = _count_table(self.first_visit, name="first_visit", copy=not owned)
        if first.shape != every.shape:
            raise ValueError(
                f"first_visit must have the shape of every_visit {every.shape}, got {first.shape}"
            )
        n_episodes = check_int(self.n_episodes, name="n_episodes", minimum=0)
        if n_episodes > _INT64_MAX:
            raise ValueError(f"n_episodes must fit in int64, got {n_episodes}")
        total = _exact_sum(every)
        if total > _INT64_MAX:
            raise ValueError(f"every_visit counts {total} transitions in all, more than int64 holds")
        rows = max(1, _CHECK_BLOCK // max(1, every.shape[1]))  # blocks: no table-sized temporary
        for i in range(0, every.shape[0], rows):
            over = first[i : i + rows] > every[i : i + rows]
            if over.any():
                s, a = np.argwhere(over)[0]
                s += i
                raise ValueError(
                    f"first_visit must be <= every_visit entrywise, got {first[s, a]} > {every[s, a]} at "
                    f"(s, a) = ({s}, {a})"
                )
        per_state = first.sum(axis=1)  # <= every_visit's row sums: no overflow
        if per_state.size and int(per_state.max()) > n_episodes:
            s = int(np.argmax(per_state))
            raise ValueError(
                f"first_visit counts state {s} first visited in {int(per_state[s])} episodes, more than "
                f"n_episodes={n_episodes}"
            )
        # A state visited at all was first visited in some episode.
        unseen = (per_state == 0) & (every.sum(axis=1) > 0)  # row sums fit: the total does
        if unseen.any():
            s = int(np.flatnonzero(unseen)[0])
            raise ValueError(
                f"every_visit counts state {s} ({int(every[s].sum())} visits) but first_visit never "
                "counts its first visit: impossible counts (every visited state has a first visit, in "
                "one of n_episodes episodes)"
            )
        if not isinstance(self.metadata, dict):
            raise TypeError(f"metadata must be a dict, got {describe(self.metadata)}")
        _check_json(self.metadata, "metadata")
        object.__setattr__(self, "every_visit", every)
        object.__setattr__(self, "first_visit", first)
        object.__setattr__(self, "n_episodes", n_episodes)
        object.__setattr__(self, "metadata", _copy_json(self.metadata))

    # -- making and combining ----------------------------------------------------------
    @staticmethod
    def from_demonstrations(demos: Demonstrations) -> Counts:
        """The counts of ``demos`` (one pass for every visit, one sort for first
        visits); the metadata is the dataset's."""
        if not isinstance(demos, Demonstrations):
            raise TypeError(f"demos must be a Demonstrations, got {describe(demos)}")
        return Counts(
            every_visit=_every_visit_counts(demos),
            first_visit=_first_visit_counts(demos),
            n_episodes=len(demos),
            metadata=demos.metadata,
        )

    @staticmethod
    def total(parts: Sequence[Counts]) -> Counts:
        """The counts of all ``parts`` together: the counts of their concatenated
        datasets, exactly.

        All parts must have the same shape. The metadata follows
        :meth:`Demonstrations.concat`: the parts' common metadata when they all agree,
        else ``{"parts": [m_1, m_2, ...]}`` (a part that is itself such a merge
        contributes its list).
        """
        parts = list(parts)
        if not parts:
            raise ValueError("parts must hold at least one Counts, got an empty sequence")
        for i, p in enumerate(parts):
            if not isinstance(p, Counts):
                raise TypeError(f"parts[{i}] must be a Counts, got {describe(p)}")
            if p.shape != parts[0].shape:
                raise ValueError(
                    f"parts must share (n_states, n_actions): parts[0] has {parts[0].shape}, parts[{i}] "
                    f"has {p.shape}"
                )
        if all(p.metadata == parts[0].metadata for p in parts):
            metadata = parts[0].metadata
        else:
            metadata = {"parts": [m for p in parts for m in _parts_of(p.metadata)]}
        n_episodes = sum(p.n_episodes for p in parts)
        if n_episodes > _INT64_MAX:
            raise ValueError(f"the parts hold {n_episodes} episodes in all, more than int64 holds")
        return Counts(
            every_visit=_add_tables([p.every_visit for p in parts], name="every_visit"),
            first_visit=_add_tables([p.first_visit for p in parts], name="first_visit"),
            n_episodes=n_episodes,
            metadata=metadata,
        )

    def __add__(self, other: object) -> Counts:
        """``Counts.total([self, other])``."""
        if not isinstance(other, Counts):
            return NotImplemented
        return Counts.total([self, other])

    def __radd__(self, other: object) -> Counts:
        """``0 + counts`` is ``counts``, so ``sum([c1, c2, ...])`` works."""
        if isinstance(other, int) and not isinstance(other, bool) and other == 0:
            return self
        return NotImplemented

    # -- sizes -------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        return int(self.every_visit.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return int(self.every_visit.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        """``(S, A)``."""
        return (self.n_states, self.n_actions)

    @property
    def n_transitions(self) -> int:
        """The number of transitions ``T`` counted (the sum of :attr:`every_visit`)."""
        return _exact_sum(self.every_visit)

    def table(self, *, first_visit: bool = False) -> np.ndarray:
        """``(S, A)`` int64: :attr:`first_visit` if ``first_visit`` else :attr:`every_visit`."""
        return self.first_visit if check_bool(first_visit, name="first_visit") else self.every_visit

    def __eq__(self, other: object) -> bool:
        """Exact equality of both tables, ``n_episodes`` and the metadata."""
        if not isinstance(other, Counts):
            return NotImplemented
        return (
            self.n_episodes == other.n_episodes
            and self.shape == other.shape
            and np.array_equal(self.every_visit, other.every_visit)
            and np.array_equal(self.first_visit, other.first_visit)
            and self.metadata == other.metadata
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Counts(n_episodes={self.n_episodes}, n_transitions={self.n_transitions}, "
            f"n_states={self.n_states}, n_actions={self.n_actions}, metadata keys={sorted(self.metadata)})"
        )

    # -- files -------------------------------------------------------------------------
    def save(self, path: str | os.PathLike, *, compress: bool | int = False) -> None:
        """Write the counts to one file at ``path``, in the archive format of
        :meth:`Demonstrations.save` (zip of ``header.json`` and ``.npy`` members in the
        smallest unsigned dtype; no pickle; atomic; the same counts give the same bytes).

        Args:
            path: where to write.
            compress: deflate the arrays: ``True`` at the default zlib level, or a level 1-9.
        """
        header = {
            "format": FORMAT_NAME,
            "schema_version": SCHEMA_VERSION,
            "library_version": library_version(),
            "n_states": self.n_states,
            "n_actions": self.n_actions,
            "n_episodes": self.n_episodes,
            "n_transitions": self.n_transitions,
            "metadata": self.metadata,
        }
        top = int(self.every_visit.max(initial=0))
        arrays = {
            "every_visit": self.every_visit.astype(smallest_unsigned(top)),
            "first_visit": self.first_visit.astype(smallest_unsigned(top)),
        }
        write_archive(path, header, arrays, compress_level=compress_level(compress))

    @staticmethod
    def load(path: str | os.PathLike, *, max_bytes: int | None = DEFAULT_MAX_BYTES) -> Counts:
        """Read counts written by :meth:`save`.

        Args:
            path: the file.
            max_bytes: the most bytes the two ``(S, A)`` tables may take once read;
                ``None`` removes the limit.

        Raises:
            FileNotFoundError: if there is no file at ``path``.
            DatasetError: if the file is not a counts file (a demonstrations file, another
                zip, any other file), is truncated or corrupted, holds inconsistent
                counts, declares more than ``max_bytes``, or has a newer schema version.
        """
        with ArchiveReader(
            path,
            format_name=FORMAT_NAME,
            schema_version=SCHEMA_VERSION,
            what="a counts file",
            required=("every_visit", "first_visit"),
            max_bytes=max_bytes,
        ) as archive:
            S = archive.header_int("n_states", minimum=1)
            A = archive.header_int("n_actions", minimum=1)
            E = archive.header_int("n_episodes")
            T = archive.header_int("n_transitions")
            archive.check_table(2 * S * A, what="two (n_states, n_actions) count tables")
            every = archive.read_array("every_visit", (S, A), kind="u")
            first = archive.read_array("first_visit", (S, A), kind="u")
            # The tables were just read into arrays nobody else holds: no second copy, so
            # the peak stays within max_bytes.
            token = _OWNED.set(True)
            try:
                counts = Counts(every_visit=every, first_visit=first, n_episodes=E,
                                metadata=archive.header.get("metadata", {}))
            except (TypeError, ValueError) as exc:
                raise DatasetError(f"{archive.path!r} holds inconsistent counts: {exc}") from exc
            finally:
                _OWNED.reset(token)
            if counts.n_transitions != T:
                raise DatasetError(
                    f"{archive.path!r}: header n_transitions is {T} but the counts sum to "
                    f"{counts.n_transitions}"
                )
            return counts


def _parts_of(metadata: dict) -> list[dict]:
    """The metadata list a part contributes to a merge: its own list if it is a merge."""
    if set(metadata) == {"parts"} and isinstance(metadata["parts"], list):
        return list(metadata["parts"])
    return [metadata]
