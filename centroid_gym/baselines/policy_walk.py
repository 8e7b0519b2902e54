"""Bayesian IRL by PolicyWalk (Ramachandran and Amir 2007): the posterior-mean reward
under the uniform prior on the hypercube ``[-1, 1]^(SA)`` (eq. ``uniform prior``) and
the Boltzmann likelihood of the demonstrations (eq. ``BIRL``), the "on-average" method
whose prior the paper shows to be biased (section ``sec: existing methods``).

The chain moves one coordinate at a time: from ``r`` it picks a pair ``(s, a)`` uniformly
and proposes ``r + u delta_(s,a) e_(s,a)`` with ``u`` uniform in ``[-1, 1]`` (a point
outside the cube has prior 0 and is rejected), accepted with the Metropolis probability
``min(1, L(r') / L(r))``. The original PolicyWalk moves on a grid of step ``delta``; a
continuous move targets the continuous posterior itself and lets each coordinate's step
be adapted during burn-in (towards an acceptance of :data:`TARGET_ACCEPTANCE`, by a
Robbins-Monro recursion on ``log delta``; frozen afterwards, so the recorded chain is a
plain Metropolis chain). The log-likelihood needs only the counts ``N(s, a)``::

    log L(r) = sum_(s,a) N(s, a) [Q*(s, a; r) / beta - log sum_b exp(Q*(s, b; r) / beta)].

``Q*`` is kept exact without re-solving the MDP at every step, as in the original: the
chain carries a deterministic policy ``pi`` optimal for ``r``, its values and
``G = (I - gamma P_pi)^(-1)``. A step on ``(s, a)`` with ``a != pi(s)`` changes only
``Q(s, a)``; a step on ``(s, pi(s))`` changes ``V`` by ``delta G[:, s]``. When the
proposed ``Q`` shows that ``pi`` is no longer greedy, policy iteration re-plans from
``pi`` (warm start), updating ``G`` by one Sherman-Morrison step per changed state. So
each step costs ``O(A)`` or ``O(SA)`` and a re-plan ``O(S^2)`` per changed state, where
solving the MDP from scratch costs far more. ``G`` and ``Q`` are recomputed exactly at
regular intervals, so round-off does not accumulate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from arviz_stats.base import array_stats

from centroid_gym._checks import as_float_array, check_int, check_positive, check_reward, check_rng
from centroid_gym._progress import progress_bar
from centroid_gym.baselines._empirical import (
    check_cost_budget,
    check_demonstrations,
    check_source_target,
    counts,
)
from centroid_gym.data import Demonstrations
from centroid_gym.mdp import TabularMDP
from centroid_gym.planner import plan

__all__ = [
    "PolicyWalkChains",
    "PolicyWalkResult",
    "chain_diagnostics",
    "chain_segment",
    "policy_walk",
    "policy_walk_chains",
]

#: The chain stores the dense ``(S, S)`` matrix ``(I - gamma P_pi)^(-1)``.
MAX_STATES = 4000
#: An action is better than the policy's when its ``Q`` exceeds it by more than this.
GREEDY_ATOL = 1e-10
#: Exact recomputation of ``G`` after this many Sherman-Morrison updates, and of ``Q``
#: after this many chain steps.
REFRESH_UPDATES, REFRESH_STEPS = 1000, 2000
#: The acceptance rate each coordinate's step is adapted towards during burn-in.
TARGET_ACCEPTANCE = 0.35
#: Bounds of an adapted step (the cube has width 2).
MIN_STEP, MAX_STEP = 1e-4, 2.0


@dataclass(frozen=True)
class PolicyWalkResult:
    """What :func:`policy_walk` returns."""

    reward: np.ndarray
    """``(S, A)`` the posterior-mean reward (the average of the recorded samples)."""
    policy: np.ndarray
    """``(S, A)`` optimal policy for ``reward`` in the target MDP."""
    acceptance_rate: float
    """Accepted proposals over the steps after burn-in (over all steps without burn-in)."""
    ess: np.ndarray
    """``(S, A)`` bulk effective sample size of each coordinate in this one chain
    (ArviZ's rank-normalised estimator; see :func:`chain_diagnostics` for several chains)."""
    n_steps: int
    """Chain steps taken: ``burn_in + n_samples * thinning``."""
    n_replans: int
    """Proposals for which the greedy policy changed and policy iteration ran."""
    draws: np.ndarray
    """``(n_samples, S, A)`` the recorded samples."""
    step_size: np.ndarray
    """``(S, A)`` each coordinate's proposal half-width after burn-in (adapted, or as given)."""
    last: np.ndarray
    """``(S, A)`` the chain's state at the end (to continue it: ``init=last,
    step_size=step_size, adapt=False``)."""


class _Chain:
    """The PolicyWalk state: grid reward, optimal policy, ``G^T``, ``V``, ``Q``, log L."""

    def __init__(self, mdp: TabularMDP, N: np.ndarray, beta: float, r: np.ndarray) -> None:
        S, A = mdp.n_states, mdp.n_actions
        self.S, self.A, self.gamma, self.beta = S, A, mdp.gamma, beta
        self.P = mdp.sparse_transitions()  # CSR: one pass over the nonzeros per product
        self.N, self.Ns = N, N.sum(axis=1)
        self.terminal = mdp.terminal.copy()
        self.seen = np.flatnonzero(self.Ns > 0)
        self.r = r.copy()
        self.pol = np.zeros(S, dtype=np.int64)
        self.updates = 0
        self._replan(self.r, self.pol, None, None)
        self.H, self.V, self.Q = self._H, self._V, self._Q
        self.lse = self._lse(self.Q)
        self.loglik = self._loglik(self.Q, self.lse)

    # -- linear algebra ----------------------------------------------------------------
    def _row(self, i: int) -> np.ndarray:
        lo, hi = self.P.indptr[i], self.P.indptr[i + 1]
        out = np.zeros(self.S)
        out[self.P.indices[lo:hi]] = self.P.data[lo:hi]
        return out

    def _exact_H(self, pol: np.ndarray) -> np.ndarray:
        rows = np.arange(self.S) * self.A + pol
        P_pi = self.P[rows].toarray()
        return np.ascontiguousarray(np.linalg.inv(np.eye(self.S) - self.gamma * P_pi).T)

    def _values(self, r: np.ndarray, pol: np.ndarray, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.terminal.any():  # the termination convention: no reward on terminal states
            r = np.where(self.terminal[:, None], 0.0, r)
        V = H.T @ r[np.arange(self.S), pol]
        return V, r + self.gamma * (self.P @ V).reshape(self.S, self.A)

    def _replan(
        self, r: np.ndarray, pol: np.ndarray, H: np.ndarray | None, VQ: tuple | None
    ) -> None:
        """Policy iteration from ``pol`` (modified in place), given ``VQ``, its values
        for ``r`` when known; results in ``_H, _V, _Q``."""
        if H is None or self.updates >= REFRESH_UPDATES:
            H, self.updates, VQ = self._exact_H(pol), 0, None
        else:
            H = H.copy()
        gamma, A = self.gamma, self.A
        while True:
            V, Q = self._values(r, pol, H) if VQ is None else VQ
            VQ = None
            adv = Q.max(axis=1) - Q[np.arange(self.S), pol]
            better = np.flatnonzero(adv > GREEDY_ATOL * max(1.0, float(np.abs(V).max())))
            if better.size == 0:
                break
            for s in better.tolist():
                b = int(np.argmax(Q[s]))
                # Sherman-Morrison: W' = W - gamma e_s u^T with u = P(.|s, b) - P(.|s, pi(s)).
                u = self._row(s * A + b) - self._row(s * A + int(pol[s]))
                c = H[s]  # column s of G
                w = H @ u  # u^T G
                H += np.outer(w, c) * (gamma / (1.0 - gamma * float(w[s])))
                pol[s] = b
                self.updates += 1
            if self.updates >= REFRESH_UPDATES:
                H, self.updates = self._exact_H(pol), 0
        self._H, self._V, self._Q = H, V, Q

    # -- likelihood --------------------------------------------------------------------
    def _lse(self, Q: np.ndarray) -> np.ndarray:
        z = Q / self.beta
        m = z.max(axis=1)
        return m + np.log(np.exp(z - m[:, None]).sum(axis=1))

    def _loglik(self, Q: np.ndarray, lse: np.ndarray) -> float:
        s = self.seen
        return float((self.N[s] * Q[s]).sum() / self.beta - (self.Ns[s] * lse[s]).sum())

    # -- one Metropolis step -----------------------------------------------------------
    def step(self, s: int, a: int, delta: float, log_u: float) -> tuple[bool, bool]:
        """Propose ``r(s, a) += delta``; returns ``(accepted, replanned)``."""
        beta = self.beta
        if self.terminal[s]:
            # A terminal state earns nothing whatever r says: the likelihood is unchanged.
            self.r[s, a] += delta
            return True, False
        if a != self.pol[s]:
            q_new = float(self.Q[s, a]) + delta
            if q_new <= float(self.V[s]) + GREEDY_ATOL * max(1.0, abs(float(self.V[s]))):
                # Only Q(s, a) moves: O(A) update of the likelihood.
                if self.Ns[s] == 0:
                    lse_new, d_ll = float(self.lse[s]), 0.0
                else:
                    row = self.Q[s].tolist()
                    row[a] = q_new
                    m = max(row) / beta
                    lse_new = m + math.log(sum(math.exp(x / beta - m) for x in row))
                    d_ll = self.N[s, a] * delta / beta - self.Ns[s] * (lse_new - float(self.lse[s]))
                if log_u < d_ll:
                    self.r[s, a] += delta
                    self.Q[s, a] = q_new
                    self.lse[s] = lse_new
                    self.loglik += d_ll
                    return True, False
                return False, False
        else:
            # The policy's own action: V moves by delta G[:, s], Q by delta (e_sa + gamma P G[:, s]).
            dV = delta * self.H[s]
            V = self.V + dV
            Q = self.Q + self.gamma * (self.P @ dV).reshape(self.S, self.A)
            Q[s, a] += delta
            if (Q.max(axis=1) - V).max() <= GREEDY_ATOL * max(1.0, float(np.abs(V).max())):
                lse = self._lse(Q)
                ll = self._loglik(Q, lse)
                if log_u < ll - self.loglik:
                    self.r[s, a] += delta
                    self.V, self.Q, self.lse, self.loglik = V, Q, lse, ll
                    return True, False
                return False, False
        # The greedy policy may change: re-plan by policy iteration from the current one.
        r = self.r.copy()
        r[s, a] += delta
        if a != self.pol[s]:
            V, Q = self.V, self.Q.copy()
            Q[s, a] = q_new
        pol = self.pol.copy()
        updates = self.updates
        self._replan(r, pol, self.H, (V, Q))
        lse = self._lse(self._Q)
        ll = self._loglik(self._Q, lse)
        if log_u < ll - self.loglik:
            self.r, self.pol = r, pol
            self.H, self.V, self.Q, self.lse, self.loglik = self._H, self._V, self._Q, lse, ll
            return True, True
        self.updates = updates
        return False, True

    def refresh(self) -> None:
        """Recompute ``V``, ``Q`` and the likelihood exactly from ``r`` and ``G``."""
        self.V, self.Q = self._values(self.r, self.pol, self.H)
        self.lse = self._lse(self.Q)
        self.loglik = self._loglik(self.Q, self.lse)


def _check_counts(expert: Any, mdp: TabularMDP) -> np.ndarray:
    if isinstance(expert, Demonstrations):
        return counts(check_demonstrations(expert, mdp, name="expert"))
    N = as_float_array(expert, name="expert", shape=(mdp.n_states, mdp.n_actions))
    if N.min() < 0 or N.sum() <= 0:
        raise ValueError(
            f"expert counts N(s, a) must be non-negative with a positive total, got min {N.min():g} "
            f"and total {N.sum():g}"
        )
    return N


def _check_steps(step_size: Any, S: int, A: int) -> np.ndarray:
    if np.ndim(step_size) == 0:
        delta = np.full(S * A, check_positive(step_size, name="step_size"))
    else:
        delta = as_float_array(step_size, name="step_size", shape=(S, A)).ravel().copy()
        if delta.min() <= 0:
            raise ValueError(f"step_size must be > 0 everywhere, got min {delta.min():g}")
    if delta.max() > MAX_STEP:
        raise ValueError(f"step_size must be at most {MAX_STEP:g} (the cube's width), got {delta.max():g}")
    return delta


def policy_walk(
    source: TabularMDP,
    expert: Any,
    *,
    n_samples: int,
    rng: np.random.Generator,
    burn_in: int = 0,
    thinning: int = 1,
    step_size: Any = 0.05,
    adapt: bool = True,
    init: Any = None,
    temperature: float = 1.0,
    target: TabularMDP | None = None,
    cost: Any = None,
    budget: float | None = None,
    progress: bool | None = None,
) -> PolicyWalkResult:
    """The posterior-mean reward of Bayesian IRL by PolicyWalk (one chain), and its plan
    on ``target``. Several chains and their diagnostics: :func:`chain_diagnostics`, and
    :func:`~centroid_gym.baselines.policy_walk_chains`.

    Args:
        source: the MDP ``M`` the expert acted in (rewards on terminal states count as
            zero, the termination convention; their coordinates follow the prior).
        expert: :class:`~centroid_gym.Demonstrations`, or counts ``N: (S, A)`` (only they
            enter the likelihood).
        n_samples: recorded samples, ``>= 1``.
        rng: the random generator (same seed, same chain).
        burn_in: steps discarded first, ``>= 0``.
        thinning: steps between recorded samples, ``>= 1``.
        step_size: the proposal half-width ``delta > 0`` (at most 2), one number or
            ``(S, A)``: the start of the adaptation, or the steps themselves without it.
        adapt: adapt each coordinate's step during burn-in towards an acceptance of
            :data:`TARGET_ACCEPTANCE` (no effect without burn-in).
        init: the starting reward ``(S, A)`` in ``[-1, 1]`` (default zeros).
        temperature: ``beta > 0`` of the Boltzmann likelihood.
        target, cost, budget: the MDP to plan the mean reward in (default ``source``),
            and an optional cost constraint there.
        progress: a bar over the chain's steps (``None``: on a terminal only, off in
            pipes and when ``CI`` is set).

    Returns:
        :class:`PolicyWalkResult`.

    Raises:
        ValueError, TypeError: on demonstrations whose ``(S, A)`` differ from the MDP's,
            zero samples, a non-positive step size or temperature, a start outside the
            cube, or an MDP above ``MAX_STATES`` states.
    """
    target = source if target is None else target
    check_source_target(source, target)
    check_cost_budget(target, cost, budget, caller="policy_walk")  # before the chain runs
    S, A = source.n_states, source.n_actions
    if S > MAX_STATES:
        raise ValueError(f"policy_walk stores a dense (S, S) matrix: S must be <= {MAX_STATES}, got {S}")
    N = _check_counts(expert, source)
    n_samples = check_int(n_samples, name="n_samples", minimum=1)
    burn_in = check_int(burn_in, name="burn_in", minimum=0)
    thinning = check_int(thinning, name="thinning", minimum=1)
    delta = _check_steps(step_size, S, A)
    beta = check_positive(temperature, name="temperature")
    rng = check_rng(rng)
    if init is None:
        r0 = np.zeros((S, A))
    else:
        r0 = check_reward(init, S, A, name="init").copy()
        if np.abs(r0).max() > 1.0:
            raise ValueError(f"init must lie in the cube [-1, 1]^(S A), got max |r| = {np.abs(r0).max():g}")
    chain = _Chain(source, N, beta, r0)
    x = chain.r.ravel().copy()  # the exact state (chain.r may carry the same values)
    log_delta = np.log(delta)
    n_prop = np.zeros(S * A)

    n_steps = burn_in + n_samples * thinning
    draws = np.zeros((n_samples, S * A))
    accepted = accepted_after = replans = recorded = 0
    chunk = 65536
    bar = progress_bar(total=n_steps, desc="policy_walk", progress=progress, unit="step")
    for start in range(0, n_steps, chunk):
        m = min(chunk, n_steps - start)
        bar.update(m)
        coord = rng.integers(0, S * A, size=m).tolist()
        move = rng.uniform(-1.0, 1.0, size=m).tolist()
        log_u = np.log(rng.random(m)).tolist()
        for i in range(m):
            t = start + i
            j = coord[i]
            adapting = adapt and t < burn_in
            d = move[i] * (math.exp(log_delta[j]) if adapting else delta[j])
            xj = x[j] + d
            acc = False
            if -1.0 <= xj <= 1.0:
                s, a = divmod(j, A)
                acc, rep = chain.step(s, a, d, log_u[i])
                replans += rep
                if acc:
                    x[j] = xj
            accepted += acc
            if t >= burn_in:
                accepted_after += acc
            if adapting:
                # Robbins-Monro on log delta_j, gains decaying as n^-1/2.
                n_prop[j] += 1.0
                log_delta[j] = min(math.log(MAX_STEP), max(math.log(MIN_STEP),
                                   log_delta[j] + 1.5 * (acc - TARGET_ACCEPTANCE) / math.sqrt(n_prop[j])))
                if t == burn_in - 1:
                    delta = np.exp(log_delta)
            if (t + 1) % REFRESH_STEPS == 0:
                chain.r[:] = x.reshape(S, A)  # the exact values, no drift
                chain.refresh()
            if t >= burn_in and (t - burn_in + 1) % thinning == 0:
                draws[recorded] = x
                recorded += 1
    bar.close()
    if adapt and burn_in > 0:
        delta = np.exp(log_delta)
    after = n_steps - burn_in
    reward = draws.mean(axis=0).reshape(S, A)
    draws = draws.reshape(n_samples, S, A)
    return PolicyWalkResult(
        reward=reward,
        policy=plan(target, reward, cost=cost, budget=budget),
        acceptance_rate=(accepted_after / after) if burn_in > 0 else accepted / n_steps,
        ess=chain_diagnostics(draws[None])[1],
        n_steps=n_steps,
        n_replans=replans,
        draws=draws,
        step_size=delta.reshape(S, A),
        last=x.reshape(S, A),
    )


def chain_diagnostics(draws: Any) -> tuple[np.ndarray, np.ndarray]:
    """Split rank-normalised R-hat and bulk effective sample size of each coordinate,
    by ArviZ (``arviz_stats``; Vehtari et al. 2021).

    Args:
        draws: ``(n_chains, n_draws, *shape)``, each chain's draws in order
            (``n_draws >= 4``).

    Returns:
        ``(rhat, ess)``, each of ``shape``. A coordinate that is constant in every chain
        gets R-hat 1 and the number of draws as its ESS (ArviZ returns ``nan`` there;
        such a coordinate has no error to diagnose); one constant within each chain but
        not across them gets R-hat ``inf`` and ESS 0.
    """
    x = as_float_array(draws, name="draws")
    if x.ndim < 2 or x.shape[1] < 4:
        raise ValueError(f"draws must have shape (n_chains, n_draws >= 4, ...), got {x.shape}")
    shape = x.shape[2:]
    flat = x.reshape(x.shape[0], x.shape[1], -1)
    with np.errstate(divide="ignore", invalid="ignore"):  # stuck chains: handled below
        rhat = np.asarray(array_stats.rhat(flat, chain_axis=0, draw_axis=1, method="rank"), dtype=np.float64)
        ess = np.asarray(array_stats.ess(flat, chain_axis=0, draw_axis=1, method="bulk"), dtype=np.float64)
    const = np.all(flat == flat[:1, :1], axis=(0, 1))
    # A coordinate that no chain moved but the chains disagree on has no within-chain
    # variance: ArviZ gives inf or nan; it is as unconverged as can be (R-hat inf, ESS 0).
    rhat = np.where(const, 1.0, np.where(np.isnan(rhat), np.inf, rhat))
    ess = np.where(const, float(flat.shape[0] * flat.shape[1]), np.nan_to_num(ess, nan=0.0))
    return rhat.reshape(shape), ess.reshape(shape)


# -- several chains, run until their diagnostics pass -------------------------------------


@dataclass(frozen=True)
class PolicyWalkChains:
    """What :func:`policy_walk_chains` returns."""

    reward: np.ndarray
    """``(S, A)`` the posterior-mean reward, pooled over the chains."""
    policy: np.ndarray
    """``(S, A)`` optimal policy for ``reward`` in the target MDP."""
    rhat: np.ndarray
    """``(S, A)`` split rank-normalised R-hat of each coordinate (:func:`chain_diagnostics`)."""
    ess: np.ndarray
    """``(S, A)`` bulk effective sample size of each coordinate, over all chains."""
    max_rhat: float
    """The largest R-hat over the coordinates that decide the plan (the pairs of
    non-terminal states; a terminal state's reward is 0 whatever the chain says)."""
    min_ess: float
    """The smallest bulk ESS over the same coordinates."""
    converged: bool
    """``max_rhat <= rhat_max`` and ``min_ess >= ess_min``."""
    n_chains: int
    """Chains run."""
    n_draws: int
    """Recorded draws per chain (after burn-in)."""
    n_rounds: int
    """Rounds run (each extends every chain; the first includes the burn-in)."""
    acceptance_rate: float
    """Mean acceptance rate of the chains after burn-in."""
    draws: np.ndarray
    """``(n_chains, n_draws, S, A)`` every chain's recorded draws."""


def chain_segment(
    source: TabularMDP,
    counts_: np.ndarray,
    spec: dict,
    *,
    seed: int,
    temperature: float,
) -> dict:
    """One segment of one chain of :func:`policy_walk_chains`, a pure function of the
    problem, the seed and ``spec``: ``{"chain": c, "round": k, "n_samples": n,
    "thinning": t, "burn_in": b, "init": (S, A) or None, "step_size": float or (S, A),
    "adapt": bool}``. Its random numbers come from ``default_rng([seed, c, k])`` (the
    start of a chain, ``init=None``, is drawn from the prior with the same generator),
    so any process running the same spec gives the same draws. Returns ``draws (n, S,
    A)``, ``last``, ``step_size`` (both ``(S, A)``), ``acceptance_rate`` and ``n_replans``."""
    rng = np.random.default_rng([seed, int(spec["chain"]), int(spec["round"])])
    init = spec.get("init")
    if init is None:
        init = rng.uniform(-1.0, 1.0, (source.n_states, source.n_actions))  # over-dispersed starts
    res = policy_walk(
        source,
        counts_,
        n_samples=int(spec["n_samples"]),
        rng=rng,
        burn_in=int(spec.get("burn_in", 0)),
        thinning=int(spec.get("thinning", 1)),
        step_size=spec["step_size"],
        adapt=bool(spec.get("adapt", False)),
        init=init,
        temperature=temperature,
        progress=False,
    )
    return {
        "draws": res.draws,
        "last": res.last,
        "step_size": res.step_size,
        "acceptance_rate": res.acceptance_rate,
        "n_replans": res.n_replans,
    }


def policy_walk_chains(
    source: TabularMDP,
    expert: Any,
    *,
    n_chains: int = 4,
    seed: int = 0,
    n_draws: int = 200,
    max_draws: int = 3200,
    thinning: int | None = None,
    burn_in: int | None = None,
    step_size: float = 0.05,
    rhat_max: float = 1.01,
    ess_min: float = 400.0,
    temperature: float = 1.0,
    target: TabularMDP | None = None,
    cost: Any = None,
    budget: float | None = None,
    map_segments: Any = None,
) -> PolicyWalkChains:
    """PolicyWalk with ``n_chains`` chains from over-dispersed starts, extended until the
    split rank-normalised R-hat is at most ``rhat_max`` and the bulk ESS at least
    ``ess_min`` on every coordinate that decides the plan, or until ``max_draws`` draws
    per chain (the declared cap).

    Round 0 runs ``burn_in`` steps (each coordinate's step adapted, then frozen) and
    ``n_draws`` draws, one every ``thinning`` steps; each later round continues every
    chain from its last state with as many draws again (the length doubles), so few
    rounds are needed. The chains of a round are independent segments
    (:func:`chain_segment`), mapped by ``map_segments(specs) -> results`` (default: one
    after the other in this process; a runner may send them to other processes or
    machines, the draws are the same).

    Args:
        source, expert, temperature, target, cost, budget: as in :func:`policy_walk`.
        n_chains: chains, ``>= 2`` (4 or more for a reliable R-hat).
        seed: the seed of every chain (chain ``c``, round ``k``: ``default_rng([seed, c, k])``).
        n_draws: draws per chain in round 0, ``>= 4``.
        max_draws: the cap on draws per chain, ``>= n_draws``.
        thinning: steps per draw (default ``S A``: one proposal per coordinate on average).
        burn_in: steps of burn-in (default ``100 S A``).
        step_size: the step each coordinate's adaptation starts from.
        rhat_max, ess_min: the convergence criterion.
        map_segments: ``callable(list of specs) -> list of results`` (see above).

    Returns:
        :class:`PolicyWalkChains`.
    """
    target = source if target is None else target
    check_source_target(source, target)
    check_cost_budget(target, cost, budget, caller="policy_walk_chains")
    S, A = source.n_states, source.n_actions
    N = _check_counts(expert, source)
    n_chains = check_int(n_chains, name="n_chains", minimum=2)
    n_draws = check_int(n_draws, name="n_draws", minimum=4)
    max_draws = check_int(max_draws, name="max_draws", minimum=n_draws)
    thinning = S * A if thinning is None else check_int(thinning, name="thinning", minimum=1)
    burn_in = 100 * S * A if burn_in is None else check_int(burn_in, name="burn_in", minimum=0)
    beta = check_positive(temperature, name="temperature")
    rhat_max = check_positive(rhat_max, name="rhat_max")
    ess_min = check_positive(ess_min, name="ess_min")
    _check_steps(step_size, S, A)
    if map_segments is None:
        def map_segments(specs: list[dict]) -> list[dict]:
            return [chain_segment(source, N, sp, seed=seed, temperature=beta) for sp in specs]

    specs = [
        {"chain": c, "round": 0, "n_samples": n_draws, "thinning": thinning, "burn_in": burn_in,
         "init": None, "step_size": float(step_size), "adapt": True}
        for c in range(n_chains)
    ]
    decisive = np.repeat(~source.terminal[:, None], A, axis=1)
    parts: list[list[np.ndarray]] = [[] for _ in range(n_chains)]
    acc = np.zeros(n_chains)
    total, k = 0, 0
    while True:
        outs = map_segments(specs)
        for c, out in enumerate(outs):
            parts[c].append(np.asarray(out["draws"], dtype=np.float64).reshape(-1, S, A))
            acc[c] = float(out["acceptance_rate"])
        total += specs[0]["n_samples"]
        draws = np.stack([np.concatenate(p) for p in parts])
        rhat, ess = chain_diagnostics(draws)
        max_rhat = float(rhat[decisive].max()) if decisive.any() else 1.0
        min_ess = float(ess[decisive].min()) if decisive.any() else float(draws.shape[0] * total)
        converged = max_rhat <= rhat_max and min_ess >= ess_min
        k += 1
        if converged or total >= max_draws:
            break
        more = min(total, max_draws - total)
        specs = [
            {"chain": c, "round": k, "n_samples": more, "thinning": thinning, "burn_in": 0,
             "init": np.asarray(out["last"]).tolist(), "step_size": np.asarray(out["step_size"]).tolist(),
             "adapt": False}
            for c, out in enumerate(outs)
        ]
    reward = draws.mean(axis=(0, 1))
    return PolicyWalkChains(
        reward=reward,
        policy=plan(target, reward, cost=cost, budget=budget),
        rhat=rhat,
        ess=ess,
        max_rhat=max_rhat,
        min_ess=min_ess,
        converged=converged,
        n_chains=n_chains,
        n_draws=total,
        n_rounds=k,
        acceptance_rate=float(acc.mean()),
        draws=draws,
    )
