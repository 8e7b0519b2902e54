"""The planner's front door: :func:`plan`, an optimal policy for a reward, under a cost
budget if one is given (value iteration; for hard constraints, value iteration over the
actions that avoid cost forever; the occupancy LP of :mod:`centroid_gym.lp` otherwise).

It sits above both :mod:`centroid_gym.planning` and :mod:`centroid_gym.lp`, so the LP may
use the value iterations and neither imports the other's caller.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from centroid_gym._checks import check_choice, check_positive, check_reward
from centroid_gym.lp import constrained_plan, cost_constraint
from centroid_gym.mdp import TabularMDP, check_mdp
from centroid_gym.planning import _METHODS, _bellman, _effective_reward, greedy_policy, value_iteration

__all__ = ["plan"]


def _safe_states(mdp: TabularMDP, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The states from which cost can be avoided forever, and the actions that do it.

    ``allowed: (S, A)`` bool marks the cost-free pairs. The safe set ``G`` is the
    greatest fixed point of ``G = {s : some allowed a has every successor in G}``: a
    state is dropped once it has no allowed action left, and an allowed pair is dropped
    once one of its successors (with positive probability) has been dropped. Computed by
    propagating the dropped states backwards along the transition pattern, one frontier
    at a time, so each nonzero of ``P`` is touched once in all.

    Returns:
        ``safe: (S,)`` bool and ``keep: (S, A)`` bool, the allowed pairs whose every
        successor is safe (false on unsafe states).
    """
    S, A = mdp.n_states, mdp.n_actions
    alive = allowed.ravel().copy()
    live = alive.reshape(S, A).sum(axis=1)
    safe = np.ones(S, dtype=bool)
    frontier = np.flatnonzero(live == 0)
    if frontier.size:
        # Column t of the CSC pattern lists the pairs (s, a) that can move into t.
        into = mdp.sparse_transitions().tocsc()
        indptr, pairs = into.indptr, into.indices
        while frontier.size:
            safe[frontier] = False
            lo, hi = indptr[frontier], indptr[frontier + 1]
            n = hi - lo
            # All the pairs leading into the frontier, in one gather.
            pos = np.repeat(lo - np.cumsum(n) + n, n) + np.arange(int(n.sum()))
            hit = pairs[pos]
            hit = np.unique(hit[alive[hit]])
            alive[hit] = False
            live -= np.bincount(hit // A, minlength=S)
            frontier = np.flatnonzero((live == 0) & safe)
    return safe, alive.reshape(S, A) & safe[:, None]


def _masked_value_iteration(
    mdp: TabularMDP, reward: np.ndarray, keep: np.ndarray, safe: np.ndarray, tol: float, method: str
) -> np.ndarray:
    """The greedy policy of value iteration restricted to the pairs ``keep`` on the
    states ``safe`` (the authors' "reward minus infinity on the costly pairs").

    Kept pairs only lead to safe states, so the values on ``safe`` are the optimal
    values over the policies that never pay a cost from there. Unsafe states plan over
    every action (their values feed no safe state, and the backup stays a contraction
    with ``T(V + c) = T(V) + gamma c``, so :func:`value_iteration`'s stopping bounds
    hold, with either ``method``).
    """
    r = _effective_reward(mdp, reward)
    # A positive scale changes no optimal policy; at unit scale the stopping tolerance and
    # greedy_policy's tie tolerance mean the same whatever the reward's units.
    top = float(np.abs(r).max())
    if top > 0:
        r = r / top
    penalty = np.where(keep | ~safe[:, None], 0.0, -np.inf)
    _, Q = _bellman(
        mdp,
        r + penalty,
        lam=None,
        tol=tol,
        max_iter=100_000,
        what="plan (budget=0)",
        method=method,
        V0=None,
        dtype=np.dtype(np.float64),
    )
    return greedy_policy(Q)


def plan(
    mdp: TabularMDP,
    reward: Any,
    *,
    cost: Any = None,
    budget: float | None = None,
    tol: float = 1e-10,
    method: str = "auto",
) -> np.ndarray:
    """An optimal policy for ``reward`` in ``mdp``, under a cost budget if one is given.

    Without ``cost``: the greedy policy of :func:`value_iteration` (deterministic, ties
    to the lowest action index), run with ``method`` (``"auto"``, ``"vi"`` or ``"mpi"``).

    With ``cost: (S, A) >= 0`` and ``budget = 0`` (hard constraints, e.g. "forbidden
    cells": ``cost = 1`` on those states): a feasible policy never takes a costly pair.
    States from which cost cannot be avoided forever (no cost-free action, or, recursively,
    every cost-free action may lead to such a state) are computed as a greatest fixed
    point on the transition graph and avoided; value iteration then runs over the
    cost-free actions that stay among the others. The result is deterministic and
    optimal from *every* state that can avoid cost, not only from ``mu0`` (on the
    states that cannot, which it never enters, it takes the unconstrained greedy action).

    With ``budget > 0``: the optimal policy among those with ``V^pi(mu0; cost) <= budget``,
    from the occupancy LP (:func:`centroid_gym.lp.constrained_plan`), possibly stochastic
    and uniform on the states it never visits. Neither path depends on a positive scale of
    ``reward``.

    Returns:
        ``(S, A)`` policy.

    Raises:
        ValueError: on a cost without a budget (or the reverse), a negative cost or
            budget, or a budget no policy meets (for ``budget = 0``: a start distribution
            with mass on states from which cost cannot be avoided, naming one).
    """
    check_mdp(mdp)
    check_reward(reward, mdp.n_states, mdp.n_actions)
    if (cost is None) != (budget is None):
        given, missing = ("cost", "budget") if budget is None else ("budget", "cost")
        raise ValueError(f"plan got a {given} without a {missing}: pass both cost= and budget=, or neither")
    method = check_choice(method, _METHODS, name="method")
    if cost is None:
        _, Q = value_iteration(mdp, reward, tol=tol, method=method)
        return greedy_policy(Q)
    flat_cost, b_ub = cost_constraint(mdp, cost, budget)
    if b_ub > 0:
        return constrained_plan(mdp, reward, cost, budget)
    tol = check_positive(tol, name="tol")
    safe, keep = _safe_states(mdp, flat_cost.reshape(mdp.n_states, mdp.n_actions) == 0)
    start = np.asarray(mdp.initial) > 0
    if (start & ~safe).any():
        bad = np.flatnonzero(start & ~safe)
        mass = float(np.asarray(mdp.initial)[bad].sum())
        V_min, _ = value_iteration(mdp, -flat_cost.reshape(mdp.n_states, mdp.n_actions))
        best = float(-(np.asarray(mdp.initial) @ V_min))
        raise ValueError(
            f"budget 0 is infeasible: no policy has an expected discounted cost below {best:.6g} "
            f"from the start distribution, which puts mass {mass:.6g} on {bad.size} state(s) from "
            f"which no policy avoids cost forever (first: state {int(bad[0])})"
        )
    return _masked_value_iteration(mdp, reward, keep, safe, tol, method)
