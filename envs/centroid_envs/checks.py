"""A check that an environment's ``tabular_model()`` agrees with its ``step()``."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from centroid_envs._common import find_model, find_state_setter
from centroid_gym._checks import check_int, check_positive
from centroid_gym.mdp import reachable

__all__ = ["check_tabular_model"]


def check_tabular_model(
    env: Any,
    *,
    samples: int = 200,
    pairs: int | None = None,
    z: float = 5.0,
    seed: int = 0,
) -> int:
    """Check that stepping ``env`` follows its tabular model; raise ``AssertionError`` if not.

    For each state-action pair ``(s, a)`` with ``s`` live (terminal states take no action)
    and reachable from the start distribution (the model of a toy-text table may differ
    from the steps on states that no episode reaches, such as Taxi's delivered states), the
    environment is put in ``s`` (``set_state`` along the wrapper chain) and steps ``a``:

    * in a deterministic model (one successor for every pair) each pair is stepped once:
      the next state, the reward, the cost in ``info["cost"]`` (when reported) and
      ``terminated == terminal[s']`` must match the model exactly;
    * otherwise each pair is stepped ``samples`` times (a single successor may still come
      with random rewards, as CliffWalking's slippery cliff): every successor must have positive
      model probability, each empirical frequency ``f`` must satisfy
      ``|f - p| <= z sqrt(p (1 - p) / n) + 1 / n``, and the mean reward (and cost) must be
      within ``z`` standard errors of the model's, plus ``z**2 / n`` times the reward range
      for outcomes too rare to be sampled.

    Args:
        env: an environment with ``Discrete`` observations (state indices), a tabular model
            and ``set_state``.
        samples: steps per stochastic row.
        pairs: check this many pairs drawn at random (without replacement) instead of all.
        z: the width of the statistical bounds, in standard errors (5: a false alarm in
            about one of 10^6 comparisons).
        seed: seeds the environment and the choice of pairs.

    Returns:
        The number of steps taken.
    """
    samples = check_int(samples, name="samples", minimum=1)
    z = check_positive(z, name="z")
    setter = find_state_setter(env)
    if setter is None:
        raise TypeError(
            f"env must offer set_state(state) along its wrapper chain; {type(env).__name__} does not"
        )
    mdp, reward, cost = find_model(env, 0.5)
    A = mdp.n_actions
    P = mdp.sparse_transitions()
    src = np.repeat(np.arange(P.shape[0]) // A, np.diff(P.indptr))
    graph = sp.csr_array((np.ones(P.nnz), (src, P.indices)), shape=(mdp.n_states, mdp.n_states))
    live_states = reachable(graph, np.flatnonzero(mdp.initial > 0)) & ~mdp.terminal
    live = np.flatnonzero(np.repeat(live_states, A))
    rng = np.random.default_rng(seed)
    if pairs is not None:
        pairs = check_int(pairs, name="pairs", minimum=1)
        live = np.sort(rng.choice(live, size=min(pairs, live.size), replace=False))
    r_range = float(reward.max() - reward.min()) if reward.size else 0.0
    c_range = float(cost.max() - cost.min()) if cost.size else 0.0
    deterministic = bool(np.all(np.diff(P.indptr) == 1))
    env.reset(seed=seed)
    steps = 0
    for row in live.tolist():
        s, a = divmod(row, A)
        succ = P.indices[P.indptr[row] : P.indptr[row + 1]]
        prob = P.data[P.indptr[row] : P.indptr[row + 1]]
        n = 1 if deterministic else samples
        landed = np.empty(n, dtype=np.int64)
        rewards = np.empty(n)
        costs = np.full(n, np.nan)
        for k in range(n):
            setter(s)
            obs, r, terminated, _, info = env.step(a)
            landed[k], rewards[k] = int(obs), float(r)
            if "cost" in info:
                costs[k] = float(info["cost"])
            if bool(terminated) != bool(mdp.terminal[int(obs)]):
                raise AssertionError(
                    f"(s, a) = ({s}, {a}) -> {int(obs)}: terminated={bool(terminated)} but the model's "
                    f"terminal[{int(obs)}] is {bool(mdp.terminal[int(obs)])}"
                )
        steps += n
        where = np.searchsorted(succ, landed)
        outside = (where >= succ.size) | (succ[np.minimum(where, succ.size - 1)] != landed)
        if outside.any():
            raise AssertionError(
                f"(s, a) = ({s}, {a}) landed in {int(landed[outside][0])}, which the model gives "
                f"probability 0 (successors {succ.tolist()[:10]})"
            )
        if n == 1:
            if rewards[0] != reward[s, a]:
                raise AssertionError(
                    f"(s, a) = ({s}, {a}): reward {rewards[0]} but the model says {reward[s, a]}"
                )
            if not np.isnan(costs[0]) and costs[0] != cost[s, a]:
                raise AssertionError(f"(s, a) = ({s}, {a}): cost {costs[0]} but the model says {cost[s, a]}")
            continue
        freq = np.bincount(where, minlength=succ.size) / n
        tol = z * np.sqrt(prob * (1 - prob) / n) + 1.0 / n
        bad = np.flatnonzero(np.abs(freq - prob) > tol)
        if bad.size:
            j = bad[0]
            raise AssertionError(
                f"(s, a) = ({s}, {a}) -> {int(succ[j])}: frequency {freq[j]:.4f} over {n} steps, model "
                f"probability {prob[j]:.4f} (bound {tol[j]:.4f})"
            )
        _check_mean(rewards, reward[s, a], r_range, z, f"(s, a) = ({s}, {a}): mean reward")
        if not np.isnan(costs).any():
            _check_mean(costs, cost[s, a], c_range, z, f"(s, a) = ({s}, {a}): mean cost")
    return steps


def _check_mean(values: np.ndarray, expected: float, value_range: float, z: float, what: str) -> None:
    n = values.size
    tol = z * values.std(ddof=1) / np.sqrt(n) + z**2 / n * value_range + 1e-9
    if abs(values.mean() - expected) > tol:
        raise AssertionError(
            f"{what} {values.mean():.6g} over {n} steps, model {expected:.6g} (bound {tol:.3g})"
        )
