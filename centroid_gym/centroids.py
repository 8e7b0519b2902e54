"""Reward centroids: the closed forms for a known expert, their estimators from
demonstrations, the sample-complexity bounds, and transfer in one call.

The centroid of the feasible reward set (theorems ``thr: centroid OPT``,
``thr: centroid MCE``, ``thr: centroid BIRL``, after rescaling) depends only on the
expert policy ``pi_E`` and its support ``S_E``:

* OPT: ``1`` on ``(s, pi_E(s))`` and ``0`` on the other actions for ``s in S_E``;
  ``1/A`` on every action of ``s not in S_E``, as printed in the theorem. This library
  returns that form **minus 1**: ``0``, ``-1`` and ``1/A - 1`` (see below).
* MCE: ``log pi_E(a|s)``.
* BIRL: ``log(pi_E(a|s) / max_a' pi_E(a'|s))``.

Why OPT is shifted. A centroid is defined up to a rescaling ``alpha r + beta`` (the
theorems' footnote): in the paper's infinite-horizon MDPs a constant shift adds the same
``beta / (1 - gamma)`` to every policy's value. Under the termination convention a
terminal state earns 0 whatever the reward, so a shift is no longer neutral: with the
printed form (every reward ``>= 0``) ending an episode forfeits a positive stream, and
planning in ``M`` would *avoid* the goal of any environment that terminates (breaking
proposition ``prop: int IL``). The paper's own model of a terminating episode is an
absorbing state in ``S_E`` where the expert's action earns 1 forever; shifting by ``-1``
makes that state worth exactly 0, the convention's value, so ``0 / -1 / (1/A - 1)`` is
the rescaling of the theorem that the convention reproduces faithfully. It is also the
centroid itself without any shift, up to the positive factor ``C2 / 2`` of the prior's
advantage bound (the mean advantage is 0 on the expert's action, ``C2 / 2`` on the
others, ``(A - 1)/A * C2 / 2`` off the support, with the mean of the potential ``V``
zero; ``benchmarks/verify_theory.py`` checks this by brute force). Without terminal
states the two forms give the same policies (and values differing by ``1 / (1 - gamma)``).
The MCE and BIRL forms need no shift: they are the (soft) advantage of the true reward,
a potential-based shaping whose potential is 0 on terminal states.

For MCE and BIRL the probabilities are clipped from below at ``pi_min`` (the
algorithms' ``pi_min'``), so no reward is ever infinite, and every state outside the
support gets ``log pi_min`` on every action (the value the estimators give to an
unvisited state, appendix ``apx: exps more difference``; the theorems themselves assume
``S_E = S``). The estimators (Algorithms ``alg: opt``, ``alg: mce``, ``alg: birl`` of
section ``sec: sample complexity analysis``) replace ``pi_E`` and ``S_E`` by counts.

Terminal states (the termination convention of :mod:`centroid_gym.mdp`) are reached but
no action is ever taken in them, so the expert reveals nothing there: they count as
*outside* the support, in the exact centroid as in the estimate (where they never
appear, since demonstrations record no action in them). Wherever they are terminal the
planners zero their reward anyway; the convention matters only for a target MDP in
which such a state is no longer terminal, and then it gets the agnostic value.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from centroid_gym._archive import (
    DEFAULT_MAX_BYTES,
    ArchiveReader,
    DatasetError,
    compress_level,
    library_version,
    smallest_unsigned,
    write_archive,
)
from centroid_gym._checks import (
    PROB_ATOL,
    as_bool_array,
    as_count_array,
    as_float_array,
    check_bool,
    check_choice,
    check_int,
    check_policy,
    check_positive,
    describe,
)
from centroid_gym.behavior import MODELS
from centroid_gym.counts import Counts, _every_visit_counts, _first_visit_counts
from centroid_gym.data import Demonstrations, _check_json, _copy_json
from centroid_gym.mdp import TabularMDP, check_mdp
from centroid_gym.planning import plan, policy_transitions, support

__all__ = [
    "MODELS",
    "Centroid",
    "estimate_centroid",
    "exact_centroid",
    "sample_bound",
    "transfer",
    "visit_probability",
]

#: Target-state rows per block of :func:`visit_probability` (bounds its memory).
_VISIT_BLOCK_ENTRIES = 1 << 22


@dataclass(frozen=True, eq=False)
class Centroid:
    """A reward centroid and what it was computed from.

    Made by :func:`exact_centroid` (known expert policy) or :func:`estimate_centroid`
    (demonstrations). The arrays are read-only. Pass the object itself (or its
    ``reward``) to :func:`centroid_gym.plan`, :class:`centroid_gym.CentroidReward` or any
    agent.
    """

    reward: np.ndarray
    """``(S, A)`` float64, the centroid reward: finite, every entry ``<= 0`` (for OPT and
    BIRL the most likely action of a visited state scores exactly 0)."""
    model: str
    """The model of behaviour: ``"opt"``, ``"mce"`` or ``"birl"``."""
    support: np.ndarray
    """``(S,)`` bool, the states where the expert is known to act: reachable under
    ``pi_E`` and not terminal (exact), or counted at least once (estimated)."""
    policy: np.ndarray
    """``(S, A)`` float64, the expert policy as the algorithms use it. OPT: ``pi_E``
    (exact) or ``N(s, a) / N(s)`` (estimated) on the support, uniform outside. MCE and
    BIRL: ``max(pi_min, pi_E(a|s))`` (exact) or ``max(pi_min, N(s, a) / max(1, N(s)))``
    (estimated), clipped and *not* renormalised, ``pi_min`` outside the support."""
    counts: np.ndarray
    """``(S, A)`` int64, the counts ``N(s, a)`` the estimate was made from (zeros for an
    exact centroid)."""
    pi_min: float
    """The clipping threshold ``pi_min'`` of the MCE and BIRL estimators (kept, unused,
    for OPT)."""
    first_visit: bool
    """Whether only the first visit of each state in each trajectory was counted
    (equation ``eq: def N sa``); ``False`` for the every-occurrence count and for exact
    centroids."""
    exact: bool
    """``True`` for a closed form from a known policy, ``False`` for an estimate."""
    n_episodes: int
    """The number of trajectories counted (0 for an exact centroid)."""
    source: dict = field(default_factory=dict)
    """The environment ``M`` the centroid comes from, as far as it is known:
    ``{"env_id": str, "env_kwargs": dict}`` (taken from the demonstrations' metadata by
    :func:`estimate_centroid`), empty when unknown (an exact centroid, demonstrations
    sampled from a bare :class:`~centroid_gym.TabularMDP`, a file of schema version 1).
    The command line compares it with the target it plans on."""

    def __post_init__(self) -> None:
        reward = np.array(as_float_array(self.reward, name="reward"), dtype=np.float64)  # our own copy
        if reward.ndim != 2:
            raise ValueError(f"reward must have shape (S, A), got {describe(reward)}")
        S, A = reward.shape
        if S < 1 or A < 1:  # it could be saved, but never loaded or planned on
            raise ValueError(f"reward must have at least one state and one action, got shape {reward.shape}")
        model = check_choice(self.model, MODELS, name="model")
        sup = as_bool_array(self.support, name="support", shape=(S,)).copy()
        policy = as_float_array(self.policy, name="policy", shape=(S, A)).copy()
        if policy.size and (policy.min() < 0 or policy.max() > 1):
            bad = np.argwhere((policy < 0) | (policy > 1))[0]
            raise ValueError(
                f"policy must hold probabilities in [0, 1], got {policy[tuple(bad)]} at (s, a) = "
                f"({bad[0]}, {bad[1]})"
            )
        counts = as_count_array(self.counts, name="counts", shape=(S, A))
        pi_min = _check_pi_min(self.pi_min)
        exact = check_bool(self.exact, name="exact")
        n_episodes = check_int(self.n_episodes, name="n_episodes", minimum=0)
        if exact and (counts.any() or n_episodes):
            raise ValueError(
                f"an exact centroid (exact=True) has zero counts and n_episodes=0, got counts summing to "
                f"{int(counts.sum())} and n_episodes={n_episodes}"
            )
        _check_form(model, reward, sup, policy, pi_min)
        if not isinstance(self.source, dict):
            raise TypeError(f"source must be a dict, got {describe(self.source)}")
        _check_json(self.source, "source")
        env_id = self.source.get("env_id")
        if env_id is not None and not isinstance(env_id, str):
            raise TypeError(f"source['env_id'] must be a str or None, got {describe(env_id)}")
        if not isinstance(self.source.get("env_kwargs", {}), dict):
            raise TypeError(f"source['env_kwargs'] must be a dict, got {describe(self.source['env_kwargs'])}")
        object.__setattr__(self, "source", _copy_json(self.source))
        for name, arr in (("reward", reward), ("support", sup), ("policy", policy), ("counts", counts)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "model", model)
        object.__setattr__(self, "pi_min", pi_min)
        object.__setattr__(self, "first_visit", check_bool(self.first_visit, name="first_visit"))
        object.__setattr__(self, "exact", exact)
        object.__setattr__(self, "n_episodes", n_episodes)

    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        return self.reward.shape[0]

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return self.reward.shape[1]

    @property
    def partial_support(self) -> bool:
        """Whether some state lies outside the support. There the reward is ``1/A - 1``
        (OPT: ``thr: centroid OPT``'s ``1/A``, shifted) or ``log pi_min`` (MCE, BIRL: beyond the
        theorems' assumption ``S_E = S``, the limit of the estimators)."""
        return not bool(self.support.all())

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        """The reward, so ``np.asarray(centroid)`` and every function taking a reward
        array accept a :class:`Centroid`."""
        return np.array(self.reward, dtype=dtype, copy=True)

    def __repr__(self) -> str:
        kind = "exact" if self.exact else f"estimated from {self.n_episodes} episodes"
        count = ", first_visit" if self.first_visit else ""
        return (
            f"Centroid(model={self.model!r}, n_states={self.n_states}, n_actions={self.n_actions}, "
            f"{kind}{count}, support={int(self.support.sum())}/{self.n_states}, pi_min={self.pi_min:g})"
        )

    # -- files -------------------------------------------------------------------------
    # Not fields: the header's format name and the newest schema version this library reads.
    _FORMAT_NAME = "centroid-gym.centroid"
    # Version 2 adds ``source``; version 1 files load with an empty one.
    _SCHEMA_VERSION = 2

    def save(self, path: str | os.PathLike[str], *, compress: bool | int = False) -> None:
        """Write the centroid to one file at ``path`` (``.npz`` is customary), in the
        archive format of :meth:`Demonstrations.save <centroid_gym.Demonstrations.save>`.

        A zip of ``header.json`` (format name, schema version, library version, sizes and
        the scalar fields) and one ``.npy`` member per array: ``reward`` and ``policy`` as
        float64, ``support`` as bytes, ``counts`` in the narrowest unsigned dtype. No
        pickle; every member carries a CRC checked on load; the file is written to a
        temporary file beside ``path`` and renamed over it, so an interrupted save leaves
        the old file or none. The same centroid always gives the same bytes.

        Args:
            path: where to write.
            compress: deflate the arrays: ``True`` at the default zlib level, or a level 1-9.
        """
        level = compress_level(compress)
        header = {
            "format": self._FORMAT_NAME,
            "schema_version": self._SCHEMA_VERSION,
            "library_version": library_version(),
            "n_states": self.n_states,
            "n_actions": self.n_actions,
            "model": self.model,
            "pi_min": self.pi_min,
            "first_visit": self.first_visit,
            "exact": self.exact,
            "n_episodes": self.n_episodes,
            "source": self.source,
        }
        top = int(self.counts.max()) if self.counts.size else 0
        arrays = {
            "reward": self.reward,
            "policy": self.policy,
            "support": self.support.view(np.uint8),
            "counts": self.counts.astype(smallest_unsigned(top)),
        }
        write_archive(path, header, arrays, compress_level=level)

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, max_bytes: int | None = DEFAULT_MAX_BYTES) -> Centroid:
        """Read a centroid written by :meth:`save`.

        Args:
            path: the file.
            max_bytes: the most bytes its arrays may take once read (8 GiB by default,
                as for datasets); a file declaring more is refused before anything is
                allocated. ``None`` removes the limit.

        Raises:
            FileNotFoundError: if there is no file at ``path``.
            DatasetError: if the file is not a centroid file (a dataset, another zip,
                any other file), is truncated or corrupted (checksums are verified),
                holds arrays that do not make a valid :class:`Centroid`, or was written
                with a newer schema version than this library reads.
        """
        with ArchiveReader(
            path,
            format_name=cls._FORMAT_NAME,
            schema_version=cls._SCHEMA_VERSION,
            what="a centroid file",
            required=("reward", "policy", "support", "counts"),
            max_bytes=max_bytes,
        ) as archive:
            S = archive.header_int("n_states", minimum=1)
            A = archive.header_int("n_actions", minimum=1)
            archive.check_table(4 * S * A, what="centroid arrays")  # reward, policy, counts, support
            reward = archive.read_array("reward", (S, A), kind="f")
            policy = archive.read_array("policy", (S, A), kind="f")
            support = archive.read_array("support", (S,), kind="u")
            counts = archive.read_array("counts", (S, A), kind="u")
            h = archive.header
            if support.size and support.max() > 1:
                raise DatasetError(f"{archive.path!r}: member support.npy must hold 0 or 1 only")
            flags = {k: h.get(k) for k in ("first_visit", "exact")}
            bad = [k for k, v in flags.items() if not isinstance(v, bool)]
            if bad:
                raise DatasetError(
                    f"{archive.path!r}: header {bad[0]} must be true or false, got {h.get(bad[0])!r}"
                )
            source = h.get("source", {}) if h["schema_version"] >= 2 else {}
            try:
                return cls(
                    reward=reward,
                    model=h.get("model"),
                    support=support.astype(bool),
                    policy=policy,
                    counts=counts,
                    pi_min=h.get("pi_min"),
                    n_episodes=archive.header_int("n_episodes"),
                    source=source,
                    **flags,
                )
            except (TypeError, ValueError) as exc:
                raise DatasetError(f"{archive.path!r} holds an invalid centroid: {exc}") from exc


# -- the closed forms ---------------------------------------------------------------------
#: Slack of the form checks of :class:`Centroid` (the library's own centroids meet them
#: exactly; the slack admits rows that are distributions to ``PROB_ATOL`` per entry).
_FORM_ATOL = 1e-6


def _first_bad(mask: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _check_form(model: str, reward: np.ndarray, sup: np.ndarray, policy: np.ndarray, pi_min: float) -> None:
    """Refuse fields outside the documented form of a centroid (the class docstring):
    every reward in ``[-1, 0]`` (OPT) or ``[log pi_min, 0]`` (MCE, BIRL), a visited
    state's best action at exactly 0 (OPT, BIRL), OPT policy rows that are
    distributions, MCE and BIRL policies clipped at ``pi_min`` (rows summing to
    ``[1, 1 + A pi_min]`` on the support, ``pi_min`` everywhere outside it)."""
    S, A = reward.shape
    low = -1.0 if model == "opt" else math.log(pi_min)
    out = (reward > 0) | (reward < low - _FORM_ATOL * max(1.0, abs(low)))
    if out.any():
        s, a = _first_bad(out)
        raise ValueError(
            f"reward of a {model!r} centroid must lie in [{low:.6g}, 0], got {reward[s, a]:.6g} at "
            f"(s, a) = ({s}, {a})"
        )
    if model in ("opt", "birl"):
        top = reward.max(axis=1)
        off = sup & (top != 0.0)
        if off.any():
            s = int(np.flatnonzero(off)[0])
            raise ValueError(
                f"reward of a {model!r} centroid must be exactly 0 on the best action of every support "
                f"state, got a maximum of {top[s]:.6g} in state {s}"
            )
    rows = policy.sum(axis=1)
    if model == "opt":
        lo, hi = np.ones(S), np.ones(S)
    else:
        if (policy < pi_min - _FORM_ATOL * pi_min).any():
            s, a = _first_bad(policy < pi_min - _FORM_ATOL * pi_min)
            raise ValueError(
                f"policy of a {model!r} centroid is clipped at pi_min={pi_min:g}, got {policy[s, a]:.6g} "
                f"at (s, a) = ({s}, {a})"
            )
        lo = np.where(sup, 1.0, A * pi_min)
        hi = np.where(sup, 1.0 + A * pi_min, A * pi_min)
    bad = (rows < lo - _FORM_ATOL) | (rows > hi + _FORM_ATOL)
    if bad.any():
        s = int(np.flatnonzero(bad)[0])
        want = "1" if lo[s] == hi[s] else f"[{lo[s]:.6g}, {hi[s]:.6g}]"
        where = "" if model == "opt" else (" (a support state)" if sup[s] else " (outside the support)")
        raise ValueError(
            f"policy rows of a {model!r} centroid must sum to {want}, got {rows[s]:.6g} in state {s}{where}"
        )


def _check_pi_min(pi_min: Any) -> float:
    v = check_positive(pi_min, name="pi_min")
    if v > 1.0:
        raise ValueError(f"pi_min must lie in (0, 1], got {pi_min!r}")
    return v


def _check_deterministic(pi: np.ndarray, sup: np.ndarray, *, name: str, label: str) -> None:
    """Refuse a policy that is not one-hot (within ``PROB_ATOL``) on every state of ``sup``."""
    det = np.all((np.abs(pi) <= PROB_ATOL) | (np.abs(pi - 1.0) <= PROB_ATOL), axis=1)
    off = sup & ~det
    if off.any():
        s = int(np.flatnonzero(off)[0])
        raise ValueError(
            f"{name} must be deterministic on the support for model='opt' ({label}), "
            f"but state {s} has probabilities {np.round(pi[s], 6).tolist()}"
        )


def _rewards_from_policy(model: str, policy: np.ndarray, sup: np.ndarray, pi_min: float) -> np.ndarray:
    """The centroid of ``model`` for a policy already clipped (MCE, BIRL) or one-hot
    (OPT) on ``sup`` and set to its outside value elsewhere."""
    if model == "opt":
        return policy - 1.0  # 0 / -1 on the support, 1/A - 1 outside (see the module docstring)
    log_pi = np.log(policy)  # policy >= pi_min > 0: finite
    if model == "mce":
        return log_pi
    # BIRL: log of the ratio to the state's largest entry. The same float is subtracted
    # from itself on the argmax, so that entry is exactly 0.
    birl = log_pi - log_pi.max(axis=1, keepdims=True)
    return np.where(sup[:, None], birl, math.log(pi_min))


def _reachable_support(mdp: TabularMDP, pi: np.ndarray) -> np.ndarray:
    """``support(mdp, pi)`` built for speed on small problems: the edge list of ``P_pi``'s
    nonzero pattern comes straight from the rows of ``P`` of the pairs with ``pi > 0``
    (no ``P_pi`` product, no block matrix), then one breadth-first search from an extra
    node linked to the start states. Nonzero patterns only, never a float threshold (and
    no product that could underflow)."""
    S, A = mdp.n_states, mdp.n_actions
    P = mdp.P
    if sp.issparse(P):
        live = np.flatnonzero(pi.ravel() > 0)
        lo, n = P.indptr[live], P.indptr[live + 1] - P.indptr[live]
        # Every stored successor of the live pairs, in one gather (rows in order).
        pos = np.repeat(lo - np.cumsum(n) + n, n) + np.arange(int(n.sum()))
        dst = P.indices[pos]
        per_state = np.bincount(live // A, weights=n, minlength=S).astype(np.int64)
    else:
        live = np.flatnonzero(pi.ravel() > 0)
        row, dst = np.nonzero(P[live])  # duplicate edges (two actions, one successor) are harmless
        per_state = np.bincount(live[row] // A, minlength=S)
    starts = np.flatnonzero(np.asarray(mdp.initial) > 0)
    indptr = np.zeros(S + 2, dtype=np.int64)
    np.cumsum(per_state, out=indptr[1 : S + 1])
    indptr[S + 1] = indptr[S] + starts.size
    indices = np.concatenate([dst, starts])
    graph = sp.csr_array((np.ones(indices.size), indices, indptr), shape=(S + 1, S + 1))
    order = csgraph.breadth_first_order(graph, S, directed=True, return_predecessors=False)
    mask = np.zeros(S + 1, dtype=bool)
    mask[order] = True
    return mask[:S]


def _check_support(support: Any, n_states: int) -> np.ndarray:
    """An explicit support: a bool array of shape ``(S,)`` (copied)."""
    arr = np.asarray(support)
    if arr.dtype != np.bool_:
        raise TypeError(f"support must be a bool array of shape ({n_states},), got {describe(support)}")
    if arr.shape != (n_states,):
        raise ValueError(f"support must be a bool array of shape ({n_states},), got shape {arr.shape}")
    return arr.copy()


def exact_centroid(
    mdp: TabularMDP,
    expert_policy: Any,
    *,
    model: str,
    pi_min: float = 1e-6,
    support: Any = None,
) -> Centroid:
    """The reward centroid of a known expert policy (``thr: centroid OPT``,
    ``thr: centroid MCE``, ``thr: centroid BIRL``, rescaled).

    The support ``S_E`` is, by default, the paper's: the states reachable from
    ``mdp.initial`` under ``expert_policy`` (graph reachability on the nonzero pattern,
    terminal states excluded since no action is taken there). An explicit ``support``
    replaces it, for an expert that is only defined on a given set (the authors'
    released code, for one, fixes the support of its Boltzmann expert by dropping the
    occupancy entries below ``1e-4``); the policy is then read only on that set. States
    outside the support get the agnostic value, as an unvisited state does in the
    estimators: the centroid of ``expert_policy`` on ``support`` is the estimate from
    counts proportional to ``expert_policy`` on ``support`` (and zero elsewhere).
    The OPT form is the theorem's shifted by ``-1`` (``0`` on the expert's action,
    ``-1`` on the others, ``1/A - 1`` outside the support), the rescaling that is
    faithful under the termination convention (module docstring).

    Args:
        mdp: the MDP ``M`` the expert acts in.
        expert_policy: ``(S, A)`` row-stochastic ``pi_E``; for OPT it must be
            deterministic (one-hot) on the support. Rows outside an explicit ``support``
            are checked but not used.
        model: ``"opt"``, ``"mce"`` or ``"birl"``.
        pi_min: clipping threshold in ``(0, 1]`` (MCE, BIRL): probabilities below it
            count as ``pi_min``, and states outside the support get ``log pi_min``.
        support: optional ``(S,)`` bool, the states where the expert is defined. Default:
            the reachable set. Terminal states are outside the support either way (the
            module's convention: the expert acts nowhere after termination).

    Returns:
        A :class:`Centroid` with ``exact=True`` and zero counts.

    Raises:
        ValueError, TypeError: on an unknown model, ``pi_min`` outside ``(0, 1]``, a policy
            of the wrong shape or not a distribution, a ``support`` that is not a bool
            array of shape ``(S,)`` or holds no non-terminal state, or (OPT) a policy that
            is not deterministic on the support (naming the first such state).
    """
    check_mdp(mdp)
    model = check_choice(model, MODELS, name="model")
    pi_min = _check_pi_min(pi_min)
    S, A = mdp.n_states, mdp.n_actions
    pi = check_policy(expert_policy, S, A, name="expert_policy")
    sup = _reachable_support(mdp, pi) if support is None else _check_support(support, S)
    sup &= ~mdp.terminal
    if support is not None and not sup.any():  # the policy would be ignored everywhere
        raise ValueError(
            "support must hold at least one non-terminal state (where the expert is defined), got "
            f"{int(np.count_nonzero(support))} state(s), all terminal or none"
        )
    if model == "opt":
        _check_deterministic(pi, sup, name="expert_policy", label="thr: centroid OPT")
        onehot = np.zeros((S, A))
        onehot[np.arange(S), np.argmax(pi, axis=1)] = 1.0
        policy = np.where(sup[:, None], onehot, 1.0 / A)
    else:
        policy = np.where(sup[:, None], np.maximum(pi, pi_min), pi_min)
    return Centroid(
        reward=_rewards_from_policy(model, policy, sup, pi_min),
        model=model,
        support=sup,
        policy=policy,
        counts=np.zeros((S, A), dtype=np.int64),
        pi_min=pi_min,
        first_visit=False,
        exact=True,
        n_episodes=0,
    )


# -- the estimators -----------------------------------------------------------------------
def _check_demos(demos: Any, *, name: str = "demos") -> Demonstrations:
    if not isinstance(demos, Demonstrations):
        raise TypeError(f"{name} must be a Demonstrations, got {describe(demos)}")
    if demos.n_transitions == 0:
        raise ValueError(
            f"{name} must hold at least one transition, got {len(demos)} episodes and 0 transitions"
        )
    return demos


def estimate_centroid(
    demos: Demonstrations | Counts, *, model: str, pi_min: float = 1e-6, first_visit: bool = False
) -> Centroid:
    """The centroid estimated from demonstrations (Algorithms ``alg: opt``,
    ``alg: mce``, ``alg: birl``), or from their :class:`~centroid_gym.Counts` (the same
    result, exactly: the estimators read nothing else).

    With counts ``N(s, a)`` and ``N(s) = sum_a N(s, a)``:

    * OPT: reward 1 on the visited pairs ``Z_hat``, 0 on the other actions of the
      visited states ``S_hat``, ``1/A`` on the states never visited, all shifted by
      ``-1`` as in :func:`exact_centroid` (``0``, ``-1``, ``1/A - 1``).
    * MCE: ``log pi_hat(a|s)`` with ``pi_hat = max(pi_min, N(s, a) / max(1, N(s)))``
      (so ``log pi_min`` on unvisited states).
    * BIRL: ``log(pi_hat(a|s) / max_a' pi_hat(a'|s))`` where ``N(s) > 0`` (the largest
      entry is exactly 0), ``log pi_min`` where ``N(s) = 0``.

    Args:
        demos: the expert's trajectories, or their counts.
        model: ``"opt"``, ``"mce"`` or ``"birl"``.
        pi_min: the clipping threshold ``pi_min'`` in ``(0, 1]``.
        first_visit: count only each state's first visit in each trajectory (equation
            ``eq: def N sa``, what the theorems analyse); the default counts every
            occurrence (what the paper does in practice).

    Returns:
        A :class:`Centroid` with ``exact=False`` and the counts.

    Raises:
        ValueError, TypeError: on an unknown model, ``pi_min`` outside ``(0, 1]``, or
            demonstrations that are not a :class:`~centroid_gym.Demonstrations` (or
            :class:`~centroid_gym.Counts`) or hold no transition.
    """
    if isinstance(demos, Counts):
        if demos.n_transitions == 0:
            raise ValueError(f"demos must count at least one transition, got {demos!r}")
    else:
        demos = _check_demos(demos)
    model = check_choice(model, MODELS, name="model")
    pi_min = _check_pi_min(pi_min)
    if not isinstance(first_visit, bool | np.bool_):
        raise TypeError(f"first_visit must be a bool, got {describe(first_visit)}")
    if isinstance(demos, Counts):
        counts = np.array(demos.table(first_visit=bool(first_visit)))
    else:
        counts = _first_visit_counts(demos) if first_visit else _every_visit_counts(demos)
    n_s = counts.sum(axis=1)
    sup = n_s > 0
    freq = counts / np.maximum(1, n_s)[:, None]
    if model == "opt":
        policy = np.where(sup[:, None], freq, 1.0 / demos.n_actions)
        reward = np.where(sup[:, None], (counts > 0).astype(np.float64), 1.0 / demos.n_actions) - 1.0
    else:
        policy = np.maximum(pi_min, freq)
        reward = _rewards_from_policy(model, policy, sup, pi_min)
    return Centroid(
        reward=reward,
        model=model,
        support=sup,
        policy=policy,
        counts=counts,
        pi_min=pi_min,
        first_visit=bool(first_visit),
        exact=False,
        n_episodes=demos.n_episodes if isinstance(demos, Counts) else len(demos),
        source=source_of(demos.metadata),
    )


def source_of(metadata: Any) -> dict:
    """``{"env_id", "env_kwargs"}`` of the environment recorded in a dataset's (or
    counts') metadata (``env_id`` and the ``env_spec`` JSON that :func:`~centroid_gym.collect`
    writes), ``{}`` when it names none. Merged shards (``{"parts": [...]}``) give the
    environment they share, if they all share one."""
    if not isinstance(metadata, dict):
        return {}
    if set(metadata) == {"parts"} and isinstance(metadata["parts"], list):
        found = [source_of(m) for m in metadata["parts"]]
        return found[0] if found and all(f == found[0] for f in found) else {}
    env_id = metadata.get("env_id")
    if not isinstance(env_id, str):
        return {}
    kwargs: Any = None
    spec = metadata.get("env_spec")
    if isinstance(spec, str):
        try:
            kwargs = json.loads(spec).get("kwargs")
        except (ValueError, AttributeError):
            kwargs = None
    if not isinstance(kwargs, dict):
        kwargs = metadata.get("env_kwargs")
    return {"env_id": env_id, "env_kwargs": kwargs if isinstance(kwargs, dict) else {}}


# -- sample complexity --------------------------------------------------------------------
def visit_probability(
    mdp: TabularMDP, policy: Any, *, horizon: int, states: Any = None
) -> np.ndarray:
    """The exact probability that ``policy`` visits each state within its first ``H``
    steps: ``P(exists t in {0, ..., H-1}: s_t = s)`` from ``mdp.initial`` (the quantity
    minimised in ``eq: def p min``; a trajectory of ``H`` steps shows ``s_0 .. s_{H-1}``).

    First passage, for all target states at once: row ``s`` of a matrix carries the
    sub-distribution of the chain that has not yet visited ``s`` (started from ``mu0``
    with the mass on ``s`` removed); each step multiplies by the sparse ``P_pi`` and
    moves the mass arriving at ``s`` into the answer. Only the states reachable under
    ``policy`` take part (the others have probability 0). Cost: ``O(H * k * nnz(P_pi))``
    time for ``k`` target states, memory ``O(k * S)`` in blocks of about 4M entries.
    A terminal state counts as visited when it is entered.

    Args:
        mdp: the MDP.
        policy: ``(S, A)`` policy.
        horizon: ``H >= 1``.
        states: optional ``(k,)`` state indices to compute (default: every state);
            the others are returned as 0.

    Returns:
        ``(S,)`` float64 in ``[0, 1]``.
    """
    check_mdp(mdp)
    pi = check_policy(policy, mdp.n_states, mdp.n_actions)
    H = check_int(horizon, name="horizon", minimum=1)
    S = mdp.n_states
    reach = support(mdp, pi)
    if states is None:
        wanted = reach.copy()
    else:
        idx = np.asarray(states)
        if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
            raise TypeError(f"states must be a 1-D array of state indices, got {describe(idx)}")
        if idx.size and (idx.min() < 0 or idx.max() >= S):
            raise ValueError(f"states must lie in [0, {S}), got {idx[(idx < 0) | (idx >= S)][0]}")
        wanted = np.zeros(S, dtype=bool)
        wanted[idx] = True
        wanted &= reach
    live = np.flatnonzero(reach)  # closed under P_pi: the chain never leaves it
    local = np.full(S, -1, dtype=np.int64)
    local[live] = np.arange(live.size)
    P_live = sp.csr_array(policy_transitions(mdp, pi))[live][:, live].tocsr()
    P_T = P_live.T.tocsr()
    mu = np.asarray(mdp.initial, dtype=np.float64)[live]
    targets = local[np.flatnonzero(wanted)]
    out = np.zeros(S)
    block = max(1, _VISIT_BLOCK_ENTRIES // max(1, live.size))
    for b in range(0, targets.size, block):
        tg = targets[b : b + block]
        cols = np.arange(tg.size)
        # M[:, j] is the not-yet-visited sub-distribution for target tg[j] (column layout
        # so that each step is one sparse-times-dense product).
        M = np.repeat(mu[:, None], tg.size, axis=1)
        hit = M[tg, cols]  # fancy indexing copies
        M[tg, cols] = 0.0
        for _ in range(H - 1):
            M = P_T @ M
            hit += M[tg, cols]
            M[tg, cols] = 0.0
        out[live[tg]] = hit
    return np.clip(out, 0.0, 1.0)


def sample_bound(
    mdp: TabularMDP,
    policy: Any,
    *,
    model: str,
    horizon: int,
    delta: float,
    epsilon: float | None = None,
    pi_min: float | None = None,
) -> int:
    """The number ``N`` of trajectories of ``H`` steps that the sample-complexity
    theorems ask for, with the constants of their appendix proofs:

    * OPT (``thr: sample OPT``, exact recovery w.p. ``1 - delta``):
      ``N >= log(|S_E| / delta) / p``.
    * MCE (``thr: sample MCE``, sup-norm error ``<= epsilon``):
      ``N >= 16 log(4SA/delta) log(2SA/delta) / (epsilon^2 p pi_min')``.
    * BIRL (``thr: sample BIRL``): ``N >= 33 log(8SA/delta) log(4SA/delta) /
      (epsilon^2 p pi_min')``.

    Here ``p = p_min^H`` (``eq: def p min``) is the smallest :func:`visit_probability`
    over the support ``S_E`` (states reachable under ``policy``, terminal ones excluded
    as in :func:`exact_centroid`).

    Args:
        mdp: the MDP ``M``.
        policy: ``(S, A)`` expert policy; deterministic on the support for OPT.
        model: ``"opt"``, ``"mce"`` or ``"birl"``.
        horizon: trajectory length ``H >= 1``.
        delta: failure probability in ``(0, 1)``.
        epsilon: target sup-norm error in ``(0, 1)`` (MCE, BIRL; not used by OPT).
        pi_min: the clipping threshold ``pi_min'`` (MCE, BIRL). The theorems need
            ``min pi_E(a|s) >= pi_min'`` on the support; the default is that minimum
            itself, the smallest valid bound.

    Returns:
        ``N`` as an int (rounded up).

    Raises:
        ValueError: on bad arguments, on an OPT policy that is not deterministic on the
            support, on a ``pi_min`` above the expert's smallest probability, or when
            some support state cannot be reached within ``horizon`` steps
            (``p_min^H = 0``; ``H >= S`` always suffices, lemma ``lemma: positive pmin``).
    """
    check_mdp(mdp)
    model = check_choice(model, MODELS, name="model")
    pi = check_policy(policy, mdp.n_states, mdp.n_actions)
    H = check_int(horizon, name="horizon", minimum=1)
    delta = check_positive(delta, name="delta")
    if not delta < 1.0:
        raise ValueError(f"delta must lie in (0, 1), got {delta!r}")
    S, A = mdp.n_states, mdp.n_actions
    sup = support(mdp, pi) & ~mdp.terminal
    n_sup = int(sup.sum())
    if n_sup == 0:
        raise ValueError(
            "the expert's support is empty (every reachable state is terminal): nothing to estimate"
        )
    if model == "opt":
        if epsilon is not None or pi_min is not None:
            raise ValueError(
                "epsilon and pi_min are not used by the OPT bound (thr: sample OPT recovers the "
                f"centroid exactly), got epsilon={epsilon!r}, pi_min={pi_min!r}"
            )
        _check_deterministic(pi, sup, name="policy", label="thr: sample OPT")
    else:
        if epsilon is None:
            raise ValueError(f"epsilon is required for model={model!r}: the target sup-norm error in (0, 1)")
        epsilon = check_positive(epsilon, name="epsilon")
        if not epsilon < 1.0:
            raise ValueError(f"epsilon must lie in (0, 1), got {epsilon!r}")
        smallest = float(pi[sup].min())
        if pi_min is None:
            if smallest <= 0.0:
                raise ValueError(
                    f"the MCE/BIRL bounds need pi_E(a|s) > 0 on the support, but the smallest "
                    f"probability there is {smallest}"
                )
            pi_min = smallest
        else:
            pi_min = _check_pi_min(pi_min)
            if pi_min > smallest * (1.0 + 1e-12):
                raise ValueError(
                    f"pi_min must be at most the expert's smallest probability on the support "
                    f"({smallest:.6g}) for the theorems to hold, got {pi_min!r}"
                )
    p = float(visit_probability(mdp, pi, horizon=H, states=np.flatnonzero(sup))[sup].min())
    if p <= 0.0:
        raise ValueError(
            f"some support state is never visited within horizon={H} steps (p_min^H = 0): "
            f"use horizon >= {S} (lemma: positive pmin)"
        )
    if model == "opt":
        n = math.log(n_sup / delta) / p
    elif model == "mce":
        n = 16.0 * math.log(4 * S * A / delta) * math.log(2 * S * A / delta) / (epsilon**2 * p * pi_min)
    else:
        n = 33.0 * math.log(8 * S * A / delta) * math.log(4 * S * A / delta) / (epsilon**2 * p * pi_min)
    # Round up, absorbing float noise just above an integer.
    return max(1, math.ceil(n - 1e-9 * max(1.0, n)))


# -- transfer -----------------------------------------------------------------------------
def transfer(
    demos: Demonstrations | Counts,
    target_mdp: TabularMDP,
    *,
    model: str,
    cost: Any = None,
    budget: float | None = None,
    pi_min: float = 1e-6,
    first_visit: bool = False,
) -> np.ndarray:
    """Demonstrations in ``M`` to a policy in ``M'``: :func:`estimate_centroid`, then
    :func:`centroid_gym.plan` on ``target_mdp`` (eq. ``avg case rewritten``), under the
    cost budget when one is given.

    Args:
        demos: the expert's trajectories in ``M``, or their
            :class:`~centroid_gym.Counts` (as :func:`estimate_centroid` takes them).
        target_mdp: ``M'`` (same states and actions, other dynamics, start or discount).
        model: ``"opt"``, ``"mce"`` or ``"birl"``.
        cost, budget: optional ``(S, A)`` cost and budget ``k`` of ``M'``.
        pi_min: the clipping threshold of the MCE and BIRL estimators.
        first_visit: the counting rule (see :func:`estimate_centroid`).

    Returns:
        ``(S, A)`` policy for ``M'``.

    Raises:
        ValueError: when the demonstrations' ``n_states`` or ``n_actions`` differ from
            ``target_mdp``'s, and on every error of the two steps.
    """
    if isinstance(demos, Counts):
        if demos.n_transitions == 0:
            raise ValueError(f"demos must count at least one transition, got {demos!r}")
    else:
        demos = _check_demos(demos)
    check_mdp(target_mdp, name="target_mdp")
    if (demos.n_states, demos.n_actions) != (target_mdp.n_states, target_mdp.n_actions):
        raise ValueError(
            f"demos has n_states={demos.n_states}, n_actions={demos.n_actions} but target_mdp has "
            f"n_states={target_mdp.n_states}, n_actions={target_mdp.n_actions}: they must agree"
        )
    centroid = estimate_centroid(demos, model=model, pi_min=pi_min, first_visit=first_visit)
    return plan(target_mdp, centroid.reward, cost=cost, budget=budget)
