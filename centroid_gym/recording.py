"""Recording experts: the :class:`ExpertRecorder` wrapper and :func:`collect`.

The paper's estimators start from ``N`` expert trajectories collected in the source
environment ``M``. :class:`ExpertRecorder` records the ``(state, action)`` pair of every
step taken through it, whoever drives the environment; :func:`collect` drives it with a
tabular policy, a callable or a Stable-Baselines3 model, ``N`` episodes of at most
``H`` steps, reproducibly from one seed. :func:`sample_demonstrations` samples the same
kind of data straight from a :class:`~centroid_gym.TabularMDP`, with no environment.

Termination follows the convention of :mod:`centroid_gym.mdp`: the state an episode
terminates in takes no action and is not a transition (it is kept as the episode's
``final_states`` entry). Truncation (a time limit, a horizon, or a reset before the
episode ended) ends the episode the same way, marked ``terminated = False``.
"""

from __future__ import annotations

import operator
from bisect import bisect_right
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from centroid_gym._archive import library_version
from centroid_gym._checks import check_action, check_int, check_policy, describe
from centroid_gym.agents import sb3_policy_table
from centroid_gym.data import Demonstrations, _check_json
from centroid_gym.mdp import TabularMDP, check_mdp
from centroid_gym.states import StateFn, state_mapper

__all__ = ["ExpertRecorder", "collect", "sample_demonstrations"]

#: Uniform draws are made this many at a time (one numpy call per batch, not per step).
_UNIFORM_BATCH = 8192


class ExpertRecorder(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Records ``(state, action)`` at every step of every episode; hands back
    :class:`~centroid_gym.Demonstrations`.

    The state is the observation (minus the space's ``start``) for ``Discrete``
    observation spaces, and ``state_fn(env, obs)`` otherwise (MiniGrid, for one). The
    action space must be ``Discrete``. What the wrapped environment returns passes
    through unchanged.

    An episode ends on ``terminated`` or ``truncated`` (its final state is kept, it
    takes no action), or when ``reset`` is called in the middle of it (kept as
    truncated there). An episode in which no step was taken is not kept.

    Args:
        env: the environment to record.
        state_fn: optional ``state_fn(env, obs) -> int`` (see
            :func:`~centroid_gym.state_mapper`; called with the wrapped ``env``).
        n_states: the number of states, needed with a ``state_fn`` when the environment
            has no tabular model.

    Raises:
        TypeError: on a non-``Discrete`` observation space without ``state_fn``, or a
            non-``Discrete`` action space.
    """

    def __init__(self, env: gym.Env, *, state_fn: StateFn | None = None, n_states: int | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, state_fn=state_fn, n_states=n_states)
        gym.Wrapper.__init__(self, env)
        self._to_state, self._n_states = state_mapper(env, state_fn, n_states=n_states)
        if not isinstance(env.action_space, spaces.Discrete):
            raise TypeError(f"env.action_space must be gymnasium.spaces.Discrete, got {env.action_space!r}")
        self._n_actions = int(env.action_space.n)
        self._action_start = int(env.action_space.start)
        self._state_fn = state_fn
        space = env.observation_space
        self._obs_start = int(space.start) if state_fn is None else None
        self._seed: int | None = None
        self._current: int | None = None  # the state the next action is taken in
        self.clear()

    # -- recording ---------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the environment; an episode in progress ends there (as truncated)."""
        obs, info = self.env.reset(seed=seed, options=options)
        if self._current is not None:
            self._end_episode(self._current, terminated=False)
        if seed is not None and self._seed is None:
            self._seed = int(seed)
        self._current = self._to_state(obs)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the environment and record ``(state, action)``.

        Raises:
            TypeError: if ``action`` is not an integer (floats and booleans included).
            ValueError: if ``action`` is not an action of the ``Discrete`` action space.
            gymnasium.error.ResetNeeded: if no episode is running.
            The mapper's error: if the environment returns an observation that is not a
                state. That step is not recorded; the running episode ends before it (as
                truncated), so the recording is exactly what it was, and the next step
                needs a ``reset``.
        """
        state = self._current
        if state is None:
            raise ResetNeeded("ExpertRecorder: call reset() before step() (no episode is running)")
        # Floats and booleans refused; a Python int (the common case) needs no call.
        a = (action if type(action) is int else check_action(action)) - self._action_start
        if not 0 <= a < self._n_actions:
            raise ValueError(
                f"action must be in the Discrete action space [{self._action_start}, "
                f"{self._action_start + self._n_actions}), got {action!r}"
            )
        out = self.env.step(action)
        try:
            if self._obs_start is None:
                nxt = self._to_state(out[0])
            else:
                # The Discrete case inlined: this runs at every step of every recording.
                try:
                    nxt = operator.index(out[0]) - self._obs_start
                except TypeError:
                    nxt = -1
                if not 0 <= nxt < self._n_states:
                    nxt = self._to_state(out[0])  # raises the mapper's error
        except BaseException:
            # The step is not recorded, and the episode ends where the data is still true:
            # the recording is exactly what it was before this step (its running episode
            # truncated at its last known state); the next step needs a reset.
            self._end_episode(state, terminated=False)
            self._current = None
            raise
        # One list of codes s * A + a: a single append per step.
        self._append(state * self._n_actions + a)
        if out[2] or out[3]:
            self._end_episode(nxt, terminated=bool(out[2]))
            self._current = None
        else:
            self._current = nxt
        return out

    def _end_episode(self, final_state: int, *, terminated: bool) -> None:
        if len(self._codes) > self._starts[-1]:
            self._starts.append(len(self._codes))
            self._finals.append(final_state)
            self._terminated.append(terminated)

    def truncate(self) -> None:
        """End the running episode here, as truncated (a horizon reached by the caller)."""
        if self._current is not None:
            self._end_episode(self._current, terminated=False)
            self._current = None

    def clear(self) -> None:
        """Forget everything recorded so far (a running episode goes on from its state)."""
        self._codes: list[int] = []
        self._starts: list[int] = [0]
        self._finals: list[int] = []
        self._terminated: list[bool] = []
        self._append = self._codes.append  # bound once: it runs at every step

    @property
    def n_episodes(self) -> int:
        """Episodes recorded and ended so far."""
        return len(self._starts) - 1

    @property
    def n_transitions(self) -> int:
        """Transitions recorded so far (the running episode's included)."""
        return len(self._codes)

    # -- hand-over ---------------------------------------------------------------------
    def demonstrations(self, *, metadata: dict | None = None) -> Demonstrations:
        """Everything recorded so far, as :class:`~centroid_gym.Demonstrations`.

        A running episode with at least one step is included as truncated where it
        stands (the recording itself goes on). ``metadata`` holds the environment's id
        and spec (JSON, when the spec serialises), the first seed passed to ``reset``,
        the library version and the ``state_fn``, updated with ``metadata``.
        """
        starts, finals, terms = list(self._starts), list(self._finals), list(self._terminated)
        if self._current is not None and len(self._codes) > starts[-1]:
            starts.append(len(self._codes))
            finals.append(self._current)
            terms.append(False)
        info = env_metadata(self.env)
        info["seed"] = self._seed
        info["state_fn"] = None if self._state_fn is None else _name(self._state_fn)
        if metadata is not None:
            if not isinstance(metadata, dict):
                raise TypeError(f"metadata must be a dict, got {describe(metadata)}")
            info.update(metadata)
        A = self._n_actions
        if self._n_states * A <= np.iinfo(np.int64).max:
            codes = np.fromiter(self._codes, dtype=np.int64, count=len(self._codes))
            states, actions = np.divmod(codes, A)
        else:  # codes beyond int64: decode them as Python integers
            states = np.fromiter((c // A for c in self._codes), dtype=np.int64, count=len(self._codes))
            actions = np.fromiter((c % A for c in self._codes), dtype=np.int64, count=len(self._codes))
        return Demonstrations(
            states=states,
            actions=actions,
            episode_starts=np.asarray(starts, dtype=np.int64),
            n_states=self._n_states,
            n_actions=self._n_actions,
            metadata=info,
            final_states=np.asarray(finals, dtype=np.int64),
            terminated=np.asarray(terms, dtype=bool),
        )


def env_metadata(env: gym.Env) -> dict[str, Any]:
    """``{"env_id", "env_spec", "library_version"}`` of ``env``: its registered id, its
    spec as JSON text (``gymnasium.envs.registration.EnvSpec.from_json`` re-creates it;
    ``None`` when the spec has no JSON form) and this library's version."""
    spec = getattr(env, "spec", None)
    spec_json = None
    if spec is not None:
        try:
            spec_json = spec.to_json()
        except Exception:  # kwargs that JSON cannot hold (callables, arrays)
            spec_json = None
    return {
        "env_id": None if spec is None else spec.id,
        "env_spec": spec_json,
        "library_version": library_version(),
    }


def _name(obj: Any) -> str:
    module = getattr(obj, "__module__", None)
    qual = getattr(obj, "__qualname__", None) or type(obj).__qualname__
    return f"{module}.{qual}" if module else qual


# -- collect -----------------------------------------------------------------------------
def has_time_limit(env: gym.Env) -> bool:
    """Whether every episode of ``env`` ends within a bounded number of steps: a
    ``TimeLimit`` wrapper, a spec with ``max_episode_steps``, or MiniGrid's own
    ``max_steps`` (it truncates inside ``step``)."""
    spec = getattr(env, "spec", None)
    if spec is not None and getattr(spec, "max_episode_steps", None) is not None:
        return True
    e: Any = env
    while isinstance(e, gym.Wrapper):
        if isinstance(e, gym.wrappers.TimeLimit):
            return True
        e = e.env
    return isinstance(getattr(getattr(env, "unwrapped", None), "max_steps", None), int | np.integer)


def check_horizon(env: gym.Env, horizon: int | None) -> int | None:
    """``horizon`` checked (an int >= 1), or ``None`` if ``env`` has a time limit of its
    own; an environment without one and no horizon could run one episode forever."""
    if horizon is not None:
        return check_int(horizon, name="horizon", minimum=1)
    if not has_time_limit(env):
        spec = getattr(env, "spec", None)
        name = repr(spec.id) if spec is not None else type(env.unwrapped).__name__
        raise ValueError(
            f"horizon must be given for an environment without a time limit, got horizon=None for "
            f"{name} (no TimeLimit wrapper or max_episode_steps): an episode might never end, and the "
            "recording would grow without bound"
        )
    return None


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
        from centroid_gym.distributed import collect_shards

        return collect_shards(  # type: ignore[return-value]
            env, policy, n_episodes=n_episodes, horizon=horizon, seed=seed, progress=progress,
            state_fn=state_fn, n_states=n_states, deterministic=deterministic, metadata=metadata,
            workers=workers, backend=backend, address=address,
        )
    n_episodes = check_int(n_episodes, name="n_episodes", minimum=1)
    horizon = check_horizon(env, horizon)
    seed = check_int(seed, name="seed", minimum=0)
    if metadata is not None:
        if not isinstance(metadata, dict):
            raise TypeError(f"metadata must be a dict, got {describe(metadata)}")
        _check_json(metadata, "metadata")
    recorder = ExpertRecorder(env, state_fn=state_fn, n_states=n_states)
    S, A = recorder._n_states, recorder._n_actions
    table, expert = _tabulate(policy, env, S, A, state_fn=state_fn, deterministic=deterministic)
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    start = recorder._action_start

    if table is not None:
        det, cum = table
        uniforms: list[float] = []

        def act(obs: Any) -> int:
            s = recorder._current
            a = det[s]
            if a < 0:
                if not uniforms:
                    uniforms.extend(rng.random(_UNIFORM_BATCH).tolist()[::-1])
                a = bisect_right(cum[s], uniforms.pop())
            return a + start
    elif callable(getattr(policy, "predict", None)):

        def act(obs: Any) -> Any:
            return policy.predict(obs, deterministic=deterministic)[0]
    else:
        act = policy

    from tqdm.auto import tqdm

    from centroid_gym._progress import show_progress

    shown = show_progress(progress)
    for episode in tqdm(range(n_episodes), disable=not shown, desc="collect", unit="episode"):
        obs, _ = recorder.reset(seed=seed if episode == 0 else None)
        t = 0
        while True:
            if horizon is not None and t >= horizon:
                recorder.truncate()
                break
            obs, _, terminated, truncated, _ = recorder.step(act(obs))
            t += 1
            if terminated or truncated:
                break
    info = {"seed": seed, "expert": expert, "horizon": horizon, "n_episodes": n_episodes}
    if metadata is not None:
        info.update(metadata)
    return recorder.demonstrations(metadata=info)


def _tabulate(
    policy: Any, env: gym.Env, S: int, A: int, *, state_fn: StateFn | None, deterministic: bool
) -> tuple[tuple[list[int], list[list[float]]] | None, str]:
    """``((det, cum), description)`` for policies that are tables (or can be made one),
    ``(None, description)`` for per-step callables."""
    if isinstance(policy, np.ndarray | list | tuple):
        pi = check_policy(policy, S, A)
        return _sampler(pi), f"policy array ({S}, {A})"
    if callable(getattr(policy, "predict", None)):
        name = type(policy).__name__
        if state_fn is None and isinstance(env.observation_space, spaces.Discrete):
            pi = sb3_policy_table(policy, env, deterministic=deterministic)
            return _sampler(pi), f"{name} (Stable-Baselines3, deterministic={deterministic}), tabulated"
        return None, f"{name} (Stable-Baselines3, deterministic={deterministic}), per step"
    if callable(policy):
        return None, f"callable {_name(policy)}"
    raise TypeError(
        "policy must be an (S, A) array, a Stable-Baselines3 model (with predict) or a callable "
        f"obs -> action, got {describe(policy)}"
    )


def _action_cdf(pi: np.ndarray) -> np.ndarray:
    """``(S, A)`` cumulative rows of ``pi``, set to 1.0 from each row's last action of
    positive probability on: a uniform in [0, 1) then never lands past it on rounding,
    and "cdf <= u" skips the actions of probability zero."""
    A = pi.shape[1]
    cum = np.cumsum(pi, axis=1)
    last = A - 1 - np.argmax(pi[:, ::-1] > 0, axis=1)
    cum[np.arange(A)[None, :] >= last[:, None]] = 1.0
    return cum


def _sampler(pi: np.ndarray) -> tuple[list[int], list[list[float]]]:
    """Per state: the action of a one-hot row (else -1), and the cumulative row
    (:func:`_action_cdf`)."""
    positive = pi > 0
    det = np.where(positive.sum(axis=1) == 1, np.argmax(positive, axis=1), -1)
    return det.tolist(), _action_cdf(pi).tolist()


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
