"""A Gymnasium wrapper that replaces the environment's reward by a tabular reward.

:class:`CentroidReward` hands a recovered reward (a :class:`~centroid_gym.Centroid` or
any ``(S, A)`` array) to an agent that learns in an environment, typically the changed
environment ``M'`` of a transfer. The environment's own reward stays visible in
``info["original_reward"]``; place Stable-Baselines3's ``Monitor`` (or any evaluation
wrapper) *inside* this one to log the true return. At the end of each episode the
centroid's return is in ``info["centroid_episode"]`` (``{"r": return, "l": length}``,
Monitor's keys), so both returns are at hand. The wrapper pickles (plain :mod:`pickle`)
when its environment and ``state_fn`` do, and ``env.spec.to_json()`` works with the
default mapper (the reward is recorded as nested lists).
"""

from __future__ import annotations

import operator
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from centroid_gym._checks import as_float_array, describe
from centroid_gym.centroids import Centroid
from centroid_gym.states import StateFn, state_mapper

__all__ = ["CentroidReward"]


class CentroidReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Replace the reward of each step by ``reward[s, a]``.

    ``s`` is the state in which action ``a`` was taken: the state of the observation
    returned by the previous ``reset`` or ``step``. The reward of the step that
    terminates is the reward of the last action; the terminal state reached takes no
    action and earns nothing, exactly the termination convention of
    :mod:`centroid_gym.mdp` under which the planners value the same reward. The
    environment's reward is kept in ``info["original_reward"]`` (the info dict of the
    inner environment, updated in place). When a step terminates or truncates the
    episode, ``info["centroid_episode"] = {"r": R, "l": n}`` holds the undiscounted sum
    ``R`` of the rewards this wrapper returned since the last reset and the number ``n``
    of steps (the keys of SB3's ``Monitor``, which reports the *original* return in
    ``info["episode"]`` when it sits inside).

    Args:
        env: an environment with a ``Discrete`` action space.
        reward: a :class:`~centroid_gym.Centroid` or an ``(S, A)`` array of finite
            rewards, ``S`` the number of states of ``env`` (see ``state_fn``) and ``A``
            its number of actions (action ``a`` of ``Discrete(A, start=k)`` is column
            ``a - k``).
        state_fn: optional ``state_fn(env, obs) -> int`` for observation spaces that are
            not ``Discrete`` (see :func:`centroid_gym.state_mapper`).

    Raises:
        TypeError: if the action space is not ``Discrete`` or the reward is not an array.
        ValueError: if the reward's shape does not match ``(S, A)`` of the environment,
            or holds NaN or infinite values.
    """

    def __init__(
        self, env: gym.Env, reward: Centroid | np.ndarray, *, state_fn: StateFn | None = None
    ) -> None:
        gym.Wrapper.__init__(self, env)
        if not isinstance(env.action_space, spaces.Discrete):
            raise TypeError(
                f"CentroidReward needs a Discrete action space, got {env.action_space!r}"
            )
        table = reward.reward if isinstance(reward, Centroid) else reward
        # A copy: the table is made read-only below, and the caller's array must stay as it was.
        table = as_float_array(table, name="reward").copy()
        to_state, n_states = state_mapper(env, state_fn)
        n_actions = int(env.action_space.n)
        if table.shape != (n_states, n_actions):
            raise ValueError(
                f"reward must have shape (n_states, n_actions) = ({n_states}, {n_actions}) to match "
                f"the environment, got shape {table.shape}"
            )
        self._table = table
        self._table.setflags(write=False)
        self._to_state = to_state
        self._state: int | None = None
        # Everything step() reads, unpacked there in one go: attribute lookups are most of
        # the wrapper's cost per step. The rows are nested Python lists (indexing them is
        # several times faster than a numpy scalar lookup); for Discrete observations
        # without a state_fn the state is computed inline in step() from the space's start
        # (the same rule as state_mapper's), saving a function call on every step.
        obs_start = int(env.observation_space.start) if state_fn is None else None
        self._consts = (table.tolist(), int(env.action_space.start), n_actions, obs_start, n_states)
        # The spec records the table as nested lists (the same ones), so env.spec.to_json()
        # and gym.make(env.spec) work; arrays and Centroids are not JSON.
        gym.utils.RecordConstructorArgs.__init__(self, reward=self._consts[0], state_fn=state_fn)
        self._episode = [0.0, 0]  # the centroid return and length of the running episode

    @property
    def reward_table(self) -> np.ndarray:
        """The ``(S, A)`` reward in use (read-only)."""
        return self._table

    @property
    def state(self) -> int | None:
        """The state of the last observation (``None`` before the first reset)."""
        return self._state

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        """Reset the environment and remember the state of the first observation."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._state = self._to_state(obs)
        self._episode = [0.0, 0]
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step, and return ``reward[s, action]`` for the state ``s`` the action was taken in.

        Raises:
            RuntimeError: before the first ``reset``.
            TypeError, ValueError: on an action that is not an integer of the ``Discrete``
                action space (checked before the environment steps).
        """
        s = self._state
        if s is None:
            raise RuntimeError("CentroidReward.step() called before reset()")
        rows, a0, n_actions, o0, n_states = self._consts
        a = (action if type(action) is int else _index(action, "action")) - a0
        if not 0 <= a < n_actions:  # a negative index would silently wrap
            raise ValueError(
                f"action must lie in the Discrete action space [{a0}, {a0 + n_actions}), got {action!r}"
            )
        obs, original, terminated, truncated, info = self.env.step(action)
        info["original_reward"] = original
        if o0 is None:
            self._state = self._to_state(obs)
        else:
            nxt = (obs if type(obs) is int else _index(obs, "observation")) - o0
            if not 0 <= nxt < n_states:
                self._to_state(obs)  # raises the mapper's error naming the observation
            self._state = nxt
        r = rows[s][a]
        episode = self._episode
        episode[0] += r
        episode[1] += 1
        if terminated or truncated:
            info["centroid_episode"] = {"r": episode[0], "l": episode[1]}
        return obs, r, terminated, truncated, info

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Unpickle; the table stays read-only (numpy unpickles arrays writable)."""
        self.__dict__.update(state)
        self._table.setflags(write=False)

    def __repr__(self) -> str:
        S, A = self._table.shape
        return f"<CentroidReward{S}x{A}{self.env}>"


def _index(x: Any, name: str) -> int:
    """``x`` as an int, refusing floats, booleans and other non-integers (``int(1.7)``
    would be 1, ``True`` action 1)."""
    if isinstance(x, bool):
        raise TypeError(f"{name} must be an integer of the Discrete space, got {describe(x)}")
    try:
        return operator.index(x)
    except TypeError:
        raise TypeError(f"{name} must be an integer of the Discrete space, got {describe(x)}") from None
