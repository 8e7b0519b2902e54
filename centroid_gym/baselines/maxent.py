"""Maximum (causal) entropy IRL (Ziebart et al. 2008, 2010), discounted, with a tabular
state-action reward: the "best-case" method most used in practice (section
``sec: existing methods``).

Gradient ascent on the discounted log-likelihood of the demonstrations under the
soft-optimal policy of the current reward. The gradient is the occupancy-matching
``(d_E - d_pi) / ((1 - gamma) lambda)``, with ``d_pi`` the occupancy of the soft-optimal
policy (eq. ``MCE``) and ``d_E`` the expert's, exact or estimated from demonstrations.

Each gradient step needs the soft-optimal policy of a reward that moved a little. The
first one comes from :func:`centroid_gym.soft_value_iteration`; the following ones from
soft policy iteration started at the previous policy (policy evaluation of the
entropy-regularised values, then the softmax improvement), which reaches the same fixed
point in a few linear solves instead of hundreds of Bellman sweeps. The gap reported at
the end is recomputed from soft value iteration.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from centroid_gym._checks import check_int, check_positive, check_reward
from centroid_gym._progress import progress_bar
from centroid_gym.baselines._empirical import (
    check_cost_budget,
    check_demonstrations,
    check_occupancy,
    check_source_target,
    empirical_occupancy,
)
from centroid_gym.data import Demonstrations
from centroid_gym.mdp import TabularMDP
from centroid_gym.planning import (
    ConvergenceWarning,
    boltzmann_policy,
    occupancy,
    plan,
    policy_transitions,
    soft_value_iteration,
)

__all__ = ["MaxEntResult", "maxent_irl"]

#: Up to this many states the solver keeps the transitions dense and solves densely.
DENSE_MAX_STATES = 1000


@dataclass(frozen=True)
class MaxEntResult:
    """What :func:`maxent_irl` returns."""

    reward: np.ndarray
    """``(S, A)`` the learned reward."""
    policy: np.ndarray
    """``(S, A)`` optimal policy for ``reward`` in the target MDP (:func:`centroid_gym.plan`,
    under the budget when one is given)."""
    soft_policy: np.ndarray
    """``(S, A)`` the soft-optimal policy of ``reward`` in the source MDP."""
    occupancy_gap: float
    """``||d_E - d_pi||_1`` in the source MDP at the end."""
    n_iter: int
    """Gradient steps taken."""
    converged: bool
    """Whether ``occupancy_gap <= tol`` was reached within ``n_iter`` steps."""


def _expert_occupancy(expert: Any, mdp: TabularMDP) -> np.ndarray:
    if isinstance(expert, Demonstrations):
        return empirical_occupancy(check_demonstrations(expert, mdp, name="expert"), gamma=mdp.gamma)
    return check_occupancy(expert, mdp)


class _SoftSolver:
    """Soft-optimal policies of nearby rewards, by warm-started soft policy iteration."""

    def __init__(self, mdp: TabularMDP, lam: float, tol: float) -> None:
        self.mdp, self.lam, self.tol = mdp, lam, tol
        self.live = ~mdp.terminal
        self.policy: np.ndarray | None = None
        small = mdp.n_states <= DENSE_MAX_STATES
        self.dense = mdp.dense_transitions() if small else None

    def _W(self, pi: np.ndarray) -> np.ndarray | sp.csc_array:
        """``I - gamma P_pi``: dense from the cached ``(S, A, S)`` transitions when small."""
        mdp, S = self.mdp, self.mdp.n_states
        if self.dense is not None:
            return np.eye(S) - mdp.gamma * np.einsum("sa,sat->st", pi, self.dense)
        return sp.csc_array(sp.eye_array(S) - mdp.gamma * sp.csr_array(policy_transitions(mdp, pi)))

    def _evaluate(self, pi: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Soft values ``V = r_pi - lambda sum_a pi log pi + gamma P_pi V`` (0 on terminals)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            ent = -np.where(pi > 0, pi * np.log(pi), 0.0).sum(axis=1)
        rhs = (pi * r).sum(axis=1) + self.lam * np.where(self.live, ent, 0.0)
        W = self._W(pi)
        return np.linalg.solve(W, rhs) if self.dense is not None else splu(W).solve(rhs)

    def occupancy(self, pi: np.ndarray) -> np.ndarray:
        """``d(s, a)`` of ``pi``: ``(I - gamma P_pi^T) d_s = (1 - gamma) mu0`` (as
        :func:`centroid_gym.occupancy`, on the cached transitions)."""
        rhs = (1.0 - self.mdp.gamma) * np.asarray(self.mdp.initial)
        W = self._W(pi)
        d_s = np.linalg.solve(W.T, rhs) if self.dense is not None else splu(W).solve(rhs, trans="T")
        return np.clip(d_s, 0.0, None)[:, None] * pi

    def solve(self, r: np.ndarray, max_iter: int = 100) -> np.ndarray:
        """The soft-optimal policy of ``r``: policy evaluation, then softmax improvement,
        until the soft Bellman residual of the evaluated values is at most
        ``tol (1 - gamma) max(1, max|V|)``, so they are within ``tol`` of ``V*`` (relatively)."""
        mdp, lam = self.mdp, self.lam
        if self.policy is None:
            _, Q = soft_value_iteration(mdp, r, temperature=lam, tol=self.tol)
            self.policy = boltzmann_policy(Q, temperature=lam)
            return self.policy
        pi = self.policy
        r_eff = np.where(self.live[:, None], r, 0.0)
        for _ in range(max_iter):
            V = self._evaluate(pi, r_eff)
            Q = r_eff + mdp.gamma * mdp.expected_next(V)
            m = Q.max(axis=1)
            soft = np.where(self.live, m + lam * np.log(np.exp((Q - m[:, None]) / lam).sum(axis=1)), 0.0)
            pi = boltzmann_policy(Q, temperature=lam)
            if np.abs(soft - V).max() <= self.tol * (1.0 - mdp.gamma) * max(1.0, np.abs(V).max()):
                break
        self.policy = pi
        return pi


def maxent_irl(
    source: TabularMDP,
    expert: Any,
    *,
    temperature: float = 1.0,
    learning_rate: float = 1.0,
    n_iter: int = 500,
    tol: float = 1e-4,
    target: TabularMDP | None = None,
    cost: Any = None,
    budget: float | None = None,
    init: Any = None,
    progress: bool | None = None,
) -> MaxEntResult:
    """MaxEnt IRL by gradient ascent on the discounted log-likelihood.

    ``r <- r + learning_rate * (d_E - d_pi) / ((1 - gamma) lambda)`` until
    ``||d_E - d_pi||_1 <= tol`` or ``n_iter`` steps, then plan with ``r`` on ``target``.

    Args:
        source: the MDP ``M`` the expert acted in.
        expert: the expert's occupancy in ``M``, an ``(S, A)`` array summing to 1 (exact,
            e.g. ``occupancy(source, expert_policy)``), or
            :class:`~centroid_gym.Demonstrations` (its discounted empirical occupancy
            with ``source.gamma``).
        temperature: ``lambda > 0`` of the soft-optimal policy.
        learning_rate: step size ``> 0``.
        n_iter: the most gradient steps, ``>= 1``.
        tol: stop when the L1 occupancy gap is at most ``tol`` (``> 0``).
        target: the MDP ``M'`` to plan in; default ``source``.
        cost, budget: optional cost ``(S, A)`` and budget of ``target``.
        init: optional ``(S, A)`` initial reward (default zeros).
        progress: a bar over the gradient steps (``None``: on a terminal only, off in
            pipes and when ``CI`` is set).

    Returns:
        :class:`MaxEntResult`. A :class:`~centroid_gym.ConvergenceWarning` is raised
        when the gap is still above ``tol`` after ``n_iter`` steps.
    """
    target = source if target is None else target
    check_source_target(source, target)
    check_cost_budget(target, cost, budget, caller="maxent_irl")  # before the gradient steps
    S, A = source.n_states, source.n_actions
    lam = check_positive(temperature, name="temperature")
    lr = check_positive(learning_rate, name="learning_rate")
    n_iter = check_int(n_iter, name="n_iter", minimum=1)
    tol = check_positive(tol, name="tol")
    d_E = _expert_occupancy(expert, source)
    r = np.zeros((S, A)) if init is None else check_reward(init, S, A, name="init").copy()
    scale = lr / ((1.0 - source.gamma) * lam)
    solver = _SoftSolver(source, lam, tol=1e-10)
    steps = 0
    with progress_bar(total=n_iter, desc="maxent_irl", progress=progress, unit="step") as bar:
        for steps in range(1, n_iter + 1):  # noqa: B007  (steps is reported)
            diff = d_E - solver.occupancy(solver.solve(r))
            if np.abs(diff).sum() <= tol:
                break
            r += scale * np.where(source.terminal[:, None], 0.0, diff)  # no reward on terminals
            bar.update(1)
    # The gap reported is that of the soft-optimal policy of the returned reward, from
    # soft value iteration (independent of the warm-started solver).
    _, Q = soft_value_iteration(source, r, temperature=lam)
    soft_policy = boltzmann_policy(Q, temperature=lam)
    gap = float(np.abs(d_E - occupancy(source, soft_policy)).sum())
    converged = gap <= tol
    if not converged:
        warnings.warn(
            f"maxent_irl stopped at n_iter={n_iter} with occupancy gap {gap:.3g} > tol={tol:g}; "
            "raise n_iter or learning_rate",
            ConvergenceWarning,
            stacklevel=2,
        )
    policy = plan(target, r, cost=cost, budget=budget)
    return MaxEntResult(
        reward=r,
        policy=policy,
        soft_policy=soft_policy,
        occupancy_gap=gap,
        n_iter=steps,
        converged=converged,
    )
