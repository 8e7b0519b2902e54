"""The registered environments of the suite (namespace ``centroid_gym/``) and their
natural source/target pairs.

The table of ids lives in the library (:mod:`centroid_gym.registration`, string entry
points into this package) and is re-exported here; ``import centroid_gym`` and
``import centroid_envs`` both register it, so either makes
``gym.make("centroid_gym/GridWorld-v0")`` work. Without any import, Gymnasium's
``module:Id`` form imports the package first:
``gym.make("centroid_envs:centroid_gym/GridWorld-v0")`` (the command line accepts it too).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from centroid_gym.registration import CLASSIC_ENV_IDS, ENV_IDS, register_envs

__all__ = ["CLASSIC_ENV_IDS", "CLASSIC_PAIRS", "ENV_IDS", "PAIRS", "make_pair", "register_envs"]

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

#: Classic-control pair name -> (source id, target id): the same environment with
#: shifted physics (see :mod:`centroid_envs.physics`).
CLASSIC_PAIRS: dict[str, tuple[str, str]] = {
    "cartpole": ("centroid_gym/CartPole-source-v0", "centroid_gym/CartPole-target-v0"),
    "mountaincar": ("centroid_gym/MountainCar-source-v0", "centroid_gym/MountainCar-target-v0"),
    "acrobot": ("centroid_gym/Acrobot-source-v0", "centroid_gym/Acrobot-target-v0"),
}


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
