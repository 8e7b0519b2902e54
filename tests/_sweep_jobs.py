"""Job functions for the sweep tests: top level of an importable module, so Ray workers
import them (the Ray tests put this folder on the workers' PYTHONPATH)."""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np


def _mark(job: dict) -> None:
    if "calls" in job:  # one file per call: counts calls across processes
        Path(job["calls"], f"{job['x']}-{uuid.uuid4().hex}").touch()


def square(job: dict) -> dict:
    """``{"y": x^2}``; with ``job["stop"]`` a folder holding a file ``stop``, job ``x == 3``
    raises KeyboardInterrupt (an interrupted driver)."""
    _mark(job)
    if "stop" in job and job["x"] == 3 and Path(job["stop"], "stop").exists():
        raise KeyboardInterrupt
    return {"x": job["x"], "y": job["x"] ** 2}


def estimate(job: dict) -> dict:
    """A centroid estimated from random demonstrations of seed ``job["seed"]``: floats
    that must come back bit for bit."""
    import centroid_gym as cg

    rng = np.random.default_rng(job["seed"])
    T = 50
    demos = cg.Demonstrations(states=rng.integers(0, 5, T), actions=rng.integers(0, 3, T),
                              episode_starts=[0, 20, T], n_states=5, n_actions=3)
    c = cg.estimate_centroid(demos, model=job["model"], pi_min=0.01)
    return {"reward": c.reward.tolist(), "mean": float(c.reward.mean() / 3.0)}


def fail(job: dict) -> dict:
    raise ValueError(f"boom {job['x']}")


def die_once(job: dict) -> dict:
    """Kills its own worker process on its first attempt, succeeds on the next."""
    _mark(job)
    marker = Path(job["dir"], f"died-{job['x']}")
    if not marker.exists():
        marker.touch()
        os._exit(1)
    return {"x": job["x"]}


def always_die(job: dict) -> dict:
    _mark(job)
    os._exit(1)


def nap(job: dict) -> dict:
    """Sleeps ``job["s"]`` seconds; returns when it ran (wall clock, comparable across processes)."""
    import time

    start = time.time()
    time.sleep(job["s"])
    return {"start": start, "end": time.time()}


def mutate(job: dict) -> dict:
    """Changes the job it is given (a function's own business; the record must not see it)."""
    x = job.pop("x")
    job["seen"] = True
    return {"y": x + 1}


def not_a_number(job: dict) -> dict:
    """A result that standard JSON cannot hold."""
    return {"loss": float("nan"), "x": job["x"]}
