"""The registered environments of the suite (namespace ``centroid_gym/``) and their
natural source/target pairs.

The ids are registered when ``centroid_envs`` is imported, and ``import centroid_gym``
imports it, so either import makes ``gym.make("centroid_gym/GridWorld-v0")`` work.
Without any import, Gymnasium's ``module:Id`` form imports the package first:
``gym.make("centroid_envs:centroid_gym/GridWorld-v0")`` (the command line accepts it too).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from centroid_envs.toy_text import FROZEN_LAKE_SHIFTED_MAP

__all__ = ["CLASSIC_ENV_IDS", "CLASSIC_PAIRS", "ENV_IDS", "PAIRS", "make_pair", "register_envs"]

_FL = "centroid_envs.toy_text:FrozenLakeTabularEnv"
_CW = "centroid_envs.toy_text:CliffWalkingTabularEnv"
_TX = "centroid_envs.toy_text:TaxiTabularEnv"
_GW = "centroid_envs.gridworld:GridWorldEnv"

#: id -> (entry point, keyword arguments, max_episode_steps).
_SPECS: dict[str, tuple[str, dict[str, Any], int | None]] = {
    "centroid_gym/GridWorld-v0": (_GW, {}, 100),
    "centroid_gym/GridWorld-reversed-v0": (_GW, {"reversed": True}, 100),
    "centroid_gym/FrozenLake-source-v0": (_FL, {"map_name": "4x4", "is_slippery": False}, 100),
    "centroid_gym/FrozenLake-target-v0": (
        _FL,
        {"map_name": "4x4", "is_slippery": True, "success_rate": 1.0 / 3.0},
        100,
    ),
    "centroid_gym/FrozenLakeMap-source-v0": (_FL, {"map_name": "4x4", "is_slippery": False}, 100),
    "centroid_gym/FrozenLakeMap-target-v0": (
        _FL,
        {"desc": list(FROZEN_LAKE_SHIFTED_MAP), "map_name": None, "is_slippery": False},
        100,
    ),
    "centroid_gym/CliffWalking-source-v0": (_CW, {"is_slippery": False}, None),
    "centroid_gym/CliffWalking-target-v0": (_CW, {"is_slippery": True}, None),
    "centroid_gym/Taxi-source-v0": (_TX, {"is_rainy": False}, 200),
    "centroid_gym/Taxi-target-v0": (_TX, {"is_rainy": True}, 200),
}

#: Every registered id.
ENV_IDS: tuple[str, ...] = tuple(_SPECS)

#: Pair name -> (source id, target id). ``"distshift"`` is MiniGrid's DistShift1 ->
#: DistShift2 through :class:`~centroid_envs.MiniGridTabular` (see :func:`make_pair`).
PAIRS: dict[str, tuple[str, str]] = {
    "gridworld": ("centroid_gym/GridWorld-v0", "centroid_gym/GridWorld-reversed-v0"),
    "frozenlake": ("centroid_gym/FrozenLake-source-v0", "centroid_gym/FrozenLake-target-v0"),
    "frozenlake-map": ("centroid_gym/FrozenLakeMap-source-v0", "centroid_gym/FrozenLakeMap-target-v0"),
    "cliffwalking": ("centroid_gym/CliffWalking-source-v0", "centroid_gym/CliffWalking-target-v0"),
    "taxi": ("centroid_gym/Taxi-source-v0", "centroid_gym/Taxi-target-v0"),
    "distshift": ("MiniGrid-DistShift1-v0", "MiniGrid-DistShift2-v0"),
}

_CP = "centroid_envs.physics:CartPolePhysics"
_MC = "centroid_envs.physics:MountainCarPhysics"
_AC = "centroid_envs.physics:AcrobotPhysics"

#: Classic control with shifted physics (``Box`` observations, no tabular model: see
#: :class:`~centroid_envs.DiscretizeObservation`). Same layout as ``_SPECS``; the time
#: limits are Gymnasium's.
_CLASSIC_SPECS: dict[str, tuple[str, dict[str, Any], int | None]] = {
    "centroid_gym/CartPole-source-v0": (_CP, {}, 500),
    # A pole twice as long (half-length 1.0 m) and three times as heavy (0.3 kg).
    "centroid_gym/CartPole-target-v0": (_CP, {"length": 1.0, "masspole": 0.3}, 500),
    "centroid_gym/MountainCar-source-v0": (_MC, {}, 200),
    # A weaker engine: 80% of the stock force.
    "centroid_gym/MountainCar-target-v0": (_MC, {"force": 0.0008}, 200),
    "centroid_gym/Acrobot-source-v0": (_AC, {}, 500),
    # A heavier second link (1.5 kg).
    "centroid_gym/Acrobot-target-v0": (_AC, {"link_mass_2": 1.5}, 500),
}

#: Every registered classic-control id (kept apart from :data:`ENV_IDS`, whose
#: environments all have a tabular model).
CLASSIC_ENV_IDS: tuple[str, ...] = tuple(_CLASSIC_SPECS)

#: Classic-control pair name -> (source id, target id): the same environment with
#: shifted physics (see :mod:`centroid_envs.physics`).
CLASSIC_PAIRS: dict[str, tuple[str, str]] = {
    "cartpole": ("centroid_gym/CartPole-source-v0", "centroid_gym/CartPole-target-v0"),
    "mountaincar": ("centroid_gym/MountainCar-source-v0", "centroid_gym/MountainCar-target-v0"),
    "acrobot": ("centroid_gym/Acrobot-source-v0", "centroid_gym/Acrobot-target-v0"),
}


def register_envs() -> None:
    """Register every environment of the suite with Gymnasium (idempotent)."""
    for env_id, (entry_point, kwargs, max_steps) in (_SPECS | _CLASSIC_SPECS).items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=entry_point, kwargs=kwargs, max_episode_steps=max_steps)


def make_pair(name: str, **kwargs: Any) -> tuple[gym.Env, gym.Env]:
    """The source ``M`` and target ``M'`` environments of a named pair (see :data:`PAIRS`).

    ``kwargs`` go to both ``gym.make`` calls (``render_mode=...``, or for ``"gridworld"``
    any option of :class:`~centroid_envs.GridWorldEnv`, such as ``size`` or ``start``).
    Both environments have a ``tabular_model()`` and share their state indices, except
    for the classic-control pairs of :data:`CLASSIC_PAIRS` (``Box`` observations).
    """
    if name in CLASSIC_PAIRS:
        register_envs()
        return tuple(gym.make(i, **kwargs) for i in CLASSIC_PAIRS[name])  # type: ignore[return-value]
    if name not in PAIRS:
        names = (*PAIRS, *CLASSIC_PAIRS)
        raise ValueError(f"name must be one of {', '.join(map(repr, names))}, got {name!r}")
    source_id, target_id = PAIRS[name]
    if name == "distshift":
        import minigrid  # noqa: F401  (registers the MiniGrid ids)

        from centroid_envs.minigrid_tabular import MiniGridTabular

        return MiniGridTabular(gym.make(source_id, **kwargs)), MiniGridTabular(gym.make(target_id, **kwargs))
    register_envs()
    return gym.make(source_id, **kwargs), gym.make(target_id, **kwargs)
