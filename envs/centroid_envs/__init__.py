"""centroid_envs: the environment suite of centroid-gym.

Importing this package registers its environments with Gymnasium under the
``centroid_gym/`` namespace (see :func:`register_envs`).
"""

from __future__ import annotations

__all__ = ["register_envs"]


def register_envs() -> None:
    """Register every environment of the suite with Gymnasium (idempotent)."""


register_envs()
