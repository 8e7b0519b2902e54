"""The ``centroid_gym/`` Gymnasium ids: one table, registered by ``import centroid_gym``.

Each id maps to a string entry point into the environment suite
(``"centroid_envs.gridworld:GridWorldEnv"``), so registering imports nothing of the
suite: Gymnasium imports the module on the first ``gym.make`` of the id. The suite
(``centroid_envs``) depends on this library, never the reverse; it re-exports this
table and registers the same ids (once: :func:`register_envs` skips the ids already
registered, so importing both warns about nothing).

``import centroid_gym`` calls :func:`register_when_imported`: the ids are registered at
once when Gymnasium is loaded already, else right after its first import, so importing
the package (and ``centroid-gym --version``) does not pay for Gymnasium.
"""

from __future__ import annotations

import sys
from typing import Any

__all__ = ["CLASSIC_ENV_IDS", "ENV_IDS", "FROZEN_LAKE_SHIFTED_MAP", "register_envs", "register_when_imported"]

#: The 4x4 lake of the map-shift target: the holes of the standard map at (1, 3) and
#: (2, 3) move to (2, 1) and (1, 2); start, goal and the hole at (3, 0) stay.
FROZEN_LAKE_SHIFTED_MAP = ("SFFF", "FHHF", "FHFF", "HFFG")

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

def register_envs() -> None:
    """Register every ``centroid_gym/`` id with Gymnasium (idempotent: an id already
    registered is left as it is)."""
    import gymnasium as gym

    for env_id, (entry_point, kwargs, max_steps) in (_SPECS | _CLASSIC_SPECS).items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=entry_point, kwargs=kwargs, max_episode_steps=max_steps)


class _AfterGymnasium:
    """A one-use finder at the front of ``sys.meta_path``: it finds ``gymnasium`` with the
    other finders and has its loader call :func:`register_envs` once the package is
    loaded (the loader itself is kept, so the module is the same as without it)."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname != "gymnasium":
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        from importlib.util import find_spec

        spec = find_spec(fullname)
        loader = getattr(spec, "loader", None)
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        run = loader.exec_module

        def exec_module(module: Any) -> None:
            try:
                run(module)
            finally:
                del loader.exec_module  # the loader's own method again
            register_envs()

        loader.exec_module = exec_module
        return spec


def register_when_imported() -> None:
    """Register the ids now if Gymnasium is loaded, else right after it is first imported."""
    if "gymnasium" in sys.modules:
        register_envs()
    elif not any(isinstance(f, _AfterGymnasium) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterGymnasium())
