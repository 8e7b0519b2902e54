"""Bayesian IRL by PolicyWalk (Ramachandran and Amir 2007): the posterior-mean reward
under the uniform prior on the hypercube ``[-1, 1]^(SA)`` (eq. ``uniform prior``) and
the Boltzmann likelihood of the demonstrations (eq. ``BIRL``), the "on-average" method
whose prior the paper shows to be biased (section ``sec: existing methods``).

The chain walks on the grid ``{-1, -1 + delta, ...}^(SA)``: from ``r`` it proposes one
of the ``2 SA`` neighbours ``r +- delta e_(s,a)`` uniformly (a neighbour outside the cube
has prior 0 and is rejected) and accepts with the Metropolis probability
``min(1, L(r') / L(r))``. The log-likelihood needs only the counts ``N(s, a)``::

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

from centroid_gym._checks import as_float_array, check_int, check_positive, check_rng
from centroid_gym._progress import progress_bar
from centroid_gym.baselines._empirical import (
    check_cost_budget,
    check_demonstrations,
    check_source_target,
    counts,
)
from centroid_gym.data import Demonstrations
from centroid_gym.mdp import TabularMDP
from centroid_gym.planning import plan

__all__ = ["PolicyWalkResult", "policy_walk"]

#: The chain stores the dense ``(S, S)`` matrix ``(I - gamma P_pi)^(-1)``.
MAX_STATES = 4000
#: An action is better than the policy's when its ``Q`` exceeds it by more than this.
GREEDY_ATOL = 1e-10
#: Exact recomputation of ``G`` after this many Sherman-Morrison updates, and of ``Q``
#: after this many chain steps.
REFRESH_UPDATES, REFRESH_STEPS = 1000, 2000
#: Recorded samples kept for the effective sample size (evenly spaced).
MAX_STORED = 2000


@dataclass(frozen=True)
class PolicyWalkResult:
    """What :func:`policy_walk` returns."""

    reward: np.ndarray
    """``(S, A)`` the posterior-mean reward (the average of the recorded samples)."""
    policy: np.ndarray
    """``(S, A)`` optimal policy for ``reward`` in the target MDP."""
    acceptance_rate: float
    """Accepted proposals over all steps (burn-in included)."""
    ess: np.ndarray
    """``(S, A)`` effective sample size of each coordinate: Geyer's initial monotone
    sequence estimator on at most ``MAX_STORED`` evenly spaced recorded samples (so at
    most that many; 1 for a coordinate that never moved)."""
    n_steps: int
    """Chain steps taken: ``burn_in + n_samples * thinning``."""
    n_replans: int
    """Proposals for which the greedy policy changed and policy iteration ran."""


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


def policy_walk(
    source: TabularMDP,
    expert: Any,
    *,
    n_samples: int,
    rng: np.random.Generator,
    burn_in: int = 0,
    thinning: int = 1,
    step_size: float = 0.05,
    temperature: float = 1.0,
    target: TabularMDP | None = None,
    cost: Any = None,
    budget: float | None = None,
    progress: bool | None = None,
) -> PolicyWalkResult:
    """The posterior-mean reward of Bayesian IRL by PolicyWalk, and its plan on ``target``.

    Args:
        source: the MDP ``M`` the expert acted in (rewards on terminal states count as
            zero, the termination convention; their coordinates follow the prior).
        expert: :class:`~centroid_gym.Demonstrations`, or counts ``N: (S, A)`` (only they
            enter the likelihood).
        n_samples: recorded samples, ``>= 1``.
        rng: the random generator (same seed, same chain).
        burn_in: steps discarded first, ``>= 0``.
        thinning: steps between recorded samples, ``>= 1``.
        step_size: the grid step ``delta > 0`` (at most 2).
        temperature: ``beta > 0`` of the Boltzmann likelihood.
        target, cost, budget: the MDP to plan the mean reward in (default ``source``),
            and an optional cost constraint there.
        progress: a bar over the chain's steps (``None``: on a terminal only, off in
            pipes and when ``CI`` is set).

    Returns:
        :class:`PolicyWalkResult`.

    Raises:
        ValueError, TypeError: on demonstrations whose ``(S, A)`` differ from the MDP's,
            zero samples, a non-positive step size or temperature, or an MDP above
            ``MAX_STATES`` states.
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
    delta = check_positive(step_size, name="step_size")
    if delta > 2.0:
        raise ValueError(f"step_size must be at most 2 (the width of [-1, 1]), got {step_size!r}")
    beta = check_positive(temperature, name="temperature")
    rng = check_rng(rng)

    # Grid indices k in [0, K] for the values -1 + k delta; start at the point nearest 0.
    K = math.floor(2.0 / delta + 1e-9)
    k = np.full(S * A, round(1.0 / delta), dtype=np.int64)
    chain = _Chain(source, N, beta, (-1.0 + delta * k).reshape(S, A))

    n_steps = burn_in + n_samples * thinning
    every = -(-n_samples // MAX_STORED)  # keep one recorded sample in `every`
    stored = np.zeros((-(-n_samples // every), S * A))
    total = np.zeros(S * A)
    accepted = replans = recorded = 0
    chunk = 65536
    bar = progress_bar(total=n_steps, desc="policy_walk", progress=progress, unit="step")
    for start in range(0, n_steps, chunk):
        m = min(chunk, n_steps - start)
        bar.update(m)
        coord = rng.integers(0, S * A, size=m).tolist()
        up = (rng.random(m) < 0.5).tolist()
        log_u = np.log(rng.random(m)).tolist()
        for i in range(m):
            t = start + i
            j = coord[i]
            kj = int(k[j]) + (1 if up[i] else -1)
            if 0 <= kj <= K:
                s, a = divmod(j, A)
                acc, rep = chain.step(s, a, delta if up[i] else -delta, log_u[i])
                if acc:
                    accepted += 1
                    k[j] = kj
                replans += rep
            if (t + 1) % REFRESH_STEPS == 0:
                chain.r[:] = (-1.0 + delta * k).reshape(S, A)  # exact grid values, no drift
                chain.refresh()
            if t >= burn_in and (t - burn_in + 1) % thinning == 0:
                x = chain.r.ravel()
                total += x
                if recorded % every == 0:
                    stored[recorded // every] = x
                recorded += 1
    bar.close()
    mean = total / recorded
    ess = geyer_ess(stored)
    reward = mean.reshape(S, A)
    return PolicyWalkResult(
        reward=reward,
        policy=plan(target, reward, cost=cost, budget=budget),
        acceptance_rate=accepted / n_steps,
        ess=ess.reshape(S, A),
        n_steps=n_steps,
        n_replans=replans,
    )


def geyer_ess(x: np.ndarray) -> np.ndarray:
    """Effective sample size of each column of ``x: (m, d)``, a stretch of a Markov chain,
    by Geyer's initial monotone sequence estimator (autocovariances by FFT).

    Returns ``(d,)`` values in ``[1, m]``; 1 for a column that never changes.
    """
    m = x.shape[0]
    if m < 4:
        return np.ones(x.shape[1])
    xc = x - x.mean(axis=0)
    f = np.fft.rfft(xc, n=2 * m, axis=0)
    acov = np.fft.irfft(f * np.conj(f), n=2 * m, axis=0)[:m] / m
    var = acov[0]
    moving = var > 1e-300
    rho = acov[:, moving] / var[moving]
    K = m // 2
    pairs = rho[0 : 2 * K : 2] + rho[1 : 2 * K : 2]  # Gamma_k = rho_2k + rho_2k+1
    positive = np.cumprod(pairs > 0, axis=0).astype(bool)  # the initial positive sequence
    mono = np.minimum.accumulate(np.where(positive, pairs, 0.0), axis=0)  # made monotone
    tau = -1.0 + 2.0 * mono.sum(axis=0)
    ess = np.ones(x.shape[1])
    ess[moving] = np.clip(m / np.maximum(tau, 1e-12), 1.0, float(m))
    return ess
