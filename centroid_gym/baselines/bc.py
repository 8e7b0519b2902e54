"""Behavioural-cloning transfer ``pi^BC_{M, pi_E}`` (appendix ``apx: BC policy``): the
expert's policy on its support, uniform elsewhere, played unchanged in the target MDP.

It ignores the target entirely, so with a cost constraint it may break the budget; the
result says so (expected cost and whether it is within budget) instead of hiding it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from centroid_gym._checks import check_policy, describe
from centroid_gym.baselines._empirical import (
    check_cost_budget,
    check_demonstrations,
    check_source_target,
    empirical_policy,
)
from centroid_gym.data import Demonstrations
from centroid_gym.mdp import TabularMDP, check_mdp
from centroid_gym.planning import occupancy, support

__all__ = ["BCResult", "bc_transfer"]

#: Slack on ``V^pi(mu0'; c) <= budget`` for round-off in the policy evaluation.
BUDGET_RTOL = 1e-9


@dataclass(frozen=True)
class BCResult:
    """What :func:`bc_transfer` returns."""

    policy: np.ndarray
    """``(S, A)``: the expert's (estimated) policy on its support, uniform elsewhere."""
    support: np.ndarray
    """``(S,)`` bool, the states where the expert's policy was used."""
    expected_cost: float | None
    """``V^pi(mu0'; cost)`` in the target MDP, or ``None`` without a cost."""
    within_budget: bool | None
    """Whether ``expected_cost <= budget`` (the policy is *not* adjusted when it is not),
    or ``None`` without a cost."""


def bc_transfer(
    target: TabularMDP,
    expert: Any,
    *,
    source: TabularMDP | None = None,
    cost: Any = None,
    budget: float | None = None,
) -> BCResult:
    """The BC-transfer baseline of appendix ``apx: BC policy``.

    Args:
        target: the target MDP ``M'`` (used only to report the expected cost).
        expert: an ``(S, A)`` expert policy (then ``source`` gives its support
            ``S_{M, pi_E}``), or :class:`~centroid_gym.Demonstrations` (the empirical policy
            ``N(s, a) / N(s)`` on the visited states).
        source: the source MDP ``M``, required with a policy array.
        cost: optional ``(S, A)`` non-negative cost of ``M'``, with ``budget``.
        budget: the budget ``k >= 0`` the policy is checked against.

    Returns:
        :class:`BCResult`.
    """
    check_mdp(target, name="target")
    row = check_cost_budget(target, cost, budget, caller="bc_transfer")
    S, A = target.n_states, target.n_actions
    if isinstance(expert, Demonstrations):
        policy, on = empirical_policy(check_demonstrations(expert, target, name="expert"))
    else:
        if not isinstance(source, TabularMDP):
            raise TypeError(
                f"source must be the TabularMDP the expert acted in (to find its support), got "
                f"{describe(source)}"
            )
        check_source_target(source, target)
        pi = check_policy(expert, S, A, name="expert")
        on = support(source, pi)
        policy = np.where(on[:, None], pi, 1.0 / A)
    expected_cost = within = None
    if row is not None:
        a_c, b_c = row
        expected_cost = float(occupancy(target, policy).ravel() @ a_c) / (1.0 - target.gamma)
        k = b_c / (1.0 - target.gamma)  # the budget, as cost_constraint checked it
        within = bool(expected_cost <= k + BUDGET_RTOL * max(1.0, k))
    return BCResult(policy=policy, support=on, expected_cost=expected_cost, within_budget=within)
