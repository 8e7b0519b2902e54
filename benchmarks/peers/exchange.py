"""The problems handed to the peer library and the scoring of what comes back (main venv).

A *problem* file (``.npz``, plain arrays, no pickle) holds what a peer needs to learn a
reward in the source MDP ``M`` and nothing about the true reward or the target:

* ``P``: ``(S, A, S)`` dense transitions ``P[s, a, s']`` of ``M`` (terminal states of the
  library's model are self-loops, so a peer without terminal states sees them as
  absorbing states);
* ``initial``: ``(S,)`` start distribution; ``gamma``: the discount; ``horizon``: ``H``,
  the length of the demonstrations;
* ``terminal``: ``(S,)`` bool, the library's terminal states (for information);
* ``state_occupancy``: ``(S,)`` the expert's *state* occupancy as imitation's MCE IRL
  expects it, ``sum_{t=0}^{H} gamma^t D_t(s)`` averaged over the demonstrations
  (unnormalised; an episode that terminated before ``H`` stays in its final state);
* ``states``, ``actions``, ``episode_starts``, ``final_states``, ``terminated``: the
  demonstrations themselves (:class:`~centroid_gym.Demonstrations`' arrays);
* ``name``, ``seed``: which scenario and seed it is.

A *result* file (written by ``peer_side.py``) holds, per method, a state reward
``<method>/reward: (S,)`` and optionally a policy table ``<method>/policy: (S, A)``,
beside a JSON file of times and diagnostics. :func:`score_reward` and
:func:`score_policy` score them in ``M'`` exactly as the transfer benchmark scores its
methods (:func:`~centroid_gym.evaluation.normalized_suboptimality` of the plan in
``M'``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from centroid_gym._io import atomic_open
from centroid_gym.data import Demonstrations
from centroid_gym.evaluation import normalized_suboptimality
from centroid_gym.mdp import TabularMDP
from centroid_gym.planner import plan

__all__ = [
    "PROBLEM_KEYS",
    "absorbing_copy",
    "export_problem",
    "imitation_state_occupancy",
    "score_policy",
    "score_reward",
]

#: Arrays every problem file holds.
PROBLEM_KEYS = (
    "name",
    "seed",
    "P",
    "initial",
    "gamma",
    "horizon",
    "terminal",
    "state_occupancy",
    "states",
    "actions",
    "episode_starts",
    "final_states",
    "terminated",
)


def imitation_state_occupancy(demos: Demonstrations, *, gamma: float, horizon: int) -> np.ndarray:
    """``(S,)`` the demonstrations' discounted state visitation ``sum_{t=0}^{H} gamma^t D_t``
    averaged over episodes: what ``imitation.algorithms.mce_irl.MCEIRL`` takes as an
    occupancy (its model ``mce_occupancy_measures`` sums ``H + 1`` time steps, the
    observation after the last action included). An episode shorter than ``H`` that
    terminated stays in its final state up to ``H`` (an absorbing state in imitation's
    model); one cut short without terminating counts what was observed."""
    if not isinstance(demos, Demonstrations):
        raise TypeError(f"demos must be Demonstrations, got {type(demos).__name__}")
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon!r}")
    lengths = demos.episode_lengths
    if lengths.size and lengths.max() > horizon:
        raise ValueError(f"horizon must be at least the longest episode ({lengths.max()}), got {horizon}")
    S = demos.n_states
    t = np.arange(demos.n_transitions) - np.repeat(demos.episode_starts[:-1], lengths)
    occ = np.bincount(demos.states, weights=gamma ** t.astype(np.float64), minlength=S)
    if demos.final_states is not None:
        ended = np.ones(lengths.size, dtype=bool) if demos.terminated is None else demos.terminated
        # gamma^L for the final observation; for a terminated episode also gamma^(L+1..H).
        powers = gamma ** np.arange(horizon + 1, dtype=np.float64)
        tail = np.cumsum(powers[::-1])[::-1]  # tail[L] = sum_{t=L}^{H} gamma^t
        weight = np.where(ended, tail[lengths], powers[lengths])
        occ += np.bincount(demos.final_states, weights=weight, minlength=S)
    return occ / max(1, lengths.size)


def export_problem(
    path: str | Path,
    mdp: TabularMDP,
    demos: Demonstrations,
    *,
    horizon: int,
    name: str,
    seed: int,
) -> dict[str, np.ndarray]:
    """Write the problem of learning a reward in ``mdp`` from ``demos`` to ``path``
    (``.npz``, atomically) and return the arrays written (see the module docstring)."""
    if not isinstance(mdp, TabularMDP):
        raise TypeError(f"mdp must be a TabularMDP, got {type(mdp).__name__}")
    if (demos.n_states, demos.n_actions) != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"demos must have the MDP's {mdp.n_states} states and {mdp.n_actions} actions, "
            f"got {demos.n_states} and {demos.n_actions}"
        )
    E = len(demos)
    final = demos.final_states if demos.final_states is not None else np.full(E, -1, dtype=np.int64)
    term = demos.terminated if demos.terminated is not None else np.zeros(E, dtype=bool)
    arrays = {
        "name": np.array(name),
        "seed": np.array(int(seed)),
        "P": mdp.dense_transitions().astype(np.float64),
        "initial": np.asarray(mdp.initial, dtype=np.float64),
        "gamma": np.array(float(mdp.gamma)),
        "horizon": np.array(int(horizon)),
        "terminal": np.asarray(mdp.terminal, dtype=bool),
        "state_occupancy": imitation_state_occupancy(demos, gamma=mdp.gamma, horizon=horizon),
        "states": np.asarray(demos.states, dtype=np.int64),
        "actions": np.asarray(demos.actions, dtype=np.int64),
        "episode_starts": np.asarray(demos.episode_starts, dtype=np.int64),
        "final_states": np.asarray(final, dtype=np.int64),
        "terminated": np.asarray(term, dtype=bool),
    }
    with atomic_open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return arrays


def absorbing_copy(mdp: TabularMDP) -> TabularMDP:
    """``mdp`` with its terminal states kept as plain absorbing states (same ``P``, start
    and discount). The library's planners earn nothing on a terminal state; a peer's
    model has no terminal states, so a reward it puts on an absorbing state is earned at
    every step spent there. Planning a peer's reward in this copy keeps that meaning; a
    true reward that is zero on terminal states has the same values in both."""
    P = mdp.sparse_transitions() if mdp.is_sparse else mdp.dense_transitions()
    return TabularMDP(P, mdp.initial, mdp.gamma)


def _state_action(reward: Any, mdp: TabularMDP) -> np.ndarray:
    r = np.asarray(reward, dtype=np.float64)
    S, A = mdp.n_states, mdp.n_actions
    if r.shape == (S,):
        r = np.repeat(r[:, None], A, axis=1)
    if r.shape != (S, A) or not np.all(np.isfinite(r)):
        raise ValueError(f"reward must be a finite ({S},) or ({S}, {A}) array, got shape {r.shape}")
    return r


def score_policy(
    target: TabularMDP, true_reward: np.ndarray, policy: Any, *, oracle: np.ndarray | None = None
) -> float:
    """Normalised suboptimality of ``policy: (S, A)`` under ``true_reward`` in ``target``
    (0 oracle, 1 uniform): the transfer benchmark's score. Rows are renormalised (a
    float32 policy table sums to 1 only up to rounding)."""
    pi = np.asarray(policy, dtype=np.float64)
    if pi.shape != (target.n_states, target.n_actions) or np.any(pi < 0) or not np.all(np.isfinite(pi)):
        raise ValueError(
            f"policy must be a nonnegative ({target.n_states}, {target.n_actions}) array, "
            f"got shape {pi.shape}"
        )
    pi = pi / pi.sum(axis=1, keepdims=True)
    return normalized_suboptimality(target, pi, true_reward, oracle_policy=oracle)


def score_reward(
    target: TabularMDP,
    true_reward: np.ndarray,
    reward: Any,
    *,
    absorbing: bool = False,
    oracle: np.ndarray | None = None,
) -> float:
    """Plan on a learned ``reward`` (``(S,)`` state-only or ``(S, A)``) in ``target`` and
    score the plan under ``true_reward`` (:func:`score_policy`). ``absorbing``: plan in
    :func:`absorbing_copy` of ``target`` (for a peer's reward, whose model has no
    terminal states); the score is always taken in ``target`` itself."""
    where = absorbing_copy(target) if absorbing else target
    pi = plan(where, _state_action(reward, target))
    return score_policy(target, true_reward, pi, oracle=oracle)
