"""What the baselines read off :class:`~centroid_gym.Demonstrations`: the counts
``N(s, a)``, the empirical policy and the empirical discounted occupancy.

Shared by MIMIC, MaxEnt IRL, PolicyWalk, BC transfer and the best-case baseline, so
every baseline sees the same numbers from the same dataset, and checks its inputs the
same way.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from centroid_gym._checks import as_float_array, check_gamma, check_probability_rows, describe
from centroid_gym.data import Demonstrations
from centroid_gym.lp import cost_constraint
from centroid_gym.mdp import TabularMDP, check_mdp

__all__ = [
    "check_cost_budget",
    "check_demonstrations",
    "check_occupancy",
    "check_source_target",
    "counts",
    "empirical_occupancy",
    "empirical_policy",
]


def check_demonstrations(demos: Any, mdp: TabularMDP, *, name: str = "demonstrations") -> Demonstrations:
    """``demos`` as :class:`Demonstrations` whose ``(S, A)`` agree with ``mdp``."""
    if not isinstance(demos, Demonstrations):
        raise TypeError(f"{name} must be a Demonstrations, got {describe(demos)}")
    if (demos.n_states, demos.n_actions) != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"{name} and the MDP disagree: the demonstrations have (n_states, n_actions) = "
            f"({demos.n_states}, {demos.n_actions}), the MDP has ({mdp.n_states}, {mdp.n_actions})"
        )
    if demos.n_transitions == 0:
        raise ValueError(f"{name} must hold at least one transition, got {demos!r}")
    return demos


def check_cost_budget(
    target: TabularMDP, cost: Any, budget: Any, *, caller: str
) -> tuple[np.ndarray, float] | None:
    """Check an optional cost constraint of ``target`` before any work is done: both
    ``cost`` and ``budget`` or neither. Returns the LP row ``(a_ub (S*A,), b_ub)`` of
    :func:`centroid_gym.lp.cost_constraint`, or ``None`` without a cost."""
    if (cost is None) != (budget is None):
        given, missing = ("cost", "budget") if budget is None else ("budget", "cost")
        raise ValueError(
            f"{caller} got a {given} without a {missing}: pass both cost= and budget=, or neither"
        )
    return None if cost is None else cost_constraint(target, cost, budget)


def check_occupancy(expert: Any, mdp: TabularMDP, *, name: str = "expert") -> np.ndarray:
    """``expert`` as an ``(S, A)`` occupancy measure of ``mdp``'s shape: finite,
    non-negative, summing to 1."""
    d = as_float_array(expert, name=name, shape=(mdp.n_states, mdp.n_actions))
    check_probability_rows(d.reshape(1, -1), name=f"{name} (an occupancy measure)", what="array")
    return d


def _check_type(demos: Any) -> Demonstrations:
    if not isinstance(demos, Demonstrations):
        raise TypeError(f"demos must be a Demonstrations, got {describe(demos)}")
    return demos


def check_source_target(source: Any, target: Any) -> None:
    """Check that ``source`` and ``target`` are :class:`TabularMDP` with the same ``(S, A)``."""
    check_mdp(source, name="source")
    check_mdp(target, name="target")
    S, A = source.n_states, source.n_actions
    if (target.n_states, target.n_actions) != (S, A):
        raise ValueError(
            f"source and target disagree: (S, A) = ({S}, {A}) vs ({target.n_states}, {target.n_actions})"
        )


def counts(demos: Demonstrations) -> np.ndarray:
    """``N(s, a)``: every occurrence of each pair, ``(S, A)`` float64 (one bincount)."""
    demos = _check_type(demos)
    S, A = demos.n_states, demos.n_actions
    flat = demos.states * A + demos.actions
    return np.bincount(flat, minlength=S * A).reshape(S, A).astype(np.float64)


def empirical_policy(demos: Demonstrations) -> tuple[np.ndarray, np.ndarray]:
    """The expert's empirical policy ``N(s, a) / N(s)`` and the visited states.

    Returns:
        ``policy: (S, A)``, uniform on unvisited states, and ``visited: (S,)`` bool.
    """
    N = counts(demos)
    n_s = N.sum(axis=1)
    visited = n_s > 0
    policy = np.where(visited[:, None], N / np.maximum(n_s, 1.0)[:, None], 1.0 / demos.n_actions)
    return policy, visited


def empirical_occupancy(demos: Demonstrations, *, gamma: float) -> np.ndarray:
    """The discounted empirical occupancy of the demonstrations, ``(S, A)`` summing to 1.

    ``d_hat(s, a) = sum_e sum_t gamma^t 1{s_t = s, a_t = a} / sum_e sum_t gamma^t``, the
    estimate of the paper's ``d_{M, pi_E}`` (section ``sec: preliminaries``) from
    episodes of finite length, time ``t`` counting from each episode's first transition.
    An episode that *terminated* in state ``f`` after ``L`` steps stays in ``f`` forever
    in the model (the termination convention), so its tail ``gamma^L / (1 - gamma)`` goes
    to ``f``, spread evenly over the actions (all alike there); with only such episodes
    the estimate is unbiased. The tail after a truncation is unknown: those episodes
    weigh what was observed, and the total is renormalised.

    Args:
        demos: the demonstrations (at least one transition).
        gamma: the discount of the MDP the expert acted in, in ``[0, 1)``.
    """
    g = check_gamma(gamma)
    demos = _check_type(demos)
    if demos.n_transitions == 0:
        raise ValueError(f"demonstrations must hold at least one transition, got {demos!r}")
    S, A = demos.n_states, demos.n_actions
    t = np.arange(demos.n_transitions) - np.repeat(demos.episode_starts[:-1], demos.episode_lengths)
    weights = g ** t.astype(np.float64)
    d = np.bincount(demos.states * A + demos.actions, weights=weights, minlength=S * A).reshape(S, A)
    if demos.terminated is not None and demos.final_states is not None and demos.terminated.any():
        ended = demos.terminated
        tails = g ** demos.episode_lengths[ended].astype(np.float64) / (1.0 - g)
        d += (np.bincount(demos.final_states[ended], weights=tails, minlength=S) / A)[:, None]
    return d / d.sum()
