"""Small MDPs shared by the tests."""

from __future__ import annotations

import numpy as np

import centroid_gym as cg


def grid(
    rows: int,
    cols: int,
    *,
    gamma: float = 0.9,
    start: int | None = 0,
    slip: float = 0.0,
    reverse: bool = False,
    n_actions: int = 5,
) -> cg.TabularMDP:
    """A ``rows x cols`` grid, state ``r * cols + c`` (row-major).

    Actions left/right/up/down/stay (the first ``n_actions`` of them) move one cell,
    walls at the border (a move off the grid stays); ``reverse`` flips every arrow.
    With ``slip``, each move happens with probability ``1 - slip`` and otherwise the
    next state is uniform over all states. The start is state ``start``, or uniform
    when ``start`` is None.
    """
    S = rows * cols
    r, c = np.divmod(np.arange(S), cols)
    moves = np.array([(0, -1), (0, 1), (-1, 0), (1, 0), (0, 0)])[:n_actions] * (-1 if reverse else 1)
    nr = np.clip(r[:, None] + moves[:, 0], 0, rows - 1)
    nc = np.clip(c[:, None] + moves[:, 1], 0, cols - 1)
    P = np.zeros((S, n_actions, S))
    P[np.arange(S)[:, None], np.arange(n_actions), nr * cols + nc] = 1.0 - slip
    P += slip / S
    initial = np.full(S, 1.0 / S) if start is None else np.eye(S)[start]
    return cg.TabularMDP(P, initial, gamma)
