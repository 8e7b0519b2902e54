"""One runner for sweeps of independent jobs, on this process or on a Ray cluster.

A benchmark that is a list of independent jobs (scenarios x seeds x methods, datasets
of a sample-complexity curve, agents trained on a recovered reward) writes them as

* ``fn``: an importable top-level function taking one JSON-able ``dict`` (the job) and
  returning a JSON-able ``dict`` (its result), and
* ``jobs``: a list of such dicts,

then calls :func:`run_sweep` and builds its tables from the results, which come back in
job order whatever the order in which they finished::

    from centroid_gym.experiments.sweep import run_sweep

    def one_seed(job: dict) -> dict:          # top level of an importable module
        return {"loss": float(job["seed"]) ** 2}

    jobs = [{"seed": s} for s in range(100)]
    results = run_sweep(one_seed, jobs, out_dir="results/sweep", backend="ray", workers=8)
    table = [(r.job["seed"], r.result["loss"]) if r.ok else (r.job["seed"], r.error) for r in results]

Backends: ``"serial"`` (the default; no Ray needed) runs the jobs one after the other in
this process; ``"ray"`` runs each job as a Ray task (``address=None`` starts a local Ray
on this machine, ``"auto"`` joins the cluster started with ``ray start`` here, and
``"ray://head:10001"`` joins a remote cluster through Ray Client; a Ray already
connected in this process is used as it is). A deterministic ``fn`` gives the same
results on both, so tables built from them are the same bytes.

Faults:

* each job has a stable key (its ``"key"`` entry, else a hash of its canonical JSON);
  with ``out_dir``, a finished job's record is written atomically to
  ``out_dir/<key>.json`` as soon as it completes, and a rerun with the same ``out_dir``
  skips the jobs already done (a killed driver resumes where it stopped); a record that
  is not valid (another version, key, a result that is not a standard JSON object, bad
  ``seconds``) is run again with a ``RuntimeWarning`` naming its file, and each call of
  ``fn`` gets a copy of its job, so a function that mutates it cannot spoil its record;
* a job that raises is reported as failed with its error (it is not retried: a
  deterministic function fails again), on both backends;
* under Ray, a job whose worker process dies is retried up to ``max_retries`` times;
  if it still fails it is reported as failed with Ray's error. No job is ever dropped:
  the result list has one entry per job.

One progress bar counts the jobs done out of the total, and the failures.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import math
import os
import re
import time
import traceback
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from centroid_gym._checks import check_choice, check_int, describe
from centroid_gym._io import atomic_open
from centroid_gym._progress import show_progress

__all__ = ["BACKENDS", "JobResult", "add_sweep_arguments", "import_ray", "job_key", "ray_map", "run_sweep",
           "sweep_options"]

#: The backends of :func:`run_sweep` (and of :func:`~centroid_gym.collect`).
BACKENDS = ("serial", "ray")
#: Explicit job keys: file-name safe.
_KEY = re.compile(r"[A-Za-z0-9._-]{1,128}")
#: Ray tasks submitted ahead per CPU (or worker), so workers never wait on the driver.
_WINDOW_PER_CPU = 4
#: The fewest Ray tasks submitted ahead.
_MIN_WINDOW = 16
#: Seconds to wait for the CPUs of ``workers`` on a Ray cluster.
_GROUP_TIMEOUT = 120
#: Version of the records written to ``out_dir``.
_RECORD_VERSION = 1


@dataclass(frozen=True)
class JobResult:
    """What became of one job of a sweep."""

    key: str
    """The job's stable key (the name of its record ``<key>.json`` in ``out_dir``)."""
    job: dict
    """The job, as the function received it (after a JSON round trip)."""
    status: str
    """``"done"`` or ``"failed"``."""
    result: dict | None
    """The function's result (after a JSON round trip), ``None`` when failed."""
    error: str | None
    """``"ExceptionType: message"`` when failed (the worker's death, under Ray, after its
    retries), else ``None``."""
    traceback: str | None
    """The formatted traceback of a job that raised, else ``None``."""
    seconds: float
    """Wall time of the job's last attempt on its worker (0 when Ray lost the worker)."""
    resumed: bool
    """Whether the result was read back from ``out_dir`` instead of being computed."""

    @property
    def ok(self) -> bool:
        """Whether the job finished."""
        return self.status == "done"


# -- keys and records ----------------------------------------------------------------------
def _canonical(job: Any, *, name: str) -> str:
    if not isinstance(job, Mapping):
        raise TypeError(f"{name} must be a dict (a JSON object), got {describe(job)}")
    bad = _non_str_key(job)
    if bad is not None:  # json.dumps would turn 1 into "1" (and merge 1 with "1")
        raise TypeError(f"{name} must be JSON-able with str keys, got the key {bad!r}")
    try:
        return json.dumps(job, sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        msg = f"{name} must be JSON-able (str keys; numbers, strings, lists, dicts): {exc}"
        raise TypeError(msg) from None


def _non_str_key(x: Any, depth: int = 0) -> Any:
    """The first dict key under ``x`` that is not a string, else ``None``."""
    if depth > 64:  # json.dumps reports the deeper cases (and cycles) itself
        return None
    if isinstance(x, Mapping):
        for k, v in x.items():
            if not isinstance(k, str):
                return k
            bad = _non_str_key(v, depth + 1)
            if bad is not None:
                return bad
    elif isinstance(x, list | tuple):
        for v in x:
            bad = _non_str_key(v, depth + 1)
            if bad is not None:
                return bad
    return None


def job_key(job: Mapping[str, Any]) -> str:
    """The stable key of ``job``: its ``"key"`` entry (a string of letters, digits,
    ``.``, ``_`` or ``-``), else the first 20 hex digits of the SHA-256 of its canonical
    JSON (sorted keys, no spaces), so equal jobs have equal keys on every machine."""
    text = _canonical(job, name="job")
    if "key" in job:
        key = job["key"]
        if not isinstance(key, str) or not _KEY.fullmatch(key):
            raise ValueError(
                f"job['key'] must be 1-128 letters, digits, '.', '_' or '-', got {key!r}"
            )
        return key
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:20]


def _fn_name(fn: Any) -> str:
    if not callable(fn):
        raise TypeError(f"fn must be a callable, got {describe(fn)}")
    module, qual = getattr(fn, "__module__", None), getattr(fn, "__qualname__", None)
    if not qual or "<" in qual:  # a lambda, or a function defined inside another
        raise TypeError(
            "fn must be a top-level function of an importable module (its records are filed "
            f"under its name, and Ray workers import it), got {fn!r}"
        )
    return f"{module or '__main__'}:{qual}"


def _run_job(fn: Callable[[dict], Any], job: dict) -> dict[str, Any]:
    """Run one job; every exception becomes a failed record (runs on the worker)."""
    t0 = time.perf_counter()
    try:
        out = fn(copy.deepcopy(job))  # a function that mutates its job leaves the record's intact
        if not isinstance(out, Mapping):
            raise TypeError(f"the job function must return a dict, got {describe(out)}")
        try:  # JSON-able (standard JSON: no NaN or infinity), and canonical
            result = json.loads(json.dumps(out, sort_keys=True, allow_nan=False))
        except ValueError as exc:
            raise ValueError(f"the job function's result must be standard JSON (no NaN or infinity): {exc}"
                             ) from None
        return {"status": "done", "result": result, "error": None, "traceback": None,
                "seconds": time.perf_counter() - t0}
    except Exception as exc:
        return {"status": "failed", "result": None, "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(), "seconds": time.perf_counter() - t0}


def _run_batch(fn: Callable[[dict], Any], jobs: list[dict]) -> list[dict[str, Any]]:
    """Run several jobs in one task, one after the other (runs on the worker)."""
    return [_run_job(fn, job) for job in jobs]


def _read_record(path: Path, fn_name: str, key: str, job: dict) -> dict | None:
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None  # unreadable: computed again (records are written whole, so rare)
    if not isinstance(record, dict) or record.get("status") != "done" or "result" not in record:
        return None
    version_ = record.get("version")
    if isinstance(version_, int) and not isinstance(version_, bool) and version_ > _RECORD_VERSION:
        raise ValueError(
            f"out_dir record {str(path)!r} was written by a newer version of the sweep runner (record "
            f"version {version_}; this one reads up to {_RECORD_VERSION}): upgrade, or use another out_dir"
        )
    if record.get("job") != job or record.get("fn") != fn_name:
        raise ValueError(
            f"out_dir holds a record {path.name} of another sweep (fn {record.get('fn')!r}, job "
            f"{record.get('job')!r}) under the key of job {job!r} of {fn_name}: use another out_dir"
        )
    seconds = record.get("seconds", 0.0)
    problem = None
    if version_ != _RECORD_VERSION or isinstance(version_, bool):
        problem = f"version {version_!r} (expected {_RECORD_VERSION})"
    elif record.get("key") != key:
        problem = f"key {record.get('key')!r} (expected {key!r})"
    elif not isinstance(record["result"], dict) or not _standard_json(record["result"]):
        problem = f"result {describe(record['result'])} (expected a standard JSON object)"
    elif (isinstance(seconds, bool) or not isinstance(seconds, int | float) or not math.isfinite(seconds)
          or seconds < 0):
        problem = f"seconds {seconds!r} (expected a finite number >= 0)"
    if problem is not None:
        warnings.warn(f"out_dir record {str(path)!r} is not a valid record ({problem}): the job is run again",
                      RuntimeWarning, stacklevel=3)
        return None
    return record


def _standard_json(value: Any) -> bool:
    """Whether ``value`` is standard JSON (no NaN or infinity)."""
    try:
        json.dumps(value, allow_nan=False)
    except ValueError:
        return False
    return True


def _write_record(path: Path, fn_name: str, key: str, job: dict, record: dict) -> None:
    payload = {"version": _RECORD_VERSION, "fn": fn_name, "key": key, "job": job, **record}
    with atomic_open(path, "w") as fh:
        json.dump(payload, fh, sort_keys=True, indent=1)
        fh.write("\n")


# -- Ray -----------------------------------------------------------------------------------
def import_ray() -> Any:
    """The ``ray`` module, or an ``ImportError`` that says how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ImportError(
            "backend='ray' needs Ray, which is not installed: pip install 'centroid-gym[distributed]'"
        ) from exc
    return ray


def _connect(address: str | None, workers: int | None) -> Any:
    """Ray, connected: the session already open in this process, else a new one."""
    ray = import_ray()
    if not ray.is_initialized():
        if address is None:  # a fresh local instance, never someone else's
            ray.init(address="local", num_cpus=workers, include_dashboard=False, log_to_driver=True)
        else:
            try:
                ray.init(address=address, log_to_driver=True)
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


def _ray_record(value: Any, error: BaseException | None, max_retries: int) -> dict[str, Any]:
    """The record of a job that came back from Ray (``_run_job``'s), or of its failure."""
    if error is None:
        return value
    text = str(error).strip()
    first = text.splitlines()[0] if text else ""
    return {"status": "failed", "result": None,
            "error": f"{type(error).__name__}: {first} (after max_retries={max_retries})",
            "traceback": text, "seconds": 0.0}


# -- the runner ----------------------------------------------------------------------------
def run_sweep(
    fn: Callable[[dict], dict],
    jobs: Sequence[Mapping[str, Any]],
    *,
    out_dir: str | os.PathLike[str] | None = None,
    backend: str = "serial",
    address: str | None = None,
    workers: int | None = None,
    max_retries: int = 2,
    batch: int = 1,
    progress: bool | None = None,
) -> list[JobResult]:
    """Run ``fn(job)`` for every job; return one :class:`JobResult` per job, in job order.

    Args:
        fn: a top-level function of an importable module, ``fn(job: dict) -> dict``
            (JSON-able in, JSON-able out). Under Ray it runs on the workers, which must
            be able to import its module (and ``centroid_gym``).
        jobs: the jobs, JSON-able dicts; keys (see :func:`job_key`) must be unique.
        out_dir: a folder for the records ``<key>.json`` of finished jobs (created if
            missing); jobs already recorded there are not run again. ``None``: nothing
            is written and nothing skipped.
        backend: ``"serial"`` or ``"ray"``.
        address: Ray only: ``None`` starts a local Ray on this machine (with ``workers``
            CPUs, default all), ``"auto"`` joins the cluster started by ``ray start`` on
            this machine, ``"ray://host:port"`` a remote cluster. Ignored if this process
            is already connected to Ray.
        workers: Ray only: at most this many jobs run at a time (a placement group of
            that many CPUs; default: every CPU of the cluster, one a job).
        max_retries: Ray only: how many times a job whose worker died is run again.
        batch: Ray only: jobs per Ray task (run one after the other on one worker), for
            jobs so short (milliseconds) that Ray's overhead per task (a few ms) would
            dominate them. Results are recorded as each task completes; a worker that dies
            takes its whole task with it, which is then retried.
        progress: a progress bar (jobs done / total, failures) on stderr; ``None``: only
            when stderr is a terminal.

    Returns:
        ``[JobResult, ...]``, ``results[i]`` for ``jobs[i]``. Failed jobs are there too,
        with ``status == "failed"`` and their error; they are not recorded in
        ``out_dir``, so a rerun tries them again.

    Raises:
        TypeError, ValueError: on a bad argument (naming it), a job that is not JSON-able,
            duplicate job keys, or an ``out_dir`` record of another sweep under a key.
        ImportError: on ``backend="ray"`` without Ray installed (saying how to install it).
    """
    fn_name = _fn_name(fn)
    backend, address, workers = _check_options(backend, address, workers)
    max_retries = check_int(max_retries, name="max_retries", minimum=0)
    batch = check_int(batch, name="batch", minimum=1)
    if progress is not None and not isinstance(progress, bool):
        raise TypeError(f"progress must be a bool or None, got {describe(progress)}")
    if isinstance(jobs, str | bytes | Mapping) or not isinstance(jobs, Sequence):
        raise TypeError(f"jobs must be a list of dicts, got {describe(jobs)}")
    canon = [json.loads(_canonical(job, name=f"jobs[{i}]")) for i, job in enumerate(jobs)]
    keys = [job_key(job) for job in canon]
    seen: dict[str, int] = {}
    for i, key in enumerate(keys):
        if key in seen:
            msg = f"jobs[{seen[key]}] and jobs[{i}] have the same key {key!r}; keys must be unique"
            raise ValueError(msg)
        seen[key] = i
    if backend == "ray":
        import_ray()  # fail before anything is read or written
    if out_dir is not None and not isinstance(out_dir, str | os.PathLike):
        msg = f"out_dir must be None or a folder path (str or os.PathLike), got {describe(out_dir)}"
        raise TypeError(msg)
    folder = None if out_dir is None else Path(out_dir)
    if folder is not None:
        if folder.exists() and not folder.is_dir():
            raise ValueError(f"out_dir must be a folder, got {str(folder)!r}, which is a file")
        folder.mkdir(parents=True, exist_ok=True)

    results: list[JobResult | None] = [None] * len(canon)
    for i, (key, job) in enumerate(zip(keys, canon, strict=True)):
        record = None if folder is None else _read_record(folder / f"{key}.json", fn_name, key, job)
        if record is not None:
            results[i] = JobResult(key=key, job=job, status="done", result=record["result"], error=None,
                                   traceback=None, seconds=float(record.get("seconds", 0.0)), resumed=True)
    todo = [i for i, r in enumerate(results) if r is None]

    from tqdm.auto import tqdm

    bar = tqdm(total=len(canon), initial=len(canon) - len(todo), desc="sweep", unit="job",
               disable=not show_progress(progress), leave=False)  # the library's rule: CI is quiet
    failures = 0

    def done(j: int, record: dict) -> None:
        nonlocal failures
        i = todo[j]
        if record["status"] == "done" and folder is not None:
            _write_record(folder / f"{keys[i]}.json", fn_name, keys[i], canon[i], record)
        results[i] = JobResult(key=keys[i], job=canon[i], resumed=False, **record)
        if record["status"] != "done":
            failures += 1
            bar.set_postfix(failed=failures)
        bar.update(1)

    try:
        pending = [canon[i] for i in todo]
        if backend == "serial":
            for j, job in enumerate(pending):
                done(j, _run_job(fn, job))
        elif pending:
            starts = list(range(0, len(pending), batch))

            def batch_done(b: int, value: Any, error: BaseException | None) -> None:
                for k, j in enumerate(range(starts[b], min(starts[b] + batch, len(pending)))):
                    done(j, _ray_record(None if value is None else value[k], error, max_retries))

            ray_map(_run_batch, [(pending[i : i + batch],) for i in starts], batch_done,
                    address=address, workers=workers, max_retries=max_retries, shared=(fn,))
    finally:
        bar.close()
    missing = [keys[i] for i, r in enumerate(results) if r is None]
    if missing:  # cannot happen: every job is resumed, done or failed
        raise RuntimeError(f"the sweep lost the results of jobs {missing}")
    return list(results)  # type: ignore[arg-type]


# -- command lines -------------------------------------------------------------------------
def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--backend {serial,ray}``, ``--address`` and ``--workers`` to a benchmark's
    command line (read them back with :func:`sweep_options`)."""
    parser.add_argument("--backend", choices=BACKENDS, default="serial", help="where the jobs run")
    parser.add_argument("--address", default=None,
                        help="Ray cluster to join: 'auto' or ray://HOST:PORT (default: a local Ray)")
    parser.add_argument("--workers", type=int, default=None, help="jobs running at a time (Ray)")


def sweep_options(args: argparse.Namespace) -> dict[str, Any]:
    """``{"backend", "address", "workers"}`` from the arguments of :func:`add_sweep_arguments`."""
    return {"backend": args.backend, "address": args.address, "workers": args.workers}
