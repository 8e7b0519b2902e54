"""Classic-control environments with their physical parameters as options, for transfer
between a source ``M`` and a target ``M'`` that differ only in physics.

Each class is Gymnasium's own environment (same dynamics code, spaces, reward and
termination) with the constants it reads in ``step()`` set from keyword arguments, so a
registered id records them in its spec. The defaults are Gymnasium's: a class made
without options is the stock environment, step for step.
"""

from __future__ import annotations

from typing import Any

from gymnasium.envs.classic_control.acrobot import AcrobotEnv
from gymnasium.envs.classic_control.cartpole import CartPoleEnv
from gymnasium.envs.classic_control.mountain_car import MountainCarEnv

from centroid_gym._checks import check_positive

__all__ = ["AcrobotPhysics", "CartPolePhysics", "MountainCarPhysics", "physics_of"]


class CartPolePhysics(CartPoleEnv):
    """CartPole with its physics as options (Gymnasium's defaults).

    Args:
        gravity: m/s^2 (9.8).
        masscart: kg (1.0).
        masspole: kg (0.1).
        length: half the pole's length, m (0.5).
        force_mag: the push of each action, N (10.0).
        render_mode: as in Gymnasium.

    The derived constants (``total_mass``, ``polemass_length``) follow the options.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        gravity: float = 9.8,
        masscart: float = 1.0,
        masspole: float = 0.1,
        length: float = 0.5,
        force_mag: float = 10.0,
    ) -> None:
        super().__init__(render_mode=render_mode)
        self.gravity = check_positive(gravity, name="gravity")
        self.masscart = check_positive(masscart, name="masscart")
        self.masspole = check_positive(masspole, name="masspole")
        self.length = check_positive(length, name="length")
        self.force_mag = check_positive(force_mag, name="force_mag")
        self.total_mass = self.masspole + self.masscart
        self.polemass_length = self.masspole * self.length

    @property
    def physics(self) -> dict[str, float]:
        """The physical parameters in use."""
        names = ("gravity", "masscart", "masspole", "length", "force_mag")
        return {k: float(getattr(self, k)) for k in names}


class MountainCarPhysics(MountainCarEnv):
    """MountainCar (discrete actions) with its physics as options (Gymnasium's defaults).

    Args:
        force: the engine's push per step (0.001).
        gravity: the slope's pull, scaled by ``cos(3 x)`` (0.0025).
        render_mode, goal_velocity: as in Gymnasium.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        goal_velocity: float = 0,
        *,
        force: float = 0.001,
        gravity: float = 0.0025,
    ) -> None:
        super().__init__(render_mode=render_mode, goal_velocity=goal_velocity)
        self.force = check_positive(force, name="force")
        self.gravity = check_positive(gravity, name="gravity")

    @property
    def physics(self) -> dict[str, float]:
        """The physical parameters in use."""
        return {"force": float(self.force), "gravity": float(self.gravity)}


class AcrobotPhysics(AcrobotEnv):
    """Acrobot with its link masses as options (Gymnasium's defaults, 1 kg each).

    Args:
        link_mass_1, link_mass_2: kg (1.0).
        render_mode: as in Gymnasium.
    """

    def __init__(
        self, render_mode: str | None = None, *, link_mass_1: float = 1.0, link_mass_2: float = 1.0
    ) -> None:
        super().__init__(render_mode=render_mode)
        # Instance attributes shadow the class constants that _dsdt reads.
        self.LINK_MASS_1 = check_positive(link_mass_1, name="link_mass_1")
        self.LINK_MASS_2 = check_positive(link_mass_2, name="link_mass_2")

    @property
    def physics(self) -> dict[str, float]:
        """The physical parameters in use."""
        return {"link_mass_1": float(self.LINK_MASS_1), "link_mass_2": float(self.LINK_MASS_2)}


def physics_of(env: Any) -> dict[str, float]:
    """The physical parameters of a (wrapped) environment of this module."""
    unwrapped = getattr(env, "unwrapped", env)
    if not isinstance(unwrapped, CartPolePhysics | MountainCarPhysics | AcrobotPhysics):
        raise TypeError(
            "env must wrap CartPolePhysics, MountainCarPhysics or AcrobotPhysics, got "
            f"{type(unwrapped).__name__}"
        )
    return dict(unwrapped.physics)
