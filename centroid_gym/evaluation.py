"""Transfer metrics: how good a policy is in the target MDP ``M'``, each measure
answering a different question.

* :func:`normalized_suboptimality`: under the expert's true reward in ``M'``, where
  does the policy sit between the oracle (0, the best policy that meets the cost budget)
  and the uniform random policy (1)?
* :func:`expected_suboptimality`: the same scale under the *average* of a sample of
  rewards (for instance rewards drawn from the feasible set under the paper's prior,
  the criterion of eq. ``avg case``, whose optimum is the centroid's policy by
  ``prop: avg case rewritten``), with a standard error over the draws.
* :func:`occupancy_l1`: ``||d_{M', pi} - d_{M, pi_E}||_1``, the criterion MIMIC
  minimises (appendix ``apx: match occupancy measure``).
* :func:`constraint_violation`: how far ``V^pi(mu0'; c)`` exceeds the budget.

Rewards and costs on terminal states count as zero (the termination convention of
:mod:`centroid_gym.mdp`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from centroid_gym._checks import as_float_array, check_policy, check_reward, describe
from centroid_gym.mdp import TabularMDP, check_mdp
from centroid_gym.planning import occupancy, plan

__all__ = [
    "Estimate",
    "constraint_violation",
    "expected_cost",
    "expected_suboptimality",
    "normalized_suboptimality",
    "occupancy_l1",
    "policy_value",
]


class Estimate(NamedTuple):
    """A Monte Carlo estimate with its standard error."""

    mean: float
    """The sample mean."""
    stderr: float
    """Its standard error (sample standard deviation over ``sqrt(n)``)."""


def _live(mdp: TabularMDP, x: np.ndarray) -> np.ndarray:
    """``x: (..., S, A)`` with the terminal states' entries set to zero."""
    return np.where(mdp.terminal[:, None], 0.0, x) if mdp.terminal.any() else x


def _uniform(mdp: TabularMDP) -> np.ndarray:
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def policy_value(mdp: TabularMDP, policy: Any, reward: Any) -> float:
    """``V^pi(mu0; r) = sum_{s,a} d(s, a) r(s, a) / (1 - gamma)`` for ``policy, reward: (S, A)``."""
    mdp = check_mdp(mdp)
    r = _live(mdp, check_reward(reward, mdp.n_states, mdp.n_actions))
    return float((occupancy(mdp, policy) * r).sum() / (1.0 - mdp.gamma))


def expected_cost(mdp: TabularMDP, policy: Any, cost: Any) -> float:
    """``V^pi(mu0; c)``, the expected discounted cost of ``policy`` (``cost: (S, A)``)."""
    return policy_value(mdp, policy, check_reward(cost, mdp.n_states, mdp.n_actions, name="cost"))


def constraint_violation(mdp: TabularMDP, policy: Any, cost: Any, budget: float) -> float:
    """``max(0, V^pi(mu0; c) - budget)``: 0 when the policy meets the budget."""
    if isinstance(budget, bool) or not isinstance(budget, int | float | np.integer | np.floating):
        raise TypeError(f"budget must be a number, got {describe(budget)}")
    if not np.isfinite(budget):  # a NaN budget would report no violation at all
        raise ValueError(f"budget must be a finite number, got {budget!r}")
    return max(0.0, expected_cost(mdp, policy, cost) - float(budget))


def normalized_suboptimality(
    mdp: TabularMDP,
    policy: Any,
    reward: Any,
    *,
    cost: Any = None,
    budget: float | None = None,
    oracle_policy: Any = None,
) -> float:
    """``(V*(r) - V^pi(r)) / (V*(r) - V^unif(r))`` at the start distribution of ``mdp``.

    ``V*`` is the value of the best policy among those with ``V(mu0; cost) <= budget``
    (all policies without a cost): 0 means as good as the oracle, 1 as good as the
    uniform random policy; values above 1 are worse than random, and a policy that
    breaks the budget can come out below 0. When the uniform policy does at least as
    well as the oracle (it is optimal, or it earns more by breaking the budget) the
    scale is undefined and the result is ``nan``.

    Args:
        mdp: the target MDP ``M'``.
        policy: ``(S, A)`` policy to score.
        reward: ``(S, A)`` true reward.
        cost, budget: the constraint of ``M'`` (both or neither).
        oracle_policy: ``(S, A)`` precomputed oracle (skips the planning, so ``cost`` and
            ``budget`` are then unused).

    Returns:
        The normalised suboptimality.
    """
    mdp = check_mdp(mdp)
    r = check_reward(reward, mdp.n_states, mdp.n_actions)
    if oracle_policy is None:
        best = plan(mdp, r, cost=cost, budget=budget)  # refuses a cost without a budget, or the reverse
    else:
        best = check_policy(oracle_policy, mdp.n_states, mdp.n_actions, name="oracle_policy")
    v_best = policy_value(mdp, best, r)
    scale = v_best - policy_value(mdp, _uniform(mdp), r)
    if scale <= 1e-12 * max(1.0, abs(v_best)):
        return float("nan")
    return (v_best - policy_value(mdp, policy, r)) / scale


def expected_suboptimality(
    mdp: TabularMDP,
    policy: Any,
    rewards: Any,
    *,
    cost: Any = None,
    budget: float | None = None,
) -> Estimate:
    """The normalised suboptimality under the average of sampled rewards, with its error.

    For rewards ``r_1..r_n`` drawn from a prior restricted to the feasible set, the
    average-case objective of eq. ``avg case`` is ``J(pi) = mean_i V^pi(mu0'; r_i) =
    V^pi(mu0'; mean_i r_i)`` (values are linear in the reward), maximised by planning
    on the mean reward (``prop: avg case rewritten``; under the paper's priors the mean
    is the centroid). This returns ``(J(pi*) - J(pi)) / (J(pi*) - J(unif))``, where
    ``pi*`` is the constrained optimum for the mean reward: 0 for the policy that is
    optimal on average, 1 for the uniform policy. The standard error comes from the
    per-draw differences ``V^{pi*}(r_i) - V^pi(r_i)`` on the same scale.

    Args:
        mdp: the target MDP ``M'``.
        policy: ``(S, A)`` policy to score.
        rewards: ``(n, S, A)`` reward draws, ``n >= 2``.
        cost, budget: the constraint of ``M'`` (both or neither).

    Returns:
        :class:`Estimate` ``(mean, stderr)``; ``(nan, nan)`` when the uniform policy is
        optimal on average.
    """
    mdp = check_mdp(mdp)
    S, A = mdp.n_states, mdp.n_actions
    R = as_float_array(rewards, name="rewards")
    if R.ndim != 3 or R.shape[1:] != (S, A) or R.shape[0] < 2:
        raise ValueError(f"rewards must have shape (n, {S}, {A}) with n >= 2, got shape {R.shape}")
    pi = check_policy(policy, S, A)
    R = _live(mdp, R)
    r_mean = R.mean(axis=0)
    best = plan(mdp, r_mean, cost=cost, budget=budget)
    # Per-draw values by one tensor contraction with each occupancy.
    d_best, d_pi, d_unif = (occupancy(mdp, p) for p in (best, pi, _uniform(mdp)))
    gap = np.tensordot(R, d_best - d_pi, axes=([1, 2], [0, 1])) / (1.0 - mdp.gamma)
    j_best = float((r_mean * d_best).sum()) / (1.0 - mdp.gamma)
    scale = j_best - float((r_mean * d_unif).sum()) / (1.0 - mdp.gamma)
    if scale <= 1e-12 * max(1.0, abs(j_best)):
        return Estimate(float("nan"), float("nan"))
    return Estimate(float(gap.mean() / scale), float(gap.std(ddof=1) / np.sqrt(gap.size) / abs(scale)))


def occupancy_l1(
    target_mdp: TabularMDP, policy: Any, source_mdp: TabularMDP, expert_policy: Any
) -> float:
    """``||d_{M', pi} - d_{M, pi_E}||_1`` over state-action pairs (appendix
    ``apx: match occupancy measure``); both occupancies are normalised, so the value
    lies in ``[0, 2]``.

    Args:
        target_mdp: ``M'``, where ``policy: (S, A)`` runs.
        source_mdp: ``M``, where ``expert_policy: (S, A)`` ran (same ``S`` and ``A``).
    """
    target_mdp = check_mdp(target_mdp, name="target_mdp")
    source_mdp = check_mdp(source_mdp, name="source_mdp")
    if (target_mdp.n_states, target_mdp.n_actions) != (source_mdp.n_states, source_mdp.n_actions):
        raise ValueError(
            "target_mdp and source_mdp must have the same states and actions, got "
            f"{(target_mdp.n_states, target_mdp.n_actions)} and {(source_mdp.n_states, source_mdp.n_actions)}"
        )
    return float(np.abs(occupancy(target_mdp, policy) - occupancy(source_mdp, expert_policy)).sum())
