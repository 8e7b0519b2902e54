"""Recording experts: :func:`collect`, and :func:`sample_demonstrations` from a model.

The paper's estimators start from ``N`` expert trajectories collected in the source
environment ``M``. :func:`collect` records them through
:class:`~centroid_gym.recorder.ExpertRecorder` with a tabular policy, a callable or a
Stable-Baselines3 model, ``N`` episodes of at most ``H`` steps, reproducibly from one
seed: as one stream here (:func:`~centroid_gym.recorder.record_episodes`), or in shards,
serially or on Ray (:func:`~centroid_gym.collect_shards`). :func:`sample_demonstrations`
samples the same kind of data straight from a :class:`~centroid_gym.TabularMDP`, with no
environment.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from centroid_gym._archive import library_version
from centroid_gym._checks import check_int, check_policy
from centroid_gym.data import Demonstrations
from centroid_gym.distributed import collect_shards
from centroid_gym.mdp import TabularMDP, check_mdp
from centroid_gym.recorder import ExpertRecorder, _action_cdf, env_metadata, record_episodes
from centroid_gym.states import StateFn

__all__ = ["ExpertRecorder", "collect", "env_metadata", "sample_demonstrations"]


def collect(
    env: gym.Env,
    policy: Any,
    *,
    n_episodes: int,
    horizon: int | None = None,
    seed: int = 0,
    progress: bool | None = None,
    state_fn: StateFn | None = None,
    n_states: int | None = None,
    deterministic: bool = True,
    metadata: dict | None = None,
    workers: int | None = None,
    backend: str = "serial",
    address: str | None = None,
) -> Demonstrations:
    """``n_episodes`` expert episodes in ``env``, recorded through :class:`ExpertRecorder`.

    ``policy`` is one of:

    * an ``(S, A)`` array of action probabilities per state (for instance from
      :func:`~centroid_gym.expert_policy`). Actions are sampled by inverse CDF from
      uniforms drawn in batches, and one-hot rows need no draw at all;
    * a Stable-Baselines3 model (anything with ``predict``). With a ``Discrete``
      observation space its policy is tabulated once (``predict`` on every state when
      ``deterministic``, else the action probabilities of ``model.policy``) and then
      sampled as an array, so the same seed gives the same bytes; otherwise
      ``predict(obs, deterministic=deterministic)`` is called at every step;
    * a callable ``policy(obs) -> action`` (its own randomness is its own business).

    The first episode resets with ``seed``; later episodes continue the environment's
    random stream, so an independent loop that resets with ``seed`` once sees the same
    episodes. Policy sampling uses a child stream of ``numpy.random.SeedSequence(seed)``,
    independent of the environment's.

    Args:
        env: the environment (a Gymnasium env, wrapped or not).
        policy: see above.
        n_episodes: the number of episodes ``N``, >= 1.
        horizon: optional maximum number of steps per episode (the paper's ``H``):
            episodes still running after ``H`` steps are truncated. Required when
            ``env`` has no time limit of its own (no ``TimeLimit``): an episode could
            otherwise never end.
        seed: the seed of the whole collection.
        progress: a progress bar over episodes (``None``: on a terminal only, off in
            pipes and when ``CI`` is set).
        state_fn, n_states: for non-``Discrete`` observation spaces (see
            :class:`ExpertRecorder`).
        deterministic: for Stable-Baselines3 models, take the most likely action.
        metadata: extra JSON-able metadata (how the expert was made, for one).
        workers, backend, address: given any of them (``workers`` not ``None``, or
            ``backend="ray"``), the episodes are collected in shards of
            :data:`~centroid_gym.distributed.DEFAULT_EPISODES_PER_SHARD`, each with its
            own seed from ``SeedSequence(seed)``, serially or on ``workers`` Ray workers
            (``address``: ``None`` starts a local Ray, ``"auto"`` or ``"ray://..."``
            joins a cluster): the result is the same for every ``workers`` and backend
            (see :func:`~centroid_gym.distributed.collect_shards`), though not the same
            episodes as the single-stream default.

    Returns:
        :class:`~centroid_gym.Demonstrations` with metadata ``env_id``, ``env_spec``,
        ``seed``, ``expert``, ``horizon``, ``n_episodes``, ``library_version``.

    Raises:
        ValueError, TypeError: naming the argument, on ``n_episodes < 1``, a bad
            ``horizon`` or ``seed``, a policy array of the wrong shape or whose rows are
            not distributions, a policy of no known kind, an action out of range, or a
            state out of range.
    """
    if workers is not None or backend != "serial" or address is not None:
        return collect_shards(  # type: ignore[return-value]
            env, policy, n_episodes=n_episodes, horizon=horizon, seed=seed, progress=progress,
            state_fn=state_fn, n_states=n_states, deterministic=deterministic, metadata=metadata,
            workers=workers, backend=backend, address=address,
        )
    return record_episodes(
        env, policy, n_episodes=n_episodes, horizon=horizon, seed=seed, progress=progress,
        state_fn=state_fn, n_states=n_states, deterministic=deterministic, metadata=metadata,
    )


# -- sampling from the model -------------------------------------------------------------
def sample_demonstrations(
    mdp: TabularMDP, policy: Any, *, n_episodes: int, horizon: int, seed: int = 0
) -> Demonstrations:
    """``n_episodes`` episodes of ``policy`` sampled from the model ``mdp`` itself.

    The paper's ``N`` trajectories of at most ``H`` steps, drawn without an environment:
    start states from ``mdp.initial``, actions from ``policy``, next states from ``P``,
    all episodes in lockstep (one vectorised draw per time step). Both draws are inverse
    CDF on uniforms; actions and next states of probability zero are never drawn. Sparse
    and dense transitions are sampled alike, from the CSR rows of ``P``.

    Termination follows :mod:`centroid_gym.mdp`: an episode whose state becomes terminal
    (``mdp.terminal``) ends there, that state its ``final_states`` entry and
    ``terminated`` True (a terminal start state gives an empty episode). Episodes still
    running after ``horizon`` steps end truncated at the state reached.

    Args:
        mdp: the model ``M`` to sample from.
        policy: ``(S, A)`` action probabilities per state.
        n_episodes: the number of episodes ``N``, >= 1.
        horizon: the maximum number of steps per episode ``H``, >= 1.
        seed: seed of ``numpy.random.default_rng``; same seed, same bytes.

    Returns:
        :class:`~centroid_gym.Demonstrations` with ``final_states`` and ``terminated``,
        and metadata ``sampler``, ``seed``, ``horizon``, ``n_episodes``,
        ``library_version``.

    Raises:
        TypeError, ValueError: naming the argument, on an ``mdp`` that is not a
            :class:`~centroid_gym.TabularMDP`, a policy of the wrong shape or whose rows
            are not distributions, or a bad ``n_episodes``, ``horizon`` or ``seed``.
    """
    check_mdp(mdp)
    S, A = mdp.n_states, mdp.n_actions
    pi = check_policy(policy, S, A)
    n = check_int(n_episodes, name="n_episodes", minimum=1)
    H = check_int(horizon, name="horizon", minimum=1)
    seed = check_int(seed, name="seed", minimum=0)
    rng = np.random.default_rng(seed)

    cum_pi = _action_cdf(pi)
    # Next states: one running sum over all of P.data; row r's CDF is the slice
    # indptr[r]:indptr[r+1] of it, offset by the sum before the row.
    P = mdp.sparse_transitions()
    indptr, indices = P.indptr.astype(np.int64), P.indices.astype(np.int64)
    cum_p = np.cumsum(P.data)
    before = np.concatenate(([0.0], cum_p))[indptr]  # (S*A + 1,): running sum before each row
    terminal = mdp.terminal

    # One chunk per step of the episodes still running: memory follows the transitions
    # produced, not n * H (a thousand one-step episodes with H = 10^6 are 1000 entries).
    chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    lengths = np.zeros(n, dtype=np.int64)
    s = rng.choice(S, size=n, p=mdp.initial)
    running = np.flatnonzero(~terminal[s])  # episodes still going, in order
    for t in range(H):
        if running.size == 0:
            break
        here = s[running]
        u = rng.random(running.size)
        a = (cum_pi[here] <= u[:, None]).sum(axis=1)
        chunks.append((running, here, a))
        lengths[running] = t + 1
        row = here * A + a
        lo, hi = before[row], before[row + 1]
        k = np.searchsorted(cum_p, lo + rng.random(running.size) * (hi - lo), side="right")
        nxt = indices[np.clip(k, indptr[row], indptr[row + 1] - 1)]
        s[running] = nxt
        running = running[~terminal[nxt]]

    starts = np.concatenate(([0], np.cumsum(lengths)))
    states = np.empty(int(starts[-1]), dtype=np.int64)
    actions = np.empty(int(starts[-1]), dtype=np.int64)
    for t, (episodes, here, a) in enumerate(chunks):  # episode by episode, step t of each
        states[starts[episodes] + t], actions[starts[episodes] + t] = here, a
    return Demonstrations(
        states=states,
        actions=actions,
        episode_starts=starts,
        n_states=S,
        n_actions=A,
        metadata={
            "sampler": "sample_demonstrations",
            "seed": seed,
            "horizon": H,
            "n_episodes": n,
            "library_version": library_version(),
        },
        final_states=s,
        terminated=terminal[s],
    )
