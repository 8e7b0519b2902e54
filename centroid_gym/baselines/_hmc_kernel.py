"""Compiled kernels of :mod:`centroid_gym.baselines.birl_hmc`: ``Q*(r)`` by policy
iteration on an explicit inverse of ``W = I - gamma P_pi`` (Sherman-Morrison updates),
the potential and its gradient, and a whole leapfrog trajectory.

A leapfrog step on the benchmark's grids touches a few hundred numbers a few times: in
numpy its cost is the per-call overhead of some thirty array operations (250-800 us for
500 coordinates), compiled it is the arithmetic (tens of microseconds). The transition
matrix comes as the CSR arrays of ``P`` restricted to the live states, ``(L A, L)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Sherman-Morrison updates of the inverse before it is recomputed (bounds round-off).
REFRESH = 400


@njit(cache=True)
def rebuild(Winv, pol, upd, indptr, indices, data, gamma):  # pragma: no cover - compiled
    """``Winv`` := the inverse of ``I - gamma P_pol``, from scratch."""
    L = pol.size
    A = (indptr.size - 1) // L
    W = np.eye(L)
    for l in range(L):
        i = l * A + pol[l]
        for k in range(indptr[i], indptr[i + 1]):
            W[l, indices[k]] -= gamma * data[k]
    Winv[:, :] = np.linalg.inv(W)
    upd[0] = 0


@njit(cache=True)
def switch(Winv, pol, upd, l, a, indptr, indices, data, gamma):  # pragma: no cover - compiled
    """Row ``l`` of ``W`` becomes that of action ``a``: ``W + e_l v^T`` with ``v = -gamma
    (P[l, a] - P[l, pol[l]])``, so ``W^-1 -= (W^-1 e_l)(v^T W^-1) / (1 + v^T W^-1 e_l)``."""
    L = pol.size
    A = (indptr.size - 1) // L
    vW = np.zeros(L)
    i, j = l * A + a, l * A + pol[l]
    for k in range(indptr[i], indptr[i + 1]):
        c, row = -gamma * data[k], indices[k]
        for y in range(L):
            vW[y] += c * Winv[row, y]
    for k in range(indptr[j], indptr[j + 1]):
        c, row = gamma * data[k], indices[k]
        for y in range(L):
            vW[y] += c * Winv[row, y]
    c = 1.0 / (1.0 + vW[l])
    col = Winv[:, l].copy()
    # Plain loops: numpy's row temporaries cost more than the arithmetic at this size.
    for x in range(L):
        f = col[x] * c
        if f != 0.0:
            for y in range(L):
                Winv[x, y] -= f * vW[y]
    pol[l] = a
    upd[0] += 1


@njit(cache=True)
def q_star(r, Winv, pol, upd, indptr, indices, data, gamma):  # pragma: no cover - compiled
    """``Q*(r)`` ``(L, A)`` by policy iteration from ``pol`` (left optimal in ``pol``)."""
    L, A = r.shape
    Q = np.empty((L, A))
    rpi = np.empty(L)
    best = np.empty(L, dtype=np.int64)
    changed = np.empty(L, dtype=np.int64)
    for _ in range(10 * L + 10):  # policy iteration terminates; this only bounds it
        for l in range(L):
            rpi[l] = r[l, pol[l]]
        V = Winv @ rpi
        qmax = 0.0
        for l in range(L):
            for a in range(A):
                i = l * A + a
                s = 0.0
                for k in range(indptr[i], indptr[i + 1]):
                    s += data[k] * V[indices[k]]
                Q[l, a] = r[l, a] + gamma * s
                qmax = max(qmax, abs(Q[l, a]))
        # Keep the current action where it ties the best (no flip-flop on round-off).
        tol = 1e-12 * (1.0 + qmax)
        n = 0
        for l in range(L):
            b = 0
            for a in range(1, A):
                if Q[l, a] > Q[l, b]:
                    b = a
            best[l] = b
            if Q[l, b] > Q[l, pol[l]] + tol:
                changed[n] = l
                n += 1
        if n == 0:
            return Q
        if n > L // 4 or upd[0] + n > REFRESH:
            for j in range(n):
                pol[changed[j]] = best[changed[j]]
            rebuild(Winv, pol, upd, indptr, indices, data, gamma)
        else:
            for j in range(n):
                switch(Winv, pol, upd, changed[j], best[changed[j]], indptr, indices, data, gamma)
    raise RuntimeError("policy iteration did not terminate (a bug)")


@njit(cache=True)
def potential(u, value, Winv, pol, upd, indptr, indices, data, N, Ns, gamma, beta):  # pragma: no cover
    """``(U, dU/du)`` at ``r = tanh(u)``: minus the log posterior of ``u`` (``nan``
    unless ``value``) and its gradient."""
    L, A = u.shape
    r = np.empty((L, A))
    for l in range(L):
        for a in range(A):
            r[l, a] = math.tanh(u[l, a])
    Q = q_star(r, Winv, pol, upd, indptr, indices, data, gamma)
    grad = np.empty((L, A))
    loglik = 0.0
    for l in range(L):
        m = Q[l, pol[l]] / beta  # the row maximum: the optimal action's
        se = 0.0
        for a in range(A):
            e = math.exp(Q[l, a] / beta - m)
            grad[l, a] = e
            se += e
        for a in range(A):
            grad[l, a] = (N[l, a] - Ns[l] / se * grad[l, a]) / beta  # d loglik / dQ
            loglik += N[l, a] * Q[l, a] / beta
        loglik -= Ns[l] * (m + math.log(se))
    # Through V = W^-1 r_pi: d loglik / d r_pi = W^-T (gamma P^T g_Q).
    t = np.zeros(L)
    for l in range(L):
        for a in range(A):
            i = l * A + a
            g = gamma * grad[l, a]
            for k in range(indptr[i], indptr[i + 1]):
                t[indices[k]] += data[k] * g
    w = t @ Winv
    for l in range(L):
        grad[l, pol[l]] += w[l]
    # dr/du = 1 - r^2, and log((1 - tanh(u)^2) / 2) has the derivative -2 tanh(u).
    G = np.empty((L, A))
    logprior = 0.0
    for l in range(L):
        for a in range(A):
            x = r[l, a]
            G[l, a] = 2.0 * x - grad[l, a] * (1.0 - x * x)
            if value:
                y = abs(u[l, a])  # log(1 - tanh(u)^2) = -2 log cosh(u), without overflow
                logprior -= 2.0 * (y + math.log1p(math.exp(-2.0 * y)) - math.log(2.0))
    if not value:
        return math.nan, G
    return -(loglik + logprior), G


@njit(cache=True)
def trajectory(u, p, G, eps, n, minv, Winv, pol, upd, indptr, indices, data, N, Ns, gamma,
               beta):  # pragma: no cover - compiled
    """``n`` leapfrog steps of size ``eps`` from ``(u, p)`` with gradient ``G``: the end
    point ``(u, p, G, U)``, ``U = inf`` if the gradient stopped being finite."""
    L, A = u.shape
    u, p = u.copy(), p.copy()
    for l in range(L):
        for a in range(A):
            p[l, a] -= 0.5 * eps * G[l, a]
    U = math.nan
    for k in range(n):
        for l in range(L):
            for a in range(A):
                u[l, a] += eps * minv[l, a] * p[l, a]
        last = k == n - 1
        U, G = potential(u, last, Winv, pol, upd, indptr, indices, data, N, Ns, gamma, beta)
        if not np.isfinite(G).all():
            return u, p, G, math.inf
        h = 0.5 * eps if last else eps
        for l in range(L):
            for a in range(A):
                p[l, a] -= h * G[l, a]
    return u, p, G, U
