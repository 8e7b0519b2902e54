"""Property-based tests (hypothesis) of the estimators and the planners.

Invariances a correct implementation must have whatever the input: relabelling states
permutes every output the same way; episode order, and splitting a dataset then
concatenating it back, change nothing; adding a constant to the reward (or scaling it
by a positive number) leaves the planned policy alone; an occupancy measure is a
probability distribution satisfying the flow equations. Examples are derandomised, so
the suite is deterministic.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import centroid_gym as cg

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None)
MODELS = ["opt", "mce", "birl"]


def _random_mdp(seed: int, n_states: int, n_actions: int, *, sparse: bool = False) -> cg.TabularMDP:
    """A random MDP with some impossible transitions (so supports are partial)."""
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.full(n_states, 0.5), size=(n_states, n_actions))
    P[P < 0.1] = 0.0
    P[np.arange(n_states), :, np.arange(n_states)] += 1e-3  # every row keeps some mass
    P /= P.sum(axis=2, keepdims=True)
    initial = np.zeros(n_states)
    initial[rng.choice(n_states, size=int(rng.integers(1, n_states + 1)), replace=False)] = 1.0
    gamma = float(rng.uniform(0.3, 0.95))
    transitions = sp.csr_array(P.reshape(n_states * n_actions, n_states)) if sparse else P
    return cg.TabularMDP(transitions, initial / initial.sum(), gamma)


def _relabelled(mdp: cg.TabularMDP, sigma: np.ndarray) -> cg.TabularMDP:
    """The same MDP with state ``s`` renamed ``sigma[s]``."""
    tau = np.argsort(sigma)  # tau[sigma[s]] = s
    P = mdp.dense_transitions()[tau][:, :, tau]
    return cg.TabularMDP(P, mdp.initial[tau], mdp.gamma)


@st.composite
def datasets(draw):
    """Demonstrations with 1-6 episodes of 0-8 steps (at least one transition)."""
    S = draw(st.integers(1, 6))
    A = draw(st.integers(1, 4))
    pair = st.tuples(st.integers(0, S - 1), st.integers(0, A - 1))
    episodes = draw(st.lists(st.lists(pair, max_size=8), min_size=1, max_size=6).filter(lambda e: any(e)))
    flat = [p for e in episodes for p in e]
    starts = np.concatenate([[0], np.cumsum([len(e) for e in episodes])])
    return cg.Demonstrations(
        states=np.array([s for s, _ in flat], dtype=np.int64),
        actions=np.array([a for _, a in flat], dtype=np.int64),
        episode_starts=starts.astype(np.int64),
        n_states=S,
        n_actions=A,
    )


def _opt_rescaling() -> tuple[float, float]:
    """``(a, b)`` such that ``exact_centroid(..., model="opt")`` is ``a c + b`` for the
    paper's form ``c`` (1 / 0 on the support, 1/A off it), read off a 2-state MDP where
    the expert at state 0 never leaves it (so all three values occur)."""
    P = np.zeros((2, 2, 2))
    P[:, :, 0] = 1.0
    reward = cg.exact_centroid(cg.TabularMDP(P, [1.0, 0.0], 0.9), np.eye(2)[[0, 0]], model="opt").reward
    one, zero, outside = reward[0, 0], reward[0, 1], reward[1, 0]
    a = one - zero
    assert a > 0 and outside == pytest.approx(zero + a / 2)
    return float(a), float(zero)


OPT_RESCALING = _opt_rescaling()


def _estimate(demos: cg.Demonstrations, model: str, first_visit: bool) -> cg.Centroid:
    return cg.estimate_centroid(demos, model=model, pi_min=1e-3, first_visit=first_visit)


# -- estimators -------------------------------------------------------------------------
@SETTINGS
@given(datasets(), st.sampled_from(MODELS), st.booleans(), st.data())
def test_relabelling_states_permutes_the_estimate(demos, model, first_visit, data):
    sigma = np.array(data.draw(st.permutations(range(demos.n_states))), dtype=np.int64)
    renamed = cg.Demonstrations(
        states=sigma[demos.states],
        actions=demos.actions,
        episode_starts=demos.episode_starts,
        n_states=demos.n_states,
        n_actions=demos.n_actions,
    )
    a, b = _estimate(demos, model, first_visit), _estimate(renamed, model, first_visit)
    np.testing.assert_array_equal(b.reward[sigma], a.reward)
    np.testing.assert_array_equal(b.counts[sigma], a.counts)
    np.testing.assert_array_equal(b.support[sigma], a.support)


@SETTINGS
@given(datasets(), st.sampled_from(MODELS), st.booleans(), st.data())
def test_episode_order_does_not_matter(demos, model, first_visit, data):
    order = data.draw(st.permutations(range(len(demos))))
    shuffled = demos.select(np.array(order, dtype=np.int64))
    a, b = _estimate(demos, model, first_visit), _estimate(shuffled, model, first_visit)
    np.testing.assert_array_equal(a.reward, b.reward)
    np.testing.assert_array_equal(a.counts, b.counts)


@SETTINGS
@given(datasets(), st.sampled_from(MODELS), st.booleans(), st.data())
def test_split_then_concat_changes_nothing(demos, model, first_visit, data):
    k = data.draw(st.integers(0, len(demos)))
    head = demos.select(np.arange(k, dtype=np.int64))
    tail = demos.select(np.arange(k, len(demos), dtype=np.int64))
    back = cg.Demonstrations.concat([head, tail])
    assert back == demos
    np.testing.assert_array_equal(
        _estimate(back, model, first_visit).reward, _estimate(demos, model, first_visit).reward
    )
    # Counts add over the parts, under either counting rule (each episode counts alone).
    parts = [p for p in (head, tail) if p.n_transitions]
    total = sum(_estimate(p, model, first_visit).counts for p in parts)
    np.testing.assert_array_equal(total, _estimate(demos, model, first_visit).counts)


@SETTINGS
@given(datasets())
def test_estimates_are_finite_and_have_the_documented_form(demos):
    S, A = demos.n_states, demos.n_actions
    opt = _estimate(demos, "opt", False)
    visited = np.bincount(demos.states, minlength=S) > 0
    # Algorithm alg: opt: 1 on the visited pairs, 0 on the other actions of visited states,
    # 1/A elsewhere; the library returns the rescaling a c + b that exact_centroid uses.
    seen = np.zeros((S, A), dtype=bool)
    seen[demos.states, demos.actions] = True
    paper = np.where(visited[:, None], seen.astype(np.float64), 1.0 / A)
    a, b = OPT_RESCALING
    np.testing.assert_allclose(opt.reward, a * paper + b, rtol=0, atol=1e-15)
    birl = _estimate(demos, "birl", False)
    assert np.all(np.isfinite(birl.reward)) and np.all(birl.reward <= 0)
    np.testing.assert_array_equal(birl.reward[visited].max(axis=1), 0.0)
    mce = _estimate(demos, "mce", False)
    assert np.all(np.isfinite(mce.reward)) and np.all(mce.reward >= np.log(1e-3))


# -- exact centroids and planners --------------------------------------------------------
mdp_args = st.tuples(st.integers(0, 2**32 - 1), st.integers(2, 6), st.integers(2, 3))


@SETTINGS
@given(mdp_args, st.sampled_from(MODELS), st.data())
def test_relabelling_states_permutes_the_exact_centroid(args, model, data):
    seed, S, A = args
    mdp = _random_mdp(seed, S, A)
    rng = np.random.default_rng(seed + 1)
    if model == "opt":
        pi = np.eye(A)[rng.integers(0, A, size=S)]
    else:
        pi = rng.dirichlet(np.ones(A), size=S)
    sigma = np.array(data.draw(st.permutations(range(S))), dtype=np.int64)
    a = cg.exact_centroid(mdp, pi, model=model)
    b = cg.exact_centroid(_relabelled(mdp, sigma), pi[np.argsort(sigma)], model=model)
    np.testing.assert_array_equal(b.reward[sigma], a.reward)
    np.testing.assert_array_equal(b.support[sigma], a.support)


@SETTINGS
@given(mdp_args, st.data())
def test_relabelling_states_permutes_planned_values_and_occupancy(args, data):
    seed, S, A = args
    mdp = _random_mdp(seed, S, A)
    r = np.random.default_rng(seed + 2).uniform(-1, 1, size=(S, A))
    sigma = np.array(data.draw(st.permutations(range(S))), dtype=np.int64)
    tau = np.argsort(sigma)
    other = _relabelled(mdp, sigma)
    pi, pi2 = cg.plan(mdp, r), cg.plan(other, r[tau])
    V, V2 = cg.policy_evaluation(mdp, pi, r), cg.policy_evaluation(other, pi2, r[tau])
    np.testing.assert_allclose(V2[sigma], V, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(cg.occupancy(other, pi2)[sigma], cg.occupancy(mdp, pi), atol=1e-9)


@SETTINGS
@given(
    mdp_args,
    st.floats(-100, 100, allow_nan=False),
    st.floats(0.01, 100, allow_nan=False),
)
def test_plan_ignores_a_constant_shift_and_a_positive_scale(args, shift, scale):
    seed, S, A = args
    mdp = _random_mdp(seed, S, A)
    r = np.random.default_rng(seed + 3).uniform(-1, 1, size=(S, A))
    base = cg.plan(mdp, r)
    np.testing.assert_array_equal(cg.plan(mdp, r + shift), base)
    np.testing.assert_array_equal(cg.plan(mdp, scale * r), base)


@settings(max_examples=15, deadline=None, derandomize=True, database=None)
@given(mdp_args, st.floats(-10, 10, allow_nan=False))
def test_constrained_plan_ignores_a_constant_shift(args, shift):
    """Under a budget the LP's optimum is the same set of policies: equal values under r."""
    seed, S, A = args
    mdp = _random_mdp(seed, S, A)
    rng = np.random.default_rng(seed + 4)
    r, cost = rng.uniform(-1, 1, size=(S, A)), rng.uniform(0, 1, size=(S, A))
    uniform = np.full((S, A), 1.0 / A)
    budget = float(mdp.initial @ cg.policy_evaluation(mdp, uniform, cost))
    value = [
        float(mdp.initial @ cg.policy_evaluation(mdp, cg.plan(mdp, r + c, cost=cost, budget=budget), r))
        for c in (0.0, shift)
    ]
    assert value[1] == pytest.approx(value[0], rel=1e-6, abs=1e-7)


@SETTINGS
@given(mdp_args, st.booleans())
def test_occupancy_is_a_distribution_satisfying_the_flow_equations(args, sparse):
    seed, S, A = args
    mdp = _random_mdp(seed, S, A, sparse=sparse)
    rng = np.random.default_rng(seed + 5)
    pi = rng.dirichlet(np.ones(A), size=S)
    pi[rng.random((S, A)) < 0.3] = 0.0  # some actions never taken
    pi[pi.sum(axis=1) == 0, 0] = 1.0
    pi /= pi.sum(axis=1, keepdims=True)
    d = cg.occupancy(mdp, pi)
    assert d.shape == (S, A) and np.all(d >= 0)
    assert d.sum() == pytest.approx(1.0, abs=1e-9)
    # sum_a d(s, a) = (1 - gamma) mu0(s) + gamma sum_{s', a'} P(s | s', a') d(s', a').
    P = mdp.dense_transitions()
    inflow = (1 - mdp.gamma) * mdp.initial + mdp.gamma * np.einsum("xat,xa->t", P, d)
    np.testing.assert_allclose(d.sum(axis=1), inflow, atol=1e-10)
    r = rng.uniform(-1, 1, size=(S, A))
    V = cg.policy_evaluation(mdp, pi, r)
    assert mdp.initial @ V == pytest.approx((d * r).sum() / (1 - mdp.gamma), rel=1e-9, abs=1e-9)
