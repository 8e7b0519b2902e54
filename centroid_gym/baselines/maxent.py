"""Maximum (causal) entropy IRL (Ziebart et al. 2008, 2010), discounted: the "best-case"
method most used in practice (section ``sec: existing methods``), as a MAP estimate.

The reward is ``r = Phi theta``, with state-action features (``theta: (S, A)``, one
weight per pair) or state features (``theta: (S,)``, the same reward for every action of
a state, the classic MaxEnt setting). The expert is modelled by the soft-optimal policy
``pi_theta(a|s) = exp((Q(s, a) - V(s)) / lambda)`` of ``r`` in ``M`` (eq. ``MCE``), and
``theta`` minimises::

    F(theta) = -(d_E . r - (1 - gamma) mu0 . V_theta) / lambda + (alpha / 2) ||theta||^2,

the negative MCE log-likelihood plus a Gaussian prior ``theta ~ N(0, I / alpha)``. The
first term is the dual of the causal-entropy program; when ``d_E`` satisfies the flow
equations of ``M`` (an exact occupancy) it equals ``-sum_(s,a) d_E(s, a) log pi(a|s)``,
the expert's discounted log-likelihood per step. Its gradient is the occupancy gap,
``-Phi^T (d_E - d_pi) / lambda + alpha theta``. ``V`` is convex in ``r``, so ``F`` is
strongly convex for ``alpha > 0``: the MAP is unique and finite, where the unpenalised
likelihood of recorded demonstrations usually has no maximiser (pairs never visited,
episodes cut short). L-BFGS (``scipy.optimize.minimize``) stops when the gradient's
sup-norm is at most ``gtol``; the prior strength ``alpha`` is chosen by the held-out
log-likelihood of the demonstrations (:func:`select_alpha`).

Each evaluation needs the soft-optimal policy of a reward near the last one. The first
comes from :func:`centroid_gym.soft_value_iteration`; the following ones from soft policy
iteration started at the previous policy (policy evaluation of the entropy-regularised
values, then the softmax improvement), which reaches the same fixed point in a few
linear solves instead of hundreds of Bellman sweeps.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from centroid_gym._checks import as_float_array, check_int, check_positive, check_reward, check_rng
from centroid_gym._progress import progress_bar
from centroid_gym.baselines._empirical import (
    check_cost_budget,
    check_demonstrations,
    check_occupancy,
    check_source_target,
    empirical_occupancy,
)
from centroid_gym.data import Demonstrations
from centroid_gym.mdp import TabularMDP, check_mdp
from centroid_gym.planner import plan
from centroid_gym.planning import (
    ConvergenceWarning,
    boltzmann_policy,
    occupancy,
    policy_transitions,
    soft_value_iteration,
)

__all__ = ["DEFAULT_ALPHA", "AlphaSelection", "MaxEntResult", "maxent_irl", "select_alpha"]

#: Up to this many states the solver keeps the transitions dense and solves densely.
DENSE_MAX_STATES = 1000
#: The prior strength when none is chosen (see :func:`select_alpha`).
DEFAULT_ALPHA = 1e-3
FEATURES = ("state_action", "state")
SOLVERS = ("lbfgs", "ascent")


@dataclass(frozen=True)
class MaxEntResult:
    """What :func:`maxent_irl` returns."""

    reward: np.ndarray
    """``(S, A)`` the learned reward (for state features, the state reward broadcast over
    the actions; 0 on terminal states)."""
    policy: np.ndarray
    """``(S, A)`` optimal policy for ``reward`` in the target MDP (:func:`centroid_gym.plan`,
    under the budget when one is given)."""
    soft_policy: np.ndarray
    """``(S, A)`` the soft-optimal policy of ``reward`` in the source MDP."""
    occupancy_gap: float
    """``||d_E - d_pi||_1`` in the source MDP at the end (not 0 at the MAP when
    ``alpha > 0``: the stationarity condition is ``Phi^T (d_E - d_pi) = lambda alpha theta``)."""
    n_iter: int
    """Iterations taken (L-BFGS iterations, or gradient steps)."""
    converged: bool
    """L-BFGS: ``grad_norm <= gtol``; gradient ascent: ``occupancy_gap <= tol``."""
    grad_norm: float = float("nan")
    """Sup-norm of the gradient of ``F`` at the returned ``theta`` (the projected gradient
    of L-BFGS-B; there are no bounds)."""
    alpha: float = 0.0
    """The prior strength ``alpha`` of the objective."""
    features: str = "state_action"
    """``"state_action"`` or ``"state"``."""
    log_likelihood: float = float("nan")
    """``(d_E . r - (1 - gamma) mu0 . V) / lambda`` at the end: the expert's discounted
    log-likelihood per step when ``d_E`` satisfies the flow equations of ``M``."""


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
        self.V: np.ndarray | None = None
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
        """The soft-optimal policy of ``r`` (its soft values are left in ``self.V``): policy
        evaluation, then softmax improvement, until the soft Bellman residual of the
        evaluated values is at most ``tol (1 - gamma) max(1, max|V|)``, so they are within
        ``tol`` of ``V*`` (relatively)."""
        mdp, lam = self.mdp, self.lam
        if self.policy is None:
            V, Q = soft_value_iteration(mdp, r, temperature=lam, tol=self.tol)
            self.policy, self.V = boltzmann_policy(Q, temperature=lam), V
            return self.policy
        pi = self.policy
        r_eff = np.where(self.live[:, None], r, 0.0)
        last = np.inf
        for _ in range(max_iter):
            V = self._evaluate(pi, r_eff)
            Q = r_eff + mdp.gamma * mdp.expected_next(V)
            m = Q.max(axis=1)
            soft = np.where(self.live, m + lam * np.log(np.exp((Q - m[:, None]) / lam).sum(axis=1)), 0.0)
            pi = boltzmann_policy(Q, temperature=lam)
            residual = float(np.abs(soft - V).max())
            # Newton-like: the residual falls quadratically, then stalls at round-off.
            if residual <= self.tol * (1.0 - mdp.gamma) * max(1.0, np.abs(V).max()) or residual >= last:
                V = soft
                break
            last = residual
        self.policy, self.V = pi, V
        return pi


class _Objective:
    """``F(theta)`` and its gradient, with the soft planner warm-started between calls."""

    def __init__(self, mdp: TabularMDP, d_E: np.ndarray, lam: float, alpha: float, features: str) -> None:
        self.mdp, self.d_E, self.lam, self.alpha, self.features = mdp, d_E, lam, alpha, features
        self.live = ~mdp.terminal
        self.solver = _SoftSolver(mdp, lam, tol=1e-15)
        self.mu0 = np.asarray(mdp.initial, dtype=np.float64)
        self.n_evals = 0

    def reward(self, theta: np.ndarray) -> np.ndarray:
        S, A = self.mdp.n_states, self.mdp.n_actions
        r = theta.reshape(S, A) if self.features == "state_action" else np.repeat(theta[:, None], A, axis=1)
        return np.where(self.live[:, None], r, 0.0)

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        self.n_evals += 1
        r = self.reward(theta)
        pi = self.solver.solve(r)
        V = self.solver.V
        d_pi = self.solver.occupancy(pi)
        g = self.mdp.gamma
        loglik = (float((self.d_E * r).sum()) - (1.0 - g) * float(self.mu0 @ V)) / self.lam
        diff = np.where(self.live[:, None], self.d_E - d_pi, 0.0) / self.lam
        grad_ll = diff.ravel() if self.features == "state_action" else diff.sum(axis=1)
        self.last = (pi, loglik, float(np.abs(self.d_E - d_pi).sum()))
        f = -loglik + 0.5 * self.alpha * float(theta @ theta)
        return f, -grad_ll + self.alpha * theta


def _init_theta(init: Any, S: int, A: int, features: str) -> np.ndarray:
    if init is None:
        return np.zeros(S * A if features == "state_action" else S)
    if features == "state":
        arr = as_float_array(init, name="init")
        if arr.shape == (S,):
            return arr.copy()
        if arr.shape == (S, A):
            return arr.mean(axis=1)
        raise ValueError(f"init must have shape ({S},) or ({S}, {A}) for features='state', got {arr.shape}")
    return check_reward(init, S, A, name="init").ravel().copy()


def maxent_irl(
    source: TabularMDP,
    expert: Any,
    *,
    features: str = "state_action",
    alpha: float = DEFAULT_ALPHA,
    temperature: float = 1.0,
    gtol: float = 1e-8,
    max_iter: int = 5000,
    target: TabularMDP | None = None,
    cost: Any = None,
    budget: float | None = None,
    init: Any = None,
    progress: bool | None = None,
    solver: str = "lbfgs",
    learning_rate: float = 1.0,
    tol: float = 1e-4,
    n_iter: int | None = None,
) -> MaxEntResult:
    """MaxEnt IRL: the MAP reward under a Gaussian prior, by L-BFGS, planned on ``target``.

    Minimises ``F(theta) = -(d_E . r - (1 - gamma) mu0 . V) / lambda + (alpha / 2)
    ||theta||^2`` (see the module docstring) with ``scipy.optimize.minimize``
    (L-BFGS-B, analytic gradient) until the gradient's sup-norm is at most ``gtol``.

    Args:
        source: the MDP ``M`` the expert acted in.
        expert: the expert's occupancy in ``M``, an ``(S, A)`` array summing to 1 (exact,
            e.g. ``occupancy(source, expert_policy)``), or
            :class:`~centroid_gym.Demonstrations` (its discounted empirical occupancy
            with ``source.gamma``).
        features: ``"state_action"`` (``theta: (S, A)``) or ``"state"`` (``theta: (S,)``).
        alpha: the prior precision ``>= 0`` (0: the plain likelihood, which may have no
            finite maximiser on demonstrations).
        temperature: ``lambda > 0`` of the soft-optimal policy.
        gtol: stop when the gradient's sup-norm is at most this (``> 0``).
        max_iter: the most L-BFGS iterations (or gradient steps), ``>= 1``.
        target: the MDP ``M'`` to plan in; default ``source``.
        cost, budget: optional cost ``(S, A)`` and budget of ``target``.
        init: optional initial ``theta``: ``(S, A)``, or ``(S,)`` for state features
            (default zeros).
        progress: a bar over the iterations (``None``: on a terminal only, off in pipes
            and when ``CI`` is set).
        solver: ``"lbfgs"``, or ``"ascent"``: plain gradient ascent
            ``theta <- theta - learning_rate (1 - gamma)^-1 grad F`` until the L1
            occupancy gap is at most ``tol`` (kept for comparison with other libraries).
        learning_rate, tol: the step and stopping gap of ``solver="ascent"``.
        n_iter: deprecated, ``solver="ascent", max_iter=n_iter``.

    Returns:
        :class:`MaxEntResult`. A :class:`~centroid_gym.ConvergenceWarning` is raised
        when the solver stops short of its tolerance.
    """
    if n_iter is not None:
        warnings.warn(
            "maxent_irl(n_iter=...) is deprecated: pass solver='ascent', max_iter=... (or use the "
            "default L-BFGS solver)",
            DeprecationWarning,
            stacklevel=2,
        )
        solver, max_iter, alpha = "ascent", n_iter, 0.0
    target = source if target is None else target
    check_source_target(source, target)
    check_cost_budget(target, cost, budget, caller="maxent_irl")  # before the solver runs
    if features not in FEATURES:
        raise ValueError(f"features must be one of {FEATURES}, got {features!r}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    S, A = source.n_states, source.n_actions
    lam = check_positive(temperature, name="temperature")
    alpha = _check_alpha(alpha)
    gtol = check_positive(gtol, name="gtol")
    max_iter = check_int(max_iter, name="max_iter", minimum=1)
    lr = check_positive(learning_rate, name="learning_rate")
    tol = check_positive(tol, name="tol")
    d_E = _expert_occupancy(expert, source)
    theta = _init_theta(init, S, A, features)
    obj = _Objective(source, d_E, lam, alpha, features)
    with progress_bar(total=max_iter, desc="maxent_irl", progress=progress, unit="iter") as bar:
        if solver == "lbfgs":
            theta, n_done = _lbfgs(obj, theta, gtol=gtol, max_iter=max_iter, bar=bar)
        else:
            theta, n_done = _ascent(obj, theta, scale=lr / (1.0 - source.gamma), tol=tol,
                                    max_iter=max_iter, bar=bar)
    # The final state is re-evaluated (the solver's last call may be a rejected trial point),
    # and the gap recomputed from soft value iteration, independently of the warm starts.
    _, grad = obj(theta)
    grad_norm = float(np.abs(grad).max())
    r = obj.reward(theta)
    _, Q = soft_value_iteration(source, r, temperature=lam)
    soft_policy = boltzmann_policy(Q, temperature=lam)
    gap = float(np.abs(d_E - occupancy(source, soft_policy)).sum())
    if solver == "lbfgs":
        converged = grad_norm <= gtol
        if not converged:
            warnings.warn(
                f"maxent_irl stopped after {n_done} L-BFGS iterations with gradient sup-norm "
                f"{grad_norm:.3g} > gtol={gtol:g}; raise max_iter or alpha",
                ConvergenceWarning,
                stacklevel=2,
            )
    else:
        converged = gap <= tol
        if not converged:
            warnings.warn(
                f"maxent_irl stopped at max_iter={max_iter} gradient steps with occupancy gap {gap:.3g} "
                f"> tol={tol:g}; raise max_iter or learning_rate",
                ConvergenceWarning,
                stacklevel=2,
            )
    return MaxEntResult(
        reward=r,
        policy=plan(target, r, cost=cost, budget=budget),
        soft_policy=soft_policy,
        occupancy_gap=gap,
        n_iter=n_done,
        converged=converged,
        grad_norm=grad_norm,
        alpha=alpha,
        features=features,
        log_likelihood=obj.last[1],
    )


def _check_alpha(alpha: Any) -> float:
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise TypeError(f"alpha must be a finite number >= 0, got {alpha!r}") from None
    if not np.isfinite(a) or a < 0:
        raise ValueError(f"alpha must be a finite number >= 0, got {alpha!r}")
    return a


def _lbfgs(
    obj: _Objective, theta: np.ndarray, *, gtol: float, max_iter: int, bar: Any
) -> tuple[np.ndarray, int]:
    def callback(intermediate_result: Any) -> None:
        bar.update(1)

    res = scipy.optimize.minimize(
        obj,
        theta,
        jac=True,
        method="L-BFGS-B",
        callback=callback,
        # Only the gradient decides: ftol = 0 never stops on a small decrease of F.
        options={"maxiter": max_iter, "gtol": gtol, "ftol": 0.0, "maxcor": 20, "maxls": 40},
    )
    return np.asarray(res.x, dtype=np.float64), int(res.nit)


def _ascent(
    obj: _Objective, theta: np.ndarray, *, scale: float, tol: float, max_iter: int, bar: Any
) -> tuple[np.ndarray, int]:
    steps = 0
    for steps in range(1, max_iter + 1):  # noqa: B007  (steps is reported)
        _, grad = obj(theta)
        if obj.last[2] <= tol:
            break
        theta = theta - scale * grad
        bar.update(1)
    return theta, steps


# -- the prior strength, by held-out likelihood ----------------------------------------


@dataclass(frozen=True)
class AlphaSelection:
    """What :func:`select_alpha` returns."""

    alpha: float
    """The chosen prior strength: the grid's best mean held-out log-likelihood."""
    alphas: tuple[float, ...]
    """The grid, as given."""
    scores: np.ndarray
    """``(len(alphas),)`` held-out log-likelihood per alpha, the mean over folds of
    ``sum_(s,a) d_held(s, a) log pi(a|s)`` (``d_held``: the held-out episodes' discounted
    empirical occupancy, ``pi``: the soft-optimal policy of the reward fitted on the
    other folds)."""
    standard_errors: np.ndarray
    """``(len(alphas),)`` the standard error of each score over the folds."""
    converged: bool = True
    """Whether every fit of the cross-validation converged."""


def held_out_log_likelihood(mdp: TabularMDP, policy: np.ndarray, demos: Demonstrations) -> float:
    """``sum_(s,a) d_hat(s, a) log pi(a|s)``: the discounted log-likelihood per step of
    ``demos`` under ``policy`` (``d_hat`` their discounted empirical occupancy with
    ``mdp.gamma``; terminal states, where no action is taken, are left out)."""
    d = empirical_occupancy(demos, gamma=mdp.gamma)
    d = np.where(mdp.terminal[:, None], 0.0, d)
    with np.errstate(divide="ignore"):
        logp = np.log(policy)
    seen = d > 0
    return float((d[seen] * logp[seen]).sum())


def fold_episodes(n_episodes: int, n_folds: int, seed: int) -> list[np.ndarray]:
    """The held-out episodes of each fold: a seeded permutation cut into ``n_folds``
    near-equal parts, each sorted."""
    perm = np.random.default_rng(seed).permutation(n_episodes)
    return [np.sort(part) for part in np.array_split(perm, n_folds)]


def select_alpha(
    source: TabularMDP,
    demos: Demonstrations,
    *,
    alphas: Any,
    n_folds: int = 5,
    features: str = "state_action",
    temperature: float = 1.0,
    seed: int = 0,
    gtol: float = 1e-8,
    max_iter: int = 5000,
) -> AlphaSelection:
    """The prior strength of :func:`maxent_irl` by ``n_folds``-fold cross-validation over
    the episodes of ``demos``: for each fold and each alpha, fit on the other folds and
    score the held-out episodes by :func:`held_out_log_likelihood`; the alpha with the
    best mean score wins (the first on ties). Fits of one fold run from the strongest
    prior to the weakest, each warm-started at the previous solution.

    Args:
        source: the MDP ``M`` the expert acted in.
        demos: the demonstrations, at least ``n_folds`` episodes.
        alphas: the grid, positive numbers.
        n_folds: ``>= 2``.
        features, temperature, gtol, max_iter: as in :func:`maxent_irl`.
        seed: the seed of the split into folds.

    Returns:
        :class:`AlphaSelection`.
    """
    check_mdp(source, name="source")
    demos = check_demonstrations(demos, source, name="demos")
    grid = _check_alphas(alphas)
    n_folds = check_int(n_folds, name="n_folds", minimum=2)
    if len(demos) < n_folds:
        raise ValueError(f"demos must hold at least n_folds={n_folds} episodes, got {len(demos)}")
    check_rng(np.random.default_rng(seed))
    folds = fold_episodes(len(demos), n_folds, seed)
    scores = np.zeros((n_folds, len(grid)))
    all_converged = True
    for k, held in enumerate(folds):
        train = demos.select(np.setdiff1d(np.arange(len(demos)), held))
        test = demos.select(held)
        s, ok = fold_scores(source, train, test, grid, features=features, temperature=temperature,
                            gtol=gtol, max_iter=max_iter)
        scores[k] = s
        all_converged &= ok
    return summarize_folds(grid, scores, converged=all_converged)


def fold_scores(
    source: TabularMDP,
    train: Demonstrations,
    test: Demonstrations,
    alphas: tuple[float, ...],
    *,
    features: str,
    temperature: float,
    gtol: float,
    max_iter: int,
) -> tuple[np.ndarray, bool]:
    """Held-out scores of one fold for each alpha (in the order given), and whether every
    fit converged. Fits run from the largest alpha down, each warm-started."""
    out = np.zeros(len(alphas))
    init, ok = None, True
    for i in np.argsort(alphas)[::-1]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)  # reported by `ok`
            res = maxent_irl(source, train, features=features, alpha=alphas[i], temperature=temperature,
                             gtol=gtol, max_iter=max_iter, init=init, progress=False)
        ok &= res.converged
        init = res.reward if features == "state_action" else res.reward[:, 0]
        out[i] = held_out_log_likelihood(source, res.soft_policy, test)
    return out, ok


def summarize_folds(
    alphas: tuple[float, ...], scores: np.ndarray, *, converged: bool = True
) -> AlphaSelection:
    """:class:`AlphaSelection` from the ``(n_folds, len(alphas))`` held-out scores."""
    scores = np.asarray(scores, dtype=np.float64)
    mean = scores.mean(axis=0)
    se = scores.std(axis=0, ddof=1) / np.sqrt(scores.shape[0])
    return AlphaSelection(
        alpha=float(alphas[int(np.argmax(mean))]),
        alphas=tuple(alphas),
        scores=mean,
        standard_errors=se,
        converged=bool(converged),
    )


def _check_alphas(alphas: Any) -> tuple[float, ...]:
    arr = as_float_array(alphas, name="alphas")
    if arr.ndim != 1 or arr.size == 0 or arr.min() <= 0:
        raise ValueError(f"alphas must be a non-empty 1-d sequence of numbers > 0, got {alphas!r}")
    return tuple(float(a) for a in arr)
