"""Observations to state indices.

The paper's estimators count visits of states ``s in {0, ..., S-1}``. A Gymnasium
environment with a ``Discrete(n, start=k)`` observation space already observes one:
state ``obs - k``. Anything else (MiniGrid's dictionaries, images, coordinates) needs a
``state_fn(env, obs) -> int`` from the user. :func:`state_mapper` turns either into one
checked function, shared by the recorder and the reward wrapper, so both index states
the same way. The mappers are small classes, not closures, so the wrappers holding them
pickle with plain :mod:`pickle` (a ``state_fn`` must then be picklable too: a
module-level function is, a ``lambda`` is not).
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

from centroid_gym._checks import check_int, describe
from centroid_gym.mdp import TabularMDP

__all__ = ["StateFn", "StateMap", "state_mapper"]

#: ``state_fn(env, obs) -> int``: the state index of an observation of ``env``.
StateFn = Callable[[Any, Any], int]


class StateMap(NamedTuple):
    """What :func:`state_mapper` returns (it unpacks as ``to_state, S = state_mapper(env)``)."""

    to_state: Callable[[Any], int]
    """``to_state(obs) -> int`` in ``[0, n_states)``, checked."""
    n_states: int
    """The number of states ``S``."""


def state_mapper(
    env: Any, state_fn: StateFn | None = None, *, n_states: int | None = None
) -> StateMap:
    """A checked map from ``env``'s observations to state indices, and the number of states.

    Without ``state_fn`` the observation space must be ``gymnasium.spaces.Discrete``;
    observation ``obs`` is state ``obs - space.start`` and ``S = space.n``.

    With ``state_fn``, each observation is state ``state_fn(env, obs)``. The number of
    states is ``n_states`` when given, else the size of the environment's tabular
    model (:meth:`TabularMDP.from_env <centroid_gym.TabularMDP.from_env>`: a
    ``tabular_model`` method along the wrapper chain, or a toy-text ``P`` table).

    Args:
        env: a Gymnasium environment (wrapped or not).
        state_fn: optional ``state_fn(env, obs) -> int``.
        n_states: the number of states ``S``; checked against the space when
            ``state_fn`` is not given.

    Returns:
        :class:`StateMap` ``(to_state, n_states)`` where ``to_state(obs)`` returns an ``int``
        in ``[0, n_states)``.
        ``to_state`` raises ``ValueError`` naming ``state_fn`` (or the observation) when
        a state falls outside that range, and ``TypeError`` when it is not an integer.

    Raises:
        TypeError: if the observation space is not ``Discrete`` and no ``state_fn`` is
            given, if ``state_fn`` is not callable, or if ``S`` cannot be found.
        ValueError: if ``n_states`` is < 1 or disagrees with a ``Discrete`` space.
    """
    if n_states is not None:
        n_states = check_int(n_states, name="n_states", minimum=1)
    if state_fn is None:
        space = getattr(env, "observation_space", None)
        if not isinstance(space, spaces.Discrete):
            raise TypeError(
                "state_fn is required when the observation space is not gymnasium.spaces.Discrete: "
                f"pass state_fn(env, obs) -> int; the observation space is {space!r}"
            )
        n, start = int(space.n), int(space.start)
        if n_states is not None and n_states != n:
            raise ValueError(f"n_states must equal the Discrete space's n = {n}, got {n_states}")
        return StateMap(_discrete_mapper(n, start), n)
    if not callable(state_fn):
        raise TypeError(f"state_fn must be callable as state_fn(env, obs) -> int, got {describe(state_fn)}")
    if n_states is None:
        try:
            n_states = TabularMDP.from_env(env).mdp.n_states
        except TypeError as exc:
            raise TypeError(
                "n_states is required with a state_fn when the environment has no tabular model "
                f"(no tabular_model() method and no toy-text P table): {exc}"
            ) from exc
    return StateMap(_custom_mapper(env, state_fn, n_states), n_states)


class _DiscreteMapper:
    """``obs - start`` checked to lie in ``[0, n)``: a class, not a closure, so the
    wrappers that hold one pickle with plain :mod:`pickle`."""

    __slots__ = ("n", "start")

    def __init__(self, n: int, start: int) -> None:
        self.n, self.start = n, start

    def __getstate__(self) -> tuple[int, int]:
        return self.n, self.start

    def __setstate__(self, state: tuple[int, int]) -> None:
        self.n, self.start = state

    def __call__(self, obs: Any) -> int:
        try:
            s = operator.index(obs) - self.start
        except TypeError:
            msg = f"observation must be an integer of the Discrete space, got {describe(obs)}"
            raise TypeError(msg) from None
        if not 0 <= s < self.n:
            lo, hi = self.start, self.start + self.n
            raise ValueError(f"observation must lie in the Discrete space [{lo}, {hi}), got {obs!r}")
        return s


class _CustomMapper:
    """``state_fn(env, obs)`` checked to be an integer in ``[0, n)``. It pickles when
    ``state_fn`` does (a module-level function does; a lambda does not)."""

    __slots__ = ("env", "n", "state_fn")

    def __init__(self, env: Any, state_fn: StateFn, n: int) -> None:
        self.env, self.state_fn, self.n = env, state_fn, n

    def __getstate__(self) -> tuple[Any, StateFn, int]:
        return self.env, self.state_fn, self.n

    def __setstate__(self, state: tuple[Any, StateFn, int]) -> None:
        self.env, self.state_fn, self.n = state

    def __call__(self, obs: Any) -> int:
        s = self.state_fn(self.env, obs)
        if isinstance(s, bool) or not isinstance(s, int | np.integer):
            if isinstance(s, np.ndarray) and s.shape == () and np.issubdtype(s.dtype, np.integer):
                s = s.item()
            else:
                raise TypeError(f"state_fn must return an integer state, got {describe(s)}")
        s = int(s)
        if not 0 <= s < self.n:
            raise ValueError(f"state_fn returned state {s}, outside [0, {self.n}) (n_states = {self.n})")
        return s


def _discrete_mapper(n: int, start: int) -> Callable[[Any], int]:
    return _DiscreteMapper(n, start)


def _custom_mapper(env: Any, state_fn: StateFn, n: int) -> Callable[[Any], int]:
    return _CustomMapper(env, state_fn, n)
