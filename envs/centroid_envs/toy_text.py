"""Gymnasium's toy-text environments (FrozenLake, CliffWalking, Taxi) with a
``tabular_model()`` read from their ``P`` tables, for the registered source/target pairs."""

from __future__ import annotations

from typing import Any

from gymnasium.envs.toy_text.cliffwalking import CliffWalkingEnv
from gymnasium.envs.toy_text.frozen_lake import FrozenLakeEnv
from gymnasium.envs.toy_text.taxi import TaxiEnv

from centroid_gym import TabularMDP, TabularModel
from centroid_gym._checks import check_int
from centroid_gym.registration import FROZEN_LAKE_SHIFTED_MAP

__all__ = [
    "FROZEN_LAKE_SHIFTED_MAP",
    "CliffWalkingTabularEnv",
    "FrozenLakeTabularEnv",
    "TaxiTabularEnv",
]


class _TableView:
    """Only the toy-text table of an environment, so that ``TabularMDP.from_env`` reads
    the ``P`` table instead of calling ``tabular_model()`` again."""

    def __init__(self, env: Any) -> None:
        self.P = env.P
        self.initial_state_distrib = env.initial_state_distrib


class _TableModelMixin:
    """``tabular_model()`` and ``set_state()`` for a toy-text environment."""

    P: dict
    s: int
    lastaction: Any

    def tabular_model(self, *, gamma: float = 0.99) -> TabularModel:
        """The model read from the ``P`` table: transitions, expected reward ``(S, A)``,
        zero cost; terminating transitions make their target terminal (the termination
        convention of :mod:`centroid_gym.mdp`)."""
        return TabularMDP.from_env(_TableView(self), gamma=gamma)

    def set_state(self, state: int) -> None:
        """Put the environment in ``state``."""
        s = check_int(state, name="state", minimum=0)
        if s >= len(self.P):
            raise ValueError(f"state must be in [0, {len(self.P)}), got {s}")
        self.s = s
        self.lastaction = None


class FrozenLakeTabularEnv(_TableModelMixin, FrozenLakeEnv):
    """Gymnasium's FrozenLake with :meth:`tabular_model`. Same options as FrozenLake
    (``desc``, ``map_name``, ``is_slippery``, ``success_rate``, ``reward_schedule``)."""


class CliffWalkingTabularEnv(_TableModelMixin, CliffWalkingEnv):
    """Gymnasium's CliffWalking with :meth:`tabular_model` (``is_slippery`` option). The
    cliff sends the agent back to the start without terminating; the goal terminates."""


class TaxiTabularEnv(_TableModelMixin, TaxiEnv):
    """Gymnasium's Taxi-v4 with :meth:`tabular_model` (``is_rainy``, ``rainy_probability``).

    The fickle passenger is applied by Taxi in ``step()``, not in its ``P`` table, so it is
    left off here: the model would not match the steps.
    """

    def __init__(
        self, render_mode: str | None = None, is_rainy: bool = False, rainy_probability: float = 0.8
    ) -> None:
        super().__init__(render_mode=render_mode, is_rainy=is_rainy, rainy_probability=rainy_probability)
