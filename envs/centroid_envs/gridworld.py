"""The paper's gridworld (section ``sec: experiments``): a square grid, five actions,
deterministic moves, walls at the border, and its reversed variant ``M'``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import scipy.sparse as sp

from centroid_envs._common import check_distribution, check_slip
from centroid_gym import TabularMDP, TabularModel
from centroid_gym._checks import check_int, check_real, describe

__all__ = ["ACTION_NAMES", "GridWorldEnv"]

#: Names of the five actions, by index.
ACTION_NAMES = ("left", "right", "up", "down", "stay")
#: (row, col) displacement of each action.
_MOVES = np.array([[0, -1], [0, 1], [-1, 0], [1, 0], [0, 0]], dtype=np.int64)
#: The reversal of the paper's M': each arrow moves the other way, stay is unchanged.
REVERSAL = np.array([1, 0, 3, 2, 4], dtype=np.int64)


def _cells_to_states(cells: Any, size: int, *, name: str) -> np.ndarray:
    """Cells given as ``(row, col)`` pairs, shape ``(k, 2)``, as sorted unique state indices."""
    if cells is None:
        return np.zeros(0, dtype=np.int64)
    try:
        arr = np.asarray(cells)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a sequence of (row, col) cells, got {describe(cells)}") from exc
    if arr.size == 0:
        return np.zeros(0, dtype=np.int64)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(
            f"{name} must be a sequence of integer (row, col) cells, shape (k, 2), got {describe(arr)}"
        )
    arr = arr.astype(np.int64)
    bad = np.flatnonzero((arr < 0).any(axis=1) | (arr >= size).any(axis=1))
    if bad.size:
        r, c = arr[bad[0]]
        raise ValueError(
            f"{name} cell ({r}, {c}) is outside the {size}x{size} grid (rows and cols 0..{size - 1})"
        )
    return np.unique(arr[:, 0] * size + arr[:, 1])


class GridWorldEnv(gym.Env):
    """The paper's gridworld ``M`` (section ``sec: experiments``) and its variants.

    A ``size x size`` grid; state ``row * size + col`` (row 0 at the top). Actions:
    0 left, 1 right, 2 up, 3 down, 4 stay. Moves are deterministic and a move into the
    border wall stays in place. There are no terminal states (as in the paper);
    ``max_episode_steps`` truncates.

    Args:
        size: side of the grid (``S = size**2`` states).
        start: the start: a ``(row, col)`` cell, a state index, or an ``(S,)``
            distribution. Default: the top-left cell ``(0, 0)``.
        reversed: the paper's ``M'``: the four arrows move the opposite way, stay stays.
        slip: probability that the chosen action is replaced by one drawn uniformly from
            all five (so ``P = (1 - slip) P_det[a] + slip * mean_a' P_det[a']``).
        forbidden: cells with cost 1 on every action (the constrained ``M'``, hard when
            planned with budget 0); ``info["cost"]`` reports it at each step.
        reward: the expert's true reward, for benchmarks: cells that give reward 1 on
            every action, or an ``(S, A)`` array. Default: the bottom-right cell.
        max_episode_steps: truncate after this many steps (``None``: never).
        render_mode: ``"rgb_array"`` or ``"ansi"``.

    The tabular model is :meth:`tabular_model`; :meth:`set_state` puts the agent on any
    state (used by the shift wrappers and the tests).
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 4}  # noqa: RUF012 (as gymnasium.Env)

    def __init__(
        self,
        size: int = 10,
        start: Any = (0, 0),
        reversed: bool = False,
        slip: float = 0.0,
        forbidden: Any = None,
        reward: Any = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.size = check_int(size, name="size", minimum=1)
        S, A = self.size * self.size, len(ACTION_NAMES)
        self.reversed = bool(reversed)
        self.slip = check_slip(slip)
        if max_episode_steps is not None:
            max_episode_steps = check_int(max_episode_steps, name="max_episode_steps", minimum=1)
        self.max_episode_steps = max_episode_steps
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        self.render_mode = render_mode

        self.start_distribution: np.ndarray = self._parse_start(start)
        """``(S,)`` start distribution."""
        self.forbidden_mask = np.zeros(S, dtype=bool)
        """``(S,)`` bool: cells with cost 1."""
        self.forbidden_mask[_cells_to_states(forbidden, self.size, name="forbidden")] = True
        self.reward_matrix: np.ndarray = self._parse_reward(reward)
        """``(S, A)`` reward of every state-action pair."""
        self.cost_matrix = np.repeat(self.forbidden_mask.astype(np.float64)[:, None], A, axis=1)
        """``(S, A)`` cost: 1 on every action of a forbidden cell."""

        # next_state[s, a]: the deterministic successor, after the reversal.
        rows, cols = np.divmod(np.arange(S, dtype=np.int64), self.size)
        moves = _MOVES[REVERSAL] if self.reversed else _MOVES
        nr = np.clip(rows[:, None] + moves[None, :, 0], 0, self.size - 1)
        nc = np.clip(cols[:, None] + moves[None, :, 1], 0, self.size - 1)
        self.next_state = nr * self.size + nc
        """``(S, A)`` int64: the successor of each ``(s, a)`` without slip."""
        for arr in (self.start_distribution, self.forbidden_mask, self.reward_matrix, self.cost_matrix):
            arr.setflags(write=False)  # step() reads the lists below: keep both in agreement
        self.next_state.setflags(write=False)
        self._next_list = self.next_state.tolist()  # Python ints: the fastest lookup in step()
        self._reward_list = self.reward_matrix.tolist()
        self._cost_list = self.forbidden_mask.astype(float).tolist()

        self.observation_space = gym.spaces.Discrete(S)
        self.action_space = gym.spaces.Discrete(A)
        self.s = int(np.flatnonzero(self.start_distribution)[0])
        self._steps = 0
        self._last_action: int | None = None

    # -- options ---------------------------------------------------------------------
    def _parse_start(self, start: Any) -> np.ndarray:
        S = self.size * self.size
        if isinstance(start, tuple | list) and len(start) == 2:  # S is never 2: a cell
            cell = _cells_to_states([start], self.size, name="start")
            return check_distribution(int(cell[0]), S, name="start")
        return check_distribution(start, S, name="start")

    def _parse_reward(self, reward: Any) -> np.ndarray:
        S, A = self.size * self.size, len(ACTION_NAMES)
        if reward is None:
            reward = [(self.size - 1, self.size - 1)]
        arr = np.asarray(reward)
        if arr.size == 0:  # no reward cells
            return np.zeros((S, A))
        if arr.ndim == 2 and arr.shape[1] == 2 and np.issubdtype(arr.dtype, np.integer):
            out = np.zeros((S, A))
            out[_cells_to_states(arr, self.size, name="reward")] = 1.0
            return out
        if arr.shape != (S, A):
            raise ValueError(
                f"reward must be (row, col) cells of shape (k, 2) or an (S, A) = ({S}, {A}) array, "
                f"got {describe(arr)}"
            )
        check_real(arr, name="reward")
        out = np.asarray(arr, dtype=np.float64)
        if not np.all(np.isfinite(out)):
            raise ValueError("reward must be finite, got a NaN or infinite entry")
        return out.copy()

    # -- the Gymnasium API -----------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict]:
        """Draw the start state from ``start_distribution``."""
        super().reset(seed=seed)
        p = self.start_distribution
        self.s = int(self.np_random.choice(p.size, p=p))
        self._steps = 0
        self._last_action = None
        return self.s, {}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Move; reward ``reward_matrix[s, a]``; ``info["cost"]`` is the cost of ``(s, a)``."""
        a = int(action)
        if not 0 <= a < 5:
            raise ValueError(f"action must be in [0, 5), got {action!r}")
        s = self.s
        moved = a
        if self.slip > 0.0 and self.np_random.random() < self.slip:
            moved = int(self.np_random.integers(5))
        self.s = self._next_list[s][moved]
        self._steps += 1
        self._last_action = a
        truncated = self.max_episode_steps is not None and self._steps >= self.max_episode_steps
        return self.s, self._reward_list[s][a], False, truncated, {"cost": self._cost_list[s]}

    def set_state(self, state: int) -> None:
        """Put the agent on ``state`` (the episode's step count is kept)."""
        s = check_int(state, name="state", minimum=0)
        if s >= self.size * self.size:
            raise ValueError(f"state must be in [0, {self.size * self.size}), got {s}")
        self.s = s

    # -- the model ---------------------------------------------------------------------
    def tabular_model(self, *, gamma: float = 0.99) -> TabularModel:
        """The exact model: sparse ``(S*A, S)`` transitions (slip included), the
        ``(S, A)`` reward and the ``(S, A)`` cost (1 on forbidden cells)."""
        S, A = self.next_state.shape
        SA = S * A
        # Row s*A + a: the intended successor with 1 - slip, each action's with slip / A.
        rows = np.concatenate([np.arange(SA), np.repeat(np.arange(SA), A)])
        cols = np.concatenate([self.next_state.ravel(), np.repeat(self.next_state, A, axis=0).ravel()])
        probs = np.concatenate([np.full(SA, 1.0 - self.slip), np.full(SA * A, self.slip / A)])
        P = sp.coo_array((probs, (rows, cols)), shape=(SA, S))
        mdp = TabularMDP(sp.csr_array(P), self.start_distribution, gamma)
        return TabularModel(mdp, self.reward_matrix.copy(), self.cost_matrix.copy())

    # -- rendering ---------------------------------------------------------------------
    def render(self) -> str | np.ndarray | None:
        """``"ansi"``: a text grid (A agent, S start, G reward, X forbidden); ``"rgb_array"``:
        an image, 16 pixels a cell."""
        if self.render_mode == "ansi":
            return self._render_text()
        if self.render_mode == "rgb_array":
            return self._render_rgb()
        return None

    def _render_text(self) -> str:
        chars = np.full(self.size * self.size, ".", dtype="<U1")
        chars[self.reward_matrix.max(axis=1) > 0] = "G"
        chars[self.forbidden_mask] = "X"
        chars[self.start_distribution > 0] = "S"
        chars[self.s] = "A"
        lines = ["".join(row) for row in chars.reshape(self.size, self.size)]
        if self._last_action is not None:
            lines.append(f"  ({ACTION_NAMES[self._last_action]})")
        return "\n".join(lines) + "\n"

    def _render_rgb(self) -> np.ndarray:
        colors = np.full((self.size * self.size, 3), 255, dtype=np.uint8)
        colors[self.reward_matrix.max(axis=1) > 0] = (80, 200, 80)
        colors[self.forbidden_mask] = (140, 90, 40)
        colors[self.start_distribution > 0] = (220, 60, 60)
        img = colors.reshape(self.size, self.size, 3).repeat(16, axis=0).repeat(16, axis=1)
        r, c = divmod(self.s, self.size)
        img[r * 16 + 4 : r * 16 + 12, c * 16 + 4 : c * 16 + 12] = (40, 60, 200)
        img[::16] = 200  # grid lines
        img[:, ::16] = 200
        return img
