"""Linear programs over occupancy measures.

One builder, :func:`flow_constraints`, gives the Bellman flow constraints of the
normalised occupancy ``d: (S*A,)`` of ``M = (S, A, mu0, P, gamma)``::

    sum_a d(s, a) - gamma sum_{s', a'} P(s | s', a') d(s', a') = (1 - gamma) mu0(s),  d >= 0

Constrained planning (maximise ``sum d r`` under ``sum d c <= (1 - gamma) k``) and the
MIMIC baseline (minimise ``||d - d_E||_1``) are two objectives over it. Everything is
built sparse and solved by HiGHS through :func:`scipy.optimize.linprog`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog

from centroid_gym._checks import check_reward
from centroid_gym.mdp import TabularMDP

__all__ = [
    "constrained_plan",
    "cost_constraint",
    "flow_constraints",
    "min_expected_cost",
    "policy_from_occupancy",
    "solve_lp",
]


def flow_constraints(mdp: TabularMDP) -> tuple[sp.csr_array, np.ndarray]:
    """The flow constraints ``A_eq d = b_eq`` of the occupancy measures of ``mdp``.

    Returns:
        ``A_eq: (S, S*A)`` sparse, equal to ``E - gamma P^T`` with ``E[s, s*A + a] = 1``,
        and ``b_eq: (S,)`` equal to ``(1 - gamma) mu0``.
    """
    S, A = mdp.n_states, mdp.n_actions
    E = sp.csr_array(
        (np.ones(S * A), (np.repeat(np.arange(S), A), np.arange(S * A))), shape=(S, S * A)
    )
    A_eq = (E - mdp.gamma * mdp.sparse_transitions().T).tocsr()
    return A_eq, (1.0 - mdp.gamma) * np.asarray(mdp.initial)


def cost_constraint(mdp: TabularMDP, cost: Any, budget: Any) -> tuple[np.ndarray, float]:
    """The row ``a_ub d <= b_ub`` saying ``V^pi(mu0; c) <= budget``.

    Costs on terminal states are zero (termination convention). Returns ``a_ub: (S*A,)``
    and ``b_ub = (1 - gamma) budget``.
    """
    c = check_reward(cost, mdp.n_states, mdp.n_actions, name="cost")
    if c.min() < 0:
        raise ValueError(f"cost must be non-negative, got minimum {c.min():.6g}")
    if isinstance(budget, bool) or not isinstance(budget, int | float | np.integer | np.floating):
        raise TypeError(f"budget must be a number >= 0, got {budget!r}")
    k = float(budget)
    if not np.isfinite(k) or k < 0:
        raise ValueError(f"budget must be a finite number >= 0, got {budget!r}")
    c = np.where(mdp.terminal[:, None], 0.0, c)
    return c.ravel(), (1.0 - mdp.gamma) * k


def solve_lp(
    objective: np.ndarray,
    *,
    A_eq: sp.csr_array,
    b_eq: np.ndarray,
    A_ub: sp.csr_array | None = None,
    b_ub: np.ndarray | None = None,
) -> np.ndarray | None:
    """Minimise ``objective @ x`` under the constraints with ``x >= 0`` (HiGHS).

    Returns the solution, or ``None`` if the program is infeasible. Callers scale the
    objective themselves (HiGHS's tolerances are absolute; see :func:`constrained_plan`).

    Raises:
        RuntimeError: if HiGHS fails for another reason (unbounded, numerical trouble),
            with the solver's status and message and the size and scale of the program.
    """
    res = linprog(
        objective, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=(0, None), method="highs"
    )
    if res.status == 2:
        return None
    if res.status != 0:
        n_ub = 0 if A_ub is None else A_ub.shape[0]
        scale = float(np.abs(objective).max()) if objective.size else 0.0
        raise RuntimeError(
            f"the occupancy LP failed (scipy status {res.status}: {res.message}) on a program with "
            f"{objective.size} variables, {A_eq.shape[0]} equality and {n_ub} inequality rows and "
            f"objective entries up to {scale:.3g} in magnitude; the solver stopped without an "
            "answer, so no policy is returned (badly scaled or nearly degenerate input is the "
            "usual cause)"
        )
    return np.asarray(res.x)


def _unit_scale(x: np.ndarray) -> float:
    """``1 / max|x|`` (``1`` for an all-zero ``x``): a positive factor that brings an
    objective or constraint row to unit scale without changing the LP's solutions."""
    m = float(np.abs(x).max()) if x.size else 0.0
    return 1.0 / m if m > 0 and np.isfinite(m) else 1.0


def policy_from_occupancy(d: np.ndarray) -> np.ndarray:
    """``pi(a|s) = d(s, a) / sum_a d(s, a)`` for ``d: (S, A)``; uniform where the state
    has no mass. Solver round-off below zero is treated as zero."""
    d = np.clip(np.asarray(d, dtype=np.float64), 0.0, None)
    mass = d.sum(axis=1, keepdims=True)
    uniform = np.full_like(d, 1.0 / d.shape[1])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(mass > 0, d / np.where(mass > 0, mass, 1.0), uniform)


def _min_cost_policy(mdp: TabularMDP, cost: Any) -> tuple[np.ndarray, float]:
    """A policy of smallest ``V^pi(mu0; c)`` and that value, evaluated exactly.

    An unconstrained MDP: value iteration on ``-c`` brought to unit scale (its tolerance
    is relative to the values, so costs of ``1e-8`` beside ``1`` keep their digits; an LP's
    absolute tolerances would not), then the greedy policy's own cost by an exact solve.
    """
    from centroid_gym.planning import greedy_policy, value_iteration

    a_ub, _ = cost_constraint(mdp, cost, 0.0)
    c = a_ub.reshape(mdp.n_states, mdp.n_actions)
    _, Q = value_iteration(mdp, -c * _unit_scale(c))
    pi = greedy_policy(Q, atol=0.0)
    return pi, _start_cost(mdp, pi, c)


def _start_cost(mdp: TabularMDP, pi: np.ndarray, c: np.ndarray) -> float:
    """``V^pi(mu0; c)``, evaluated by the exact solve of :func:`policy_evaluation`."""
    from centroid_gym.planning import policy_evaluation

    return float(np.asarray(mdp.initial) @ policy_evaluation(mdp, pi, c))


def min_expected_cost(mdp: TabularMDP, cost: Any) -> float:
    """The smallest ``V^pi(mu0; c)`` over all policies (to explain an infeasible budget):
    the exact cost of a policy found by value iteration, accurate relative to the cost's
    own scale."""
    return _min_cost_policy(mdp, cost)[1]


#: Relative slack on the budget when the returned policy's cost is checked.
_BUDGET_RTOL = 1e-9


def constrained_plan(mdp: TabularMDP, reward: Any, cost: Any, budget: Any) -> np.ndarray:
    """An optimal policy for ``reward`` among those with ``V^pi(mu0; cost) <= budget``.

    Solves ``max sum d r  s.t.  flow constraints, sum d c <= (1 - gamma) budget`` and
    returns ``pi: (S, A)``, possibly stochastic (a constrained MDP may need it). The
    program is solved with the objective and the cost row rescaled to unit magnitude,
    so the result does not depend on the scale of ``reward`` or ``cost``.

    The returned policy's cost is then evaluated exactly: the solver's tolerances are
    absolute, so with costs of very different sizes (``1e-8`` beside ``1``) it can accept
    a point over a small budget. If the policy exceeds the budget (beyond a relative
    ``1e-9``), its occupancy is mixed with that of a least-cost policy just enough to meet
    the budget (occupancies form a convex set and the cost is linear in them), or, if even
    the least-cost policy exceeds it, the budget is refused.

    Raises:
        ValueError: if no policy meets the budget (the message gives the smallest
            achievable expected cost, evaluated exactly).
    """
    r = check_reward(reward, mdp.n_states, mdp.n_actions)
    a_ub, b_ub = cost_constraint(mdp, cost, budget)
    A_eq, b_eq = flow_constraints(mdp)
    r_eff = np.where(mdp.terminal[:, None], 0.0, r).ravel()
    # A positive factor on the objective or on the cost row changes no solution, but
    # HiGHS's tolerances are absolute: bring both to unit scale (``R * 1e9`` failed).
    c_scale = _unit_scale(a_ub)
    x = solve_lp(
        -r_eff * _unit_scale(r_eff),
        A_eq=A_eq,
        b_eq=b_eq,
        A_ub=sp.csr_array(a_ub[None, :] * c_scale),
        b_ub=np.array([b_ub * c_scale]),
    )
    k = float(budget)
    c = a_ub.reshape(mdp.n_states, mdp.n_actions)
    # The slack: relative to the budget, and the round-off of the exact evaluation.
    slack = k * _BUDGET_RTOL + 1e-12 * float(np.abs(c).max(initial=0.0)) / (1.0 - mdp.gamma)
    if x is not None:
        pi = policy_from_occupancy(x.reshape(mdp.n_states, mdp.n_actions))
        J = _start_cost(mdp, pi, c)
        if J <= k + slack:
            return pi
    pi_min, best = _min_cost_policy(mdp, cost)
    if best > k + slack:
        raise ValueError(
            f"budget {k:.6g} is infeasible: no policy has an expected discounted "
            f"cost below {best:.6g} from the start distribution"
        )
    if x is None:  # the solver's tolerance refused a budget that the least cost meets
        return pi_min
    # The solver's point is over the budget by its tolerance: move its occupancy towards
    # the least-cost one, aiming just inside the budget.
    from centroid_gym.planning import occupancy

    target = max(best, k * (1.0 - _BUDGET_RTOL))
    lam = 1.0 if J <= best else min(1.0, (J - target) / (J - best))
    d = (1.0 - lam) * occupancy(mdp, pi) + lam * occupancy(mdp, pi_min)
    return policy_from_occupancy(d)

