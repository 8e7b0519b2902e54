"""The moves of the actions of the grid layouts, as ``(d_row, d_col)`` per action index:
shared by the scenarios (data) and the policy panels (:mod:`centroid_gym.plotting`)
without importing matplotlib."""

from __future__ import annotations

__all__ = ["CLIFFWALKING_DIRECTIONS", "FROZENLAKE_DIRECTIONS", "GRID_DIRECTIONS"]

#: ``(d_row, d_col)`` per action of ``centroid_gym/GridWorld-v0``: left, right, up, down, stay.
GRID_DIRECTIONS: tuple[tuple[int, int], ...] = ((0, -1), (0, 1), (-1, 0), (1, 0), (0, 0))
#: FrozenLake's actions: left, down, right, up.
FROZENLAKE_DIRECTIONS: tuple[tuple[int, int], ...] = ((0, -1), (1, 0), (0, 1), (-1, 0))
#: CliffWalking's actions: up, right, down, left.
CLIFFWALKING_DIRECTIONS: tuple[tuple[int, int], ...] = ((-1, 0), (0, 1), (1, 0), (0, -1))
