"""The three models of behaviour: an expert's policy from its true reward.

Section ``sec: preliminaries`` of the paper considers experts that are optimal (OPT,
eq. ``eq: OPT``), soft-optimal under maximum causal entropy (MCE, eq. ``eq: MCE``) or
Boltzmann-rational over the optimal Q-function (BIRL, eq. ``eq: BIRL``).
:func:`expert_policy` builds each from ``(M, r_E)``; the recorder then samples it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from centroid_gym._checks import check_choice, check_positive, check_reward

if TYPE_CHECKING:
    from centroid_gym.mdp import TabularMDP

__all__ = ["MODELS", "expert_policy"]

#: The models of behaviour :func:`expert_policy` knows.
MODELS = ("opt", "mce", "birl")


def expert_policy(
    mdp: TabularMDP,
    reward: Any,
    *,
    model: str,
    temperature: float = 1.0,
    tol: float = 1e-12,
) -> np.ndarray:
    """The policy of an expert with true reward ``reward`` in ``mdp``, under ``model``.

    * ``"opt"`` (eq. ``eq: OPT``): the deterministic optimal policy ``pi(s) = argmax_a
      Q*(s, a)``, with ``Q*`` from :func:`~centroid_gym.value_iteration`. Among optimal
      actions (within ``1e-9`` of the maximum, to absorb round-off) the one with the
      **lowest index** is taken, so the expert is the same on every run and equals
      :func:`~centroid_gym.plan` for the same reward.
    * ``"mce"`` (eq. ``eq: MCE``): the soft-optimal policy for temperature ``lambda``,
      ``pi(a|s) = exp((Q*_lambda(s, a) - V*_lambda(s)) / lambda)`` from
      :func:`~centroid_gym.soft_value_iteration`.
    * ``"birl"`` (eq. ``eq: BIRL``): ``pi(a|s) proportional to exp(Q*(s, a) / beta)``
      with ``Q*`` the (hard) optimal Q-function and ``beta`` the temperature.

    On terminal states no action is ever taken; every model gives them the uniform row
    there (their Q-values are all zero), so the result is a valid ``(S, A)`` policy.

    Args:
        mdp: the environment's model ``M``.
        reward: ``(S, A)`` true reward ``r_E``.
        model: ``"opt"``, ``"mce"`` or ``"birl"``.
        temperature: ``lambda`` (MCE) or ``beta`` (BIRL), > 0; ignored by OPT.
        tol: tolerance of the value iteration behind the policy.

    Returns:
        ``(S, A)`` float64 policy; one-hot rows for OPT.

    Raises:
        ValueError, TypeError: on an unknown model, a reward of the wrong shape, or a
            temperature that is not a positive number.
    """
    # Imported here: MODELS alone (the command line's choices) needs no scipy.
    from centroid_gym.mdp import check_mdp
    from centroid_gym.planning import boltzmann_policy, greedy_policy, soft_value_iteration, value_iteration

    check_mdp(mdp)
    model = check_choice(model, MODELS, name="model")
    r = check_reward(reward, mdp.n_states, mdp.n_actions)
    lam = check_positive(temperature, name="temperature")
    if model == "opt":
        _, Q = value_iteration(mdp, r, tol=tol)
        return greedy_policy(Q)
    if model == "mce":
        _, Q = soft_value_iteration(mdp, r, temperature=lam, tol=tol)
        # V_lambda is lambda * log-sum-exp(Q / lambda), so exp((Q - V) / lambda) is the
        # softmax of Q / lambda; terminal states (Q = 0) get the uniform row.
        return boltzmann_policy(Q, temperature=lam)
    _, Q = value_iteration(mdp, r, tol=tol)
    return boltzmann_policy(Q, temperature=lam)
