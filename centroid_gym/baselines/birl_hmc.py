"""Bayesian IRL by Hamiltonian Monte Carlo in reward space: the posterior of PolicyWalk
(Ramachandran and Amir 2007; the Boltzmann likelihood of eq. ``BIRL``, the uniform prior
on the cube ``[-1, 1]^(S A)``) sampled with gradients.

The chain moves ``u = artanh(r)`` on the live (non-terminal) states. The uniform prior of
``r`` is the smooth density ``prod (1 - tanh(u)^2) / 2`` of ``u``: the prior is exactly
PolicyWalk's, with no smoothed box (whose walls of width ``eps`` would cap the leapfrog
step near ``eps``). Each evaluation needs ``Q*`` of ``r``: policy iteration from the last
optimal policy, on an explicit inverse of ``W = I - gamma P_pi`` that a change of the
optimal action in one state updates in ``O(S^2)`` (Sherman-Morrison) instead of a new
factorisation. The log-likelihood::

    log L(r) = sum_(s,a) N(s, a) [Q*(s, a) / beta - log sum_b exp(Q*(s, b) / beta)]

has the gradient ``g_Q + e_pi W^-T (gamma P^T g_Q)`` in ``r`` (``g_Q`` its gradient in ``Q``),
exact wherever the optimal policy is unique; ``Q*`` has kinks where it changes.

**Why reward space and not ValueWalk's Q-space.** ValueWalk (Bajgar et al. 2024;
:mod:`centroid_gym.baselines.value_walk`) samples ``Q`` and maps it to ``r(Q) = Q - gamma
P max Q`` without planning; but the density of ``Q`` carries the Jacobian ``|det(I -
gamma P_pi)|``, which jumps by a factor ``1 - gamma`` whenever the greedy action of a
state turns into (or out of) a self-loop (a wall bump, a "stay" action). On the
benchmark's grids the trajectories cross such jumps all the time: the acceptance fell to
``1 - gamma`` per jump and the adapted step to zero.

**The cost.** A leapfrog step touches a few hundred numbers a few times, so numpy's
per-call overhead dominated it; the potential, ``Q*`` and the whole trajectory are
compiled (:mod:`centroid_gym.baselines._hmc_kernel`, numba; about 60 us a step on a
10x10 grid, 15 on CliffWalking). The first call in a fresh environment compiles them
(about 25 s, then cached on disk).

**The sampler.** HMC with a diagonal mass matrix (the inverse of the variance of ``u`` in
Stan's doubling warm-up windows), the leapfrog step adapted by dual averaging (Hoffman
and Gelman 2014) towards an acceptance of ``target_accept`` and jittered by +-10 %, and a
trajectory of ``path_length`` times a uniform factor in [0.5, 1.5]. Chain ``c`` of seed ``seed``
draws every random number from ``default_rng([seed, c])``: a chain run alone or among
others gives the same draws.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from centroid_gym._checks import check_int, check_positive
from centroid_gym.baselines._empirical import check_cost_budget, check_source_target
from centroid_gym.baselines.policy_walk import _check_counts, chain_diagnostics
from centroid_gym.mdp import TabularMDP
from centroid_gym.planner import plan

__all__ = ["BirlHmcResult", "birl_hmc", "hmc_segment"]

@dataclass(frozen=True)
class BirlHmcResult:
    """What :func:`birl_hmc` returns."""

    reward: np.ndarray
    """``(S, A)`` the posterior-mean reward, pooled over the chains (0 on terminal states)."""
    policy: np.ndarray
    """``(S, A)`` optimal policy for ``reward`` in the target MDP."""
    draws: np.ndarray
    """``(n_chains, n_draws, S, A)`` every chain's draws after warm-up."""
    rhat: np.ndarray
    """``(S, A)`` split rank-normalised R-hat (ArviZ; 1 on terminal states)."""
    ess: np.ndarray
    """``(S, A)`` bulk effective sample size over all chains (ArviZ)."""
    max_rhat: float
    """The largest R-hat over the coordinates of non-terminal states."""
    min_ess: float
    """The smallest bulk ESS over the same coordinates."""
    converged: bool
    """``max_rhat <= rhat_max`` and ``min_ess >= ess_min``."""
    n_draws: int
    """Draws per chain after warm-up."""
    n_rounds: int
    """Rounds run (each after the first extends every chain by ``n_draws`` draws)."""
    acceptance_rate: float
    """Mean acceptance probability after warm-up, over the chains."""
    step_size: float
    """The adapted leapfrog step, averaged over the chains."""
    n_divergent: int
    """Trajectories after warm-up whose energy error exceeded 1000 (rejected)."""
    gradient_evaluations: int
    """Leapfrog steps over all chains, warm-up included."""
    seconds: float
    """Wall time of the sampling."""


class _Posterior:
    """``-log p(u | D)`` of the live states' ``u = artanh(r)`` ``(L, A)`` up to a constant,
    and its gradient; ``Q*(r)`` by policy iteration on an explicit inverse of ``I - gamma
    P_pi`` (the compiled kernels of :mod:`centroid_gym.baselines._hmc_kernel`)."""

    def __init__(self, mdp: TabularMDP, N: np.ndarray, beta: float) -> None:
        from centroid_gym.baselines import _hmc_kernel  # numba: imported only when sampling

        self.kernel = _hmc_kernel
        self.live = np.flatnonzero(~mdp.terminal)
        L, A = self.live.size, mdp.n_actions
        self.L, self.A = L, A
        P = mdp.sparse_transitions().tocsr()  # (S A, S)
        rows = (self.live[:, None] * A + np.arange(A)).ravel()
        P = P[rows][:, self.live].tocsr()  # a terminal successor is worth 0
        P.sort_indices()
        self.csr = (P.indptr.astype(np.int64), P.indices.astype(np.int64), P.data.astype(np.float64))
        self.N = np.ascontiguousarray(N[self.live], dtype=np.float64)
        self.Ns = self.N.sum(axis=1)
        self.gamma, self.beta = float(mdp.gamma), float(beta)
        self.pol = np.zeros(L, dtype=np.int64)
        self.upd = np.zeros(1, dtype=np.int64)  # Sherman-Morrison updates since the last inverse
        self.Winv = np.empty((L, L))
        self._rebuild()

    def _rebuild(self) -> None:
        """The inverse of ``I - gamma P_pi`` for the current policy, from scratch."""
        self.kernel.rebuild(self.Winv, self.pol, self.upd, *self.csr, self.gamma)

    def q_star(self, r: np.ndarray) -> np.ndarray:
        """``Q*(r)`` ``(L, A)`` (the optimal policy left in ``self.pol``)."""
        r = np.ascontiguousarray(r, dtype=np.float64)
        return self.kernel.q_star(r, self.Winv, self.pol, self.upd, *self.csr, self.gamma)

    def __call__(self, u: np.ndarray, *, value: bool = True) -> tuple[float, np.ndarray]:
        """``(U, dU/du)`` at ``r = tanh(u)``: minus the log posterior of ``u`` and its
        gradient (``U`` is ``nan`` unless ``value``: a leapfrog step needs only the gradient)."""
        u = np.ascontiguousarray(u, dtype=np.float64)
        return self.kernel.potential(u, value, self.Winv, self.pol, self.upd, *self.csr, self.N, self.Ns,
                                     self.gamma, self.beta)

    def trajectory(self, u: np.ndarray, p: np.ndarray, G: np.ndarray, eps: float, n: int,
                   minv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """``n`` leapfrog steps: the end point ``(u, p, G, U)`` (``U`` infinite if the
        gradient stopped being finite)."""
        return self.kernel.trajectory(u, p, G, eps, n, minv, self.Winv, self.pol, self.upd, *self.csr,
                                      self.N, self.Ns, self.gamma, self.beta)


def _windows(warmup: int) -> tuple[int, list[int]]:
    """Stan's warm-up schedule: a first 15 % for the step alone, then mass-matrix windows
    of doubling length (from 25) ending 10 % before the end. Returns ``(start, ends)``."""
    if warmup < 20:
        return warmup, []
    start, term = int(0.15 * warmup), max(1, int(0.1 * warmup))
    ends, begin, size = [], start, 25
    while True:
        end = begin + size
        if end + 2 * size > warmup - term:
            ends.append(warmup - term)
            return start, ends
        ends.append(end)
        begin, size = end, 2 * size


class _Chain:
    """One HMC chain; :meth:`run` continues it (warm-up first), and :meth:`state` /
    ``state=`` carry it from one segment (process, machine) to the next."""

    def __init__(self, post: _Posterior, *, seed: int, chain: int, warmup: int, path_length: float,
                 target_accept: float, max_steps: int, state: dict | None = None) -> None:
        self.post = post
        self.warmup, self.path, self.delta, self.max_steps = warmup, path_length, target_accept, max_steps
        self.rng = np.random.default_rng([seed, chain])
        if state is None:
            # Over-dispersed starts: uniform on most of the box.
            self.u = np.arctanh(self.rng.uniform(-0.9, 0.9, (post.L, post.A)))
            self.minv = np.ones_like(self.u)  # inverse mass: the variance estimate of u
            self.step = 0.1
            self.done_warmup = 0
            self.accept_sum, self.n_after, self.divergent, self.leapfrogs = 0.0, 0, 0, 0
        else:
            self.rng.bit_generator.state = state["rng"]
            self.u = np.asarray(state["u"], dtype=np.float64).reshape(post.L, post.A)
            self.minv = np.asarray(state["minv"], dtype=np.float64).reshape(post.L, post.A)
            self.step = float(state["step"])
            self.done_warmup = int(state["done_warmup"])
            self.accept_sum, self.n_after = float(state["accept_sum"]), int(state["n_after"])
            self.divergent, self.leapfrogs = int(state["divergent"]), int(state["leapfrogs"])
            post.pol[:] = np.asarray(state["policy"], dtype=np.int64)  # Q* starts from it
            post._rebuild()
        self.U, self.G = post(self.u)

    def state(self) -> dict:
        """Everything a later segment needs to continue this chain (JSON-ready)."""
        return {"rng": self.rng.bit_generator.state, "u": self.u.tolist(), "minv": self.minv.tolist(),
                "step": self.step, "done_warmup": self.done_warmup, "accept_sum": self.accept_sum,
                "n_after": self.n_after, "divergent": self.divergent, "leapfrogs": self.leapfrogs,
                "policy": self.post.pol.tolist()}

    def _transition(self) -> float:
        post, rng, minv = self.post, self.rng, self.minv
        p = rng.standard_normal(self.u.shape) / np.sqrt(minv)
        H0 = self.U + 0.5 * float((p * p * minv).sum())
        # A random trajectory length (Neal 2011): a fixed one makes the draws of a nearly
        # uniform coordinate periodic, and their folded (tail) R-hat exceeds 1.01 however
        # well the chains agree.
        eps = self.step * rng.uniform(0.9, 1.1)
        n = int(min(self.max_steps, max(1, math.ceil(self.path * rng.uniform(0.5, 1.5) / eps))))
        u, p, G, U = post.trajectory(self.u, p, self.G, eps, n, minv)
        self.leapfrogs += n
        H1 = U + 0.5 * float((p * p * minv).sum()) if math.isfinite(U) else math.inf
        dH = H0 - H1
        accept = math.exp(min(0.0, dH)) if math.isfinite(dH) else 0.0
        if not dH > -1000.0:
            self.divergent += self.done_warmup >= self.warmup
        if rng.uniform() < accept:
            self.u, self.U, self.G = u, U, G
        return accept

    def run(self, n_draws: int) -> np.ndarray:
        """Finish the warm-up if not done, then ``n_draws`` draws ``(n_draws, L, A)``."""
        if self.done_warmup < self.warmup:
            self._warm_up()
        out = np.empty((n_draws, self.post.L, self.post.A))
        for i in range(n_draws):
            self.accept_sum += self._transition()
            self.n_after += 1
            out[i] = np.tanh(self.u)
        return out

    def _warm_up(self) -> None:
        start, ends = _windows(self.warmup)
        mu, hbar, logbar, t = math.log(10 * self.step), 0.0, 0.0, 0
        window: list[np.ndarray] = []
        for it in range(self.warmup):
            a = self._transition()
            t += 1
            hbar = (1 - 1 / (t + 10)) * hbar + (self.delta - a) / (t + 10)
            logstep = mu - math.sqrt(t) / 0.05 * hbar
            w = t**-0.75
            logbar = w * logstep + (1 - w) * logbar
            self.step = math.exp(logstep)
            if it >= start and ends:
                window.append(self.u.copy())
            if ends and it + 1 == ends[0]:
                x = np.array(window)
                n = len(x)
                # Stan's regularised variance: shrunk towards 1e-3 for short windows.
                self.minv = (n / (n + 5.0)) * x.var(axis=0) + 1e-3 * (5.0 / (n + 5.0))
                window, ends = [], ends[1:]
                mu, hbar, logbar, t = math.log(10 * self.step), 0.0, 0.0, 0
        if t:
            self.step = math.exp(logbar)
        self.done_warmup = self.warmup


def hmc_segment(
    source: TabularMDP,
    counts_: np.ndarray,
    spec: dict,
    *,
    seed: int,
    temperature: float,
    path_length: float = 2.5,
    target_accept: float = 0.65,
    max_steps: int = 256,
) -> dict:
    """One segment of one chain of :func:`birl_hmc`, a pure function of its arguments
    (the same draws whatever process runs it): ``spec = {"chain": c, "n_draws": n,
    "warmup": w, "state": None or the last segment's "state"}``. A new chain (``state``
    ``None``) warms up first. Returns ``draws (n, S, A)``, ``state`` (JSON-ready),
    ``acceptance_rate`` (mean over the chain's draws so far), ``step_size``,
    ``n_divergent`` and ``leapfrogs`` (both counted over the whole chain)."""
    post = _Posterior(source, counts_, temperature)
    ch = _Chain(post, seed=seed, chain=int(spec["chain"]), warmup=int(spec["warmup"]),
                path_length=path_length, target_accept=target_accept, max_steps=max_steps,
                state=spec.get("state"))
    n = int(spec["n_draws"])
    out = np.zeros((n, source.n_states, source.n_actions))
    out[:, post.live] = ch.run(n)
    return {"draws": out, "state": ch.state(), "acceptance_rate": ch.accept_sum / max(1, ch.n_after),
            "step_size": ch.step, "n_divergent": ch.divergent, "leapfrogs": ch.leapfrogs}


def birl_hmc(
    source: TabularMDP,
    expert: Any,
    *,
    n_chains: int = 4,
    n_draws: int = 500,
    max_draws: int = 4000,
    warmup: int = 300,
    seed: int = 0,
    temperature: float = 1.0,
    path_length: float = 2.5,
    target_accept: float = 0.65,
    rhat_max: float = 1.01,
    ess_min: float = 400.0,
    target: TabularMDP | None = None,
    cost: Any = None,
    budget: float | None = None,
    map_segments: Any = None,
) -> BirlHmcResult:
    """The posterior-mean reward of Bayesian IRL (hypercube prior, Boltzmann likelihood)
    by HMC, with ``n_chains`` chains extended until ArviZ's split R-hat is at most
    ``rhat_max`` and its bulk ESS at least ``ess_min`` on every coordinate of a
    non-terminal state, or until ``max_draws`` draws per chain (the declared cap).

    Args:
        source: the MDP ``M`` the expert acted in.
        expert: :class:`~centroid_gym.Demonstrations` or counts ``N: (S, A)``.
        n_chains: chains, ``>= 2`` (each from its own start in the box).
        n_draws: draws per chain in the first round (each later round adds as many).
        max_draws: the cap on draws per chain, ``>= n_draws``.
        warmup: warm-up transitions per chain (step size and mass matrix adapted).
        seed: chain ``c`` draws from ``default_rng([seed, c])``.
        temperature: ``beta > 0`` of the Boltzmann likelihood.
        path_length: the trajectory's length in the mass matrix's units.
        target_accept: the acceptance the step size is adapted towards, in (0, 1).
        rhat_max, ess_min: the convergence criterion.
        target, cost, budget: the MDP to plan the mean reward in (default ``source``),
            and an optional cost constraint there.
        map_segments: ``callable(list of specs) -> list of results`` running
            :func:`hmc_segment` on each spec (default: one after the other in this
            process; a runner may send them to other processes or machines, the draws are
            the same).

    Returns:
        :class:`BirlHmcResult`.
    """
    target = source if target is None else target
    check_source_target(source, target)
    check_cost_budget(target, cost, budget, caller="birl_hmc")
    N = _check_counts(expert, source)
    n_chains = check_int(n_chains, name="n_chains", minimum=2)
    n_draws = check_int(n_draws, name="n_draws", minimum=4)
    max_draws = check_int(max_draws, name="max_draws", minimum=n_draws)
    warmup = check_int(warmup, name="warmup", minimum=0)
    seed = check_int(seed, name="seed", minimum=0)
    beta = check_positive(temperature, name="temperature")
    path_length = check_positive(path_length, name="path_length")
    target_accept = check_positive(target_accept, name="target_accept")
    if target_accept >= 1:
        raise ValueError(f"target_accept must be in (0, 1), got {target_accept:g}")
    rhat_max = check_positive(rhat_max, name="rhat_max")
    ess_min = check_positive(ess_min, name="ess_min")
    S, A = source.n_states, source.n_actions
    if map_segments is None:
        def map_segments(specs: list[dict]) -> list[dict]:
            return [hmc_segment(source, N, sp, seed=seed, temperature=beta, path_length=path_length,
                                target_accept=target_accept) for sp in specs]

    t0 = time.perf_counter()
    live = np.repeat(~source.terminal[:, None], A, axis=1)
    parts: list[list[np.ndarray]] = [[] for _ in range(n_chains)]
    outs: list[dict] = [{"state": None}] * n_chains
    total, rounds = 0, 0
    while True:
        outs = map_segments([{"chain": c, "n_draws": n_draws, "warmup": warmup, "state": o["state"]}
                             for c, o in enumerate(outs)])
        for c, o in enumerate(outs):
            parts[c].append(np.asarray(o["draws"], dtype=np.float64).reshape(-1, S, A))
        total += n_draws
        rounds += 1
        draws = np.stack([np.concatenate(p) for p in parts])
        rhat, ess = chain_diagnostics(draws)
        max_rhat = float(rhat[live].max()) if live.any() else 1.0
        min_ess = float(ess[live].min()) if live.any() else float(n_chains * total)
        converged = max_rhat <= rhat_max and min_ess >= ess_min
        if converged or total + n_draws > max_draws:
            break
    reward = draws.mean(axis=(0, 1))
    return BirlHmcResult(
        reward=reward,
        policy=plan(target, reward, cost=cost, budget=budget),
        draws=draws,
        rhat=rhat,
        ess=ess,
        max_rhat=max_rhat,
        min_ess=min_ess,
        converged=bool(converged),
        n_draws=total,
        n_rounds=rounds,
        acceptance_rate=float(np.mean([o["acceptance_rate"] for o in outs])),
        step_size=float(np.mean([o["step_size"] for o in outs])),
        n_divergent=int(sum(o["n_divergent"] for o in outs)),
        gradient_evaluations=int(sum(o["leapfrogs"] for o in outs)),
        seconds=time.perf_counter() - t0,
    )
