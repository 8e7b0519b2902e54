"""The best-case baseline (appendix ``apx: BC policy``, eq. ``best case``): plan in the
target MDP with one *arbitrary* reward of the expert's feasible set.

The reward is one draw of :func:`centroid_gym.feasible.sample_feasible_rewards` with the
appendix's box: ``V ~ U[-1, 1]^S`` and, for OPT, advantages ``U[-0.5, 0]`` off the
expert's actions (the appendix prints ``A in [-0.5, +0.5]``, but an advantage above 0
would make another action optimal and leave the feasible set, so the draw is on
``[0, 0.5]`` subtracted, as Proposition ``prop: fs OPT explicit`` requires), optimal actions
outside the support drawn at random; for MCE and BIRL the advantage is fixed by the
expert's policy (Propositions ``prop: fs MCE explicit``, ``prop: fs BIRL explicit``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from centroid_gym._checks import check_choice, check_policy, check_positive
from centroid_gym.baselines._empirical import check_demonstrations, check_source_target, empirical_policy
from centroid_gym.data import Demonstrations
from centroid_gym.feasible import MODELS, sample_feasible_rewards
from centroid_gym.mdp import TabularMDP
from centroid_gym.planner import plan

__all__ = ["BestCaseResult", "best_case"]

#: The appendix's box: ``|V| <= 1`` and advantages in ``[-0.5, 0]`` ("meaningless" numbers).
VALUE_BOUND, ADVANTAGE_BOUND = 1.0, 0.5


@dataclass(frozen=True)
class BestCaseResult:
    """What :func:`best_case` returns."""

    policy: np.ndarray
    """``(S, A)`` optimal policy for ``reward`` in the target MDP (under the budget)."""
    reward: np.ndarray
    """``(S, A)`` the feasible reward drawn in the source MDP."""


def best_case(
    source: TabularMDP,
    target: TabularMDP,
    expert: Any,
    *,
    model: str,
    rng: np.random.Generator,
    temperature: float = 1.0,
    pi_min: float = 1e-6,
    cost: Any = None,
    budget: float | None = None,
) -> BestCaseResult:
    """The best-case baseline: plan on ``target`` with one random feasible reward.

    Args:
        source: the MDP ``M`` the expert acted in (defines the feasible set).
        target: the MDP ``M'`` to plan in (same ``S`` and ``A``).
        expert: an ``(S, A)`` expert policy (its support is computed in ``source``), or
            :class:`~centroid_gym.Demonstrations`: the empirical policy on the visited
            states; for MCE and BIRL clipped below at ``pi_min`` and renormalised, since
            their feasible sets need ``log pi``.
        model: ``"opt"``, ``"mce"`` or ``"birl"``.
        rng: the random generator.
        temperature: ``lambda`` (MCE) or ``beta`` (BIRL), ``> 0``.
        pi_min: the clip of the empirical policy (Demonstrations with MCE and BIRL).
        cost, budget: optional cost ``(S, A)`` and budget of ``target``; then the plan
            is the constrained LP of :func:`centroid_gym.plan`.

    Returns:
        :class:`BestCaseResult`.

    Raises:
        ValueError, TypeError: as :func:`~centroid_gym.feasible.sample_feasible_rewards`
            and :func:`~centroid_gym.plan` (an infeasible budget among them).
    """
    model = check_choice(model, MODELS, name="model")
    check_source_target(source, target)
    S, A = source.n_states, source.n_actions
    if isinstance(expert, Demonstrations):
        pi, on = empirical_policy(check_demonstrations(expert, source, name="expert"))
        if model != "opt":
            floor = check_positive(pi_min, name="pi_min")
            if floor * A >= 1.0:
                raise ValueError(f"pi_min must be below 1/A = {1.0 / A:.6g}, got {pi_min!r}")
            pi = np.maximum(pi, floor)
            pi /= pi.sum(axis=1, keepdims=True)
    else:
        pi = check_policy(expert, S, A, name="expert")
        on = None
    reward = sample_feasible_rewards(
        source,
        pi,
        model=model,
        n=1,
        rng=rng,
        temperature=temperature,
        value_bound=VALUE_BOUND,
        advantage_bound=None if model != "opt" else ADVANTAGE_BOUND,
        support_mask=on,
        scale_by_det=False,
    )[0]
    policy = plan(target, reward, cost=cost, budget=budget)
    return BestCaseResult(policy=policy, reward=reward)
