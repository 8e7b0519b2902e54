"""Argument checks shared by the public functions.

Every check raises ``ValueError`` or ``TypeError`` with a message that names the
argument, the form that was expected and what was given. This module imports nothing
from the rest of the package, so any module may use it.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

#: Tolerance on ``sum(row) == 1`` for probability rows.
PROB_ATOL = 1e-8


def describe(x: Any) -> str:
    """A short description of ``x`` for error messages."""
    if isinstance(x, np.ndarray):
        return f"array of shape {x.shape} and dtype {x.dtype}"
    if hasattr(x, "shape") and hasattr(x, "dtype"):
        return f"{type(x).__name__} of shape {x.shape} and dtype {x.dtype}"
    text = repr(x)
    return text if len(text) <= 60 else f"{type(x).__name__} {text[:57]}..."


def check_real(x: Any, *, name: str) -> None:
    """Refuse complex numbers (an array, a sparse matrix or a sequence holding them): a
    cast to float would drop their imaginary part with only a ``ComplexWarning``."""
    dtype = getattr(x, "dtype", None)
    if dtype is not None:
        try:
            complex_ = np.dtype(dtype).kind == "c"
        except TypeError:  # a dtype numpy does not know (a tensor library's): it says itself
            complex_ = "complex" in str(dtype)
    else:
        complex_ = isinstance(x, complex | np.complexfloating)
    if complex_:
        raise TypeError(f"{name} must hold real numbers, got complex values ({describe(x)})")


def as_float_array(x: Any, *, name: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``x`` as a finite float64 array, checked against ``shape`` when given. Complex
    values are refused (never cast to their real part)."""
    check_real(x, name=name)
    try:
        with warnings.catch_warnings():
            # Sequences of numpy complex scalars warn instead of failing: make it an error.
            warnings.simplefilter("error", np.exceptions.ComplexWarning)
            arr = np.asarray(x, dtype=np.float64)
    except np.exceptions.ComplexWarning:
        raise TypeError(f"{name} must hold real numbers, got complex values in {describe(x)}") from None
    except (TypeError, ValueError) as exc:
        if _holds_complex(x):
            raise TypeError(f"{name} must hold real numbers, got complex values in {describe(x)}") from None
        raise TypeError(f"{name} must be an array of numbers, got {describe(x)}") from exc
    if shape is not None and arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"{name} must be finite, got {arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}"
        )
    return arr


def _holds_complex(x: Any) -> bool:
    try:
        return np.asarray(x).dtype.kind == "c"
    except (TypeError, ValueError):
        return False


def check_probability_rows(rows: np.ndarray, *, name: str, what: str = "row") -> None:
    """Check that each row of ``rows: (n, k)`` is a probability vector."""
    if rows.size and rows.min() < 0:
        bad = np.argwhere(rows < 0)[0]
        raise ValueError(
            f"{name} must be non-negative, got {rows[tuple(bad)]} at {what} {int(bad[0])}"
        )
    sums = rows.sum(axis=1)
    off = np.flatnonzero(np.abs(sums - 1.0) > PROB_ATOL)
    if off.size:
        raise ValueError(
            f"each {what} of {name} must sum to 1, but {what} {int(off[0])} sums to "
            f"{sums[off[0]]:.12g}"
        )


def check_policy(policy: Any, n_states: int, n_actions: int, *, name: str = "policy") -> np.ndarray:
    """``policy`` as a row-stochastic ``(S, A)`` float64 array."""
    pi = as_float_array(policy, name=name, shape=(n_states, n_actions))
    check_probability_rows(pi, name=name, what="state")
    return pi


def check_reward(reward: Any, n_states: int, n_actions: int, *, name: str = "reward") -> np.ndarray:
    """``reward`` as a finite ``(S, A)`` float64 array."""
    return as_float_array(reward, name=name, shape=(n_states, n_actions))


def check_positive(value: Any, *, name: str) -> float:
    """``value`` as a finite float > 0."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a positive number, got {describe(value)}")
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def check_int(value: Any, *, name: str, minimum: int | None = None) -> int:
    """``value`` as an int, at least ``minimum`` when given."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name} must be an integer, got {describe(value)}")
    v = int(value)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {v}")
    return v


def check_choice(value: Any, choices: tuple[str, ...], *, name: str) -> str:
    """``value`` as one of ``choices`` (case-insensitive strings)."""
    if not isinstance(value, str) or value.lower() not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value.lower()


def check_gamma(gamma: Any, *, name: str = "gamma") -> float:
    """``gamma`` as a float discount in ``[0, 1)``."""
    if isinstance(gamma, bool) or not isinstance(gamma, int | float | np.integer | np.floating):
        raise TypeError(f"{name} must be a float in [0, 1), got {describe(gamma)}")
    g = float(gamma)
    if not 0.0 <= g < 1.0:
        raise ValueError(f"{name} must be in [0, 1), got {gamma!r}")
    return g


def check_rng(rng: Any, *, name: str = "rng") -> np.random.Generator:
    """``rng`` itself, after checking that it is a ``numpy.random.Generator``."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"{name} must be a numpy.random.Generator (np.random.default_rng(seed)), got {describe(rng)}"
        )
    return rng


def check_action(action: Any, *, name: str = "action") -> int:
    """``action`` as a Python int: integers only. Floats (``int(1.7)`` would run action
    1), booleans and anything else are refused."""
    if type(action) is int:
        return action
    if isinstance(action, bool | np.bool_) or not isinstance(action, int | np.integer):
        # 0-d integer arrays (what a policy's argmax or a sampler gives) are accepted.
        if isinstance(action, np.ndarray) and action.ndim == 0 and action.dtype.kind in "iu":
            return int(action)
        raise TypeError(f"{name} must be an integer of the Discrete action space, got {describe(action)}")
    return int(action)


def check_bool(value: Any, *, name: str) -> bool:
    """``value`` as a bool: ``True``/``False`` (or numpy's) only, never a truthy string."""
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be True or False, got {describe(value)}")
    return bool(value)


def as_bool_array(x: Any, *, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """``x`` as a bool array of ``shape``; floats and integers are refused (a cast would
    make 0.3 True)."""
    arr = np.asarray(x)
    if arr.dtype != np.bool_:
        raise TypeError(f"{name} must be a bool array, got {describe(arr)}")
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {arr.shape}")
    return arr


def as_count_array(x: Any, *, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """``x`` as a non-negative int64 array of ``shape``, converted only when no value
    changes (integer-valued floats pass, 0.7 is refused)."""
    check_real(x, name=name)
    arr = np.asarray(x)
    if arr.dtype.kind == "f":
        if arr.size and not (np.all(np.isfinite(arr)) and np.all(arr == np.round(arr))
                             and np.abs(arr).max() < 2.0**63):
            raise TypeError(f"{name} must hold integers, got non-integer values in {describe(arr)}")
    elif arr.dtype.kind not in "iu":
        raise TypeError(f"{name} must be an integer array, got {describe(arr)}")
    elif arr.dtype == np.uint64 and arr.size and arr.max() > np.iinfo(np.int64).max:
        raise ValueError(f"{name} must fit in int64, got the value {arr.max()}")
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {arr.shape}")
    arr = arr.astype(np.int64)
    if arr.size and arr.min() < 0:
        bad = np.argwhere(arr < 0)[0]
        where = tuple(int(i) for i in bad)
        raise ValueError(f"{name} must be non-negative, got {arr[where]} at {where}")
    return arr
