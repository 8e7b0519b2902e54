"""Wrappers that turn a tabular source environment into its target ``M'``:
:class:`DynamicsShift` (permuted actions, slip noise, new start distribution) and
:class:`CostConstraint` (a cost array and budget, reported in ``info["cost"]``).

Both change ``step()`` and ``tabular_model()`` together, so a planner on the model and an
agent on the steps see the same ``M'``.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import scipy.sparse as sp

from centroid_envs._common import check_distribution, check_slip, find_model, find_state_setter
from centroid_gym import TabularMDP, TabularModel
from centroid_gym._checks import as_float_array, check_action, describe

__all__ = ["CostConstraint", "DynamicsShift"]


def _discrete_n(space: gym.Space, *, name: str) -> int:
    if not isinstance(space, gym.spaces.Discrete) or int(space.start) != 0:
        raise TypeError(f"env's {name} must be Discrete(n) starting at 0, got {space}")
    return int(space.n)


def _set_state_below(env: gym.Env, state: int) -> None:
    setter = find_state_setter(env)
    if setter is None:
        raise TypeError(f"{type(env.unwrapped).__name__} has no set_state(state)")
    setter(state)


def _check_permutation(perm: Any, n_actions: int) -> np.ndarray:
    if perm is None:
        return np.arange(n_actions, dtype=np.int64)
    arr = np.asarray(perm)
    if (
        arr.shape != (n_actions,)
        or not np.issubdtype(arr.dtype, np.integer)
        or not np.array_equal(np.sort(arr), np.arange(n_actions))
    ):
        raise ValueError(
            f"action_permutation must be a permutation of 0..{n_actions - 1} (shape ({n_actions},), "
            f"each action once), got {arr.tolist() if arr.size <= 20 else describe(arr)}"
        )
    return arr.astype(np.int64)


class DynamicsShift(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """The same environment with shifted dynamics: the target ``M'`` of a transfer.

    Taking action ``a`` runs ``action_permutation[a]`` in the environment below, except
    that with probability ``slip`` a uniformly random action is run instead; resets
    start from ``initial`` when given. The model changes accordingly:
    ``P'(.|s, a) = (1 - slip) P(.|s, perm[a]) + slip * mean_a' P(.|s, a')``, and the
    reward and cost arrays the same way (they are expectations over the action run).
    The paper's reversed gridworld is ``action_permutation=[1, 0, 3, 2, 4]``.

    Args:
        env: an environment with ``Discrete`` observations (the state index) and actions,
            and a tabular model (``tabular_model()`` or a toy-text ``P`` table).
        action_permutation: ``(A,)`` permutation of the actions. Default: identity.
        slip: probability in ``[0, 1]`` of running a uniformly random action.
        initial: new start distribution, a state index or ``(S,)``; the environment below
            must offer ``set_state(state)`` (every environment of this suite does), and no
            start may be terminal.
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        action_permutation: Any = None,
        slip: float = 0.0,
        initial: Any = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, action_permutation=action_permutation, slip=slip, initial=initial
        )
        gym.Wrapper.__init__(self, env)
        S = _discrete_n(env.observation_space, name="observation_space")
        A = _discrete_n(env.action_space, name="action_space")
        self.action_permutation = _check_permutation(action_permutation, A)
        """``(A,)`` int64: the action run below for each action taken."""
        self.action_permutation.setflags(write=False)
        self.slip = check_slip(slip)
        base = find_model(env, 0.5)  # the discount is replaced in tabular_model()
        if (base.mdp.n_states, base.mdp.n_actions) != (S, A):
            raise ValueError(
                f"env's tabular model has {base.mdp.n_states} states and {base.mdp.n_actions} actions but "
                f"its spaces have {S} and {A}"
            )
        self._state_setter = None
        if initial is not None:
            dist = check_distribution(initial, S, name="initial")
            bad = np.flatnonzero((dist > 0) & base.mdp.terminal)
            if bad.size:
                raise ValueError(
                    f"initial puts mass on terminal state {int(bad[0])}; starts must be live states"
                )
            self._state_setter = find_state_setter(env)
            if self._state_setter is None:
                raise TypeError(
                    f"initial= needs an environment with set_state(state); {type(env.unwrapped).__name__} "
                    "has none"
                )
        else:
            dist = base.mdp.initial
        self.initial = None if initial is None else dist
        """``(S,)`` start distribution of the shifted environment, or ``None`` (unchanged)."""
        self._model = self._shift(base, dist)
        self._rng: np.random.Generator | None = None

    def _shift(self, base: TabularModel, initial: np.ndarray) -> TabularModel:
        S, A = base.mdp.n_states, base.mdp.n_actions
        perm_rows = (np.arange(S)[:, None] * A + self.action_permutation[None, :]).ravel()
        P = base.mdp.sparse_transitions()[perm_rows]
        reward, cost = base.reward[:, self.action_permutation], base.cost[:, self.action_permutation]
        if self.slip > 0.0:
            # Row s*A + a of `mean` averages the rows s*A + a' of P over a'.
            rows = np.repeat(np.arange(S * A), A)
            cols = (np.repeat(np.arange(S), A * A) * A) + np.tile(np.arange(A), S * A)
            mean = sp.csr_array((np.full(S * A * A, 1.0 / A), (rows, cols)), shape=(S * A, S * A))
            P = (1.0 - self.slip) * P + self.slip * (mean @ base.mdp.sparse_transitions())
            reward = (1.0 - self.slip) * reward + self.slip * base.reward.mean(axis=1, keepdims=True)
            cost = (1.0 - self.slip) * cost + self.slip * base.cost.mean(axis=1, keepdims=True)
        mdp = TabularMDP(sp.csr_array(P), initial, base.mdp.gamma, terminal=base.mdp.terminal)
        return TabularModel(mdp, np.ascontiguousarray(reward), np.ascontiguousarray(cost))

    def tabular_model(self, *, gamma: float = 0.99) -> TabularModel:
        """The shifted model ``M'`` (transitions, reward ``(S, A)``, cost ``(S, A)``)."""
        mdp, reward, cost = self._model
        return TabularModel(mdp.with_gamma(gamma), reward.copy(), cost.copy())

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        """Reset below; with ``initial`` set, move to a start drawn from it. The info is
        then empty: the info of the reset below describes the state it started in."""
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            # A stream of its own, so the slips are not the draws of the env below.
            self._rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0x5EED,)))
        elif self._rng is None:
            self._rng = np.random.default_rng(int(self.env.np_random.integers(2**63)))
        if self.initial is not None:
            obs = int(self._rng.choice(self.initial.size, p=self.initial))
            assert self._state_setter is not None  # found in __init__ whenever initial is set
            self._state_setter(obs)
            info = {}
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Run the permuted action, or with probability ``slip`` a uniform one."""
        a = check_action(action)  # int(1.7) would run action 1
        if not 0 <= a < self.action_permutation.size:
            raise ValueError(f"action must be in [0, {self.action_permutation.size}), got {action!r}")
        run = int(self.action_permutation[a])
        if self.slip > 0.0:
            if self._rng is None:
                raise gym.error.ResetNeeded("call reset() before step()")
            if self._rng.random() < self.slip:
                run = int(self._rng.integers(self.action_permutation.size))
        return self.env.step(run)

    def set_state(self, state: int) -> None:
        """Put the environment below in ``state``."""
        _set_state_below(self.env, state)


class CostConstraint(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Adds a cost ``c[s, a]`` to every step as ``info["cost"]`` (the convention of
    safe-RL libraries) and carries the array and the budget ``k`` for the planners: the
    feasible policies are those with ``V^pi(mu0; c) <= k`` (the paper's ``Pi_{c,k}``).

    Forbidden states (hard constraints) are ``c = 1`` on their rows and ``budget=0``.
    The cost replaces any cost of the environment below, in ``info`` and in the model.

    Args:
        env: an environment with ``Discrete`` observations (the state index) and actions,
            and a tabular model.
        cost: ``(S, A)`` non-negative cost, or ``(S,)`` for a cost on states (every action).
        budget: ``k >= 0``, the bound on the expected discounted cost.
    """

    def __init__(self, env: gym.Env, cost: Any, *, budget: float) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, cost=cost, budget=budget)
        gym.Wrapper.__init__(self, env)
        S = _discrete_n(env.observation_space, name="observation_space")
        A = _discrete_n(env.action_space, name="action_space")
        find_model(env, 0.5)  # fail now, not at planning time, if there is no model
        c = as_float_array(cost, name="cost")
        if c.shape == (S,):
            c = np.repeat(c[:, None], A, axis=1)
        if c.shape != (S, A):
            raise ValueError(
                f"cost must have shape (S, A) = ({S}, {A}) or (S,) = ({S},), got shape {c.shape}"
            )
        if c.min() < 0:
            s, a = np.argwhere(c < 0)[0]
            raise ValueError(f"cost must be non-negative, got {c[s, a]} at (s, a) = ({s}, {a})")
        c = c.copy()
        c.setflags(write=False)
        self._cost = c
        if isinstance(budget, bool) or not isinstance(budget, int | float | np.integer | np.floating):
            raise TypeError(f"budget must be a number >= 0, got {describe(budget)}")
        if not np.isfinite(budget) or budget < 0:
            raise ValueError(f"budget must be a finite number >= 0, got {budget!r}")
        self._budget = float(budget)
        self._cost_list = c.tolist()
        self._state: int | None = None

    @property
    def cost(self) -> np.ndarray:
        """``(S, A)`` cost array (read-only)."""
        return self._cost

    @property
    def budget(self) -> float:
        """The budget ``k``."""
        return self._budget

    def tabular_model(self, *, gamma: float = 0.99) -> TabularModel:
        """The model below with this cost."""
        mdp, reward, _ = find_model(self.env, gamma)
        return TabularModel(mdp, reward, self._cost.copy())

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        """Reset below and remember the state."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._state = int(obs)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step below; ``info["cost"] = cost[s, action]`` for the state ``s`` acted in."""
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = check_action(action)  # int(2.9) would charge action 2
        if not 0 <= a < self._cost.shape[1]:
            raise ValueError(f"action must be in [0, {self._cost.shape[1]}), got {action!r}")
        c = self._cost_list[self._state][a]
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._state = int(obs)
        info = dict(info)
        info["cost"] = c
        return obs, reward, terminated, truncated, info

    def set_state(self, state: int) -> None:
        """Put the environment below in ``state``."""
        _set_state_below(self.env, state)
        self._state = int(state)
