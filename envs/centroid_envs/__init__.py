"""centroid_envs: the environment suite of centroid-gym.

Importing this package registers its environments with Gymnasium under the
``centroid_gym/`` namespace (see :func:`register_envs` and :data:`ENV_IDS`). Every
environment and wrapper here has ``tabular_model(gamma=...)``, the exact model that
``centroid_gym.TabularMDP.from_env`` returns, consistent with ``step()``.
"""

from __future__ import annotations

from centroid_envs.checks import check_tabular_model
from centroid_envs.gridworld import ACTION_NAMES, REVERSAL, GridWorldEnv
from centroid_envs.minigrid_tabular import MiniGridTabular
from centroid_envs.registration import ENV_IDS, PAIRS, make_pair, register_envs
from centroid_envs.toy_text import (
    FROZEN_LAKE_SHIFTED_MAP,
    CliffWalkingTabularEnv,
    FrozenLakeTabularEnv,
    TaxiTabularEnv,
)
from centroid_envs.wrappers import CostConstraint, DynamicsShift

__all__ = [
    "ACTION_NAMES",
    "ENV_IDS",
    "FROZEN_LAKE_SHIFTED_MAP",
    "PAIRS",
    "REVERSAL",
    "CliffWalkingTabularEnv",
    "CostConstraint",
    "DynamicsShift",
    "FrozenLakeTabularEnv",
    "GridWorldEnv",
    "MiniGridTabular",
    "TaxiTabularEnv",
    "check_tabular_model",
    "make_pair",
    "register_envs",
]

register_envs()
