"""Reward wrappers for Stable-Baselines3 ``VecEnv``\\ s: the centroid in one batched lookup.

:class:`~centroid_gym.CentroidReward` and :class:`~centroid_gym.LearnedCentroidReward`
wrap *one* Gymnasium environment. SB3 users usually hold a ``VecEnv`` already
(``make_vec_env(env_id, n_envs=8)``, which puts a ``Monitor`` inside every copy); the two
wrappers here wrap that ``VecEnv`` instead, as ``imitation``'s ``RewardVecEnvWrapper``
does, and replace the reward of all the environments at once:

* :class:`VecCentroidReward`: ``reward[s, a]`` for a tabular centroid, one numpy gather
  over the ``n_envs`` states and actions of the step;
* :class:`VecLearnedCentroidReward`: ``reward(obs, action)`` for a
  :class:`~centroid_gym.LearnedCentroid` (or any batched callable), one call of the
  network on the ``(n_envs, d)`` observations.

Both give, step for step, the rewards the per-environment wrappers give (the same
termination convention: the step that terminates earns the reward of its action, the
terminal state earns nothing) and keep the environment's reward in
``info["original_reward"]`` of each environment, and the centroid's episode return in
``info["centroid_episode"]`` (``{"r": return, "l": length}``) when an episode ends. The
``Monitor`` inside keeps logging the *true* return (``info["episode"]``), so SB3's
``evaluate_policy``, ``EvalCallback`` and the logger's ``ep_rew_mean`` report it::

    from stable_baselines3.common.env_util import make_vec_env
    venv = cg.VecCentroidReward(make_vec_env(lambda: target_env_factory(), n_envs=8), centroid)
    model = cg.train_sb3("ppo", venv, total_timesteps=50_000, seed=0)

Rewards come back as a float64 array (the exact table entries; SB3 stores them as
float32 in its buffers). This module imports Stable-Baselines3 (and so torch).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from centroid_gym._checks import as_float_array, describe
from centroid_gym.centroids import Centroid

__all__ = ["VecCentroidReward", "VecLearnedCentroidReward"]


def _check_venv(venv: Any, cls: str) -> None:
    if not isinstance(venv, VecEnv):
        raise TypeError(
            f"{cls} wraps a Stable-Baselines3 VecEnv (make_vec_env, DummyVecEnv, SubprocVecEnv); for one "
            f"gymnasium.Env use {cls.removeprefix('Vec')}; got {describe(venv)}"
        )
    if not isinstance(venv.action_space, spaces.Discrete):
        raise TypeError(f"{cls} needs a Discrete action space, got {venv.action_space!r}")


class _RewardVecEnv(VecEnvWrapper):
    """What both wrappers share: check and remember the actions, replace the rewards,
    keep both returns in the infos. Subclasses define ``_remember(obs)`` (the input of
    the next rewards) and ``_rewards(columns, dones, infos) -> (n_envs,)``."""

    def __init__(self, venv: VecEnv) -> None:
        VecEnvWrapper.__init__(self, venv)
        self._a0 = int(venv.action_space.start)
        self._n_actions = int(venv.action_space.n)
        self._columns: np.ndarray | None = None
        self._ready = False
        self._ep_return = np.zeros(self.num_envs)
        self._ep_length = np.zeros(self.num_envs, dtype=np.int64)

    @abstractmethod
    def _remember(self, obs: Any) -> None:
        """Keep what the next step's rewards need from the observations ``obs``."""

    @abstractmethod
    def _rewards(self, columns: np.ndarray, dones: np.ndarray, infos: list[dict]) -> np.ndarray:
        """The ``(n_envs,)`` rewards of the step just taken (action columns ``columns``)."""

    def reset(self) -> Any:
        """Reset every environment and remember the first observations."""
        obs = self.venv.reset()
        self._remember(obs)
        self._ready = True
        self._ep_return[:] = 0.0
        self._ep_length[:] = 0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Check the actions (integers of the action space), remember them, pass them on."""
        if not self._ready:
            raise RuntimeError(f"{type(self).__name__}.step() called before reset()")
        arr = np.asarray(actions)
        if arr.dtype.kind not in "iu" or arr.size != self.num_envs:
            raise TypeError(
                f"actions must be {self.num_envs} integers of the Discrete action space, "
                f"got {describe(actions)}"
            )
        columns = arr.reshape(self.num_envs) - self._a0 if self._a0 else arr.reshape(self.num_envs)
        # One comparison for both ends: a negative column is a huge unsigned one (and would wrap).
        if (columns.astype(np.uint64, copy=False) >= self._n_actions).any():
            raise ValueError(
                f"actions must lie in the Discrete action space [{self._a0}, {self._a0 + self._n_actions}), "
                f"got {arr.reshape(-1)}"
            )
        self._columns = columns
        self.venv.step_async(actions)

    def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict]]:
        """Step every environment: the centroid's rewards, the true ones in the infos."""
        if self._columns is None:
            raise RuntimeError("step_wait() called without step_async()")
        obs, original, dones, infos = self.venv.step_wait()
        columns, self._columns = self._columns, None
        rewards = self._rewards(columns, dones, infos)
        self._remember(obs)  # after an automatic reset: the first observation of the next episode
        self._ep_return += rewards
        self._ep_length += 1
        for info, r in zip(infos, original.tolist(), strict=True):
            info["original_reward"] = r
        if dones.any():
            for i in np.flatnonzero(dones).tolist():
                infos[i]["centroid_episode"] = {"r": float(self._ep_return[i]), "l": int(self._ep_length[i])}
            self._ep_return[dones] = 0.0
            self._ep_length[dones] = 0
        return obs, rewards, dones, infos


class VecCentroidReward(_RewardVecEnv):
    """Replace the reward of every environment of a ``VecEnv`` by ``reward[s, a]``, one
    batched lookup per step (the ``VecEnv`` sibling of :class:`~centroid_gym.CentroidReward`).

    ``s`` is the state of the observation the action was taken at (after an automatic
    reset, the new episode's first observation), ``a`` the action; the environment's
    reward goes to ``info["original_reward"]``, and when an episode ends
    ``info["centroid_episode"] = {"r": R, "l": n}`` holds the centroid's undiscounted
    return and length. Wrap the raw ``VecEnv`` (the one ``make_vec_env`` returns, with
    ``Monitor`` inside each environment, so the Monitor logs the true return), before
    any ``VecNormalize``.

    Args:
        venv: an SB3 ``VecEnv`` with ``Discrete`` observation and action spaces
            (observation ``o`` of ``Discrete(S, start=k)`` is state ``o - k``).
        reward: a :class:`~centroid_gym.Centroid` or an ``(S, A)`` array of finite rewards.

    Raises:
        TypeError: if ``venv`` is not a ``VecEnv`` or its spaces are not ``Discrete``;
            on actions that are not integers.
        ValueError: if the reward's shape is not ``(S, A)`` or it is not finite; on
            actions or observations outside their spaces.
    """

    def __init__(self, venv: VecEnv, reward: Centroid | np.ndarray) -> None:
        _check_venv(venv, "VecCentroidReward")
        if not isinstance(venv.observation_space, spaces.Discrete):
            raise TypeError(
                "VecCentroidReward needs a Discrete observation space (a tabular state); for other "
                f"observations use VecLearnedCentroidReward, got {venv.observation_space!r}"
            )
        table = reward.reward if isinstance(reward, Centroid) else reward
        table = as_float_array(table, name="reward").copy()
        S, A = int(venv.observation_space.n), int(venv.action_space.n)
        if table.shape != (S, A):
            raise ValueError(
                f"reward must have shape (n_states, n_actions) = ({S}, {A}) to match the VecEnv, "
                f"got shape {table.shape}"
            )
        table.setflags(write=False)
        self._table = table
        self._o0 = int(venv.observation_space.start)
        self._states = np.zeros(venv.num_envs, dtype=np.int64)
        super().__init__(venv)

    @property
    def reward_table(self) -> np.ndarray:
        """The ``(S, A)`` reward in use (read-only)."""
        return self._table

    def _remember(self, obs: Any) -> None:
        arr = np.asarray(obs)
        states = arr.reshape(self.num_envs) - self._o0 if self._o0 else arr.reshape(self.num_envs)
        if arr.dtype.kind not in "iu" or (states.astype(np.uint64, copy=False) >= self._table.shape[0]).any():
            raise ValueError(
                f"observations must be integers of Discrete({self._table.shape[0]}, start={self._o0}), "
                f"got {arr.reshape(-1)}"
            )
        self._states = states

    def _rewards(self, columns: np.ndarray, dones: np.ndarray, infos: list[dict]) -> np.ndarray:
        return self._table[self._states, columns]

    def __repr__(self) -> str:
        S, A = self._table.shape
        return f"<VecCentroidReward{S}x{A} of {self.num_envs} envs {self.venv!r}>"


class VecLearnedCentroidReward(_RewardVecEnv):
    """Replace the reward of every environment of a ``VecEnv`` by ``reward(obs, action)``,
    one batched call per step (the ``VecEnv`` sibling of
    :class:`~centroid_gym.LearnedCentroidReward`).

    ``obs`` are the ``(n_envs, d)`` observations the actions were taken at. As in the
    per-environment wrapper, ``termination_reward`` is added to the reward of a step that
    *terminates* (not of one the time limit truncates: SB3 marks those with
    ``info["TimeLimit.truncated"]``); the true reward and the centroid's episode return
    go to the infos as in :class:`VecCentroidReward`.

    Args:
        venv: an SB3 ``VecEnv`` with a ``Discrete`` action space and array observations.
        reward: a fitted :class:`~centroid_gym.LearnedCentroid`, or any batched callable
            ``reward(obs (n, d), action (n,)) -> (n,)`` (such as
            ``DiscretizeObservation.reward_fn(centroid)`` of ``centroid_envs``).
        termination_reward: added to every terminating step's reward (default 0; see
            :func:`~centroid_gym.termination_penalty`).

    Raises:
        TypeError: on a non-``VecEnv``, a non-``Discrete`` action space, a reward that is
            not callable, or a ``termination_reward`` that is not a number.
        ValueError: on a ``termination_reward`` that is not finite, or rewards of the wrong
            shape or not finite.
    """

    def __init__(self, venv: VecEnv, reward: Any, *, termination_reward: float = 0.0) -> None:
        from centroid_gym.learned import LearnedCentroid

        _check_venv(venv, "VecLearnedCentroidReward")
        fn = reward.reward if isinstance(reward, LearnedCentroid) else reward
        if not callable(fn):
            raise TypeError(
                f"reward must be a LearnedCentroid or a callable reward(obs, action), got {describe(reward)}"
            )
        if isinstance(termination_reward, bool) or not isinstance(termination_reward, int | float):
            raise TypeError(f"termination_reward must be a number, got {describe(termination_reward)}")
        if not math.isfinite(termination_reward):
            raise ValueError(f"termination_reward must be finite, got {termination_reward!r}")
        self._fn = fn
        self._end = float(termination_reward)
        self._obs: np.ndarray | None = None
        super().__init__(venv)

    def _remember(self, obs: Any) -> None:
        self._obs = np.asarray(obs, dtype=np.float64).reshape(self.num_envs, -1)

    def _rewards(self, columns: np.ndarray, dones: np.ndarray, infos: list[dict]) -> np.ndarray:
        r = np.asarray(self._fn(self._obs, columns), dtype=np.float64)
        if r.shape != (self.num_envs,) or not np.all(np.isfinite(r)):
            raise ValueError(
                f"reward(obs, action) must return {self.num_envs} finite numbers, got {describe(r)}"
            )
        if self._end:
            truncated = np.array([info.get("TimeLimit.truncated", False) for info in infos], dtype=bool)
            terminated = np.asarray(dones, dtype=bool) & ~truncated
            r = r + self._end * terminated
        return r
