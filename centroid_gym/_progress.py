"""The one rule for progress bars: shown on a terminal, off in pipes and CI unless asked.

Every long job of the library (recording, Q-learning, PolicyWalk, MaxEnt IRL, SB3
training, the command line's runs) takes ``progress: bool | None = None``: ``True``
always shows a bar, ``False`` never does, ``None`` (the default) shows one when standard
error is a terminal and the ``CI`` environment variable is unset or empty. Bars go to
standard error, so standard output keeps only results. This module imports nothing from
the rest of the package.
"""

from __future__ import annotations

import os
import sys
from typing import Any

__all__ = ["progress_bar", "show_progress"]


def show_progress(progress: bool | None) -> bool:
    """Whether to show a bar: ``progress`` itself when it is a bool; for ``None``, whether
    standard error is a terminal and ``CI`` is not set.

    Raises:
        TypeError: if ``progress`` is neither a bool nor ``None``.
    """
    if progress is None:
        isatty = getattr(sys.stderr, "isatty", None)
        return bool(isatty is not None and isatty()) and not os.environ.get("CI")
    if isinstance(progress, bool):
        return progress
    raise TypeError(f"progress must be True, False or None (automatic), got {progress!r}")


def progress_bar(
    *, total: int | None, desc: str, progress: bool | None = None, unit: str = "it", leave: bool = False
) -> Any:
    """A ``tqdm`` bar on standard error, disabled unless :func:`show_progress` says so.

    Use as a context manager and call ``update(n)``; a disabled bar costs almost nothing.
    """
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        leave=leave,
        disable=not show_progress(progress),
        file=sys.stderr,
        dynamic_ncols=True,
    )
