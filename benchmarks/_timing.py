"""Small helpers shared by the benchmarks: timing and peak memory (the result files are
:mod:`_results`, whose writers are re-exported here for the scripts that import them
from this module).

Only the standard library at import time, so a benchmark can also run this module under
another interpreter.

    seconds, result = median_time(lambda: solve(mdp), repeats=5)
    episodes = step_loop(env, actions)  # the raw stepping a wrapper's overhead is timed on
    run = run_child([sys.executable, __file__, "--child", "big"], timeout=600)
    run.peak_rss_bytes, run.cpu_seconds, run.seconds, run.stdout
"""

from __future__ import annotations

import os
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from _results import (  # noqa: F401  (re-exported: the writers live in _results)
    RESULTS_DIR,
    fmt_bytes,
    fmt_seconds,
    format_table,
    save_figure,
    write_markdown,
    write_text,
)

T = TypeVar("T")
#: Scratch space of the benchmarks (git-ignored): data handed to child processes, venvs.
CACHE_DIR = Path(__file__).resolve().parent / ".cache"


def median_time(fn: Callable[[], T], *, repeats: int = 5) -> tuple[float, T]:
    """Run ``fn`` ``repeats`` times back to back; return the median wall time in seconds
    and the last result. The median resists the noise of a shared machine."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def step_loop(env: Any, actions: Sequence[int]) -> int:
    """Step a Gymnasium ``env`` through ``actions`` from ``reset(seed=0)``, resetting
    whenever an episode ends; return the number of episodes ended."""
    env.reset(seed=0)
    episodes = 0
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
            episodes += 1
    return episodes


@dataclass(frozen=True)
class ChildRun:
    """What one child process did."""

    returncode: int | None
    """Exit code, or ``None`` when it was killed at the timeout."""
    stdout: str
    """Everything it printed."""
    stderr: str
    """Everything it printed to stderr."""
    seconds: float
    """Wall time from start to exit."""
    peak_rss_bytes: int
    """Peak resident memory of that process alone (``ru_maxrss`` from ``wait4``): it
    counts allocations made by C and Fortran code too, which ``tracemalloc`` misses."""
    cpu_seconds: float = 0.0
    """User plus system CPU time of that process (``wait4``): less moved by other work on a
    shared machine than the wall time."""

    @property
    def timed_out(self) -> bool:
        """Whether the child was killed at the timeout."""
        return self.returncode is None


def run_child(
    argv: Sequence[str], *, timeout: float | None = None, env: dict[str, str] | None = None
) -> ChildRun:
    """Run ``argv`` in a child process and measure its time and peak memory.

    Peak memory is that child's own ``ru_maxrss`` (``os.wait4``), not the maximum over
    every child this process ever waited for, so several children can be measured
    one after another. A child still running after ``timeout`` seconds is killed.
    """
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        start = time.perf_counter()
        proc = subprocess.Popen(list(argv), stdout=out, stderr=err, env=env)
        deadline = None if timeout is None else start + timeout
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if deadline is not None and time.perf_counter() > deadline:
                proc.kill()
                pid, status, usage = os.wait4(proc.pid, 0)
                status = None
                break
            time.sleep(0.02)
        seconds = time.perf_counter() - start
        code = None if status is None else os.waitstatus_to_exitcode(status)
        proc.returncode = -9 if code is None else code  # reaped above: Popen must not wait again
        out.seek(0)
        err.seek(0)
        # Linux reports ru_maxrss in KiB.
        return ChildRun(code, out.read(), err.read(), seconds, int(usage.ru_maxrss) * 1024,
                        usage.ru_utime + usage.ru_stime)
