"""Parallel collection: expert episodes recorded by many workers, the same bytes as one.

:func:`collect_shards` (behind ``collect(..., workers=, backend=, address=)`` and
:func:`collect_counts`) splits the ``N`` episodes into shards whose number and sizes
depend on ``N`` and ``episodes_per_shard`` only, never on the number of workers: shard
``i`` holds ``episodes_per_shard`` episodes (the last one the rest) and is collected by
:func:`~centroid_gym.collect` with its own seed, drawn from
``numpy.random.SeedSequence(seed).spawn(n_shards)[i]``. Shards are concatenated (or
their :class:`~centroid_gym.Counts` summed) in shard order. So 1, 2 or 100 workers,
serial or Ray, give identical datasets and counts for a given seed; workers only take
shards.

Under Ray each shard is a task: the worker re-creates the environment from its spec
(``env.spec``, so the environment must come from ``gymnasium.make``; a wrapper that the
spec cannot re-create is refused rather than silently dropped), collects its episodes
and sends back a dataset shard, or only its ``(S, A)`` counts (``counts=True``, a few
kilobytes whatever the number of steps). A task whose worker dies is retried
``max_retries`` times; a shard that still fails stops the collection with an error
(a dataset with a missing shard would be a different dataset).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from centroid_gym._checks import check_bool, check_int, describe
from centroid_gym._progress import show_progress
from centroid_gym.counts import Counts
from centroid_gym.data import Demonstrations, _check_json
from centroid_gym.experiments.sweep import _check_options, import_ray, ray_map
from centroid_gym.recording import check_horizon, collect, env_metadata
from centroid_gym.states import StateFn

__all__ = ["DEFAULT_EPISODES_PER_SHARD", "collect_counts", "collect_shards", "shard_plan"]

#: Episodes per shard unless told otherwise: large enough that a shard's task overhead
#: (milliseconds) is small against its stepping, small enough to balance many workers.
DEFAULT_EPISODES_PER_SHARD = 1000


def shard_plan(n_episodes: int, *, seed: int, episodes_per_shard: int = DEFAULT_EPISODES_PER_SHARD
               ) -> list[tuple[int, int]]:
    """``[(episodes, seed), ...]``, one per shard: the split of ``n_episodes`` into
    shards of ``episodes_per_shard`` (the last holds the rest) and each shard's seed
    (a 64-bit integer from ``SeedSequence(seed).spawn(n_shards)[i]``). It depends on its
    arguments only, not on who collects."""
    n_episodes = check_int(n_episodes, name="n_episodes", minimum=1)
    seed = check_int(seed, name="seed", minimum=0)
    per = check_int(episodes_per_shard, name="episodes_per_shard", minimum=1)
    n_shards = math.ceil(n_episodes / per)
    children = np.random.SeedSequence(seed).spawn(n_shards)
    sizes = [per] * (n_shards - 1) + [n_episodes - per * (n_shards - 1)]
    return [(k, int(c.generate_state(1, np.uint64)[0])) for k, c in zip(sizes, children, strict=True)]


def _collect_one(env_source: Any, policy: Any, n: int, shard_seed: int, options: dict, counts: bool
                 ) -> Demonstrations | Counts:
    """One shard (runs on the worker under Ray): the episodes, or their counts."""
    env = env_source if isinstance(env_source, gym.Env) else gym.make(env_source)
    try:
        # One bar, over shards, on the driver: none per shard (progress=False used to show them).
        demos = collect(env, policy, n_episodes=n, seed=shard_seed, progress=False, **options)
    finally:
        if env is not env_source:
            env.close()
    return Counts.from_demonstrations(demos) if counts else demos


def _remote_spec(env: gym.Env) -> Any:
    """The spec a worker re-creates ``env`` from, checked to rebuild the same wrappers."""
    spec = getattr(env, "spec", None)
    if spec is None:
        raise ValueError(
            "backend='ray' re-creates the environment on each worker from env.spec, but env.spec is None: "
            "make the environment with gymnasium.make (or register it)"
        )
    try:
        copy = gym.make(spec)
    except ValueError as exc:  # gymnasium: a wrapper of the chain cannot be recreated
        msg = f"backend='ray' re-creates the environment on each worker from env.spec: {exc}"
        raise ValueError(msg) from None
    try:
        if str(copy) != str(env):
            raise ValueError(
                f"backend='ray' re-creates the environment from env.spec, which gives {copy} and not {env}: "
                "a wrapper is missing from the spec (wrappers must subclass "
                "gymnasium.utils.RecordConstructorArgs to be re-created)"
            )
    finally:
        copy.close()
    return spec


def collect_shards(
    env: gym.Env,
    policy: Any,
    *,
    n_episodes: int,
    horizon: int | None = None,
    seed: int = 0,
    workers: int | None = None,
    backend: str = "serial",
    address: str | None = None,
    episodes_per_shard: int = DEFAULT_EPISODES_PER_SHARD,
    counts: bool = False,
    max_retries: int = 2,
    progress: bool | None = None,
    state_fn: StateFn | None = None,
    n_states: int | None = None,
    deterministic: bool = True,
    metadata: dict | None = None,
) -> Demonstrations | Counts:
    """``n_episodes`` expert episodes collected in shards (see the module docstring),
    serially or on Ray workers; identical for every ``workers`` and ``backend``.

    Args:
        env: the environment. The serial backend steps this object (each shard resets
            it with the shard's seed); Ray workers re-create it from ``env.spec``.
        policy: as for :func:`~centroid_gym.collect` (an ``(S, A)`` array, a
            Stable-Baselines3 model or a callable); sent to every worker.
        n_episodes: the number of episodes ``N``, >= 1.
        horizon: optional maximum number of steps per episode ``H``.
        seed: the root seed: with ``n_episodes`` and ``episodes_per_shard`` it fixes
            every shard's episodes.
        workers: Ray: at most this many shards run at a time (and the CPUs of a local
            Ray started here); serial: ignored (one shard after the other).
        backend: ``"serial"`` or ``"ray"``.
        address: Ray only: ``None`` starts a local Ray, ``"auto"`` or ``"ray://..."``
            joins a cluster (see :func:`~centroid_gym.experiments.sweep.run_sweep`).
        episodes_per_shard: the episodes of one shard (part of what the seed means).
        counts: return :class:`~centroid_gym.Counts` (summed on the driver; workers
            send only ``(S, A)`` tables) instead of the episodes.
        max_retries: Ray only: how many times a shard whose worker died is run again.
        progress: a tqdm progress bar over shards (``None``: on a terminal only, off in
            pipes and CI; see :func:`~centroid_gym.collect`).
        state_fn, n_states, deterministic: as for :func:`~centroid_gym.collect`.
        metadata: extra JSON-able metadata.

    Returns:
        :class:`~centroid_gym.Demonstrations` (or :class:`~centroid_gym.Counts`) whose
        metadata holds ``env_id``, ``env_spec``, ``library_version``, ``seed``,
        ``expert``, ``horizon``, ``n_episodes``, ``n_shards``, ``episodes_per_shard``
        and ``metadata``'s entries (nothing about the workers or the backend).

    Raises:
        ValueError, TypeError: naming the argument, as :func:`~centroid_gym.collect`
            does, or on ``backend="ray"`` with an environment its spec cannot re-create.
        ImportError: on ``backend="ray"`` without Ray installed.
        RuntimeError: if a shard still fails under Ray after its retries.
    """
    backend, address, workers = _check_options(backend, address, workers)
    plan = shard_plan(n_episodes, seed=seed, episodes_per_shard=episodes_per_shard)
    max_retries = check_int(max_retries, name="max_retries", minimum=0)
    if not isinstance(counts, bool):
        raise TypeError(f"counts must be a bool, got {describe(counts)}")
    shown = show_progress(progress)  # the library's rule: None shows a bar on a terminal only
    deterministic = check_bool(deterministic, name="deterministic")
    if metadata is not None:
        if not isinstance(metadata, dict):
            raise TypeError(f"metadata must be a dict, got {describe(metadata)}")
        _check_json(metadata, "metadata")
    if not isinstance(env, gym.Env):
        raise TypeError(f"env must be a gymnasium.Env, got {describe(env)}")
    horizon = check_horizon(env, horizon)
    options = {"horizon": horizon, "state_fn": state_fn, "n_states": n_states, "deterministic": deterministic}

    from tqdm.auto import tqdm

    bar = tqdm(total=len(plan), desc="collect", unit="shard", disable=not shown, leave=False)
    # Counts are summed as the shards arrive: the driver holds one pair of (S, A) tables
    # whatever the number of shards (a list of every shard's tables grew with n_episodes).
    shards: Any = _CountSum() if counts else [None] * len(plan)
    try:
        if backend == "serial":
            for i, (n, s) in enumerate(plan):
                shards[i] = _collect_one(env, policy, n, s, options, counts)
                bar.update(1)
        else:
            import_ray()
            spec = _remote_spec(env)
            _collect_ray(shards, plan, spec, policy, options, counts, address=address, workers=workers,
                         max_retries=max_retries, bar=bar)
    finally:
        bar.close()

    info = dict(shards.metadata_0 if counts else shards[0].metadata)
    info.update(env_metadata(env))  # the driver's view: the same whoever collected
    info.update({"seed": seed, "n_episodes": n_episodes, "n_shards": len(plan),
                 "episodes_per_shard": episodes_per_shard})
    if metadata is not None:
        info.update(metadata)
    if counts:
        return Counts(every_visit=shards.every_visit, first_visit=shards.first_visit,
                      n_episodes=shards.n_episodes, metadata=info)
    whole = Demonstrations.concat(shards)
    return Demonstrations(
        states=whole.states, actions=whole.actions, episode_starts=whole.episode_starts,
        n_states=whole.n_states, n_actions=whole.n_actions, metadata=info,
        final_states=whole.final_states, terminated=whole.terminated,
    )


class _CountSum:
    """The running sum of count shards, filled by ``sums[i] = counts`` like a list (in
    any order: integer sums are exact), keeping shard 0's metadata."""

    def __init__(self) -> None:
        self.every_visit: np.ndarray | None = None
        self.first_visit: np.ndarray | None = None
        self.n_episodes = 0
        self.metadata_0: dict = {}

    def __setitem__(self, i: int, part: Counts) -> None:
        if self.every_visit is None:
            self.every_visit, self.first_visit = part.every_visit.copy(), part.first_visit.copy()
        else:
            self.every_visit += part.every_visit
            self.first_visit += part.first_visit
        self.n_episodes += part.n_episodes
        if i == 0:
            self.metadata_0 = part.metadata


def _collect_ray(
    shards: list, plan: list[tuple[int, int]], spec: Any, policy: Any, options: dict, counts: bool, *,
    address: str | None, workers: int | None, max_retries: int, bar: Any,
) -> None:
    import ray

    def done(i: int, value: Any, error: BaseException | None) -> None:
        if isinstance(error, ray.exceptions.RayTaskError):  # the collection itself raised
            raise error.as_instanceof_cause() from None
        if error is not None:
            raise RuntimeError(
                f"shard {i} of {len(plan)} failed on Ray after max_retries={max_retries}: {error}"
            ) from error
        shards[i] = value
        bar.update(1)

    ray_map(_collect_one, [(n, s, options, counts) for n, s in plan], done, address=address,
            workers=workers, max_retries=max_retries, shared=(spec, policy))


def collect_counts(env: gym.Env, policy: Any, *, n_episodes: int, **options: Any) -> Counts:
    """The :class:`~centroid_gym.Counts` of ``n_episodes`` expert episodes:
    ``collect_shards(env, policy, n_episodes=n_episodes, counts=True, **options)``. The
    memory it needs is that of one shard per worker, whatever ``n_episodes``."""
    return collect_shards(env, policy, n_episodes=n_episodes, counts=True, **options)  # type: ignore[return-value]
