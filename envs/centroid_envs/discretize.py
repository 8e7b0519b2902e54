"""Discretised observations: a ``Box`` observation as one ``Discrete`` state.

The estimators of the paper count ``N(s, a)`` over a finite state set. Classic-control
environments (CartPole, MountainCar, Acrobot) observe a real vector instead;
:class:`DiscretizeObservation` cuts each dimension into bins and numbers the cells of
the grid, so the recorder, the centroid estimators, the reward wrapper and the tabular
agents of ``centroid_gym`` run on it unchanged. The tabular theorems then hold for the
*discretised* process, which is only approximately Markov: the closer the bins, the
better the approximation and the more demonstrations the counts need.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from centroid_gym._checks import check_action, check_int, check_real, describe

__all__ = ["UNBOUNDED", "DiscretizeObservation", "quantile_edges", "uniform_edges"]

#: A ``Box`` bound of at least this magnitude counts as unbounded: Gymnasium marks
#: "no bound" with ``inf`` or with the largest float32 (CartPole's velocities).
UNBOUNDED = 1e10


def _floats(x: Any, *, name: str) -> np.ndarray:
    """``x`` as a float64 array: real numbers only (a complex value would lose its
    imaginary part, text like ``"1.0"`` would be parsed)."""
    check_real(x, name=name)
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be an array of numbers, got {describe(x)}") from None
    check_real(arr, name=name)
    if arr.dtype.kind not in "biuf":
        raise TypeError(f"{name} must be an array of numbers, got {describe(x)}")
    return arr.astype(np.float64)


def _check_bins(bins: Any, n_dims: int) -> np.ndarray:
    """``bins`` (an int or one int per dimension) as an ``(d,)`` int64 array, each >= 1."""
    if isinstance(bins, int | np.integer) and not isinstance(bins, bool):
        counts = np.full(n_dims, int(bins), dtype=np.int64)
    else:
        arr = np.asarray(bins)
        if arr.shape != (n_dims,) or not np.issubdtype(arr.dtype, np.integer):
            raise TypeError(
                f"bins must be an int or {n_dims} ints (one per observation dimension), got {describe(bins)}"
            )
        counts = arr.astype(np.int64)
    if counts.min() < 1:
        d = int(np.argmin(counts))
        raise ValueError(f"bins must be >= 1 in every dimension, got {int(counts[d])} in dimension {d}")
    return counts


def uniform_edges(low: Any, high: Any, bins: Any) -> list[np.ndarray]:
    """Bin edges of ``bins[i]`` equal bins between ``low[i]`` and ``high[i]`` per dimension.

    Args:
        low, high: ``(d,)`` finite bounds with ``low < high``.
        bins: an int or ``(d,)`` ints >= 1.

    Returns:
        ``d`` arrays of ``bins[i] + 1`` increasing edges, the first ``low[i]`` and the last
        ``high[i]``.
    """
    lo = np.atleast_1d(_floats(low, name="low"))
    hi = np.atleast_1d(_floats(high, name="high"))
    if lo.ndim != 1 or lo.shape != hi.shape:
        raise ValueError(f"low and high must be (d,) arrays of one shape, got {lo.shape} and {hi.shape}")
    bad = ~(np.isfinite(lo) & np.isfinite(hi) & (np.abs(lo) < UNBOUNDED) & (np.abs(hi) < UNBOUNDED))
    if bad.any():
        d = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"low and high must be finite (|bound| < {UNBOUNDED:g}) in every dimension, got "
            f"[{lo[d]}, {hi[d]}] in dimension {d}: pass finite bounds for it"
        )
    if np.any(lo >= hi):
        d = int(np.flatnonzero(lo >= hi)[0])
        raise ValueError(f"low must be < high in every dimension, got [{lo[d]}, {hi[d]}] in dimension {d}")
    counts = _check_bins(bins, lo.size)
    edges = [np.linspace(lo[d], hi[d], int(counts[d]) + 1) for d in range(lo.size)]
    for d, e in enumerate(edges):
        if np.any(np.diff(e) <= 0):  # bins narrower than the spacing of floats there
            raise ValueError(
                f"dimension {d} cannot be cut into {int(counts[d])} bins: [{lo[d]!r}, {hi[d]!r}] is too "
                f"narrow for float64 at that magnitude ({int(np.sum(np.diff(e) <= 0))} edges would "
                "repeat); use fewer bins or a wider range"
            )
    return edges


def quantile_edges(observations: Any, bins: Any) -> list[np.ndarray]:
    """Bin edges at the empirical quantiles of recorded observations, per dimension.

    Each dimension's ``bins[i]`` bins hold about equally many of the observations; the
    outer edges are the smallest and largest values seen. Repeated quantiles (a
    dimension with few distinct values) are merged, so a dimension may get fewer bins
    than asked: the edges returned say how many it got.

    Args:
        observations: ``(T, d)`` finite observations, ``T >= 2``.
        bins: an int or ``(d,)`` ints >= 1.

    Returns:
        ``d`` arrays of at least 2 increasing edges.
    """
    obs = _floats(observations, name="observations")
    if obs.ndim != 2 or obs.shape[0] < 2:
        raise ValueError(f"observations must be a (T, d) array with T >= 2, got {describe(obs)}")
    if not np.all(np.isfinite(obs)):
        t, d = np.argwhere(~np.isfinite(obs))[0]
        raise ValueError(f"observations must be finite, got {obs[t, d]} at row {t}, dimension {d}")
    counts = _check_bins(bins, obs.shape[1])
    edges = []
    for d in range(obs.shape[1]):
        e = np.unique(np.quantile(obs[:, d], np.linspace(0.0, 1.0, int(counts[d]) + 1)))
        if e.size < 2:  # a constant dimension: one bin around its value, wider than its ulp
            w = max(0.5, 4.0 * float(np.spacing(abs(e[0]))))
            e = np.array([e[0] - w, e[0] + w])
            if not (np.all(np.isfinite(e)) and e[0] < e[1]):
                raise ValueError(
                    f"observations are constant in dimension {d} at {obs[0, d]!r}, too close to the "
                    "largest float for a bin around it"
                )
        edges.append(e)
    return edges


class DiscretizeObservation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """A ``Box`` observation as a ``Discrete`` state: per-dimension bins, numbered row-major.

    Dimension ``i`` has edges ``e_i[0] < ... < e_i[n_i]``; a value ``x`` falls in bin
    ``j`` when ``e_i[j] <= x < e_i[j+1]``, and values below ``e_i[1]`` or at least
    ``e_i[n_i - 1]`` go to the edge bins (so anything outside the bounds is clipped to
    the first or last bin). The state of a cell ``(j_0, ..., j_{d-1})`` is its row-major
    index (``numpy.ravel_multi_index``); :meth:`bin_centres` gives each state's centre.

    With ``terminal_state=True`` one more state, ``terminal_index = prod(n_i)``, is the
    observation of every *terminating* step. The library's termination convention (a
    state entered by a terminating transition is a self-looping terminal state) then
    holds exactly, where otherwise the bin of a terminating observation may also be
    entered by steps that go on.

    The observation space becomes ``Discrete(S)``, so :class:`~centroid_gym.ExpertRecorder`,
    :func:`~centroid_gym.estimate_centroid`, :class:`~centroid_gym.CentroidReward` and
    :class:`~centroid_gym.QLearning` work on the wrapped environment as on a tabular one.
    The raw observation is kept in ``info["raw_observation"]``.

    Args:
        env: an environment with a 1-D ``Box`` observation space.
        bins: bins per dimension (an int for all, or one per dimension), each >= 1;
            ignored when ``edges`` is given.
        low, high: optional ``(d,)`` bounds of the uniform bins; ``None`` (or a NaN
            entry) takes the space's bound, which must then be finite (see
            :data:`UNBOUNDED`).
        edges: optional per-dimension increasing edges (for instance
            :func:`quantile_edges` of recorded observations), overriding ``bins``,
            ``low`` and ``high``.
        terminal_state: add the terminal state described above.

    Raises:
        TypeError: if the observation space is not a 1-D ``Box``.
        ValueError: on zero or negative bins, an unbounded dimension without a given
            bound, edges that do not increase, and (at ``reset``/``step``) an
            observation holding NaN.
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        bins: int | Sequence[int] = 10,
        low: Any = None,
        high: Any = None,
        edges: Sequence[Any] | None = None,
        terminal_state: bool = False,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, bins=bins, low=low, high=high, edges=edges, terminal_state=terminal_state
        )
        gym.Wrapper.__init__(self, env)
        space = env.observation_space
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise TypeError(f"DiscretizeObservation needs a 1-D Box observation space, got {space!r}")
        d = space.shape[0]
        if edges is None:
            lo = self._bound(low, space.low, "low", d)
            hi = self._bound(high, space.high, "high", d)
            self._edges = uniform_edges(lo, hi, bins)
        else:
            self._edges = self._check_edges(edges, d)
        if not isinstance(terminal_state, bool | np.bool_):
            raise TypeError(f"terminal_state must be a bool, got {describe(terminal_state)}")
        self._shape = tuple(e.size - 1 for e in self._edges)
        self._inner = [e[1:-1] for e in self._edges]  # searchsorted on these clips for free
        n_cells = math.prod(self._shape)  # Python ints: np.prod would wrap around int64
        if n_cells + int(bool(terminal_state)) > np.iinfo(np.int64).max:
            raise ValueError(
                f"the grid of bins {list(self._shape)} has {n_cells} cells"
                f"{' plus the terminal state' if terminal_state else ''}, more than a Discrete space "
                f"(int64) can number ({np.iinfo(np.int64).max}): use fewer bins or dimensions"
            )
        self._n_cells = int(n_cells)
        self._terminal = bool(terminal_state)
        self.observation_space = spaces.Discrete(self._n_cells + int(self._terminal))

    @staticmethod
    def _bound(given: Any, space_bound: np.ndarray, name: str, d: int) -> np.ndarray:
        bound = np.asarray(space_bound, dtype=np.float64).copy()
        if given is not None:
            arr = _floats(given, name=name)
            if arr.shape == ():
                arr = np.full(d, float(arr))
            if arr.shape != (d,):
                raise ValueError(f"{name} must be a number or a ({d},) array, got {describe(given)}")
            take = ~np.isnan(arr)
            bound[take] = arr[take]
        bad = ~np.isfinite(bound) | (np.abs(bound) >= UNBOUNDED)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"dimension {i} of the observation space is unbounded ({name} = {bound[i]:g}): pass "
                f"{name}=... with a finite bound for it (or edges=quantile_edges(observations, bins))"
            )
        return bound

    @staticmethod
    def _check_edges(edges: Any, d: int) -> list[np.ndarray]:
        if isinstance(edges, np.ndarray) and edges.ndim == 2:
            edges = list(edges)
        if not isinstance(edges, Sequence) or len(edges) != d:
            raise TypeError(
                f"edges must be a sequence of {d} arrays (one per dimension), got {describe(edges)}"
            )
        out = []
        for i, e in enumerate(edges):
            arr = _floats(e, name=f"edges[{i}]")
            if arr.ndim != 1 or arr.size < 2 or not np.all(np.isfinite(arr)) or np.any(np.diff(arr) <= 0):
                raise ValueError(
                    f"edges[{i}] must hold at least 2 finite, strictly increasing values, got {describe(arr)}"
                )
            out.append(arr.copy())
        return out

    # -- the mapping ---------------------------------------------------------------------
    @property
    def edges(self) -> list[np.ndarray]:
        """Per-dimension edges (copies): ``n_i + 1`` values for ``n_i`` bins."""
        return [e.copy() for e in self._edges]

    @property
    def shape(self) -> tuple[int, ...]:
        """Bins per dimension ``(n_0, ..., n_{d-1})``."""
        return self._shape

    @property
    def n_states(self) -> int:
        """Number of states: ``prod(n_i)``, plus 1 with the terminal state."""
        return int(self.observation_space.n)

    @property
    def terminal_index(self) -> int | None:
        """The state of terminating steps, or ``None`` without ``terminal_state``."""
        return self._n_cells if self._terminal else None

    def index(self, observations: Any) -> np.ndarray | int:
        """The state of each observation (never the terminal state).

        Args:
            observations: ``(d,)`` one observation or ``(n, d)`` a batch.

        Returns:
            an ``int`` for one observation, an ``(n,)`` int64 array for a batch.

        Raises:
            ValueError: on a wrong shape or a NaN entry.
        """
        obs = _floats(observations, name="observations")
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        d = len(self._edges)
        if batch.ndim != 2 or batch.shape[1] != d:
            raise ValueError(f"observations must have shape ({d},) or (n, {d}), got shape {obs.shape}")
        if np.isnan(batch).any():
            t, i = np.argwhere(np.isnan(batch))[0]
            raise ValueError(
                f"observation must not hold NaN, got NaN in dimension {i}"
                + ("" if single else f" of row {t}")
            )
        cells = tuple(np.searchsorted(self._inner[i], batch[:, i], side="right") for i in range(d))
        idx = np.ravel_multi_index(cells, self._shape).astype(np.int64)
        return int(idx[0]) if single else idx

    def bin_centres(self) -> np.ndarray:
        """``(prod(n_i), d)``: the centre of each cell, row ``s`` for state ``s`` (the
        terminal state, having no cell, has no row)."""
        mids = [(e[:-1] + e[1:]) / 2.0 for e in self._edges]
        grids = np.meshgrid(*mids, indexing="ij")
        return np.stack([g.ravel() for g in grids], axis=1)

    def centre(self, state: int) -> np.ndarray:
        """The centre ``(d,)`` of one state's cell (inverse of :meth:`index` up to the bin)."""
        s = check_int(state, name="state", minimum=0)
        if s >= self._n_cells:
            raise ValueError(f"state must be a cell in [0, {self._n_cells}), got {s}")
        cell = np.unravel_index(s, self._shape)
        return np.array([(e[j] + e[j + 1]) / 2.0 for e, j in zip(self._edges, cell, strict=True)])

    def reward_fn(self, reward: Any) -> Callable[[Any, Any], np.ndarray]:
        """A batched ``reward(obs (n, d), action (n,)) -> (n,)`` that looks up a tabular
        reward (an ``(S, A)`` array or a :class:`~centroid_gym.Centroid`) at the state of
        each raw observation: the discretised centroid, for
        :class:`centroid_gym.learned.LearnedCentroidReward` or any agent that observes
        the raw ``Box``."""
        table = _floats(reward, name="reward")
        if table.ndim != 2 or table.shape[0] != self.n_states or not np.all(np.isfinite(table)):
            raise ValueError(f"reward must be a finite ({self.n_states}, A) array, got {describe(table)}")
        table.setflags(write=False)
        n_actions = table.shape[1]

        def fn(obs: Any, action: Any) -> np.ndarray:
            states = np.atleast_1d(self.index(obs))
            a = np.asarray(action)
            # Integers in range only: a cast would truncate 1.7, a negative index wrap around.
            if a.dtype.kind not in "iu" or a.size != states.size:
                raise TypeError(
                    f"action must be {states.size} integer(s), one per observation, got {describe(action)}"
                )
            a = a.astype(np.int64).reshape(states.shape)
            if a.min() < 0 or a.max() >= n_actions:
                raise ValueError(f"action must lie in [0, {n_actions}), got {a.min()}..{a.max()}")
            return table[states, a]

        return fn

    # -- the environment -----------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict]:
        """Reset and return the state of the first observation."""
        obs, info = self.env.reset(seed=seed, options=options)
        info["raw_observation"] = obs
        return self.index(obs), info

    def step(self, action: Any) -> tuple[int, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step and return the state of the observation (the terminal state when the step
        terminates and ``terminal_state`` is set)."""
        # Integers only, as in every wrapper: step(1.7) or step(True) would run action 1.
        obs, reward, terminated, truncated, info = self.env.step(check_action(action))
        info["raw_observation"] = obs
        if terminated and self._terminal:
            if np.isnan(np.asarray(obs, dtype=np.float64)).any():
                raise ValueError("observation must not hold NaN, got NaN on a terminating step")
            return self._n_cells, reward, terminated, truncated, info
        return self.index(obs), reward, terminated, truncated, info

    def __repr__(self) -> str:
        return f"<DiscretizeObservation{self._shape}{self.env}>"
