"""Bayesian IRL by ValueWalk (Bajgar, Abate, Gatsis and Osborne 2024, "Walking the Values
in Bayesian Inverse Reinforcement Learning"): the same posterior as PolicyWalk, sampled
in the space of optimal Q-functions by Hamiltonian Monte Carlo (Pyro's NUTS).

PolicyWalk's state is the reward, and every proposal needs ``Q*`` of the proposed
reward. ValueWalk's state is ``Q``; the reward that makes it optimal is one Bellman map
away, ``r(Q)(s, a) = Q(s, a) - gamma sum_s' P(s'|s, a) max_b Q(s', b)`` (``V = 0`` on
terminal states), so the Boltzmann likelihood (eq. ``BIRL``)::

    log L = sum_(s,a) N(s, a) [Q(s, a) / beta - log sum_b exp(Q(s, b) / beta)]

and the prior of ``r(Q)`` cost one sparse product, with gradients by torch. The density
of ``Q`` is the reward posterior's times the Jacobian of the map, ``|det(I - gamma
P_pi)|`` with ``pi`` greedy for ``Q`` (matrix determinant lemma; piecewise constant, so
it changes the acceptance, not the gradient).

**Where the prior is smoothed.** PolicyWalk's prior is uniform on the cube ``[-1, 1]^(S
A)``: flat inside, zero outside, with no gradient to turn a trajectory back. Here each
coordinate's indicator is replaced by ``sigma((r + 1) / eps) sigma((1 - r) / eps)``
(``eps = smoothing``, default 0.02), the same box with edges of width about ``eps``; as
``eps -> 0`` it is PolicyWalk's prior. Only coordinates of non-terminal states are
sampled (a terminal state's reward is 0 whatever the prior says).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from centroid_gym._checks import check_int, check_positive
from centroid_gym.baselines._empirical import check_cost_budget, check_source_target
from centroid_gym.baselines.policy_walk import _check_counts, chain_diagnostics
from centroid_gym.mdp import TabularMDP
from centroid_gym.planner import plan
from centroid_gym.planning import value_iteration

__all__ = ["ValueWalkResult", "reward_of_q", "value_walk", "value_walk_chains"]


@dataclass(frozen=True)
class ValueWalkResult:
    """What :func:`value_walk` and :func:`value_walk_chains` return."""

    reward: np.ndarray
    """``(S, A)`` the posterior-mean reward (the mean of ``r(Q)`` over the draws; 0 on
    terminal states)."""
    policy: np.ndarray
    """``(S, A)`` optimal policy for ``reward`` in the target MDP."""
    draws: np.ndarray
    """``(n_chains, n_samples, S, A)`` the reward of every draw."""
    rhat: np.ndarray
    """``(S, A)`` split rank-normalised R-hat (1 on terminal states; ``nan`` with one chain)."""
    ess: np.ndarray
    """``(S, A)`` bulk effective sample size over all chains."""
    max_rhat: float
    """The largest R-hat over the coordinates of non-terminal states."""
    min_ess: float
    """The smallest bulk ESS over the same coordinates."""
    converged: bool
    """``max_rhat <= rhat_max`` and ``min_ess >= ess_min`` (several chains only)."""
    seconds: float
    """Wall time of the sampling (warm-up included)."""


def reward_of_q(mdp: TabularMDP, Q: np.ndarray) -> np.ndarray:
    """``r(Q) = Q - gamma P max_b Q``, ``(S, A)``, 0 on terminal states: the reward for
    which ``Q`` is the optimal Q-function."""
    V = np.where(mdp.terminal, 0.0, Q.max(axis=1))
    return np.where(mdp.terminal[:, None], 0.0, Q - mdp.gamma * mdp.expected_next(V))


class _Potential:
    """``-log p(Q | D)`` up to a constant, on the live states' Q: value and analytic
    gradient in numpy (sparse ``P``), wrapped as a torch function for Pyro's NUTS."""

    def __init__(self, mdp: TabularMDP, N: np.ndarray, beta: float, eps: float) -> None:
        live = ~mdp.terminal
        self.live = np.flatnonzero(live)
        L, A = self.live.size, mdp.n_actions
        self.L, self.A = L, A
        P = mdp.sparse_transitions().tocsr()  # (S A, S)
        rows = (self.live[:, None] * A + np.arange(A)).ravel()
        self.P = P[rows][:, self.live].tocsr()  # next-state values of terminal states are 0
        self.PT = self.P.T.tocsr()
        self.P_dense = self.P.toarray().reshape(L, A, L) if L <= 2000 else None
        self.N = N[self.live]
        self.Ns = self.N.sum(axis=1)
        self.gamma, self.beta, self.eps = mdp.gamma, beta, eps

    def reward(self, q: np.ndarray) -> np.ndarray:
        """``r(Q)`` on the live states, ``(L, A)``."""
        return q - self.gamma * (self.P @ q.max(axis=1)).reshape(self.L, self.A)

    def value_and_grad(self, q: np.ndarray) -> tuple[float, np.ndarray]:
        L, A, g, b, e = self.L, self.A, self.gamma, self.beta, self.eps
        z = q / b
        m = z.max(axis=1, keepdims=True)
        lse = m[:, 0] + np.log(np.exp(z - m).sum(axis=1))
        loglik = float((self.N * z).sum() - (self.Ns * lse).sum())
        d_loglik = (self.N - self.Ns[:, None] * np.exp(z - lse[:, None])) / b
        pol = q.argmax(axis=1)
        r = q - g * (self.P @ q[np.arange(L), pol]).reshape(L, A)
        lo, hi = (r + 1.0) / e, (1.0 - r) / e
        logprior = float(-(np.logaddexp(0.0, -lo) + np.logaddexp(0.0, -hi)).sum())
        g_r = (np.exp(-np.logaddexp(0.0, lo)) - np.exp(-np.logaddexp(0.0, hi))) / e  # d logprior / dr
        d_prior = g_r.copy()
        d_prior[np.arange(L), pol] -= g * (self.PT @ g_r.ravel())  # through V = max_a Q
        logdet = 0.0
        if self.P_dense is not None:  # the Jacobian |det(I - gamma P_pi)|: piecewise constant
            logdet = float(np.linalg.slogdet(np.eye(L) - g * self.P_dense[np.arange(L), pol])[1])
        return -(loglik + logprior + logdet), -(d_loglik + d_prior)

    def __call__(self, params: dict) -> Any:
        return _NumpyPotential.apply(params["q"], self)


def _numpy_potential_class() -> Any:
    import torch

    class NumpyPotential(torch.autograd.Function):
        @staticmethod
        def forward(ctx: Any, q: Any, pot: _Potential) -> Any:
            v, grad = pot.value_and_grad(q.detach().numpy())
            ctx.save_for_backward(torch.from_numpy(grad))
            return torch.tensor(v, dtype=q.dtype)

        @staticmethod
        def backward(ctx: Any, out: Any) -> Any:
            (grad,) = ctx.saved_tensors
            return out * grad, None

    return NumpyPotential


class _Lazy:
    """The torch function, made on first use (torch loads only when ValueWalk runs)."""

    cls: Any = None

    def apply(self, q: Any, pot: _Potential) -> Any:
        if _Lazy.cls is None:
            _Lazy.cls = _numpy_potential_class()
        return _Lazy.cls.apply(q, pot)


_NumpyPotential = _Lazy()


def _one_chain(
    mdp: TabularMDP, N: np.ndarray, *, n_samples: int, warmup: int, seed: int, beta: float, eps: float,
    max_tree_depth: int,
) -> np.ndarray:
    """One NUTS chain; the rewards of its draws, ``(n_samples, S, A)``."""
    import torch
    from pyro.infer import MCMC, NUTS

    pot = _Potential(mdp, N, beta, eps)
    rng = np.random.default_rng([seed, 0])
    r0 = rng.uniform(-0.5, 0.5, (mdp.n_states, mdp.n_actions))  # an over-dispersed start
    q0 = value_iteration(mdp, r0)[1][pot.live]
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(np.random.default_rng([seed, 1]).integers(2**62)))
        kernel = NUTS(potential_fn=pot, adapt_step_size=True, adapt_mass_matrix=True,
                      max_tree_depth=max_tree_depth, target_accept_prob=0.8)
        mcmc = MCMC(kernel, num_samples=n_samples, warmup_steps=warmup,
                    initial_params={"q": torch.tensor(q0)}, disable_progbar=True)
        mcmc.run()
        qs = mcmc.get_samples()["q"].numpy()
        r_live = np.stack([pot.reward(q) for q in qs])
    out = np.zeros((n_samples, mdp.n_states, mdp.n_actions))
    out[:, pot.live] = r_live
    return out


def value_walk(
    source: TabularMDP,
    expert: Any,
    *,
    n_samples: int = 500,
    warmup: int = 500,
    seed: int = 0,
    temperature: float = 1.0,
    smoothing: float = 0.02,
    max_tree_depth: int = 8,
    target: TabularMDP | None = None,
    cost: Any = None,
    budget: float | None = None,
) -> ValueWalkResult:
    """One ValueWalk chain (NUTS in Q-space, step size and diagonal mass matrix adapted
    during ``warmup``), its posterior-mean reward and the plan on ``target``.

    Args:
        source: the MDP ``M`` the expert acted in.
        expert: :class:`~centroid_gym.Demonstrations` or counts ``N: (S, A)``.
        n_samples, warmup: draws kept and warm-up iterations, ``>= 1`` and ``>= 0``.
        seed: the seed of the start and of the sampler (torch's generator is forked, so
            the caller's random state is left alone).
        temperature: ``beta > 0`` of the Boltzmann likelihood.
        smoothing: ``eps > 0`` of the smoothed box prior (see the module docstring).
        max_tree_depth: NUTS's largest tree depth (at most ``2^depth`` gradient
            evaluations per draw).
        target, cost, budget: the MDP to plan the mean reward in (default ``source``),
            and an optional cost constraint there.

    Returns:
        :class:`ValueWalkResult` with one chain (R-hat ``nan``; ``converged`` False).
    """
    return value_walk_chains(
        source, expert, n_chains=1, n_samples=n_samples, warmup=warmup, seed=seed, temperature=temperature,
        smoothing=smoothing, max_tree_depth=max_tree_depth, target=target, cost=cost, budget=budget,
    )


def value_walk_chains(
    source: TabularMDP,
    expert: Any,
    *,
    n_chains: int = 4,
    n_samples: int = 500,
    warmup: int = 500,
    seed: int = 0,
    temperature: float = 1.0,
    smoothing: float = 0.02,
    max_tree_depth: int = 8,
    rhat_max: float = 1.01,
    ess_min: float = 400.0,
    target: TabularMDP | None = None,
    cost: Any = None,
    budget: float | None = None,
) -> ValueWalkResult:
    """``n_chains`` ValueWalk chains (chain ``c`` seeded ``[seed, c]``, each from its own
    start), pooled, with ArviZ's R-hat and bulk ESS of every reward coordinate
    (:func:`~centroid_gym.baselines.chain_diagnostics`). Arguments as in
    :func:`value_walk`; ``rhat_max`` and ``ess_min`` decide ``converged``."""
    target = source if target is None else target
    check_source_target(source, target)
    check_cost_budget(target, cost, budget, caller="value_walk")
    N = _check_counts(expert, source)
    n_chains = check_int(n_chains, name="n_chains", minimum=1)
    n_samples = check_int(n_samples, name="n_samples", minimum=4)
    warmup = check_int(warmup, name="warmup", minimum=0)
    beta = check_positive(temperature, name="temperature")
    eps = check_positive(smoothing, name="smoothing")
    max_tree_depth = check_int(max_tree_depth, name="max_tree_depth", minimum=1)
    seed = check_int(seed, name="seed", minimum=0)
    t0 = time.perf_counter()
    draws = np.stack([
        _one_chain(source, N, n_samples=n_samples, warmup=warmup, seed=int(np.random.SeedSequence([seed, c])
                   .generate_state(1)[0]), beta=beta, eps=eps, max_tree_depth=max_tree_depth)
        for c in range(n_chains)
    ])
    seconds = time.perf_counter() - t0
    reward = draws.mean(axis=(0, 1))
    live = np.repeat(~source.terminal[:, None], source.n_actions, axis=1)
    if n_chains > 1:
        rhat, ess = chain_diagnostics(draws)
    else:
        ess = chain_diagnostics(draws)[1]
        rhat = np.full_like(ess, np.nan)
    max_rhat = float(rhat[live].max()) if live.any() else 1.0
    min_ess = float(ess[live].min()) if live.any() else float(draws.shape[0] * draws.shape[1])
    return ValueWalkResult(
        reward=reward,
        policy=plan(target, reward, cost=cost, budget=budget),
        draws=draws,
        rhat=rhat,
        ess=ess,
        max_rhat=max_rhat,
        min_ess=min_ess,
        converged=bool(n_chains > 1 and max_rhat <= rhat_max and min_ess >= ess_min),
        seconds=seconds,
    )
