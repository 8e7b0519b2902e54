"""Monte Carlo checks of the paper's theorems, by brute force that shares no code with
the library.

Each check samples rewards uniformly in a box that contains the set under study, keeps
the samples that belong to it (membership decided by this file's own tiny planners:
enumeration of deterministic policies with exact linear solves, or a vectorised soft /
hard value iteration) and compares the sample mean, or the fraction kept, with the
closed form:

* ``thr: centroid OPT``: the centroid of ``R^OPT_M`` intersected with the expert's
  feasible set, against ``centroid_gym.exact_centroid(..., model="opt")``.
* ``prop: counterexample OPT``: the volume the hypercube ``[-1, 1]^4`` gives to "always
  a1" in the two-state MDP of the appendix is 8/3 out of 16 (gamma -> 1), not 4.
* ``prop: same vol OPT``: under ``R^OPT_M`` every deterministic policy gets the volume
  ``2^S C1^S C2^(S(A-1))``.
* ``thr: centroid MCE`` and ``thr: centroid BIRL``: on the S-dimensional flat of
  Propositions B.2-B.3, sampled through an orthonormal frame of the flat; and
  ``prop: same vol MCE`` / ``prop: same vol BIRL``: two experts, the same volume.
* ``prop: rel hypercube``: the unit hypercube lies in every ``R^m_M``.
* ``prop: bound diff r``: on random instances, the planned values under ``r_hat`` and
  ``r`` differ by at most ``||r_hat - r||_inf / (1 - gamma')``.
* ``thr: sample OPT``: ``N = centroid_gym.sample_bound`` trajectories recover the exact
  OPT centroid in at least ``1 - delta`` of independent batches (and
  ``visit_probability`` matches the frequencies of this file's own sampler).

Run ``python benchmarks/verify_theory.py`` (``--quick`` for a smaller run). It prints a
table and writes ``benchmarks/results/verify_theory.md`` with its figures. The fast
versions of these checks are the tests in ``tests/test_theory.py``, which import the
brute force from this file.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS_DIR as RESULTS
from _results import save_figure, write_text

# -- the brute force: tiny planners in plain numpy ------------------------------------


def deterministic_policies(n_states: int, n_actions: int) -> np.ndarray:
    """Every deterministic policy as a row of actions: ``(A**S, S)`` int64."""
    return np.array(list(itertools.product(range(n_actions), repeat=n_states)), dtype=np.int64)


def policy_matrix(P: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """``P_pi: (S, S)`` of the deterministic policy ``actions: (S,)``; ``P: (S, A, S)``."""
    return P[np.arange(P.shape[0]), actions]


def k_factor(P: np.ndarray, gamma: float, actions: np.ndarray) -> float:
    """``k_pi = |det(I - gamma P_pi)|^(-1/S)`` of the paper's ``R^OPT_M``."""
    S = P.shape[0]
    return float(abs(np.linalg.det(np.eye(S) - gamma * policy_matrix(P, actions))) ** (-1.0 / S))


def reachable_states(P: np.ndarray, policy: np.ndarray, initial: np.ndarray) -> np.ndarray:
    """States reached with positive probability from ``initial`` under ``policy: (S, A)``."""
    step = (np.einsum("sa,sat->st", policy, P) > 0).astype(np.int64)
    seen = np.asarray(initial) > 0
    for _ in range(P.shape[0]):
        seen = seen | (seen.astype(np.int64) @ step > 0)
    return seen


def optimal_values(P: np.ndarray, gamma: float, rewards: np.ndarray) -> np.ndarray:
    """``V*: (N, S)`` for ``rewards: (N, S, A)``, as the elementwise maximum of the exact
    values of all ``A**S`` deterministic policies (one of them is optimal everywhere)."""
    S, A, _ = P.shape
    pols = deterministic_policies(S, A)
    W_inv = np.linalg.inv(np.eye(S)[None] - gamma * P[np.arange(S)[None, :], pols])  # (K, S, S)
    r_pi = rewards[:, np.arange(S)[None, :], pols]  # (N, K, S)
    return np.einsum("kij,nkj->nki", W_inv, r_pi).max(axis=1)


def q_from_values(P: np.ndarray, gamma: float, rewards: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``Q(s, a) = r(s, a) + gamma sum_s' P(s'|s, a) V(s')`` for a batch: ``(N, S, A)``."""
    return rewards + gamma * np.einsum("sat,nt->nsa", P, V)


def value_iteration_batch(
    P: np.ndarray, gamma: float, rewards: np.ndarray, *, soft: float | None = None, tol: float = 1e-12
) -> np.ndarray:
    """``V: (N, S)`` by value iteration for a batch of rewards; ``soft=lambda`` gives the
    soft-optimal (log-sum-exp) values of MCE, ``None`` the hard optimum."""
    V = np.zeros(rewards.shape[:2])
    for _ in range(100_000):
        Q = q_from_values(P, gamma, rewards, V)
        if soft is None:
            V_new = Q.max(axis=2)
        else:
            m = Q.max(axis=2)
            V_new = m + soft * np.log(np.exp((Q - m[..., None]) / soft).sum(axis=2))
        done = np.abs(V_new - V).max() <= tol * max(1.0, np.abs(V_new).max())
        V = V_new
        if done:
            return V
    raise RuntimeError("value iteration did not converge")


def softmax(x: np.ndarray, temperature: float) -> np.ndarray:
    """Row softmax of ``x / temperature`` over the last axis."""
    z = np.exp((x - x.max(axis=-1, keepdims=True)) / temperature)
    return z / z.sum(axis=-1, keepdims=True)


# -- OPT: the SA-dimensional feasible set ---------------------------------------------


class _KeptVolume:
    """The Monte Carlo volume of a sample's kept ``rewards`` among ``n_drawn`` draws from
    a box of volume ``box_volume`` (fields of the dataclasses below)."""

    @property
    def volume(self) -> float:
        """Monte Carlo estimate of the volume of the kept set (S-dimensional on a flat)."""
        return self.box_volume * len(self.rewards) / self.n_drawn

    @property
    def volume_se(self) -> float:
        """Standard error of :attr:`volume` (binomial)."""
        p = len(self.rewards) / self.n_drawn
        return self.box_volume * np.sqrt(p * (1 - p) / self.n_drawn)


@dataclass(frozen=True)
class OptSample(_KeptVolume):
    """Rewards kept by :func:`sample_opt_set`, with what is needed to read them."""

    rewards: np.ndarray
    """Kept rewards: ``(n_kept, S, A)``."""
    policies: np.ndarray
    """The unique optimal deterministic policy of each kept reward: ``(n_kept, S)``."""
    n_drawn: int
    """Number of rewards drawn from the box."""
    box_volume: float
    """Volume of the box the rewards were drawn from."""


def opt_box(
    P: np.ndarray, gamma: float, c1: float, c2: float, fixed: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A box ``[lo, hi]: (S, A)`` that contains ``R^OPT_M`` (intersected with the rewards
    whose optimal action is fixed where ``fixed: (S, A)`` bool is true).

    Every ``r`` in ``R^OPT_M`` is ``V*(s) - gamma P V*(s, a) + A*(s, a)`` with
    ``|V*| <= C1 k_pi`` and ``-C2 <= A* <= 0``, ``A* = 0`` on the optimal action
    (Proposition B.1, as in the proof of ``prop: rel hypercube``). The ``V`` part is
    bounded by ``C1 max_pi k_pi`` times the row's L1 norm ``|1 - gamma p(s|s,a)| +
    gamma (1 - p(s|s,a))``.
    """
    S, A, _ = P.shape
    k_max = max(k_factor(P, gamma, pi) for pi in deterministic_policies(S, A))
    stay = P[np.arange(S), :, np.arange(S)]  # p(s | s, a): (S, A)
    half = c1 * k_max * (np.abs(1 - gamma * stay) + gamma * (1 - stay))
    lo = -half - c2
    if fixed is not None:
        lo = np.where(fixed, -half, lo)
    return lo, half


def sample_opt_set(
    P: np.ndarray,
    gamma: float,
    *,
    c1: float,
    c2: float,
    n: int,
    rng: np.random.Generator,
    initial: np.ndarray | None = None,
    expert: np.ndarray | None = None,
    box: str = "tight",
    chunk: int = 200_000,
) -> OptSample:
    """Rewards drawn uniformly from a box, kept when in ``R^OPT_M`` (and, given the
    deterministic ``expert: (S,)`` and ``initial``, when the expert is optimal on its
    support ``S_E``).

    ``box="hypercube"`` draws from ``[-1, 1]^(SA)`` and keeps every reward whose optimal
    policy is unique (so ``c1, c2`` are unused: the prior of Ramachandran and Amir).
    """
    S, A, _ = P.shape
    fixed = None
    on_support = np.zeros(S, dtype=bool)
    if expert is not None:
        on_support = reachable_states(P, np.eye(A)[expert], initial)
        fixed = np.zeros((S, A), dtype=bool)
        fixed[on_support, expert[on_support]] = True
    if box == "hypercube":
        lo, hi = -np.ones((S, A)), np.ones((S, A))
    else:
        lo, hi = opt_box(P, gamma, c1, c2, fixed)
    pols = deterministic_policies(S, A)
    k_of = np.array([k_factor(P, gamma, pi) for pi in pols])
    kept_r, kept_pi = [], []
    for start in range(0, n, chunk):
        m = min(chunk, n - start)
        r = rng.uniform(lo, hi, size=(m, S, A))
        V = optimal_values(P, gamma, r)
        Q = q_from_values(P, gamma, r, V)
        adv = Q - V[..., None]
        best = adv.argmax(axis=2)
        keep = np.ones(m, dtype=bool)
        if box != "hypercube":
            index = best @ (A ** np.arange(S - 1, -1, -1))  # row of `pols` holding `best`
            keep &= (np.abs(V) <= c1 * k_of[index][:, None]).all(axis=1)
            keep &= (np.abs(adv) <= c2).all(axis=(1, 2))
        if expert is not None:
            keep &= (best[:, on_support] == expert[on_support]).all(axis=1)
        kept_r.append(r[keep])
        kept_pi.append(best[keep])
    return OptSample(
        rewards=np.concatenate(kept_r),
        policies=np.concatenate(kept_pi),
        n_drawn=n,
        box_volume=float(np.prod(hi - lo)),
    )


def mean_and_se(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample mean and its standard error over the first axis."""
    return x.mean(axis=0), x.std(axis=0, ddof=1) / np.sqrt(len(x))


def affine_fit(y: np.ndarray, x: np.ndarray, se: np.ndarray) -> tuple[float, float]:
    """Weighted least-squares ``y ~ alpha x + beta`` over all entries (the paper's
    "rescaling"), each entry weighted by ``1 / se^2``."""
    w = 1.0 / se.ravel()
    X = np.stack([x.ravel(), np.ones(x.size)], axis=1) * w[:, None]
    (alpha, beta), *_ = np.linalg.lstsq(X, y.ravel() * w, rcond=None)
    return float(alpha), float(beta)


def opt_centroid_closed_form(support_mask: np.ndarray, expert: np.ndarray, n_actions: int) -> np.ndarray:
    """Eq. ``centroid OPT`` written out here: 1 / 0 on ``S_E`` (expert action / other), 1/A off it."""
    c = np.where(support_mask[:, None], 0.0, 1.0 / n_actions) * np.ones((len(expert), n_actions))
    c[np.flatnonzero(support_mask), expert[support_mask]] = 1.0
    return c


# -- MCE and BIRL: the S-dimensional flats of Propositions B.2-B.3 ---------------------


@dataclass(frozen=True)
class FlatSample(_KeptVolume):
    """Rewards kept by :func:`sample_flat_set`."""

    rewards: np.ndarray
    """Kept rewards: ``(n_kept, S, A)``."""
    n_drawn: int
    """Number of points drawn on the flat."""
    box_volume: float
    """S-dimensional volume of the box (in orthonormal coordinates of the flat)."""
    policy_error: float
    """Largest ``|pi(a|s) - pi_E(a|s)|`` over all drawn points (the flat is the feasible set)."""


def sample_flat_set(
    P: np.ndarray,
    gamma: float,
    expert: np.ndarray,
    *,
    model: str,
    temperature: float,
    c1: float,
    c2: float,
    n: int,
    rng: np.random.Generator,
    chunk: int = 100_000,
) -> FlatSample:
    """Rewards drawn uniformly (S-dimensional measure) on the affine flat of rewards
    that make the stochastic ``expert: (S, A)`` soft-optimal (``model="mce"``, eq. MCE)
    or Boltzmann in ``Q*`` (``model="birl"``, eq. BIRL), kept when in ``R^m_M``:
    ``|V| <= C1`` and ``|A| <= C2`` for the model's own (soft-)optimal values.

    The flat is ``eta + range(J)``, ``J = E - gamma P: (SA, S)`` (Propositions B.2-B.3);
    it is sampled through an orthonormal basis of ``range(J)`` around a random point of
    it, in the projection of the box of ``prop: rel hypercube`` onto that basis, so
    the uniform measure does not depend on the paper's ``V`` parametrisation. Whether
    each point is kept is decided by this file's own value iteration.
    """
    S, A, _ = P.shape
    pi = np.asarray(expert, dtype=np.float64)
    if model == "mce":
        eta = temperature * np.log(pi)
    else:
        eta = temperature * np.log(pi / pi.max(axis=1, keepdims=True))
    J = (np.eye(S)[:, None, :] - gamma * P).reshape(S * A, S)
    frame, _ = np.linalg.qr(J)  # orthonormal (SA, S)
    origin = eta.ravel() + J @ rng.uniform(-c1, c1, size=S)
    # Every kept r lies in the cube [-(1+gamma) C1 - C2, (1+gamma) C1]^(SA), so its
    # coordinate z_i = frame_i . (r - origin) lies within the projection of that cube.
    lo, hi = -(1 + gamma) * c1 - c2, (1 + gamma) * c1
    centre = frame.T @ (np.full(S * A, (lo + hi) / 2) - origin)
    reach = np.abs(frame).sum(axis=0) * (hi - lo) / 2
    kept, worst = [], 0.0
    for start in range(0, n, chunk):
        m = min(chunk, n - start)
        z = rng.uniform(centre - reach, centre + reach, size=(m, S))
        r = (origin + z @ frame.T).reshape(m, S, A)
        if model == "mce":
            V = value_iteration_batch(P, gamma, r, soft=temperature)
            adv = q_from_values(P, gamma, r, V) - V[..., None]
            got = np.exp(adv / temperature)
        else:
            V = value_iteration_batch(P, gamma, r)
            adv = q_from_values(P, gamma, r, V) - V[..., None]
            got = softmax(adv, temperature)
        worst = max(worst, float(np.abs(got - pi).max()))
        keep = (np.abs(V) <= c1).all(axis=1) & (np.abs(adv) <= c2).all(axis=(1, 2))
        kept.append(r[keep])
    return FlatSample(
        rewards=np.concatenate(kept), n_drawn=n, box_volume=float(np.prod(2 * reach)), policy_error=worst
    )


# -- prop: bound diff r -----------------------------------------------------------------


def random_mdp(rng: np.random.Generator, n_states: int, n_actions: int, *, branching: int = 3) -> np.ndarray:
    """Random dense transitions ``(S, A, S)`` with ``branching`` successors per pair."""
    P = np.zeros((n_states, n_actions, n_states))
    for s, a in itertools.product(range(n_states), range(n_actions)):
        nxt = rng.choice(n_states, size=min(branching, n_states), replace=False)
        P[s, a, nxt] = rng.dirichlet(np.ones(len(nxt)))
    return P


def start_value(P: np.ndarray, gamma: float, initial: np.ndarray, policy: np.ndarray, r: np.ndarray) -> float:
    """``V^pi(mu0) = mu0 (I - gamma P_pi)^-1 r_pi`` by one linear solve (own code)."""
    P_pi = np.einsum("sa,sat->st", policy, P)
    return float(initial @ np.linalg.solve(np.eye(len(P)) - gamma * P_pi, (policy * r).sum(axis=1)))


def bound_diff_r_gaps(
    n_instances: int, rng: np.random.Generator, *, constrained: bool
) -> tuple[np.ndarray, np.ndarray]:
    """``(gap, bound)`` arrays over random instances of ``prop: bound diff r``.

    ``gap = |V^{pi_hat}(mu0; r_hat) - V^{pi}(mu0; r)|`` where ``pi_hat``, ``pi`` are the
    library's planned policies (``centroid_gym.plan``, with a cost budget when
    ``constrained``), values computed here; ``bound = ||r_hat - r||_inf / (1 - gamma)``.
    """
    import centroid_gym as cg

    gaps, bounds = [], []
    for _ in range(n_instances):
        S, A = int(rng.integers(3, 9)), int(rng.integers(2, 4))
        gamma = float(rng.uniform(0.5, 0.95))
        P = random_mdp(rng, S, A)
        initial = rng.dirichlet(np.ones(S))
        mdp = cg.TabularMDP(P, initial, gamma)
        r = rng.uniform(-1, 1, size=(S, A))
        r_hat = r + rng.uniform(-1, 1) * rng.uniform(0, 0.5, size=(S, A))
        kwargs = {}
        if constrained:
            cost = rng.uniform(0, 1, size=(S, A))
            # Budget between the cheapest achievable cost and the uniform policy's.
            cheapest = cg.plan(mdp, -cost)
            low = start_value(P, gamma, initial, cheapest, cost)
            high = start_value(P, gamma, initial, np.full((S, A), 1 / A), cost)
            kwargs = {"cost": cost, "budget": low + rng.uniform(0.1, 1.0) * (high - low)}
        v_hat = start_value(P, gamma, initial, cg.plan(mdp, r_hat, **kwargs), r_hat)
        v = start_value(P, gamma, initial, cg.plan(mdp, r, **kwargs), r)
        gaps.append(abs(v_hat - v))
        bounds.append(np.abs(r_hat - r).max() / (1 - gamma))
    return np.array(gaps), np.array(bounds)


# -- thr: sample OPT --------------------------------------------------------------------


def sample_paths(
    P: np.ndarray, policy: np.ndarray, initial: np.ndarray, *, n: int, horizon: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` trajectories of ``horizon`` steps, own sampler: states and actions ``(n, H)``."""
    S, A, _ = P.shape
    states = np.empty((n, horizon), dtype=np.int64)
    actions = np.empty((n, horizon), dtype=np.int64)
    s = rng.choice(S, size=n, p=initial)
    cum_pi, cum_P = np.cumsum(policy, axis=1), np.cumsum(P, axis=2)
    for t in range(horizon):
        a = np.minimum((cum_pi[s] < rng.random(n)[:, None]).sum(axis=1), A - 1)
        states[:, t], actions[:, t] = s, a
        s = np.minimum((cum_P[s, a] < rng.random(n)[:, None]).sum(axis=1), S - 1)
    return states, actions


def visit_frequency(states: np.ndarray, n_states: int) -> np.ndarray:
    """Fraction of trajectories ``states: (n, H)`` that visit each state: ``(S,)``."""
    hit = np.zeros((len(states), n_states), dtype=bool)
    hit[np.arange(len(states))[:, None], states] = True
    return hit.mean(axis=0)


def opt_recovery_failures(
    P: np.ndarray,
    gamma: float,
    initial: np.ndarray,
    expert: np.ndarray,
    *,
    horizon: int,
    n_trajectories: int,
    repeats: int,
    rng: np.random.Generator,
) -> int:
    """How many of ``repeats`` batches of ``n_trajectories`` paths give an OPT estimate
    (``centroid_gym.estimate_centroid``) different from the exact centroid."""
    import centroid_gym as cg

    S, A, _ = P.shape
    pi = np.eye(A)[expert]
    exact = cg.exact_centroid(cg.TabularMDP(P, initial, gamma), pi, model="opt").reward
    failures = 0
    for _ in range(repeats):
        st, ac = sample_paths(P, pi, initial, n=n_trajectories, horizon=horizon, rng=rng)
        demos = cg.Demonstrations(
            states=st.ravel(),
            actions=ac.ravel(),
            episode_starts=np.arange(0, st.size + 1, horizon),
            n_states=S,
            n_actions=A,
        )
        failures += not np.array_equal(cg.estimate_centroid(demos, model="opt").reward, exact)
    return failures


def sample_opt_mdp() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Five states in a ring with a slow, noisy drift under the expert's action: some
    states are rarely seen within a short horizon, so ``p_min^H`` is small."""
    S = 5
    P = np.zeros((S, 2, S))
    for s in range(S):
        P[s, 0, (s + 1) % S], P[s, 0, s] = 0.3, 0.7  # the expert's action: creep forward
        P[s, 1, (s - 1) % S], P[s, 1, s] = 0.5, 0.5
    return P, np.eye(S)[0], np.zeros(S, dtype=np.int64)


# -- the MDPs of the checks --------------------------------------------------------------


def counterexample_mdp() -> np.ndarray:
    """The two-state MDP of ``prop: counterexample OPT``: ``s1 -a1-> s1``, ``s1 -a2-> s2``,
    ``s2`` absorbing."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[0, 1, 1] = P[1, 0, 1] = P[1, 1, 1] = 1.0
    return P


def corner_mdp() -> np.ndarray:
    """``s0 -a0-> s1``, ``s0 -a1-> s2``, both absorbing: with ``r = +1`` on the way to ``s1``
    and ``-1`` on the way to ``s2``, a reward of the unit hypercube whose optimal advantage
    reaches ``-2 / (1 - gamma)``."""
    P = np.zeros((3, 2, 3))
    P[0, 0, 1] = P[0, 1, 2] = 1.0
    P[1, :, 1] = P[2, :, 2] = 1.0
    return P


def two_state_mdp() -> np.ndarray:
    """A stochastic two-state, two-action MDP with every transition possible."""
    return np.array([[[0.7, 0.3], [0.2, 0.8]], [[0.5, 0.5], [0.9, 0.1]]])


def three_state_mdp() -> np.ndarray:
    """Three states, two actions; from state 0 the policy (0, 0, *) never leaves {0, 1},
    while action 1 leads to state 2, so an expert there has ``S_E = {0, 1}``."""
    P = np.zeros((3, 2, 3))
    P[0, 0] = [0.6, 0.4, 0.0]
    P[0, 1] = [0.0, 0.0, 1.0]
    P[1, 0] = [0.5, 0.5, 0.0]
    P[1, 1] = [0.0, 0.3, 0.7]
    P[2, 0] = [0.5, 0.0, 0.5]
    P[2, 1] = [0.0, 1.0, 0.0]
    return P


def three_action_mdp() -> np.ndarray:
    """Two states, three actions; action 0 keeps state 0, so an expert playing it from
    state 0 has ``S_E = {0}`` and state 1 is off its support (the ``1/A`` case, A = 3)."""
    P = np.zeros((2, 3, 2))
    P[0, 0] = [1.0, 0.0]
    P[0, 1] = [0.4, 0.6]
    P[0, 2] = [0.0, 1.0]
    P[1, 0] = [0.3, 0.7]
    P[1, 1] = [0.8, 0.2]
    P[1, 2] = [0.5, 0.5]
    return P


def three_state_full_mdp() -> np.ndarray:
    """Three states, two actions, every transition possible (for MCE and BIRL)."""
    return np.array(
        [
            [[0.6, 0.3, 0.1], [0.1, 0.2, 0.7]],
            [[0.3, 0.4, 0.3], [0.5, 0.1, 0.4]],
            [[0.2, 0.2, 0.6], [0.7, 0.2, 0.1]],
        ]
    )


# -- the full report ------------------------------------------------------------------


def _save_png(fig, path: Path) -> None:
    save_figure(fig, path, dpi=110)


def _library_centroid(P: np.ndarray, gamma: float, initial: np.ndarray, policy: np.ndarray, model: str):
    """The library's closed form, ``centroid_gym.exact_centroid``: ``(S, A)``."""
    import centroid_gym as cg

    mdp = cg.TabularMDP(P, initial, gamma)
    return np.asarray(cg.exact_centroid(mdp, policy, model=model).reward)


def _rescaling(lib: np.ndarray, closed: np.ndarray) -> tuple[float, float, float]:
    """``(a, b, residual)`` of the exact fit ``lib ~ a closed + b``: the library's form is a
    rescaling of the theorem's when ``a > 0`` and the residual is at round-off level."""
    (a, b), *_ = np.linalg.lstsq(
        np.stack([closed.ravel(), np.ones(closed.size)], axis=1), lib.ravel(), rcond=None
    )
    off = float(np.abs(lib - (a * closed + b)).max())
    return float(a), float(b) if abs(b) > 1e-12 else 0.0, off


def _z(mean: np.ndarray, expected: np.ndarray, se: np.ndarray) -> float:
    return float((np.abs(mean - expected) / se).max())


def check_counterexample(n: int, rng: np.random.Generator, lines: list[str], rows: list[list[str]]):
    """prop: counterexample OPT, and the contrast with R^OPT_M, over a sweep of gamma."""
    P = counterexample_mdp()
    # R^OPT_M is sampled from a box sized for the largest k_pi, which grows like
    # 1 / (1 - gamma) while the smallest stays near 1: few draws are kept near gamma = 1,
    # so the R^OPT_M column stops at 0.99.
    gammas = [0.5, 0.9, 0.99, 0.9999]
    cube, ours = [], []
    for gamma in gammas:
        c = (1 + gamma) / (1 - gamma)
        for box, out in (("hypercube", cube), ("tight", ours)):
            if box == "tight" and gamma > 0.99:
                continue
            s = sample_opt_set(P, gamma, c1=c, c2=c, n=n, rng=rng, box=box)
            p = np.bincount(s.policies @ np.array([2, 1]), minlength=4) / len(s.policies)
            out.append((p, np.sqrt(p * (1 - p) / len(s.policies)), len(s.policies)))
    p, se, _ = cube[-1]
    expected = np.array([8, 8, 16, 16]) / 3
    lines += [
        "## prop: counterexample OPT (the hypercube is biased)",
        "",
        "Two states (s1 -a1-> s1, s1 -a2-> s2, s2 absorbing), rewards uniform in [-1, 1]^4,",
        f"{n:,} draws per row; volume of the set of rewards that make each deterministic policy",
        "optimal (out of 16). The appendix computes 8/3 for (a1, a1) in the limit gamma -> 1;",
        "an unbiased prior would give every policy 4.",
        "",
        "| policy (s1, s2) | MC volume, gamma = 0.9999 | exact limit gamma -> 1 | uniform |",
        "|---|---|---|---|",
    ]
    names = ["(a1, a1)", "(a1, a2)", "(a2, a1)", "(a2, a2)"]
    for i in range(4):
        lines.append(f"| {names[i]} | {16 * p[i]:.4f} +- {16 * se[i]:.4f} | {expected[i]:.4f} | 4 |")
    z = _z(16 * p, expected, 16 * se)
    rows.append(["counterexample OPT: vol(a1, a1) = 8/3", f"{16 * p[0]:.4f} vs {8 / 3:.4f}", f"{z:.2f}"])
    lines += [
        "",
        "The same policies under R^OPT_M (C1 = C2 = (1 + gamma)/(1 - gamma)), fraction of the set:",
        "",
        "| gamma | hypercube: fraction of (a1, a1) | R^OPT_M: fractions of the 4 policies | kept |",
        "|---|---|---|---|",
    ]
    for i, gamma in enumerate(gammas):
        pc, sc, _ = cube[i]
        if i < len(ours):
            po, so, kept = ours[i]
            theirs = ", ".join(f"{x:.4f}" for x in po) + f" (+- {so.max():.4f}) | {kept:,}"
        else:
            theirs = "(too few kept from the box at this gamma) | -"
        lines.append(f"| {gamma} | {pc[0]:.4f} +- {sc[0]:.4f} | {theirs} |")
    lines.append("")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4))
    x = np.arange(4)
    ax.bar(x - 0.2, cube[1][0], 0.4, yerr=2 * cube[1][1], label="hypercube [-1, 1]^4")
    ax.bar(x + 0.2, ours[1][0], 0.4, yerr=2 * ours[1][1], label="R^OPT_M")
    ax.axhline(0.25, color="k", lw=0.8, ls="--", label="unbiased (1/4)")
    ax.set_xticks(x, names)
    ax.set_ylabel("fraction of the prior's volume")
    ax.set_title("Which policy each prior makes optimal (gamma = 0.9, error bars 2 SE)")
    ax.legend(fontsize=8)
    _save_png(fig, RESULTS / "verify_theory_counterexample.png")
    plt.close(fig)
    lines += ["![volumes per policy](verify_theory_counterexample.png)", ""]


OPT_MDPS = {
    "2 states, 2 actions, S_E = S": (two_state_mdp, np.array([1.0, 0.0]), np.array([1, 0])),
    "3 states, 2 actions, S_E = {0, 1}": (three_state_mdp, np.array([1.0, 0.0, 0.0]), np.array([0, 0, 1])),
    "2 states, 3 actions, S_E = {0}": (three_action_mdp, np.array([1.0, 0.0]), np.array([0, 2])),
}


def check_opt(n: int, rng: np.random.Generator, lines: list[str], rows: list[list[str]], gamma: float = 0.5):
    """prop: same vol OPT and thr: centroid OPT on the small MDPs."""
    c1 = (1 + gamma) / (1 - gamma)
    c2 = 4 * c1
    lines += [
        "## prop: same vol OPT (every deterministic policy gets the same volume of R^OPT_M)",
        "",
        f"gamma = {gamma}, C1 = (1 + gamma)/(1 - gamma) = {c1:g}, C2 = 4 C1 = {c2:g}; rewards uniform in",
        "a box containing R^OPT_M, kept when |V*| <= C1 k_pi and |A*| <= C2 for their optimal policy",
        f"(found by enumerating all A^S policies with exact solves); {n:,} draws per MDP.",
        "",
        "| MDP | fractions per policy (expected 1/A^S) | max z | volume | 2^S C1^S C2^(S(A-1)) A^S |",
        "|---|---|---|---|---|",
    ]
    for name, (make, _, _) in OPT_MDPS.items():
        P = make()
        S, A, _ = P.shape
        s = sample_opt_set(P, gamma, c1=c1, c2=c2, n=n, rng=rng)
        p = np.bincount(s.policies @ (A ** np.arange(S - 1, -1, -1)), minlength=A**S) / len(s.policies)
        z = _z(p, np.full(A**S, 1 / A**S), np.sqrt(p * (1 - p) / len(s.policies)))
        vol = A**S * 2**S * c1**S * c2 ** (S * (A - 1))
        frac = ", ".join(f"{x:.3f}" for x in p)
        lines.append(
            f"| {name} | {frac} (1/A^S = {1 / A**S:.3f}) | {z:.2f} | "
            f"{s.volume:.4g} +- {s.volume_se:.2g} | {vol:.4g} |"
        )
        rows.append(
            [
                f"same vol OPT: {name}",
                f"largest deviation from 1/A^S: {np.abs(p - 1 / A**S).max():.4f}",
                f"{z:.2f}",
            ]
        )
    lines += [
        "",
        "## thr: centroid OPT (brute-force mean of the feasible set vs the closed form)",
        "",
        "Same sampler, now also keeping only rewards for which the expert's action is the",
        "optimal one on its support S_E. The theorem's centroid, before rescaling, is exactly",
        "(C2 / 2) (c - 1) for the closed form c (1 / 0 on S_E, 1/A off it): 0 on the expert's",
        "action, the mean -C2/2 of the uniform advantage elsewhere, averaged over the A^(S - |S_E|)",
        "extensions off S_E, which all get the same volume. `library` is `centroid_gym.exact_centroid`",
        "written as a c + b in the closed form c (a rescaling of the theorem when a > 0); alpha,",
        "beta: the weighted least-squares fit mean ~ alpha c + beta (theory: C2/2, -C2/2).",
        "",
        "| MDP | kept | max z vs (C2/2)(c - 1) | alpha (C2/2) | beta (-C2/2) | library |"
        " max z vs library, rescaled |",
        "|---|---|---|---|---|---|---|",
    ]
    errors = []
    for name, (make, initial, expert) in OPT_MDPS.items():
        P = make()
        S, A, _ = P.shape
        s = sample_opt_set(P, gamma, c1=c1, c2=c2, n=n, rng=rng, initial=initial, expert=expert)
        mean, se = mean_and_se(s.rewards)
        on_support = reachable_states(P, np.eye(A)[expert], initial)
        closed = opt_centroid_closed_form(on_support, expert, A)
        z = _z(mean, c2 / 2 * (closed - 1), se)
        alpha, beta = affine_fit(mean, closed, se)
        lib = _library_centroid(P, gamma, initial, np.eye(A)[expert], "opt")
        a, b, off = _rescaling(lib, closed)
        la, lb = affine_fit(mean, lib, se)
        z_lib = _z(mean, la * lib + lb, se)
        lines.append(
            f"| {name} | {len(s.rewards):,} | {z:.2f} | {alpha:.4f} ({c2 / 2:g}) | "
            f"{beta:.4f} ({-c2 / 2:g}) | {a:.4g} c {b:+.4g} (residual {off:.0e}) | {z_lib:.2f} |"
        )
        rows.append(
            [f"centroid OPT: {name}", f"alpha {alpha:.3f} (C2/2 = {c2 / 2:g}), beta {beta:.3f}", f"{z:.2f}"]
        )
        if name.startswith("3 states"):
            # Error of the running mean against the number of kept samples (1/sqrt(n) law).
            sizes = np.unique(np.geomspace(100, len(s.rewards), 12).astype(int))
            target = c2 / 2 * (closed - 1)
            errors = [(k, float(np.abs(s.rewards[:k].mean(axis=0) - target).max())) for k in sizes]
    lines.append("")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.4))
    k, e = np.array(errors).T
    ax.loglog(k, e, "o-", label="max |MC mean - closed form|")
    ax.loglog(k, e[0] * np.sqrt(k[0] / k), "k--", lw=0.8, label="1 / sqrt(n)")
    ax.set_xlabel("kept samples")
    ax.set_ylabel("sup-norm error")
    ax.set_title("thr: centroid OPT, 3 states, S_E = {0, 1}")
    ax.legend(fontsize=8)
    _save_png(fig, RESULTS / "verify_theory_opt_convergence.png")
    plt.close(fig)
    lines += ["![convergence](verify_theory_opt_convergence.png)", ""]


FLAT_EXPERTS = {
    "2 states": (two_state_mdp, np.array([[0.3, 0.7], [0.6, 0.4]])),
    "3 states": (three_state_full_mdp, np.array([[0.3, 0.7], [0.6, 0.4], [0.15, 0.85]])),
}


def check_flats(
    n: int, rng: np.random.Generator, lines: list[str], rows: list[list[str]], gamma: float = 0.5
):
    """thr: centroid MCE and thr: centroid BIRL, and the BIRL condition on C2."""
    temperature = 0.7
    lines += [
        "## thr: centroid MCE and thr: centroid BIRL (on the S-dimensional flats)",
        "",
        "The feasible set is the flat eta + range(E - gamma P) (Propositions B.2-B.3). Points are",
        "drawn uniformly on it through an orthonormal basis (so the S-dimensional measure does",
        "not rely on the paper's V parametrisation), kept when the script's own soft (MCE) or",
        "hard (BIRL) value iteration gives |V| <= C1 and |A| <= C2, and the policy they induce",
        f"is checked to be the expert's. gamma = {gamma}, temperature = {temperature}, C1 of prop: rel",
        f"hypercube, C2 = max(C1, temperature log(1/pi_min)); {n:,} draws per row. The centroid",
        "is exactly temperature x (log pi_E for MCE, log(pi_E / max pi_E) for BIRL).",
        "",
        "`library` is `centroid_gym.exact_centroid` written as a c + b in the closed form c (a",
        "rescaling when a > 0); alpha, beta: the weighted fit mean ~ alpha c + beta.",
        "",
        "| model | MDP | kept | max policy error | max z vs theory | alpha (temperature) | beta (0) |"
        " library | max z vs library, rescaled |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for model in ("mce", "birl"):
        for name, (make, pi) in FLAT_EXPERTS.items():
            P = make()
            A = P.shape[1]
            c1 = (2 + temperature * np.log(A)) / (1 - gamma) if model == "mce" else 1 / (1 - gamma)
            c2 = max(c1, temperature * np.log(1 / pi.min()))
            s = sample_flat_set(
                P, gamma, pi, model=model, temperature=temperature, c1=c1, c2=c2, n=n, rng=rng
            )
            mean, se = mean_and_se(s.rewards)
            closed = np.log(pi) if model == "mce" else np.log(pi / pi.max(axis=1, keepdims=True))
            z = _z(mean, temperature * closed, se)
            alpha, beta = affine_fit(mean, closed, se)
            lib = _library_centroid(P, gamma, np.eye(len(P))[0], pi, model)
            a, b, off = _rescaling(lib, closed)
            la, lb = affine_fit(mean, lib, se)
            z_lib = _z(mean, la * lib + lb, se)
            lines.append(
                f"| {model.upper()} | {name} | {len(s.rewards):,} | {s.policy_error:.1e} | {z:.2f} | "
                f"{alpha:.4f} | {beta:.4f} | {a:.4g} c {b:+.4g} (residual {off:.0e}) | {z_lib:.2f} |"
            )
            rows.append(
                [f"centroid {model.upper()}: {name}", f"alpha {alpha:.3f}, beta {beta:.3f}", f"{z:.2f}"]
            )
    # prop: same vol MCE / BIRL: two experts, one MDP, the same volume.
    P = two_state_mdp()
    S, A, _ = P.shape
    experts = {
        "(0.3, 0.7), (0.6, 0.4)": np.array([[0.3, 0.7], [0.6, 0.4]]),
        "(0.5, 0.5), (0.1, 0.9)": np.array([[0.5, 0.5], [0.1, 0.9]]),
    }
    J = (np.eye(S)[:, None, :] - gamma * P).reshape(S * A, S)
    lines += [
        "",
        "**prop: same vol MCE / prop: same vol BIRL.** Two experts on the 2-state MDP, C2 =",
        "max(C1, temperature log(1/pi_min)) over both; S-dimensional volume of each feasible set",
        "in R^m_M against the proof's sqrt(det(J^T J)) (2 C1)^S, the same for every expert:",
        "",
        "| model | expert pi(.\\|s0), pi(.\\|s1) | volume | sqrt(det J^T J) (2 C1)^S | z |",
        "|---|---|---|---|---|",
    ]
    for model in ("mce", "birl"):
        c1 = (2 + temperature * np.log(A)) / (1 - gamma) if model == "mce" else 1 / (1 - gamma)
        c2 = max(c1, temperature * np.log(1 / min(pi.min() for pi in experts.values())))
        expected = float(np.sqrt(np.linalg.det(J.T @ J)) * (2 * c1) ** S)
        zs = []
        for label, pi in experts.items():
            s = sample_flat_set(
                P, gamma, pi, model=model, temperature=temperature, c1=c1, c2=c2, n=n, rng=rng
            )
            zs.append(abs(s.volume - expected) / s.volume_se)
            lines.append(
                f"| {model.upper()} | {label} | {s.volume:.4g} +- {s.volume_se:.2g} | "
                f"{expected:.4g} | {zs[-1]:.2f} |"
            )
        rows.append(
            [f"same vol {model.upper()}: two experts", f"volume {expected:.4g} each", f"{max(zs):.2f}"]
        )
    # The BIRL condition on C2.
    P, pi, beta = two_state_mdp(), np.array([[0.1, 0.9], [0.5, 0.5]]), 1.0
    c1 = 1 / (1 - gamma)
    kept = {}
    for label, c2 in (
        ("paper", beta * np.log(1 / (2 * pi.min()))),
        ("sufficient", beta * np.log(1 / pi.min())),
    ):
        kept[label] = len(
            sample_flat_set(
                P, gamma, pi, model="birl", temperature=beta, c1=c1, c2=c2, n=n // 4, rng=rng
            ).rewards
        )
    lines += [
        "",
        "**A correction to the BIRL condition.** `thr: centroid BIRL` and `prop: same vol BIRL` ask",
        "C2 >= beta log(1 / (A pi_min)). But A*(s, a) = beta log(pi(a|s) / max_a' pi(a'|s)) reaches",
        "-beta log(max pi / pi_min), larger in size whenever max pi > 1/A (the proof's step",
        '"log max pi >= log 1/A" bounds it from the wrong side). With pi = (0.1, 0.9) in one state',
        f"and C2 = log 5 (the paper's bound), none of {n // 4:,} points of the flat is kept "
        f"(kept: {kept['paper']}):",
        f"the set is empty. With C2 = beta log(1 / pi_min) = log 10, {kept['sufficient']:,} are kept.",
        "C2 >= beta log(1/pi_min) is sufficient (MCE's condition lambda log(1/pi_min) is right as stated).",
        "",
    ]
    rows.append(
        ["BIRL: paper's C2 leaves the set empty", f"kept {kept['paper']} vs {kept['sufficient']}", "-"]
    )


def check_rel_hypercube(n: int, rng: np.random.Generator, lines: list[str], rows: list[list[str]]):
    """prop: rel hypercube: the unit cube inside R^m_M; the advantage bound."""
    gamma, lam = 0.5, 0.5
    P = three_state_full_mdp()
    S, A, _ = P.shape
    r = rng.uniform(-1, 1, size=(n, S, A))
    V = optimal_values(P, gamma, r)
    adv = q_from_values(P, gamma, r, V) - V[..., None]
    Vs = value_iteration_batch(P, gamma, r, soft=lam)
    adv_s = q_from_values(P, gamma, r, Vs) - Vs[..., None]
    c_opt, c_birl, c_mce = (1 + gamma) / (1 - gamma), 1 / (1 - gamma), (2 + lam * np.log(A)) / (1 - gamma)
    corner = corner_mdp()
    rc = np.array([[[1.0, -1.0], [1.0, 1.0], [-1.0, -1.0]]])
    Vc = optimal_values(corner, gamma, rc)
    worst = float(-(q_from_values(corner, gamma, rc, Vc) - Vc[..., None]).min())
    lines += [
        "## prop: rel hypercube (the unit cube lies inside the new sets)",
        "",
        f"{n:,} rewards uniform in [-1, 1]^6 on a 3-state, 2-action MDP, gamma = {gamma}, lambda = {lam}.",
        "",
        "| quantity | max over the samples | the proposition's C |",
        "|---|---|---|",
        f"| max abs V* | {np.abs(V).max():.4f} | "
        f"C1 = {c_birl:g} (BIRL), C1 k_pi >= {c_opt / (1 + gamma):g} (OPT) |",
        f"| max abs A* | {np.abs(adv).max():.4f} | C2 = {c_opt:g} (OPT), {c_birl:g} (BIRL) |",
        f"| max abs V*_lambda | {np.abs(Vs).max():.4f} | C1 = {c_mce:.4f} (MCE) |",
        f"| max abs A*_lambda | {np.abs(adv_s).max():.4f} | C2 = {c_mce:.4f} (MCE) |",
        "",
        "**A correction to the constants.** The proof bounds the optimal advantage of a reward",
        "in [-r_max, r_max] by r_max / (1 - gamma); it can reach 2 r_max / (1 - gamma). On the",
        "three-state MDP s0 -a0-> s1, s0 -a1-> s2 (both absorbing) with reward +1 toward s1 and",
        f"-1 toward s2, A*(s0, a1) = {-worst:.4f} = -2/(1 - gamma), beyond C2 = {c_opt:g} (OPT) and",
        f"{c_birl:g} (BIRL): the unit cube is not inside R^OPT_M or R^BIRL_M with the stated constants;",
        "it is with C2 >= 2 / (1 - gamma). MCE's constant (2 + lambda log A)/(1 - gamma) has the 2.",
        "None of this touches the centroid theorems, which hold for any C1, C2 > 0 (OPT) and for",
        "C2 large enough (MCE, BIRL).",
        "",
    ]
    rows.append(["rel hypercube: advantage reaches 2/(1-gamma)", f"{worst:.4f} vs C2 = {c_opt:g}", "-"])


def check_bound_diff_r(n_instances: int, rng: np.random.Generator, lines: list[str], rows: list[list[str]]):
    """prop: bound diff r on random instances, with and without a cost budget."""
    import matplotlib.pyplot as plt

    lines += [
        "## prop: bound diff r (planning on r_hat instead of r)",
        "",
        "Random MDPs (S in 3..8, A in 2..3, 3 successors per pair, gamma in [0.5, 0.95]), r uniform",
        "in [-1, 1], r_hat = r + a random perturbation; policies from `centroid_gym.plan` (with a",
        "random cost and budget in the constrained rows), values by this script's own linear",
        "solve. The statement writes gamma; the proof's occupancy sums to 1/(1 - gamma') of M',",
        "which is what is checked.",
        "",
        "| planning | instances | max gap / bound | mean gap / bound |",
        "|---|---|---|---|",
    ]
    fig, ax = plt.subplots(figsize=(4.6, 3.6))
    for constrained in (False, True):
        m = n_instances if not constrained else max(n_instances // 4, 4)
        gaps, bounds = bound_diff_r_gaps(m, rng, constrained=constrained)
        ratio = gaps / bounds
        label = "with a cost budget (LP)" if constrained else "unconstrained (value iteration)"
        lines.append(f"| {label} | {m} | {ratio.max():.4f} | {ratio.mean():.4f} |")
        rows.append([f"bound diff r: {label}", f"max gap/bound {ratio.max():.4f}", "-"])
        ax.scatter(bounds, gaps, s=10, label=label)
    top = ax.get_xlim()[1]
    ax.plot([0, top], [0, top], "k--", lw=0.8, label="the bound")
    ax.set_xlabel("||r_hat - r||_inf / (1 - gamma)")
    ax.set_ylabel("|max V(r_hat) - max V(r)|")
    ax.legend(fontsize=7)
    _save_png(fig, RESULTS / "verify_theory_bound_diff_r.png")
    plt.close(fig)
    lines += ["", "![gap vs bound](verify_theory_bound_diff_r.png)", ""]


def check_sample_opt(repeats: int, rng: np.random.Generator, lines: list[str], rows: list[list[str]]):
    """thr: sample OPT, and the visit probabilities ``p_min^H`` it rests on."""
    import centroid_gym as cg

    P, initial, expert = sample_opt_mdp()
    S, A, _ = P.shape
    gamma, horizon = 0.9, 12
    mdp, pi = cg.TabularMDP(P, initial, gamma), np.eye(A)[expert]
    p = cg.visit_probability(mdp, pi, horizon=horizon)
    n_paths = 100 * repeats
    freq = visit_frequency(sample_paths(P, pi, initial, n=n_paths, horizon=horizon, rng=rng)[0], S)
    se = np.sqrt(np.maximum(p * (1 - p), 1e-300) / n_paths)
    z = float((np.abs(freq - p) / se)[p < 1].max())
    lines += [
        "## thr: sample OPT (exact recovery from N = sample_bound trajectories)",
        "",
        f"A 5-state ring where the expert creeps forward (p = 0.3 per step), H = {horizon} steps.",
        "`centroid_gym.visit_probability` against the frequency in "
        f"{n_paths:,} trajectories of this script's own sampler:",
        "",
        "| state | " + " | ".join(str(i) for i in range(S)) + " |",
        "|---|" + "---|" * S,
        "| visit_probability | " + " | ".join(f"{x:.4f}" for x in p) + " |",
        "| MC frequency | " + " | ".join(f"{x:.4f}" for x in freq) + " |",
        "",
        f'Largest z {z:.2f}. Then, for N from `centroid_gym.sample_bound(model="opt")`, the',
        f"fraction of {repeats:,} independent batches whose OPT estimate differs from the exact",
        "centroid (the theorem promises at most delta at N):",
        "",
        "| delta | N | failures at N | at N/2 | at N/4 | at 1 |",
        "|---|---|---|---|---|---|",
    ]
    rows.append(["sample OPT: visit_probability vs MC", f"largest z over states {z:.2f}", f"{z:.2f}"])
    for delta in (0.05, 0.1, 0.3):
        N = cg.sample_bound(mdp, pi, model="opt", horizon=horizon, delta=delta)
        rates = []
        for n in (N, max(1, N // 2), max(1, N // 4), 1):
            fails = opt_recovery_failures(
                P, gamma, initial, expert, horizon=horizon, n_trajectories=n, repeats=repeats, rng=rng
            )
            rates.append(fails / repeats)
        lines.append(f"| {delta} | {N} | " + " | ".join(f"{x:.3f}" for x in rates) + " |")
        rows.append(
            [f"sample OPT: delta = {delta}, N = {N}", f"failure rate {rates[0]:.3f} (<= {delta})", "-"]
        )
    lines.append("")


def main(argv: list[str] | None = None) -> int:
    """Run every check at full size (or ``--quick``), print a table, write the report."""
    import matplotlib

    matplotlib.use("Agg")
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10x fewer samples (about a minute)")
    parser.add_argument("--seed", type=int, default=2026)
    args = parser.parse_args(argv)
    scale = 10 if args.quick else 1
    rng = np.random.default_rng(args.seed)
    RESULTS.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Monte Carlo checks of the paper's theorems",
        "",
        f"`python benchmarks/verify_theory.py{' --quick' if args.quick else ''}` (seed {args.seed}). "
        "Each check",
        "draws rewards uniformly from a box containing the set under study and decides",
        "membership with this script's own brute force (enumeration of deterministic policies",
        "with exact linear solves, or its own value iteration), sharing no code with the",
        "library. z is |MC - closed form| in Monte Carlo standard errors (maximum over entries).",
        "",
    ]
    rows: list[list[str]] = []
    start = time.perf_counter()
    check_counterexample(2_000_000 // scale, rng, lines, rows)
    check_opt(4_000_000 // scale, rng, lines, rows)
    check_flats(600_000 // scale, rng, lines, rows)
    check_rel_hypercube(200_000 // scale, rng, lines, rows)
    check_bound_diff_r(200 // scale, rng, lines, rows)
    check_sample_opt(2_000 // scale, rng, lines, rows)
    seconds = time.perf_counter() - start
    lines += [f"Total time {seconds:.0f} s on a shared 2-core machine.", ""]
    summary = ["## Summary", "", "| check | figure | max z |", "|---|---|---|"]
    summary += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    text = "\n".join(lines[:8] + summary + [""] + lines[8:])
    write_text(RESULTS / "verify_theory.md", text)
    width = max(len(r[0]) for r in rows)
    for a, b, c in rows:
        print(f"{a:<{width}}  {b:<45}  z = {c}")
    print(f"wrote {RESULTS / 'verify_theory.md'} in {seconds:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
