"""Small helpers shared by the benchmarks: timing, peak memory, result files.

Only the standard library at import time (matplotlib and the library's file writer are
imported when a file is saved), so a benchmark can also run this module under another
interpreter.

    seconds, result = median_time(lambda: solve(mdp), repeats=5)
    episodes = step_loop(env, actions)  # the raw stepping a wrapper's overhead is timed on
    run = run_child([sys.executable, __file__, "--child", "big"], timeout=600)
    run.peak_rss_bytes, run.seconds, run.stdout
    write_markdown(RESULTS_DIR / "x.md", "Title", headers, rows, notes=["..."])
    save_figure(fig, RESULTS_DIR / "x.png")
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

T = TypeVar("T")

#: Where every benchmark writes its tables and figures.
RESULTS_DIR = Path(__file__).resolve().parent / "results"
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
        return ChildRun(code, out.read(), err.read(), seconds, int(usage.ru_maxrss) * 1024)


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` whole: a temporary file beside it, then ``os.replace``."""
    from centroid_gym._io import atomic_open  # not at import time: children run elsewhere

    with atomic_open(path, "w") as fh:
        fh.write(text)


def format_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A markdown table (also readable as plain text on a terminal)."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]

    def line(row: Sequence[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(cells[0]), rule, *(line(r) for r in cells[1:])])


def write_markdown(path: Path, sections: Sequence[tuple[str, str]], *, title: str) -> str:
    """Write a markdown file of ``title`` and ``(heading, body)`` sections; return its text."""
    parts = [f"# {title}", ""]
    for heading, body in sections:
        parts += [f"## {heading}", "", body.rstrip(), ""]
    text = "\n".join(parts)
    write_text(path, text)
    return text


def save_figure(fig: Any, path: Path) -> None:
    """Save a matplotlib figure as PNG, whole (temporary file, then ``os.replace``)."""
    from centroid_gym._io import atomic_open

    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=120, bbox_inches="tight")


def fmt_seconds(seconds: float | None) -> str:
    """``1.23 s`` / ``45.6 ms`` / ``-`` for a missing figure."""
    if seconds is None:
        return "-"
    return f"{seconds * 1e3:.1f} ms" if seconds < 1 else f"{seconds:.2f} s"


def fmt_bytes(n: int | None) -> str:
    """``1.23 GiB`` / ``456 MiB``."""
    if n is None:
        return "-"
    return f"{n / 2**30:.2f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"
