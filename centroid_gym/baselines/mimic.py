"""MIMIC: the policy whose occupancy in the target MDP ``M'`` is closest in L1 to the
expert's occupancy in ``M`` (appendix ``apx: match occupancy measure``).

One LP over the occupancy ``d`` of ``M'``, with the flow constraints and the cost row of
:mod:`centroid_gym.lp` (the same builder as constrained planning; only the objective
differs), plus one auxiliary variable ``t(s, a) >= |d(s, a) - d_E(s, a)|`` for each pair
the expert visits. Pairs with ``d_E(s, a) = 0`` need none: there ``|d - d_E| = d``. The
program is::

    min  sum_{d_E > 0} t + sum_{d_E = 0} d
    s.t. flow(M') d = (1 - gamma') mu0',   d - t <= d_E,   -d - t <= -d_E   (on d_E > 0)
         sum d c <= (1 - gamma') k   (with a cost),   d, t >= 0

(the flow constraints already imply ``sum d = 1``, the appendix's last constraint).

Which optimum. The program often has many optimal occupancies (every ``d`` of an optimal
face reaches the same distance: in a target whose dynamics cannot follow the expert, many
ways of spending the unmatched mass cost the same). :func:`mimic` returns the one HiGHS
ends on, a vertex of that face (a basic solution), and nothing else is promised: which
vertex depends on the solver, its version and its options. Ties leave ``distance``
unchanged but not the policy, so MIMIC's value under the expert's *true* reward can differ
between solvers (between this library and the authors' code, for one) wherever the
optimum is not unique. Compare MIMIC by its distance, or report such a value as one
solver's choice.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from centroid_gym.baselines._empirical import (
    check_cost_budget,
    check_demonstrations,
    check_occupancy,
    empirical_occupancy,
)
from centroid_gym.data import Demonstrations
from centroid_gym.lp import (
    flow_constraints,
    min_expected_cost,
    policy_from_occupancy,
    solve_lp,
)
from centroid_gym.mdp import TabularMDP, check_mdp

__all__ = ["MimicResult", "mimic"]


@dataclass(frozen=True)
class MimicResult:
    """What :func:`mimic` returns."""

    policy: np.ndarray
    """``(S, A)`` policy on the target MDP, ``d(s, a) / sum_a d(s, a)`` (uniform where
    ``d`` puts no mass)."""
    occupancy: np.ndarray
    """``(S, A)`` its occupancy in the target MDP (the LP's ``d``, sums to 1)."""
    distance: float
    """``||d - d_E||_1``, the L1 distance reached (0 when the target can reproduce the
    expert's occupancy exactly; at most 2)."""
    expert_occupancy: np.ndarray
    """``(S, A)`` the expert occupancy that was matched."""


def _check_expert_occupancy(expert: Any, target: TabularMDP, gamma: float | None) -> np.ndarray:
    if isinstance(expert, Demonstrations):
        demos = check_demonstrations(expert, target, name="expert")
        if gamma is None:
            raise ValueError(
                "gamma is required with Demonstrations: pass the discount of the MDP the expert "
                "acted in, gamma=..., to weight the empirical occupancy"
            )
        return empirical_occupancy(demos, gamma=gamma)
    if gamma is not None:
        raise ValueError("gamma is used only with Demonstrations; an occupancy array is already discounted")
    return check_occupancy(expert, target)


def mimic(
    target: TabularMDP,
    expert: Any,
    *,
    gamma: float | None = None,
    cost: Any = None,
    budget: float | None = None,
) -> MimicResult:
    """The MIMIC baseline ``pi^MIMIC_{M, pi_E, M'}`` of appendix ``apx: match occupancy measure``.

    Args:
        target: the target MDP ``M'`` (its transitions, start distribution and discount).
        expert: the expert's occupancy in ``M``, either exact, an ``(S, A)`` array summing
            to 1 (e.g. ``occupancy(source_mdp, expert_policy)``), or estimated from
            :class:`~centroid_gym.Demonstrations` (discounted empirical frequencies,
            :func:`~centroid_gym.baselines.empirical_occupancy`).
        gamma: with Demonstrations, the discount of the source MDP ``M`` (required);
            not allowed with an occupancy array.
        cost: optional ``(S, A)`` non-negative cost of ``M'``; with ``budget``, the
            policy must keep ``V^pi(mu0'; cost) <= budget`` (the appendix's constraint).
        budget: the cost budget ``k >= 0``.

    Returns:
        :class:`MimicResult`. Among several optimal occupancies, the solver's vertex (see
        the module docstring: the true-reward value of ties differs between solvers).

    Raises:
        ValueError, TypeError: on demonstrations whose ``(S, A)`` differ from the target's,
            an occupancy that is not a distribution, a cost without a budget (or the
            reverse), or a budget no policy meets (giving the smallest reachable cost).
    """
    check_mdp(target, name="target")
    row = check_cost_budget(target, cost, budget, caller="mimic")
    d_E = _check_expert_occupancy(expert, target, gamma).ravel()
    SA = d_E.size
    A_flow, b_flow = flow_constraints(target)
    K = np.flatnonzero(d_E > 0)
    k = K.size
    # Variables x = [d (SA), t (k)].
    A_eq = sp.hstack([A_flow, sp.csr_array((A_flow.shape[0], k))], format="csr")
    pick = sp.csr_array((np.ones(k), (np.arange(k), K)), shape=(k, SA))
    eye_t = sp.eye_array(k, format="csr")
    rows = [sp.hstack([pick, -eye_t]), sp.hstack([-pick, -eye_t])]
    b_ub = [d_E[K], -d_E[K]]
    if row is not None:
        a_c, b_c = row
        rows.append(sp.csr_array(np.concatenate([a_c, np.zeros(k)])[None, :]))
        b_ub.append(np.array([b_c]))
    A_ub = sp.vstack(rows, format="csr")
    objective = np.concatenate([np.where(d_E > 0, 0.0, 1.0), np.ones(k)])
    x = solve_lp(objective, A_eq=A_eq, b_eq=b_flow, A_ub=A_ub, b_ub=np.concatenate(b_ub))
    if x is None:
        best = min_expected_cost(target, cost)
        raise ValueError(
            f"budget {budget!r} is infeasible: no policy has an expected discounted "
            f"cost below {best:.6g} from the start distribution of the target MDP"
        )
    d = np.clip(x[:SA], 0.0, None).reshape(target.n_states, target.n_actions)
    return MimicResult(
        policy=policy_from_occupancy(d),
        occupancy=d,
        distance=float(np.abs(d.ravel() - d_E).sum()),
        expert_occupancy=d_E.reshape(target.n_states, target.n_actions),
    )
