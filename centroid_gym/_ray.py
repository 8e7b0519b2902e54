"""Ray, as the parallel parts of the library use it: one connection rule and one task map.

Both :func:`~centroid_gym.collect_shards` (the shards of a collection) and
:func:`~centroid_gym.run_sweep` (the jobs of a sweep) run their tasks through
:func:`ray_map`; Ray itself is imported only when a Ray backend is asked for.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from typing import Any

from centroid_gym._checks import check_choice, check_int, describe

__all__ = ["BACKENDS", "import_ray", "ray_map"]

#: The backends of :func:`~centroid_gym.run_sweep` and :func:`~centroid_gym.collect`.
BACKENDS = ("serial", "ray")
#: Ray tasks submitted ahead per CPU (or worker), so workers never wait on the driver.
_WINDOW_PER_CPU = 4
#: The fewest Ray tasks submitted ahead.
_MIN_WINDOW = 16
#: Seconds to wait for the CPUs of ``workers`` on a Ray cluster.
_GROUP_TIMEOUT = 120


def import_ray() -> Any:
    """The ``ray`` module, or an ``ImportError`` that says how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            "backend='ray' needs Ray, which is not installed: pip install -e '.[distributed]' in the "
            "project's checkout (make test installs it too)"
        ) from exc
    return ray


def _connect(address: str | None, workers: int | None) -> Any:
    """Ray, connected: the session already open in this process, else a new one.

    Ray's own messages below warnings (its INFO lines: "Started a local Ray instance",
    "Connecting to existing Ray cluster", ...) are kept off standard error, where they
    would break the sweep's progress bar into pieces; the jobs' own output and Ray's
    warnings and errors still reach the driver."""
    ray = import_ray()
    if not ray.is_initialized():
        quiet = {"log_to_driver": True, "logging_level": logging.WARNING}
        if address is None:  # a fresh local instance, never someone else's
            ray.init(address="local", num_cpus=workers, include_dashboard=False, **quiet)
        else:
            try:
                ray.init(address=address, **quiet)
            except ConnectionError as exc:  # no cluster there: a bad address, as a malformed one is
                raise ValueError(f"address={address!r} reaches no Ray cluster: {exc}") from exc
    return ray


def _check_options(backend: Any, address: Any, workers: Any) -> tuple[str, str | None, int | None]:
    backend = check_choice(backend, BACKENDS, name="backend")
    if address is not None and not isinstance(address, str):
        raise TypeError(f"address must be None, 'auto' or a Ray address string, got {describe(address)}")
    if address is not None and backend != "ray":
        raise ValueError(f"address is for backend='ray', got address={address!r} with backend={backend!r}")
    if workers is not None:
        workers = check_int(workers, name="workers", minimum=1)
    return backend, address, workers


def ray_map(
    func: Callable[..., Any],
    calls: Sequence[tuple],
    on_done: Callable[[int, Any, BaseException | None], None],
    *,
    address: str | None,
    workers: int | None,
    max_retries: int,
    shared: tuple = (),
) -> None:
    """Run ``func(*shared, *calls[i])`` as Ray tasks of one CPU each, calling
    ``on_done(i, value, None)`` as each one completes, or ``on_done(i, None, error)``
    with Ray's error when it failed even after ``max_retries`` (a dead worker) or raised.

    ``shared`` arguments are put in the object store once. With ``workers``, the tasks
    run in a placement group of ``workers`` one-CPU bundles, so at most that many run at
    a time whatever the size of the cluster, while a queue of tasks waits on the workers
    (no round trip to the driver between two tasks). An interrupted driver cancels what
    is still running.
    """
    ray = _connect(address, workers)
    task = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(func)
    shared_refs = [ray.put(x) for x in shared]  # sent once, not once per task
    group = None
    if workers is not None:
        from ray.util.placement_group import placement_group
        from ray.util.scheduling_strategies import PlacementGroupSchedulingStrategy

        group = placement_group([{"CPU": 1}] * workers)
        try:
            ray.get(group.ready(), timeout=_GROUP_TIMEOUT)
        except ray.exceptions.GetTimeoutError:
            _remove_group(ray, group)
            free, total = (r().get("CPU", 0) for r in (ray.available_resources, ray.cluster_resources))
            raise RuntimeError(
                f"workers={workers} needs {workers} free CPUs on the Ray cluster, which has {free:g} free "
                f"of {total:g}"
            ) from None
        task = task.options(scheduling_strategy=PlacementGroupSchedulingStrategy(placement_group=group))
    cpus = workers or max(1, math.ceil(ray.cluster_resources().get("CPU", 1)))
    window = max(_MIN_WINDOW, _WINDOW_PER_CPU * cpus)
    inflight: dict[Any, int] = {}
    todo = iter(range(len(calls)))
    try:
        while True:
            for i in todo:
                inflight[task.remote(*shared_refs, *calls[i])] = i
                if len(inflight) >= window:
                    break
            if not inflight:
                return
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                i = inflight.pop(ref)
                try:
                    value = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    on_done(i, None, exc)
                else:
                    on_done(i, value, None)
    except BaseException:
        for ref in inflight:
            try:
                ray.cancel(ref, force=True)
            except Exception:
                pass
        raise
    finally:
        if group is not None:
            _remove_group(ray, group)


def _remove_group(ray: Any, group: Any) -> None:
    from ray.util.placement_group import remove_placement_group

    try:
        remove_placement_group(group)
    except Exception:  # the cluster may be gone already
        pass
