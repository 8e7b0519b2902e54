"""Transfer metrics: how good a policy is in the target MDP ``M'``, each measure
answering a different question.

* :func:`normalized_suboptimality`: under the expert's true reward in ``M'``, where
  does the policy sit between the oracle (0, the best policy that meets the cost budget)
  and the uniform random policy (1)?
* :func:`expected_suboptimality`: the same scale under the *average* of a sample of
  rewards (for instance rewards drawn from the feasible set under the paper's prior,
  the criterion of eq. ``avg case``, whose optimum is the centroid's policy by
  ``prop: avg case rewritten``), with a standard error over the draws.
* :func:`prior_criterion` and :func:`prior_suboptimality`: the same scale under the
  paper's prior over the expert's feasible set, computed *exactly* where it can be. By
  linearity ``E_r[J(pi; r)] = J(pi; E[r])``, and ``E[r]`` is closed-form
  (:func:`centroid_gym.feasible.feasible_reward_mean`, a rescaling of the centroid), so
  each policy's expected value carries no sampling error; only the normalisation, the
  expected optimal value ``E_r[max_pi J(pi; r)]``, is estimated from draws, once, shared
  by every policy (:func:`optimal_values` plans all draws at once).
* :func:`occupancy_l1`: ``||d_{M', pi} - d_{M, pi_E}||_1``, the criterion MIMIC
  minimises (appendix ``apx: match occupancy measure``).
* :func:`constraint_violation`: how far ``V^pi(mu0'; c)`` exceeds the budget.

Rewards and costs on terminal states count as zero (the termination convention of
:mod:`centroid_gym.mdp`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from centroid_gym._checks import (
    as_float_array,
    check_int,
    check_policy,
    check_positive,
    check_reward,
    describe,
)
from centroid_gym.mdp import TabularMDP, check_mdp
from centroid_gym.planner import plan
from centroid_gym.planning import occupancy

__all__ = [
    "Estimate",
    "PriorCriterion",
    "constraint_violation",
    "control_variate_mean",
    "expected_cost",
    "expected_suboptimality",
    "normalized_regret",
    "normalized_suboptimality",
    "occupancy_l1",
    "optimal_values",
    "policy_value",
    "prior_criterion",
    "prior_suboptimality",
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

    For the paper's prior prefer :func:`prior_suboptimality`: it scores every policy with
    the exact prior mean and samples only the expected optimal value. Here the reference is
    the plan on the *sample* mean, which biases the score of every policy by the sampling
    error of that mean (large for MCE and BIRL priors, whose values vary widely).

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


def occupancy_l1(target_mdp: TabularMDP, policy: Any, source_mdp: TabularMDP, expert_policy: Any) -> float:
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


# -- the exact prior criterion -----------------------------------------------------------
def _safe_actions(mdp: TabularMDP, cost: np.ndarray) -> np.ndarray:
    """``(S, A)`` bool: the pairs a policy meeting ``V(mu0; cost) <= 0`` may use from a
    state it can reach (``cost >= 0``): zero cost and every successor safe, the greatest
    fixed point (a state is safe when it has such an action)."""
    P = mdp.sparse_transitions()
    S, A = mdp.n_states, mdp.n_actions
    free = _live(mdp, cost) <= 0.0
    safe = np.ones(S, dtype=bool)
    while True:
        leak = np.asarray(P @ (~safe).astype(np.float64)).reshape(S, A) > 0.0
        allowed = free & ~leak
        now = allowed.any(axis=1)
        if np.array_equal(now, safe):
            return allowed
        safe = now


def optimal_values(
    mdp: TabularMDP,
    rewards: Any,
    *,
    cost: Any = None,
    budget: float | None = None,
    tol: float = 1e-9,
    max_iter: int = 1_000_000,
) -> np.ndarray:
    """``max_pi V^pi(mu0; r_i)`` for every reward ``r_i`` of ``rewards: (n, S, A)``, as ``(n,)``
    (the inner maximum of eq. ``avg case``, over ``Pi_{c,k}`` with a constraint).

    Without a constraint, one value iteration over all draws at once (each sweep is one
    sparse product with an ``(S, n)`` block), stopped on MacQueen's bounds once every
    draw is within ``tol * max(1, max|V|)`` of its optimum (the midpoint is returned). A
    hard constraint (``budget = 0``, ``cost >= 0``, the paper's forbidden cells) is the
    same iteration restricted to the pairs that keep the cost at 0 forever, which is what
    the occupancy LP of :func:`~centroid_gym.plan` optimises over; any other budget plans
    each draw with the LP.

    Raises:
        ValueError: on rewards of the wrong shape, a cost without a budget (or the
            reverse), or a start from which the hard constraint cannot be met.
    """
    mdp = check_mdp(mdp)
    tol = check_positive(tol, name="tol")
    max_iter = check_int(max_iter, name="max_iter", minimum=1)
    S, A, gamma = mdp.n_states, mdp.n_actions, mdp.gamma
    R = as_float_array(rewards, name="rewards")
    if R.ndim != 3 or R.shape[1:] != (S, A) or R.shape[0] < 1:
        raise ValueError(f"rewards must have shape (n, {S}, {A}) with n >= 1, got shape {R.shape}")
    if (cost is None) != (budget is None):
        raise ValueError("optimal_values got only one of cost= and budget=: pass both, or neither")
    R = _live(mdp, R)
    allowed = None
    if cost is not None:
        c = check_reward(cost, S, A, name="cost")
        if isinstance(budget, bool) or not isinstance(budget, int | float | np.integer | np.floating):
            raise TypeError(f"budget must be a number, got {describe(budget)}")
        if budget != 0 or (c < 0).any():
            return np.array([policy_value(mdp, plan(mdp, r, cost=c, budget=budget), r) for r in R])
        allowed = _safe_actions(mdp, c)
        if (mdp.initial[~allowed.any(axis=1)] > 0).any():
            raise ValueError("budget=0 cannot be met: the start reaches a cost with positive probability")
    P = mdp.sparse_transitions()
    n = R.shape[0]
    Rt = np.ascontiguousarray(R.transpose(1, 2, 0)).reshape(S * A, n)  # (S*A, n)
    if allowed is not None:
        Rt[~allowed.ravel()] = -np.inf
        safe = allowed.any(axis=1)
    V = np.zeros((S, n))
    k = gamma / (1.0 - gamma) if gamma > 0 else 0.0
    for _ in range(max_iter):
        Q = Rt + gamma * (P @ V)
        V_new = Q.reshape(S, A, n).max(axis=1)
        if allowed is not None:
            V_new[~safe] = 0.0  # never reached by an allowed action; keeps the products finite
        diff = V_new - V if allowed is None else (V_new - V)[safe]
        lo, hi = diff.min(axis=0), diff.max(axis=0)
        V = V_new
        scale = np.maximum(1.0, np.abs(V).max(axis=0))
        if np.all(k * (hi - lo) <= tol * scale):
            break
    else:
        raise RuntimeError(f"optimal_values did not converge in max_iter={max_iter} sweeps")
    mid = V + k * (lo + hi) / 2.0
    if allowed is not None:
        mid[~safe] = 0.0
    return mdp.initial @ mid


def _finite(value: Any, *, name: str, allow_nan: bool = False) -> float:
    """``value`` as a finite float (or NaN with ``allow_nan``): a real number, not a bool
    or a string."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a number, got {describe(value)}")
    if not (np.isfinite(value) or (allow_nan and np.isnan(value))):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return float(value)


def control_variate_mean(y: Any, x: Any, x_mean: float) -> Estimate:
    """The mean of ``y: (n,)`` with the control variate ``x: (n,)`` whose exact mean is
    ``x_mean``: ``mean(y) - b (mean(x) - x_mean)`` with the regression coefficient
    ``b = cov(x, y) / var(x)`` (0 when ``x`` is constant), and its standard error
    ``std(y - b x) / sqrt(n)``. The estimated ``b`` adds a bias of order ``1/n`` only."""
    y = as_float_array(y, name="y")
    x = as_float_array(x, name="x")
    x_mean = _finite(x_mean, name="x_mean")
    if y.ndim != 1 or x.shape != y.shape or y.size < 2:
        raise ValueError(
            f"y and x must be (n,) arrays of the same shape with n >= 2, got {y.shape}, {x.shape}"
        )
    xc = x - x.mean()
    var = float(xc @ xc)
    b = float(xc @ (y - y.mean())) / var if var > 1e-300 else 0.0
    adjusted = y - b * x
    return Estimate(float(y.mean() - b * (x.mean() - x_mean)), float(adjusted.std(ddof=1) / np.sqrt(y.size)))


class PriorCriterion(NamedTuple):
    """What scores a policy under the paper's prior in ``M'``: the terms of the objective of
    eq. ``avg case`` (see :func:`prior_criterion`)."""

    mean_reward: np.ndarray
    """``(S, A)``, ``E[r]`` over the prior (exact)."""
    optimal_value: float
    """The estimate of ``E_r[max_pi J(pi; r)]`` (the mean of the draws' optimal values)."""
    optimal_stderr: float
    """Its standard error over the draws."""
    uniform_value: float
    """``J(unif; E[r])`` (exact)."""
    n_draws: int
    """Draws behind :attr:`optimal_value`."""


def normalized_regret(
    value: float, uniform_value: float, optimal_value: float, optimal_stderr: float
) -> Estimate:
    """``(M - J(pi)) / (M - J(unif))`` with ``M`` an estimate of the expected optimal value,
    and its standard error by the delta method: ``|J(pi) - J(unif)| / (M - J(unif))^2``
    times the error of ``M``. ``(nan, nan)`` when ``M <= J(unif)``."""
    # Numbers only; a NaN (a missing reference) propagates to a NaN estimate.
    value, uniform_value, optimal_value, optimal_stderr = (
        _finite(v, name=k, allow_nan=True)
        for v, k in (
            (value, "value"),
            (uniform_value, "uniform_value"),
            (optimal_value, "optimal_value"),
            (optimal_stderr, "optimal_stderr"),
        )
    )
    scale = optimal_value - uniform_value
    if not scale > 1e-12 * max(1.0, abs(optimal_value)):
        return Estimate(float("nan"), float("nan"))
    return Estimate(
        float((optimal_value - value) / scale), float(abs(value - uniform_value) / scale**2 * optimal_stderr)
    )


def prior_criterion(
    mdp: TabularMDP, mean_reward: Any, draws: Any, *, cost: Any = None, budget: float | None = None
) -> PriorCriterion:
    """The normalisation of the prior criterion in ``M'`` (the objective of eq. ``avg case``,
    its first term ``E_r[max_pi V^pi(r)]`` estimated, its second exact by
    ``prop: avg case rewritten``): ``E[r]`` (give it exact, e.g.
    :func:`~centroid_gym.feasible.feasible_reward_mean`) and the expected optimal value
    estimated from ``draws: (n, S, A)`` of the same prior (``n >= 2``), planned in
    ``mdp`` under the constraint (:func:`optimal_values`). The estimate is
    the mean of the optimal values with the control variate ``J(pi_m; r_i)``, ``pi_m`` the
    plan on ``E[r]``, whose mean ``J(pi_m; E[r])`` is exact (:func:`control_variate_mean`):
    a potential shaping of the reward moves both alike, so the spread shrinks, down to
    0 when ``M'`` has the dynamics and discount of ``M``."""
    mdp = check_mdp(mdp)
    r_mean = _live(mdp, check_reward(mean_reward, mdp.n_states, mdp.n_actions, name="mean_reward"))
    R = as_float_array(draws, name="draws")
    if R.ndim != 3 or R.shape[0] < 2:
        raise ValueError(f"draws must have shape (n, S, A) with n >= 2, got shape {R.shape}")
    R = _live(mdp, R)
    best = optimal_values(mdp, R, cost=cost, budget=budget)
    # Control variate: the plan on the mean has an exact expected value, and its per-draw
    # regret varies far less than the optimal value (a shaping moves both alike).
    ref = plan(mdp, r_mean, cost=cost, budget=budget)
    d_ref = occupancy(mdp, ref) / (1.0 - mdp.gamma)
    mean, se = control_variate_mean(
        best, np.tensordot(R, d_ref, axes=([1, 2], [0, 1])), float((r_mean * d_ref).sum())
    )
    return PriorCriterion(
        mean_reward=r_mean,
        optimal_value=mean,
        optimal_stderr=se,
        uniform_value=policy_value(mdp, _uniform(mdp), r_mean),
        n_draws=int(best.size),
    )


def prior_suboptimality(mdp: TabularMDP, policy: Any, criterion: PriorCriterion) -> Estimate:
    """The expected regret of ``policy`` under the prior, on the normalised scale:
    ``(E_r[max J(r)] - E_r[J(pi; r)]) / (E_r[max J(r)] - E_r[J(unif; r)])``.

    ``E_r[J(pi; r)] = J(pi; E[r])`` is exact (values are linear in the reward), so two
    policies' difference carries no sampling noise and the ranking is exact: the policy
    that plans on ``E[r]`` (the centroid's, ``prop: avg case rewritten``) is the best, and
    no policy scores 0 unless one policy is optimal for every reward. The standard error
    comes from the estimate of the normalisation only (:func:`normalized_regret`).
    """
    if not isinstance(criterion, PriorCriterion):
        raise TypeError(f"criterion must be a PriorCriterion (prior_criterion), got {describe(criterion)}")
    c = criterion
    return normalized_regret(
        policy_value(mdp, policy, c.mean_reward), c.uniform_value, c.optimal_value, c.optimal_stderr
    )
