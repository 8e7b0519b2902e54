"""What the environments of the suite share: argument checks, and the lookups of
``set_state`` and of the tabular model along a wrapper chain."""

from __future__ import annotations

from typing import Any

import numpy as np

from centroid_gym import TabularMDP, TabularModel
from centroid_gym._checks import check_real, describe


def check_slip(slip: Any, *, name: str = "slip") -> float:
    """``slip`` as a float in ``[0, 1]``."""
    if isinstance(slip, bool) or not isinstance(slip, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a number in [0, 1], got {describe(slip)}")
    value = float(slip)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {slip!r}")
    return value


def check_distribution(dist: Any, n_states: int, *, name: str) -> np.ndarray:
    """An ``(S,)`` start distribution given as a state index or a probability vector."""
    if isinstance(dist, int | np.integer) and not isinstance(dist, bool):
        if not 0 <= int(dist) < n_states:
            raise ValueError(f"{name} must be a state in [0, {n_states}), got {int(dist)}")
        out = np.zeros(n_states)
        out[int(dist)] = 1.0
        return out
    check_real(dist, name=name)
    try:
        arr = np.asarray(dist, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"{name} must be a state index or an ({n_states},) distribution, got {describe(dist)}"
        ) from exc
    if arr.shape != (n_states,):
        raise ValueError(
            f"{name} must be a state index or an ({n_states},) distribution, got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)) or arr.min() < 0 or abs(arr.sum() - 1.0) > 1e-8:
        raise ValueError(
            f"{name} must be a probability vector (finite, non-negative, summing to 1), got min "
            f"{arr.min():.6g} and sum {arr.sum():.12g}"
        )
    return arr / arr.sum()


def find_state_setter(env: Any) -> Any:
    """The ``set_state(state)`` method found along the wrapper chain of ``env``, or ``None``."""
    current = env
    while current is not None:
        if callable(getattr(type(current), "set_state", None)):
            return current.set_state
        inner = getattr(current, "env", None)
        current = inner if inner is not current else None
    return None


def find_model(env: Any, gamma: float) -> TabularModel:
    """The tabular model of ``env`` (its ``tabular_model()`` along the wrapper chain, or its
    toy-text ``P`` table)."""
    return TabularMDP.from_env(env, gamma=gamma)
