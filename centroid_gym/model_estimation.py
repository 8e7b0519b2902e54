"""An empirical :class:`~centroid_gym.TabularMDP` estimated from recorded transitions.

Environments without a transition table (a discretised CartPole, for one) still give
transitions ``(s, a, s', terminated)`` when they are played. The maximum-likelihood
model ``P_hat(s' | s, a) = N(s, a, s') / N(s, a)`` lets :func:`~centroid_gym.plan` and
the baselines (which all take a ``TabularMDP``) run on them. It converges to the true
model on every pair visited infinitely often; on a discretised continuous system it is
the model of the discretised (only approximately Markov) process.

Rules (documented, since the data cannot decide them):

* **Termination** (the convention of :mod:`centroid_gym.mdp`): a state entered by a
  terminating transition is terminal, a self-loop under every action (its recorded
  actions, if any, are ignored). A state entered both by terminating and by
  non-terminating transitions is refused by default; ``mixed="terminal"`` makes it
  terminal anyway and ``mixed="continue"`` treats its terminating entries as ordinary
  ones. On a discretised environment, :class:`centroid_envs.DiscretizeObservation` with
  ``terminal_state=True`` avoids mixed states altogether.
* **Unseen pairs**: a non-terminal ``(s, a)`` never tried is a self-loop, ``P(s | s, a)
  = 1`` (the agent learns nothing it did not see; ``seen`` marks them).
* **Start distribution**: the empirical distribution of the episodes' first states
  (the reset state of an empty episode), unless ``initial`` is given.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp

from centroid_gym._checks import check_choice, check_gamma, check_int, describe
from centroid_gym.data import Demonstrations, _as_index_array
from centroid_gym.mdp import TabularMDP

__all__ = ["EmpiricalModel", "Transitions", "estimate_model", "transitions_from_demonstrations"]

#: How a state entered both by terminating and by non-terminating transitions is modelled.
MIXED = ("error", "terminal", "continue")


class Transitions(NamedTuple):
    """Recorded transitions, flat (one entry per step)."""

    states: np.ndarray
    """``(T,)`` int64, the state each action was taken in."""
    actions: np.ndarray
    """``(T,)`` int64, the action."""
    next_states: np.ndarray
    """``(T,)`` int64, the state it led to."""
    terminated: np.ndarray
    """``(T,)`` bool, whether the step terminated the episode."""


def transitions_from_demonstrations(demos: Demonstrations) -> Transitions:
    """The ``(s, a, s', terminated)`` steps implied by demonstrations.

    Within an episode the next state of a step is the state of the following step; the
    last step of an episode leads to its ``final_states`` entry and terminates when the
    episode's ``terminated`` entry is set (a truncated episode's last step is an ordinary
    transition).

    Raises:
        TypeError: if ``demos`` is not a :class:`~centroid_gym.Demonstrations`.
        ValueError: if it has no ``final_states`` or no ``terminated`` (both are
            recorded by :class:`~centroid_gym.ExpertRecorder` and
            :func:`~centroid_gym.sample_demonstrations`).
    """
    if not isinstance(demos, Demonstrations):
        raise TypeError(f"demos must be a Demonstrations, got {describe(demos)}")
    if demos.final_states is None or demos.terminated is None:
        raise ValueError(
            "demos must have final_states and terminated to imply the next state of each episode's "
            "last step; record them with ExpertRecorder or sample_demonstrations"
        )
    T = demos.n_transitions
    nxt = np.empty(T, dtype=np.int64)
    term = np.zeros(T, dtype=bool)
    if T:
        nxt[:-1] = demos.states[1:]
        lengths = demos.episode_lengths
        full = lengths > 0
        last = demos.episode_starts[1:][full] - 1
        nxt[last] = demos.final_states[full]
        term[last] = demos.terminated[full]
    return Transitions(demos.states, demos.actions, nxt, term)


@dataclass(frozen=True, eq=False)
class EmpiricalModel:
    """The maximum-likelihood model of :func:`estimate_model` and its counts."""

    mdp: TabularMDP
    """The estimated MDP (sparse transitions, terminal states as in the module's rules)."""
    counts: sp.csr_array
    """``(S*A, S)`` int64 ``N(s, a, s')``, row ``s*A + a`` (every recorded step, the
    ignored ones of terminal states included)."""
    visits: np.ndarray
    """``(S, A)`` int64 ``N(s, a)``."""
    seen: np.ndarray
    """``(S, A)`` bool, the pairs whose row is estimated (tried at least once, from a
    state that is not terminal); the others are self-loops."""
    mixed: np.ndarray
    """``(S,)`` bool, the states entered both by terminating and by non-terminating steps."""


def _check_transitions_arrays(data: Any) -> Transitions:
    if isinstance(data, Demonstrations):
        return transitions_from_demonstrations(data)
    if not isinstance(data, tuple | list) or len(data) != 4:
        raise TypeError(
            "data must be a Demonstrations or a tuple (states, actions, next_states, terminated) of "
            f"(T,) arrays, got {describe(data)}"
        )
    s, a, n = (
        _as_index_array(x, name=k)
        for x, k in zip(data[:3], ("states", "actions", "next_states"), strict=True)
    )
    term = np.asarray(data[3])
    if term.dtype != np.bool_:
        raise TypeError(f"terminated must be a bool array, got {describe(term)}")
    T = s.size
    for name, arr in (("actions", a), ("next_states", n), ("terminated", term)):
        if arr.shape != (T,):
            raise ValueError(f"{name} must have the shape of states ({T},), got shape {arr.shape}")
    return Transitions(s, a, n, term)


def estimate_model(
    data: Demonstrations | tuple[Any, Any, Any, Any],
    *,
    gamma: float,
    n_states: int | None = None,
    n_actions: int | None = None,
    initial: Any = None,
    mixed: str = "error",
) -> EmpiricalModel:
    """The maximum-likelihood tabular model ``P_hat = N(s, a, s') / N(s, a)`` of recorded
    transitions, under the rules of the module docstring (termination convention,
    self-loops on unseen pairs).

    Args:
        data: :class:`~centroid_gym.Demonstrations` with ``final_states`` and
            ``terminated``, or a tuple ``(states, actions, next_states, terminated)`` of
            ``(T,)`` arrays (int, int, int, bool).
        gamma: the discount of the model.
        n_states, n_actions: the sizes ``S`` and ``A`` (taken from demonstrations; required
            with arrays).
        initial: optional ``(S,)`` start distribution or state index; default: the
            empirical distribution of the episodes' first states (required with arrays).
        mixed: ``"error"`` (default), ``"terminal"`` or ``"continue"``: the rule for a
            state entered both by terminating and by non-terminating transitions.

    Returns:
        :class:`EmpiricalModel`.

    Raises:
        TypeError, ValueError: naming the argument, on data of the wrong form, a state or
            action out of range, sizes missing or disagreeing with demonstrations, no
            transition at all, or (``mixed="error"``) a mixed state, named with its counts.
    """
    gamma = check_gamma(gamma)
    mixed = check_choice(mixed, MIXED, name="mixed")
    steps = _check_transitions_arrays(data)
    if isinstance(data, Demonstrations):
        for name, given, own in (
            ("n_states", n_states, data.n_states),
            ("n_actions", n_actions, data.n_actions),
        ):
            if given is not None and check_int(given, name=name, minimum=1) != own:
                raise ValueError(f"{name} must match the demonstrations' {own}, got {given}")
        S, A = data.n_states, data.n_actions
    else:
        if n_states is None or n_actions is None:
            raise TypeError("n_states and n_actions are required when data is a tuple of arrays")
        S = check_int(n_states, name="n_states", minimum=1)
        A = check_int(n_actions, name="n_actions", minimum=1)
    T = steps.states.size
    if T == 0:
        raise ValueError("data must hold at least one transition, got 0")
    for name, arr, n in (
        ("states", steps.states, S),
        ("actions", steps.actions, A),
        ("next_states", steps.next_states, S),
    ):
        if arr.min() < 0 or arr.max() >= n:
            i = int(np.flatnonzero((arr < 0) | (arr >= n))[0])
            raise ValueError(f"{name} must lie in [0, {n}), got {arr[i]} at transition {i}")

    rows = steps.states * A + steps.actions
    counts = sp.coo_array((np.ones(T, dtype=np.int64), (rows, steps.next_states)), shape=(S * A, S)).tocsr()
    counts.sum_duplicates()
    visits = np.bincount(rows, minlength=S * A).reshape(S, A)
    ends = np.bincount(steps.next_states[steps.terminated], minlength=S)
    goes_on = np.bincount(steps.next_states[~steps.terminated], minlength=S)
    is_mixed = (ends > 0) & (goes_on > 0)
    if mixed == "error" and is_mixed.any():
        s = int(np.flatnonzero(is_mixed)[0])
        raise ValueError(
            f"state {s} is entered by {int(ends[s])} terminating and {int(goes_on[s])} non-terminating "
            "transitions, which the termination convention cannot model: pass mixed='terminal' or "
            "mixed='continue' (or, on a discretised environment, DiscretizeObservation(..., "
            "terminal_state=True))"
        )
    terminal = (ends > 0) & ~(is_mixed & (mixed == "continue"))
    seen = (visits > 0) & ~terminal[:, None]

    # Estimated rows: counts / N(s, a); every other row a self-loop.
    coo = counts.tocoo()
    keep = seen.ravel()[coo.row]
    probs = coo.data[keep] / visits.ravel()[coo.row[keep]]
    loop_rows = np.flatnonzero(~seen.ravel())
    P = sp.coo_array(
        (
            np.concatenate([probs, np.ones(loop_rows.size)]),
            (np.concatenate([coo.row[keep], loop_rows]), np.concatenate([coo.col[keep], loop_rows // A])),
        ),
        shape=(S * A, S),
    ).tocsr()

    if initial is None:
        if not isinstance(data, Demonstrations):
            raise TypeError("initial is required when data is a tuple of arrays")
        lengths = data.episode_lengths
        firsts = np.where(
            lengths > 0,
            data.states[np.minimum(data.episode_starts[:-1], T - 1)],
            data.final_states,
        )
        mu0 = np.bincount(firsts, minlength=S).astype(np.float64)
        mu0 /= mu0.sum()
        mdp = TabularMDP(P, mu0, gamma, terminal=terminal)
    else:
        mdp = TabularMDP(P, np.full(S, 1.0 / S), gamma, terminal=terminal).with_initial(initial)
    for arr in (visits, seen, is_mixed):
        arr.setflags(write=False)
    return EmpiricalModel(mdp=mdp, counts=counts, visits=visits, seen=seen, mixed=is_mixed)
