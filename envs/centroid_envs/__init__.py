"""centroid_envs: the environment suite of centroid-gym.

Importing this package registers its environments with Gymnasium under the
``centroid_gym/`` namespace (see :func:`register_envs` and :data:`ENV_IDS`). Every
environment and wrapper here has ``tabular_model(gamma=...)``, the exact model that
``centroid_gym.TabularMDP.from_env`` returns, consistent with ``step()``.
"""

from __future__ import annotations

from centroid_envs.checks import check_tabular_model
from centroid_envs.controllers import acrobot_controller, cartpole_controller, mountain_car_controller, noisy
from centroid_envs.discretize import DiscretizeObservation, quantile_edges, uniform_edges
from centroid_envs.gridworld import ACTION_NAMES, REVERSAL, GridWorldEnv
from centroid_envs.minigrid_tabular import MiniGridTabular
from centroid_envs.physics import AcrobotPhysics, CartPolePhysics, MountainCarPhysics, physics_of
from centroid_envs.registration import (
    CLASSIC_ENV_IDS,
    CLASSIC_PAIRS,
    ENV_IDS,
    PAIRS,
    make_pair,
    register_envs,
)
from centroid_envs.toy_text import (
    FROZEN_LAKE_SHIFTED_MAP,
    CliffWalkingTabularEnv,
    FrozenLakeTabularEnv,
    TaxiTabularEnv,
)
from centroid_envs.wrappers import CostConstraint, DynamicsShift

__all__ = [
    "ACTION_NAMES",
    "CLASSIC_ENV_IDS",
    "CLASSIC_PAIRS",
    "ENV_IDS",
    "FROZEN_LAKE_SHIFTED_MAP",
    "PAIRS",
    "REVERSAL",
    "AcrobotPhysics",
    "CartPolePhysics",
    "CliffWalkingTabularEnv",
    "CostConstraint",
    "DiscretizeObservation",
    "DynamicsShift",
    "FrozenLakeTabularEnv",
    "GridWorldEnv",
    "MiniGridTabular",
    "MountainCarPhysics",
    "TaxiTabularEnv",
    "acrobot_controller",
    "cartpole_controller",
    "check_tabular_model",
    "make_pair",
    "mountain_car_controller",
    "noisy",
    "physics_of",
    "quantile_edges",
    "register_envs",
    "uniform_edges",
]

register_envs()
