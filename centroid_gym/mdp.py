"""The tabular MDP without reward, ``M = (S, A, mu0, P, gamma)``, and its construction
from Gymnasium environments.

Termination convention (used by the recorder, the reward wrapper and the evaluation):
a Gymnasium episode that *terminates* on entering state ``s'`` is modelled in the
discounted infinite-horizon MDP by making ``s'`` **terminal**: it loops on itself under
every action and earns nothing under any reward, so ``V(s') = 0``. The planners apply
this by zeroing every reward (and cost) on terminal states, which matches the
environment, where no action is ever taken after termination. A state entered both by
terminating and by non-terminating transitions cannot be modelled this way without
extra memory and is refused. Truncation (a time limit) is not part of the model: the
model is the infinite-horizon discounted problem the paper studies.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from centroid_gym._checks import PROB_ATOL, as_float_array, check_gamma, check_real, describe

__all__ = ["TabularMDP", "TabularModel", "check_mdp"]


class TabularMDP:
    """A finite MDP without reward: transitions ``P``, start distribution ``mu0`` and
    discount ``gamma`` (the paper's ``M``; its ``s0`` is the one-hot ``mu0``).

    Args:
        transitions: ``(S, A, S)`` dense array with ``P[s, a, s']``, or a ``scipy.sparse``
            matrix of shape ``(S*A, S)`` whose row ``s*A + a`` is ``P(. | s, a)``. Both give
            identical results; sparse is what lets the planners scale.
        initial: ``(S,)`` start distribution ``mu0``.
        gamma: discount factor in ``[0, 1)``.
        terminal: ``(S,)`` bool, states where the episode has ended (see the module's
            termination convention). Their rows must be self-loops. Default: none.

    Raises:
        ValueError, TypeError: on a wrong shape, a non-finite or negative probability,
            a row that does not sum to 1 (naming the first ``(s, a)`` and its sum), an
            ``initial`` that is not a distribution, or ``gamma`` outside ``[0, 1)``.
    """

    __slots__ = ("_P", "_gamma", "_initial", "_n_actions", "_n_states", "_terminal")

    def __init__(
        self,
        transitions: Any,
        initial: Any,
        gamma: float,
        *,
        terminal: Any = None,
    ) -> None:
        self._P, self._n_states, self._n_actions = _check_transitions(transitions)
        self._initial = _check_initial(initial, self._n_states)
        self._gamma = check_gamma(gamma)
        self._terminal = self._check_terminal(terminal)

    # -- views -------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """Number of states ``S``."""
        return self._n_states

    @property
    def n_actions(self) -> int:
        """Number of actions ``A``."""
        return self._n_actions

    @property
    def gamma(self) -> float:
        """Discount factor."""
        return self._gamma

    @property
    def initial(self) -> np.ndarray:
        """Start distribution ``mu0: (S,)`` (read-only)."""
        return self._initial

    @property
    def terminal(self) -> np.ndarray:
        """``(S,)`` bool mask of terminal states (read-only)."""
        return self._terminal

    @property
    def is_sparse(self) -> bool:
        """Whether the transitions are stored as a sparse ``(S*A, S)`` matrix."""
        return sp.issparse(self._P)

    @property
    def P(self) -> np.ndarray | sp.csr_array:
        """Transitions as an ``(S*A, S)`` matrix (dense array or CSR), row ``s*A + a``.

        Read-only: shared by every MDP derived with :meth:`with_initial` or
        :meth:`with_gamma`.
        """
        return self._P

    def dense_transitions(self) -> np.ndarray:
        """Transitions as a dense ``(S, A, S)`` array (a copy when stored sparse)."""
        P = self._P.toarray() if sp.issparse(self._P) else self._P
        return P.reshape(self._n_states, self._n_actions, self._n_states)

    def sparse_transitions(self) -> sp.csr_array:
        """Transitions as a CSR ``(S*A, S)`` matrix."""
        return self._P if sp.issparse(self._P) else sp.csr_array(self._P)

    def expected_next(self, values: np.ndarray) -> np.ndarray:
        """``sum_s' P(s'|s, a) values[s']`` for ``values: (S,)`` or ``(S, k)``.

        Returns ``(S, A)`` or ``(S, A, k)``.
        """
        out = self._P @ values
        return out.reshape(self._n_states, self._n_actions, *values.shape[1:])

    # -- derived MDPs, sharing the transitions -----------------------------------------
    def with_initial(self, initial: Any) -> TabularMDP:
        """The same MDP with another start distribution (transitions not copied).

        ``initial`` is an ``(S,)`` distribution or a state index (one-hot).
        """
        if isinstance(initial, bool) or (np.ndim(initial) == 0 and not isinstance(initial, int | np.integer)):
            raise TypeError(
                f"initial must be a state index (int) or a distribution of shape ({self._n_states},), "
                f"got {describe(initial)}"
            )
        if isinstance(initial, int | np.integer):
            if not 0 <= int(initial) < self._n_states:
                raise ValueError(
                    f"initial state must be in [0, {self._n_states}), got {int(initial)}"
                )
            dist = np.zeros(self._n_states)
            dist[int(initial)] = 1.0
            initial = dist
        return self._replace(initial=_check_initial(initial, self._n_states))

    def with_gamma(self, gamma: float) -> TabularMDP:
        """The same MDP with another discount (transitions not copied)."""
        return self._replace(gamma=check_gamma(gamma))

    def _replace(self, **fields: Any) -> TabularMDP:
        new = object.__new__(TabularMDP)
        for slot in TabularMDP.__slots__:
            object.__setattr__(new, slot, getattr(self, slot))
        for key, value in fields.items():
            object.__setattr__(new, f"_{key}", value)
        return new

    def _check_terminal(self, terminal: Any) -> np.ndarray:
        S, A = self._n_states, self._n_actions
        if terminal is None:
            mask = np.zeros(S, dtype=bool)
        else:
            mask = np.asarray(terminal)
            if mask.shape != (S,) or mask.dtype != np.bool_:
                raise ValueError(f"terminal must be a bool array of shape ({S},), got {describe(mask)}")
            mask = mask.copy()
        term = np.flatnonzero(mask)
        if term.size:
            rows = (term[:, None] * A + np.arange(A)).ravel()
            self_loop = np.asarray(self._P[rows, np.repeat(term, A)]).ravel()
            off = np.flatnonzero(np.abs(self_loop - 1.0) > PROB_ATOL)
            if off.size:
                s, a = divmod(int(rows[off[0]]), A)
                raise ValueError(
                    f"terminal state {s} must loop on itself, but P({s} | {s}, {a}) = "
                    f"{self_loop[off[0]]:.12g}"
                )
        mask.setflags(write=False)
        return mask

    # -- construction from environments ------------------------------------------------
    @staticmethod
    def from_env(env: Any, *, gamma: float = 0.99, initial: Any = None) -> TabularModel:
        """The tabular model of a Gymnasium environment.

        Works for any environment that offers ``tabular_model(gamma=...)`` (every
        environment and shift wrapper of ``centroid_envs``; looked up through the wrapper
        chain), and for any whose unwrapped environment has the toy-text table
        ``P[s][a] = [(prob, next, reward, terminated), ...]`` (FrozenLake, CliffWalking,
        Taxi). Terminating transitions follow the module's termination convention.

        Args:
            env: a Gymnasium environment (wrapped or not).
            gamma: the discount of the model (Gymnasium environments have none).
            initial: optional ``(S,)`` start distribution overriding the environment's.

        Returns:
            ``TabularModel(mdp, reward, cost)``: ``reward: (S, A)`` is the expected
            immediate reward ``sum_s' P(s'|s,a) R(s,a,s')`` (zero on terminal states) and
            ``cost: (S, A)`` the environment's cost (zeros when it has none).

        Raises:
            TypeError: if the environment has neither a ``tabular_model`` method nor a
                toy-text ``P`` table.
        """
        model_fn = _find_attr(env, "tabular_model")
        if model_fn is not None:
            model = model_fn(gamma=gamma)
            if not isinstance(model, TabularModel):
                raise TypeError(
                    f"env.tabular_model() must return a TabularModel, got {describe(model)}"
                )
        else:
            model = _from_toy_text(env, gamma)
        if initial is not None:
            model = model._replace(mdp=model.mdp.with_initial(initial))
        return model

    def __repr__(self) -> str:
        kind = "sparse" if self.is_sparse else "dense"
        return (
            f"TabularMDP(n_states={self._n_states}, n_actions={self._n_actions}, "
            f"gamma={self._gamma}, {kind}, terminal={int(self._terminal.sum())})"
        )


def check_mdp(mdp: Any, *, name: str = "mdp") -> TabularMDP:
    """``mdp`` itself, after checking that it is a :class:`TabularMDP` (``TypeError``
    naming ``name`` otherwise)."""
    if not isinstance(mdp, TabularMDP):
        raise TypeError(f"{name} must be a TabularMDP, got {describe(mdp)}")
    return mdp


class TabularModel(NamedTuple):
    """What an environment's tabular model consists of (unpack it as a tuple)."""

    mdp: TabularMDP
    """The MDP without reward."""
    reward: np.ndarray
    """``(S, A)`` expected immediate reward of the environment (its true reward)."""
    cost: np.ndarray
    """``(S, A)`` cost array (zeros when the environment has no cost)."""


# -- helpers -----------------------------------------------------------------------------
def _check_transitions(transitions: Any) -> tuple[np.ndarray | sp.csr_array, int, int]:
    check_real(transitions, name="transitions")
    if sp.issparse(transitions):
        if transitions.ndim != 2:
            raise ValueError(f"sparse transitions must be 2-D (S*A, S), got {describe(transitions)}")
        n_rows, S = transitions.shape
        if S == 0 or n_rows % S != 0 or n_rows == 0:
            raise ValueError(
                f"sparse transitions must have shape (S*A, S) with A >= 1, got shape "
                f"{transitions.shape}"
            )
        A = n_rows // S
        P = sp.csr_array(transitions, dtype=np.float64, copy=True)
        P.sum_duplicates()
        values = P.data
        if not np.all(np.isfinite(values)):
            raise ValueError("transitions must be finite, got a NaN or infinite entry")
        if values.size and values.min() < 0:
            row = int(np.searchsorted(P.indptr, np.flatnonzero(values < 0)[0], side="right") - 1)
            s, a = divmod(row, A)
            raise ValueError(f"transitions must be non-negative, got a negative entry at (s, a) = ({s}, {a})")
        P.eliminate_zeros()
        if P.indices.dtype != np.int32 and P.nnz < 2**31 and max(P.shape) < 2**31:
            P.indices = P.indices.astype(np.int32)
            P.indptr = P.indptr.astype(np.int32)
        sums = np.asarray(P.sum(axis=1)).ravel()
    else:
        dense = as_float_array(transitions, name="transitions")
        if dense.ndim != 3 or dense.shape[0] != dense.shape[2] or 0 in dense.shape:
            raise ValueError(
                f"dense transitions must have shape (S, A, S) with S, A >= 1, got shape {dense.shape}"
            )
        S, A, _ = dense.shape
        if dense.min() < 0:
            s, a, _ = np.argwhere(dense < 0)[0]
            raise ValueError(
                f"transitions must be non-negative, got {dense[s, a].min()} at (s, a) = ({s}, {a})"
            )
        P = np.ascontiguousarray(dense.reshape(S * A, S)).copy()
        P.setflags(write=False)
        sums = P.sum(axis=1)
    off = np.flatnonzero(np.abs(sums - 1.0) > PROB_ATOL)
    if off.size:
        s, a = divmod(int(off[0]), A)
        raise ValueError(
            f"transitions P(. | s, a) must sum to 1 for every (s, a), but (s, a) = ({s}, {a}) "
            f"sums to {sums[off[0]]:.12g}"
        )
    return P, S, A


def _check_initial(initial: Any, n_states: int) -> np.ndarray:
    mu = as_float_array(initial, name="initial")
    if mu.shape != (n_states,):
        raise ValueError(f"initial must be a distribution of shape ({n_states},), got shape {mu.shape}")
    if mu.min() < 0 or abs(mu.sum() - 1.0) > PROB_ATOL:
        raise ValueError(
            f"initial must be a probability vector (non-negative, summing to 1), got min "
            f"{mu.min():.6g} and sum {mu.sum():.12g}"
        )
    mu = mu.copy()
    mu.setflags(write=False)
    return mu


def _find_attr(env: Any, name: str) -> Any:
    """A method defined somewhere along the Gymnasium wrapper chain, or ``None``."""
    current = env
    while current is not None:
        if callable(getattr(type(current), name, None)):
            return getattr(current, name)
        inner = getattr(current, "env", None)
        current = inner if inner is not current else None
    return None


def reachable(graph: sp.csr_array, starts: np.ndarray) -> np.ndarray:
    """States reachable from ``starts`` along the nonzero pattern of ``graph: (S, S)``.

    Returns ``(S,)`` bool. Breadth-first search from an extra node linked to every start.
    """
    S = graph.shape[0]
    starts = np.asarray(starts, dtype=np.int64)
    src = sp.csr_array((np.ones(starts.size), (np.full(starts.size, S), starts)), shape=(S + 1, S + 1))
    big = sp.block_array([[graph, None], [None, sp.csr_array((1, 1))]], format="csr") + src
    order = csgraph.breadth_first_order(big, S, directed=True, return_predecessors=False)
    mask = np.zeros(S + 1, dtype=bool)
    mask[order] = True
    return mask[:S]


def _from_toy_text(env: Any, gamma: float) -> TabularModel:
    unwrapped = getattr(env, "unwrapped", env)
    table = getattr(unwrapped, "P", None)
    if not isinstance(table, dict):
        raise TypeError(
            "env must have a tabular model: a tabular_model() method or a toy-text table "
            f"unwrapped.P[s][a] = [(prob, next, reward, terminated), ...]; {type(unwrapped).__name__} "
            "has neither"
        )
    S, A = len(table), len(table[0])
    rows, cols, probs, rewards, ends = [], [], [], [], []
    for s in range(S):
        if len(table[s]) != A:
            raise ValueError(f"env.unwrapped.P[{s}] has {len(table[s])} actions, expected {A}")
        for a in range(A):
            for prob, nxt, rew, done in table[s][a]:
                rows.append(s * A + a)
                cols.append(int(nxt))
                probs.append(float(prob))
                rewards.append(float(rew))
                ends.append(bool(done))
    rows_a, cols_a = np.asarray(rows), np.asarray(cols)
    probs_a, rewards_a, ends_a = np.asarray(probs), np.asarray(rewards), np.asarray(ends)
    live = probs_a > 0
    # Terminal: entered by a terminating transition. Entering it otherwise is refused.
    terminal = np.zeros(S, dtype=bool)
    terminal[cols_a[live & ends_a]] = True
    # A non-terminating entry into a terminal state breaks the convention, unless it
    # comes from a state that cannot be reached from the start without terminating
    # (Taxi's "already delivered" states, for one).
    src = rows_a // A
    step = live & ~ends_a & ~terminal[src]
    graph = sp.csr_array((np.ones(int(step.sum())), (src[step], cols_a[step])), shape=(S, S))
    starts = np.flatnonzero(np.asarray(getattr(unwrapped, "initial_state_distrib", np.ones(S))) > 0)
    reach = reachable(graph, starts)
    mixed = step & terminal[cols_a] & reach[src]
    if mixed.any():
        s, a = divmod(int(rows_a[mixed][0]), A)
        raise ValueError(
            f"state {int(cols_a[mixed][0])} is entered both by terminating transitions and by a "
            f"non-terminating one (from (s, a) = ({s}, {a})); the termination convention needs "
            "terminal states that are only entered by terminating transitions"
        )
    reward = np.bincount(rows_a, weights=probs_a * rewards_a, minlength=S * A).reshape(S, A)
    keep = ~terminal[rows_a // A]
    P = sp.coo_array(
        (probs_a[keep], (rows_a[keep], cols_a[keep])), shape=(S * A, S)
    ).tocsr()
    term = np.flatnonzero(terminal)
    loops = sp.coo_array(
        (np.ones(term.size * A), ((term[:, None] * A + np.arange(A)).ravel(), np.repeat(term, A))),
        shape=(S * A, S),
    )
    P = (P + loops).tocsr()
    reward[terminal] = 0.0
    initial = getattr(unwrapped, "initial_state_distrib", None)
    if initial is None:
        raise TypeError(
            f"{type(unwrapped).__name__} has no initial_state_distrib; pass initial= to from_env"
        )
    mdp = TabularMDP(P, np.asarray(initial, dtype=np.float64), gamma, terminal=terminal)
    return TabularModel(mdp, reward, np.zeros((S, A)))
