"""A MiniGrid environment with a fixed layout as a tabular one: ``Discrete``
observations (the state index) and an exact model built by simulating every action
from every state.

A state is the agent's cell and direction plus the configuration of the objects that can
change: where each key or ball lies (or that the agent carries it) and whether each door
is open or locked. Walls, floor, goal and lava never change. Without such objects the
state space is every (non-wall cell, direction), indexed in row-major order
``(y, x, direction)``, so two layouts with the same walls (DistShift1 and DistShift2) share
their state indices; with them it is every configuration reachable from the start.

The reward is 1 on a transition where MiniGrid pays a positive reward (reaching the
goal), 0 elsewhere: MiniGrid's ``1 - 0.9 * step_count / max_steps`` depends on the step
count, which the state leaves out. Goal and lava cells are terminal states (the
termination convention of :mod:`centroid_gym.mdp`); MiniGrid's own truncation at
``max_steps`` is passed through and is not in the model.
"""

from __future__ import annotations

from collections import deque
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import scipy.sparse as sp
from minigrid.minigrid_env import MiniGridEnv

from centroid_gym import TabularMDP, TabularModel
from centroid_gym._checks import check_int

__all__ = ["MiniGridTabular"]

#: Objects that never change: they are part of the layout, not of the state.
_STATIC = frozenset({"wall", "floor", "goal", "lava"})
#: Objects whose changes the state tracks (doors open/lock, keys and balls move).
_DYNAMIC = frozenset({"door", "key", "ball"})
#: Cells where standing ends the episode.
_TERMINAL = frozenset({"goal", "lava"})
#: MiniGrid actions that can change an object (pickup, drop, toggle).
_OBJECT_ACTIONS = frozenset({3, 4, 5})


class MiniGridTabular(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """A fixed-layout MiniGrid environment as a tabular environment.

    Observations are state indices (``Discrete(S)``); actions are MiniGrid's seven.
    The model (:meth:`tabular_model`) is built once, in the constructor, by setting the
    simulator to each state and stepping each action (MiniGrid has no transition table),
    with rendering off whatever the ``render_mode``.

    Args:
        env: a MiniGrid environment (``gym.make("MiniGrid-DistShift1-v0")``).
        seed: the layout seed: every reset resets MiniGrid with it, which fixes the layout
            of environments that draw one per reset (``MiniGrid-FourRooms-v0``). Without
            it the layout must be the same for every seed (checked on three seeds).
        max_states: refuse layouts with more states than this (many movable objects),
            instead of enumerating for a long time.

    Raises:
        TypeError: if ``env`` is not a MiniGrid environment.
        ValueError: if the layout changes between resets (and no ``seed``), if it holds
            objects whose changes are not modelled (boxes, ...), if the steps use
            randomness, or if there are more than ``max_states`` states.
    """

    def __init__(self, env: gym.Env, *, seed: int | None = None, max_states: int = 20_000) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, seed=seed, max_states=max_states)
        gym.Wrapper.__init__(self, env)
        base = env.unwrapped
        if not isinstance(base, MiniGridEnv):
            raise TypeError(f"env must be a MiniGrid environment, got {type(base).__name__}")
        self.layout_seed = None if seed is None else check_int(seed, name="seed", minimum=0)
        self.max_states = check_int(max_states, name="max_states", minimum=1)
        self._base = base
        if not isinstance(env.action_space, gym.spaces.Discrete):
            raise TypeError(f"env's action_space must be Discrete, got {env.action_space}")
        self._n_actions = int(env.action_space.n)
        # No rendering while the model is built: a render_mode="human" env would draw (and
        # wait for pygame's clock) at every reset and step of the enumeration.
        render_mode, base.render_mode = base.render_mode, None
        try:
            if self.layout_seed is None:
                layouts = {self._layout_key(s) for s in (0, 1, 2)}
                if len(layouts) > 1:
                    raise ValueError(
                        f"env {self._name()} draws a different layout (walls, objects or start) on each "
                        "reset; pass seed= to fix one layout"
                    )
            self.env.reset(seed=self.layout_seed if self.layout_seed is not None else 0)
            self._track_objects()
            self._enumerate()
        finally:
            base.render_mode = render_mode
        self.observation_space = gym.spaces.Discrete(len(self._states))
        self.action_space = env.action_space

    # -- layout ----------------------------------------------------------------------------
    def _name(self) -> str:
        spec = self._base.spec
        return spec.id if spec is not None else type(self._base).__name__

    def _layout_key(self, seed: int) -> bytes:
        self.env.reset(seed=seed)
        b = self._base
        pos = np.asarray(b.agent_pos, dtype=np.int64)
        return b.grid.encode().tobytes() + pos.tobytes() + bytes([int(b.agent_dir)])

    def _track_objects(self) -> None:
        """Find the movable objects and doors of the current grid and where they are."""
        self._objects = self._find_objects()
        grid = self._base.grid.grid
        self._where = [
            -1 if self._base.carrying is obj else next(i for i, o in enumerate(grid) if o is obj)
            for obj in self._objects
        ]

    def _find_objects(self) -> list[Any]:
        objects = []
        for obj in self._base.grid.grid:
            if obj is None or obj.type in _STATIC:
                continue
            if obj.type not in _DYNAMIC:
                raise ValueError(
                    f"env {self._name()} holds a {obj.type!r}, whose changes are not modelled (supported: "
                    f"static {sorted(_STATIC)} and movable {sorted(_DYNAMIC)})"
                )
            objects.append(obj)
        if self._base.carrying is not None:
            objects.append(self._base.carrying)
        return objects

    # -- the simulator state <-> the state tuple ----------------------------------------
    def _read(self) -> tuple[int, ...]:
        """The state tuple ``(y, x, dir, per object: cell or -1 if carried [, door flags])``."""
        b = self._base
        x, y = (int(v) for v in b.agent_pos)
        key = [y, x, int(b.agent_dir)]
        if self._objects:
            grid = b.grid.grid
            cells = []
            for obj, where in zip(self._objects, self._where, strict=True):
                if b.carrying is obj:
                    cell = -1
                elif where >= 0 and grid[where] is obj:
                    cell = where
                else:
                    found = next((i for i, o in enumerate(grid) if o is obj), None)
                    if found is None:
                        raise ValueError(
                            f"a {obj.type} of {self._name()} left the grid: unsupported dynamics"
                        )
                    cell = found
                key.append(cell)
                cells.append(cell)
                if obj.type == "door":
                    key.append(int(obj.is_open) + 2 * int(obj.is_locked))
            self._where = cells  # where _write() will find the objects to move
        return tuple(key)

    def _write(self, state: tuple[int, ...]) -> None:
        """Put the simulator in ``state``."""
        b = self._base
        b.agent_pos = (state[1], state[0])
        b.agent_dir = state[2]
        if not self._objects:
            return
        grid = b.grid
        for obj, where in zip(self._objects, self._where, strict=True):
            if where >= 0 and grid.grid[where] is obj:
                grid.grid[where] = None
        b.carrying = None
        i = 3
        placed = []
        for obj in self._objects:
            cell = state[i]
            i += 1
            if cell >= 0:
                grid.grid[cell] = obj
                obj.cur_pos = np.array(divmod(cell, grid.width)[::-1])
            else:
                b.carrying = obj
                obj.cur_pos = np.array([-1, -1])
            placed.append(cell)
            if obj.type == "door":
                obj.is_open, obj.is_locked = bool(state[i] & 1), bool(state[i] & 2)
                i += 1
        self._where = placed

    def _foreign_object(self) -> str | None:
        """The type of an object in the grid that is neither static nor tracked."""
        known = {id(o) for o in self._objects}
        for obj in self._base.grid.grid:
            if obj is not None and obj.type not in _STATIC and id(obj) not in known:
                return obj.type
        return None

    # -- enumeration -----------------------------------------------------------------------
    def _enumerate(self) -> None:
        b = self._base
        grid = b.grid
        start = self._read()
        self._start_tuple = start
        seeds = [start]
        if not self._objects:
            # Every cell the agent could stand on, so layouts with equal walls share indices.
            cells = [i for i, o in enumerate(grid.grid) if o is None or o.type != "wall"]
            seeds += [(c // grid.width, c % grid.width, d) for c in cells for d in range(4)]
        index: dict[tuple[int, ...], int] = {}
        order: list[tuple[int, ...]] = []
        for s in seeds:
            if s not in index:
                index[s] = len(order)
                order.append(s)
        if len(order) > self.max_states:  # the limit holds for every layout, objects or none
            raise ValueError(
                f"env {self._name()} has at least {len(order)} states, more than "
                f"max_states={self.max_states}; raise max_states or use a smaller layout"
            )
        n_actions = self._n_actions
        edges: list[tuple[int, int, int, float, bool]] = []
        terminal: set[int] = set()
        queue = deque(range(len(order)))
        rng_state = b.np_random.bit_generator.state
        # The observation is not needed, and is 95% of a step's time.
        b.gen_obs = lambda: None  # type: ignore[method-assign]
        try:
            while queue:
                i = queue.popleft()
                state = order[i]
                if i in terminal or self._cell_type(state) in _TERMINAL:
                    terminal.add(i)  # entered by a terminating step, or on a goal or lava cell
                    continue
                for a in range(n_actions):
                    self._write(state)
                    b.step_count = 0
                    _, reward, terminated, _, _ = b.step(a)
                    if a in _OBJECT_ACTIONS and (foreign := self._foreign_object()) is not None:
                        raise ValueError(
                            f"a step of {self._name()} created a {foreign!r}: unsupported dynamics"
                        )
                    nxt = self._read()
                    j = index.get(nxt)
                    if j is None:
                        if len(order) >= self.max_states:
                            raise ValueError(
                                f"env {self._name()} has more than max_states={self.max_states} states "
                                f"({len(self._objects)} movable objects or doors); raise max_states or "
                                "use a layout with fewer objects"
                            )
                        j = index[nxt] = len(order)
                        order.append(nxt)
                        queue.append(j)
                    if terminated:
                        terminal.add(j)
                    edges.append((i, a, j, 1.0 if float(reward) > 0 else 0.0, bool(terminated)))
        finally:
            del b.gen_obs
        if b.np_random.bit_generator.state != rng_state:
            raise ValueError(
                f"the steps of {self._name()} draw random numbers: its model is not deterministic"
            )
        # Canonical order: sorted state tuples (row-major cell, then direction, then objects).
        ranked = sorted(range(len(order)), key=order.__getitem__)
        rank = np.empty(len(order), dtype=np.int64)
        rank[ranked] = np.arange(len(order))
        self._states = [order[k] for k in ranked]
        self._index = {s: k for k, s in enumerate(self._states)}
        S = len(self._states)
        e = np.array([(i, a, j) for i, a, j, _, _ in edges], dtype=np.int64).reshape(-1, 3)
        flags = np.array([(r, t) for _, _, _, r, t in edges], dtype=np.float64).reshape(-1, 2)
        src, act, dst = rank[e[:, 0]], e[:, 1], rank[e[:, 2]]
        term_mask = np.zeros(S, dtype=bool)
        term_mask[rank[list(terminal)]] = True
        # A seed expanded before a terminating step into it was found: its steps do not count.
        keep = ~term_mask[src]
        src, act, dst, flags = src[keep], act[keep], dst[keep], flags[keep]
        mixed = ~flags[:, 1].astype(bool) & term_mask[dst]
        if term_mask[rank[0]]:  # order[0] is the start
            raise ValueError(
                f"the start state of {self._name()} is entered by a terminating step; the termination "
                "convention cannot model it"
            )
        if mixed.any():
            raise ValueError(
                f"state {int(dst[mixed][0])} of {self._name()} is entered both by terminating and by "
                "non-terminating steps; the termination convention cannot model it"
            )
        next_state = np.repeat(np.arange(S, dtype=np.int64)[:, None], n_actions, axis=1)  # terminal: loop
        next_state[src, act] = dst
        reward = np.zeros((S, n_actions))
        reward[src, act] = flags[:, 0]
        self.next_state = next_state
        """``(S, A)`` int64: the successor of each ``(s, a)`` (terminal states loop)."""
        self.reward_matrix = reward
        """``(S, A)``: 1 where the step reaches the goal."""
        self.terminal_mask = term_mask
        """``(S,)`` bool: goal and lava states."""
        self.start_state = self._index[start]
        """Index of the start state."""
        states = np.array(self._states, dtype=np.int64).reshape(S, -1)
        self.agent_pos = states[:, [1, 0]]
        """``(S, 2)`` int64: MiniGrid's ``agent_pos`` ``(x, y)`` of each state."""
        self.agent_dir = states[:, 2]
        """``(S,)`` int64: MiniGrid's ``agent_dir`` of each state (0 right, 1 down, 2 left, 3 up)."""
        self._write(start)
        b.step_count = 0

    def _cell_type(self, state: tuple[int, ...]) -> str | None:
        obj = self._base.grid.get(state[1], state[0])
        return None if obj is None else obj.type

    # -- the Gymnasium API -----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict]:
        """Reset MiniGrid and return the state index. With a layout seed, MiniGrid is reset
        with it (same layout every time) and its generator then reseeded with ``seed``."""
        if self.layout_seed is None:
            _, info = self.env.reset(seed=seed, options=options)
        else:
            _, info = self.env.reset(seed=self.layout_seed, options=options)
            if seed is not None:
                self._base.np_random = gym.utils.seeding.np_random(seed)[0]
        self._track_objects()  # a reset builds new object instances
        return self._state_index(), info

    def step(self, action: Any) -> tuple[int, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step MiniGrid; the reward is 1 if MiniGrid's is positive, else 0."""
        _, reward, terminated, truncated, info = self.env.step(action)
        return self._state_index(), 1.0 if float(reward) > 0 else 0.0, terminated, truncated, info

    def _state_index(self) -> int:
        key = self._read()
        index = self._index.get(key)
        if index is None:
            raise RuntimeError(f"{self._name()} reached a state outside its enumerated model: {key}")
        return index

    def set_state(self, state: int) -> None:
        """Put the simulator in state ``state``, as at the start of an episode: MiniGrid's
        step count (which its reward and its truncation read) restarts at 0."""
        s = check_int(state, name="state", minimum=0)
        if s >= len(self._states):
            raise ValueError(f"state must be in [0, {len(self._states)}), got {s}")
        self._write(self._states[s])
        self._base.step_count = 0

    def tabular_model(self, *, gamma: float = 0.99) -> TabularModel:
        """The exact model: deterministic sparse transitions, reward 1 on reaching the
        goal, zero cost; goal and lava states are terminal."""
        S, A = self.next_state.shape
        P = sp.csr_array((np.ones(S * A), self.next_state.ravel(), np.arange(S * A + 1)), shape=(S * A, S))
        mdp = TabularMDP(P, np.eye(1, S, self.start_state).ravel(), gamma, terminal=self.terminal_mask)
        return TabularModel(mdp, self.reward_matrix.copy(), np.zeros((S, A)))
