"""Random rewards from the feasible set of an expert, through its explicit
parametrisations (Propositions ``prop: fs OPT explicit``, ``prop: fs MCE explicit``,
``prop: fs BIRL explicit``), and random rewards from the hypercube ``[-1, 1]^(SA)``.

Every feasible reward is ``r(s, a) = V(s) - gamma sum_s' P(s'|s, a) V(s') + A(s, a)``
with ``V`` its optimal (soft) value and ``A`` its optimal (soft) advantage:

* OPT: ``A = 0`` on the actions the expert takes, ``A <= 0`` elsewhere; ``V`` and ``A``
  free. The paper's prior ``w^OPT_M`` (eq. ``our prior``) is uniform on
  ``|V| <= C1 k_pi``, ``|A| <= C2`` (eq. ``our sets of rewards``,
  ``k_pi = |det W_{p,pi}|^(-1/S)``). Outside the expert's support any deterministic
  completion of the policy is feasible, and each has the same prior volume (Proposition
  ``prop: same vol OPT``), so a uniform draw picks the optimal action there uniformly.
* MCE: ``A = lambda log pi_E`` (fixed by the expert); ``V`` uniform on ``|V| <= C1``.
* BIRL: ``A = beta log(pi_E / max_a' pi_E)``; ``V`` uniform on ``|V| <= C1``.

The map from ``(V, A)`` to ``r`` is linear, so a uniform draw of ``(V, A)`` in its box
is a uniform draw of ``r`` on the feasible part of the prior's support, exactly.

For MCE and BIRL the paper's centroid theorems assume the expert reaches every state.
On states outside the support the expert's behaviour says nothing and every reward is
feasible there; these functions then draw the advantage as for OPT (a random optimal
action with advantage 0, the others uniform in ``[-C2, 0]``), normalised by log-sum-exp
for MCE so that it is a soft advantage. This choice is ours, not the paper's.

Terminal states (the termination convention of :mod:`centroid_gym.mdp`) get ``V = 0``
and reward 0, which keeps every draw feasible for the planners, which zero rewards there.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from centroid_gym._checks import (
    check_choice,
    check_gamma,
    check_int,
    check_policy,
    check_positive,
    check_rng,
    describe,
)
from centroid_gym.behavior import MODELS
from centroid_gym.mdp import TabularMDP, check_mdp
from centroid_gym.planning import policy_transitions, support

__all__ = ["default_bounds", "feasible_reward_mean", "sample_feasible_rewards", "sample_hypercube_rewards"]

#: Quasi-random points for the one expectation with no closed form (MCE off the support).
MCE_OUTSIDE_POINTS = 2**16

#: Above this many states, ``log|det W_{p,pi}|`` comes from a sparse LU factorisation.
DENSE_DET_MAX_STATES = 3000


def default_bounds(
    model: str, *, gamma: float, n_actions: int, temperature: float = 1.0
) -> tuple[float, float]:
    """The smallest ``(C1, C2)`` for which the paper's set ``sR^m_M`` contains the
    hypercube ``[-1, 1]^(SA)`` (Proposition ``prop: rel hypercube``).

    OPT: ``C1 = C2 = (1 + gamma) / (1 - gamma)``; MCE: ``(2 + lambda log A) / (1 - gamma)``;
    BIRL: ``1 / (1 - gamma)``. ``gamma`` in ``[0, 1)``, ``n_actions >= 1``, ``temperature``
    (``lambda``, MCE only) ``> 0``.
    """
    model = check_choice(model, MODELS, name="model")
    gamma = check_gamma(gamma)
    n_actions = check_int(n_actions, name="n_actions", minimum=1)
    temperature = check_positive(temperature, name="temperature")
    if model == "opt":
        c = (1.0 + gamma) / (1.0 - gamma)
    elif model == "mce":
        c = (2.0 + temperature * np.log(n_actions)) / (1.0 - gamma)
    else:
        c = 1.0 / (1.0 - gamma)
    return float(c), float(c)


def _log_abs_det_W(mdp: TabularMDP, policy: np.ndarray) -> float:
    """``log |det(I - gamma P_pi)|`` (the paper's ``W_{p,pi}``)."""
    P_pi = policy_transitions(mdp, policy)
    S = mdp.n_states
    if S <= DENSE_DET_MAX_STATES:
        dense = P_pi.toarray() if sp.issparse(P_pi) else P_pi
        return float(np.linalg.slogdet(np.eye(S) - mdp.gamma * dense)[1])
    lu = splu(sp.csc_array(sp.eye_array(S) - mdp.gamma * sp.csr_array(P_pi)))
    return float(np.log(np.abs(lu.U.diagonal())).sum())


def _opt_like_advantage(
    n: int, S_out: np.ndarray, A: int, bound: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """For the states ``S_out``: a uniformly drawn optimal action per draw, advantage 0
    on it and ``U[-bound, 0]`` on the others. Returns ``(adv (n, k, A), best (n, k))``."""
    k = S_out.size
    best = rng.integers(0, A, size=(n, k))
    adv = -bound * rng.random((n, k, A))
    np.put_along_axis(adv, best[..., None], 0.0, axis=2)
    return adv, best


def _support_and_advantage(
    mdp: TabularMDP,
    pi: np.ndarray,
    *,
    model: str,
    lam: float,
    c2_default: float,
    advantage_bound: float | None,
    support_mask: Any,
) -> tuple[np.ndarray, np.ndarray, float]:
    """The expert's support ``(S,)`` bool, the advantage it fixes there ``(S, A)`` (MCE
    and BIRL; zeros for OPT) and the advantage bound ``C2`` (the default raised to what
    the expert needs, or the given one, checked)."""
    S, A = mdp.n_states, mdp.n_actions
    if support_mask is None:
        on = support(mdp, pi)
    else:
        on = np.asarray(support_mask)
        if on.shape != (S,) or on.dtype != np.bool_:
            raise ValueError(f"support_mask must be a bool array of shape ({S},), got {describe(on)}")
    # The advantage on the support, fixed by the expert for MCE and BIRL.
    fixed, needed = np.zeros((S, A)), 0.0
    if model != "opt":
        zero = on[:, None] & (pi <= 0.0)
        if zero.any():
            s, a = np.argwhere(zero)[0]
            raise ValueError(
                f"expert_policy must be positive on every action of the support for model={model!r} "
                f"(its feasible set needs log pi), but pi({a} | {s}) = 0; clip it at a pi_min > 0"
            )
        with np.errstate(divide="ignore"):
            log_pi = np.log(np.where(on[:, None], pi, 1.0))
        fixed = lam * (log_pi if model == "mce" else log_pi - log_pi.max(axis=1, keepdims=True))
        needed = float(np.abs(fixed).max())
    if advantage_bound is None:
        c2 = max(c2_default, needed)
    else:
        c2 = check_positive(advantage_bound, name="advantage_bound")
        if needed > c2:
            raise ValueError(
                f"advantage_bound={c2:g} is below the expert's largest |advantage| {needed:.6g} "
                f"({model.upper()} with temperature {lam:g}): the prior gives its feasible set no mass"
            )
    return on, fixed, c2


def sample_feasible_rewards(
    mdp: TabularMDP,
    expert_policy: Any,
    *,
    model: str,
    n: int,
    rng: np.random.Generator,
    temperature: float = 1.0,
    value_bound: float | None = None,
    advantage_bound: float | None = None,
    support_mask: Any = None,
    scale_by_det: bool = True,
) -> np.ndarray:
    """``n`` rewards drawn uniformly from the expert's feasible set under the paper's prior.

    The draw follows the explicit parametrisations of the feasible sets (Propositions
    ``prop: fs OPT explicit``, ``prop: fs MCE explicit``, ``prop: fs BIRL explicit``) with
    the value bound ``C1`` and advantage bound ``C2`` of the paper's sets ``sR^m_M`` (eq.
    ``our sets of rewards``); see the module docstring for the exact distribution. Their
    mean is the centroid of Theorems ``thr: centroid OPT``, ``thr: centroid MCE`` and
    ``thr: centroid BIRL`` up to rescaling, so averaging many draws checks it, and the
    draws give the prior expectation of the suboptimality the centroid minimises.

    Args:
        mdp: the MDP ``M`` the expert acted in.
        expert_policy: ``(S, A)``, the expert's policy. OPT: the actions with
            ``pi(a|s) > 0`` on the support are the optimal ones (ties allowed). MCE and
            BIRL: must be positive on every action of every supported state.
        model: ``"opt"``, ``"mce"`` or ``"birl"``.
        n: number of draws, ``>= 1``.
        rng: the random generator (same seed, same draws).
        temperature: ``lambda`` (MCE) or ``beta`` (BIRL), ``> 0``; unused for OPT.
        value_bound: ``C1``; default: the paper's smallest (:func:`default_bounds`).
        advantage_bound: ``C2``; default: the paper's smallest, raised if needed to the
            largest ``|advantage|`` the expert's policy implies (MCE, BIRL). A given
            ``C2`` that the expert's advantage exceeds leaves nothing to draw: an error.
        support_mask: ``(S,)`` bool, the expert's support ``S_{M, pi_E}``; default: the
            states reachable under the policy (:func:`centroid_gym.support`).
        scale_by_det: OPT only: scale the value box by ``k_pi = |det W_{p,pi}|^(-1/S)``
            as the paper's prior does (``False`` gives ``|V| <= C1``, the box of the
            best-case baseline of appendix ``apx: BC policy``).

    Returns:
        ``(n, S, A)`` float64 rewards.

    Raises:
        ValueError, TypeError: on a bad model, ``n < 1``, a non-positive temperature or
            bound, a policy of the wrong shape, an MCE/BIRL policy with a zero
            probability on the support, or an advantage bound the expert's exceeds.
    """
    model = check_choice(model, MODELS, name="model")
    check_mdp(mdp)
    n = check_int(n, name="n", minimum=1)
    rng = check_rng(rng)
    S, A, gamma = mdp.n_states, mdp.n_actions, mdp.gamma
    pi = check_policy(expert_policy, S, A, name="expert_policy")
    lam = check_positive(temperature, name="temperature")
    c1_default, c2_default = default_bounds(model, gamma=gamma, n_actions=A, temperature=lam)
    c1 = c1_default if value_bound is None else check_positive(value_bound, name="value_bound")
    on, fixed, c2 = _support_and_advantage(
        mdp, pi, model=model, lam=lam, c2_default=c2_default, advantage_bound=advantage_bound,
        support_mask=support_mask,
    )
    out = np.flatnonzero(~on)

    # Advantage term A(s, a) of every draw: (n, S, A).
    if model == "opt":
        adv = np.where(on[:, None] & (pi > 0.0), 0.0, -c2 * rng.random((n, S, A)))
    else:
        adv = np.broadcast_to(fixed, (n, S, A)).copy()
    best = None
    if out.size:
        adv_out, best = _opt_like_advantage(n, out, A, c2, rng)
        if model == "mce":
            m = adv_out.max(axis=2, keepdims=True)
            adv_out = adv_out - (m + lam * np.log(np.exp((adv_out - m) / lam).sum(axis=2, keepdims=True)))
        adv[:, out] = adv_out

    # Value V of every draw: uniform on the box, scaled by k_pi for OPT.
    V = c1 * rng.uniform(-1.0, 1.0, size=(n, S))
    if model == "opt" and scale_by_det:
        completion = pi.copy()
        if best is None:
            V *= np.exp(-_log_abs_det_W(mdp, completion) / S)
        else:
            # k_pi depends on the optimal actions drawn outside the support: one
            # determinant per distinct completion, shared by the draws that drew it.
            choices, which = np.unique(best, axis=0, return_inverse=True)
            k_pi = np.empty(len(choices))
            for j, choice in enumerate(choices):
                completion[out] = 0.0
                completion[out, choice] = 1.0
                k_pi[j] = np.exp(-_log_abs_det_W(mdp, completion) / S)
            V *= k_pi[which.ravel()][:, None]
    term = mdp.terminal
    if term.any():
        V[:, term] = 0.0
    PV = np.asarray(mdp.P @ V.T).T.reshape(n, S, A)  # sum_s' P(s'|s, a) V(s')
    r = V[:, :, None] - gamma * PV + adv
    if term.any():
        r[:, term] = 0.0
    return r


def _mce_outside_mean(n_actions: int, bound: float, temperature: float) -> float:
    """``E[A(s, a)]`` on a state outside the support for MCE: the log-sum-exp normalised
    OPT-like advantage (the same for every action, by symmetry). One action is 0, the
    other ``A - 1`` are ``-bound U`` with ``U ~ U[0, 1]``, so the mean is
    ``-bound (A - 1) / (2 A) - lambda E[log(1 + sum_i exp(-bound U_i / lambda))]``; the
    second expectation has no closed form and is computed by an unscrambled Sobol rule
    on ``MCE_OUTSIDE_POINTS`` points (deterministic; its error is far below 1e-4 of
    ``bound`` for smooth integrands like this one)."""
    from scipy.stats import qmc

    k = n_actions - 1
    if k == 0:
        return 0.0
    u = qmc.Sobol(d=k, scramble=False).random(MCE_OUTSIDE_POINTS)
    u = (u + 0.5 / MCE_OUTSIDE_POINTS) % 1.0  # midpoints: avoids the corner u = 0
    lse = np.log1p(np.exp(-bound * u / temperature).sum(axis=1)).mean()
    return float(-bound * k / (2.0 * n_actions) - temperature * lse)


def feasible_reward_mean(
    mdp: TabularMDP,
    expert_policy: Any,
    *,
    model: str,
    temperature: float = 1.0,
    value_bound: float | None = None,
    advantage_bound: float | None = None,
    support_mask: Any = None,
) -> np.ndarray:
    """``E[r]: (S, A)``, the exact mean of :func:`sample_feasible_rewards` (same options).

    By linearity of values in the reward, a policy's expected value under the prior in
    any MDP ``M'`` is its value under this mean: ``E_r[J_M'(pi; r)] = J_M'(pi; E[r])``
    (the objective of eq. ``avg case``, rewritten in ``prop: avg case rewritten``). The
    value term ``V - gamma P V`` has mean 0 (``V`` is symmetric about 0), so the mean is
    that of the advantage:

    * OPT: ``0`` on the expert's actions, ``-C2 / 2`` on the others of the support, and
      ``-C2 (A - 1) / (2 A)`` on every action outside it: exactly ``C2 / 2`` times the
      library's OPT centroid (:func:`~centroid_gym.exact_centroid`, the printed form
      minus 1).
    * MCE: ``lambda log pi_E`` on the support; BIRL: ``beta log(pi_E / max pi_E)``: ``lambda``
      (``beta``) times the centroid there.
    * MCE and BIRL outside the support (the library's choice of prior there, see the module
      docstring): the same constant on every action, ``-C2 (A - 1) / (2 A)`` for BIRL and
      the log-sum-exp normalised mean for MCE (a quasi-Monte Carlo integral). The
      centroid's ``log pi_min`` there is another constant, so with a partial support the
      MCE and BIRL centroids are not exactly this mean's rescaling.

    Terminal states get 0. Raises as :func:`sample_feasible_rewards` does.
    """
    model = check_choice(model, MODELS, name="model")
    check_mdp(mdp)
    S, A, gamma = mdp.n_states, mdp.n_actions, mdp.gamma
    pi = check_policy(expert_policy, S, A, name="expert_policy")
    lam = check_positive(temperature, name="temperature")
    c2_default = default_bounds(model, gamma=gamma, n_actions=A, temperature=lam)[1]
    if value_bound is not None:
        check_positive(value_bound, name="value_bound")  # the value term has mean 0 whatever C1
    on, fixed, c2 = _support_and_advantage(
        mdp, pi, model=model, lam=lam, c2_default=c2_default, advantage_bound=advantage_bound,
        support_mask=support_mask,
    )
    if model == "opt":
        mean = np.where(on[:, None] & (pi > 0.0), 0.0, -c2 / 2.0)
    else:
        mean = fixed.copy()
    if (~on).any():
        outside = -c2 * (A - 1) / (2.0 * A) if model != "mce" else _mce_outside_mean(A, c2, lam)
        mean[~on] = outside
    mean[mdp.terminal] = 0.0
    return mean


def sample_hypercube_rewards(mdp: TabularMDP, *, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` rewards uniform on the hypercube ``[-1, 1]^(SA)``, the prior ``w-bar`` of
    Bayesian IRL (eq. ``uniform prior``), as ``(n, S, A)`` float64.

    Keep the draws that make the expert optimal (check with the planners) to sample
    the feasible set under this prior, the biased one the paper replaces.
    """
    n = check_int(n, name="n", minimum=1)
    rng = check_rng(rng)
    check_mdp(mdp)
    return rng.uniform(-1.0, 1.0, size=(n, mdp.n_states, mdp.n_actions))
