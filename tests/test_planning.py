"""Planners: closed forms on hand-built MDPs, brute force on small ones, dense == sparse."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp
from _mdps import grid

import centroid_gym as cg


def random_mdp(S: int, A: int, *, seed: int, gamma: float = 0.9, sparse: bool = False) -> cg.TabularMDP:
    rng = np.random.default_rng(seed)
    P = rng.random((S, A, S)) ** 3  # uneven rows, some near zero
    P /= P.sum(axis=2, keepdims=True)
    mu = rng.random(S)
    mu /= mu.sum()
    T = sp.csr_array(P.reshape(S * A, S)) if sparse else P
    return cg.TabularMDP(T, mu, gamma)


def all_deterministic_values(mdp: cg.TabularMDP, reward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values from mu0 and state occupancies of every deterministic policy (brute force)."""
    S, A, g = mdp.n_states, mdp.n_actions, mdp.gamma
    P = mdp.dense_transitions()
    choices = np.array(list(itertools.product(range(A), repeat=S)))  # (n, S)
    P_pi = P[np.arange(S), choices]  # (n, S, S)
    r_pi = reward[np.arange(S), choices]  # (n, S)
    M = np.eye(S) - g * P_pi
    V = np.linalg.solve(M, r_pi[..., None])[..., 0]
    mu = np.broadcast_to(mdp.initial, (len(choices), S))[..., None]
    d_s = (1 - g) * np.linalg.solve(np.transpose(M, (0, 2, 1)), mu)[..., 0]
    return V @ mdp.initial, d_s


def test_two_state_chain_closed_form():
    p, g, r0, r1 = 0.3, 0.8, 2.0, -1.0
    mdp = cg.TabularMDP(np.array([[[1 - p, p]], [[0.0, 1.0]]]), np.array([1.0, 0.0]), g)
    reward = np.array([[r0], [r1]])
    V1 = r1 / (1 - g)
    V0 = (r0 + g * p * V1) / (1 - g * (1 - p))
    pi = np.ones((2, 1))
    np.testing.assert_allclose(cg.policy_evaluation(mdp, pi, reward), [V0, V1])
    V, _ = cg.value_iteration(mdp, reward)
    np.testing.assert_allclose(V, [V0, V1], rtol=1e-9)
    d0 = (1 - g) / (1 - g * (1 - p))
    np.testing.assert_allclose(cg.occupancy(mdp, pi), [[d0], [1 - d0]])


@pytest.mark.parametrize("seed", range(3))
def test_value_equals_occupancy_dot_reward(seed):
    mdp = random_mdp(6, 3, seed=seed)
    rng = np.random.default_rng(seed + 10)
    pi = rng.dirichlet(np.ones(3), size=6)
    reward = rng.normal(size=(6, 3))
    d = cg.occupancy(mdp, pi)
    assert d.min() >= 0 and d.sum() == pytest.approx(1.0)
    V = cg.policy_evaluation(mdp, pi, reward)
    assert mdp.initial @ V == pytest.approx((d * reward).sum() / (1 - mdp.gamma), rel=1e-10)


@pytest.mark.parametrize("seed", range(3))
def test_value_iteration_is_the_best_deterministic_policy(seed):
    mdp = random_mdp(4, 3, seed=seed)
    reward = np.random.default_rng(seed).normal(size=(4, 3))
    V, Q = cg.value_iteration(mdp, reward)
    np.testing.assert_allclose(Q, reward + mdp.gamma * mdp.expected_next(V), atol=1e-8)
    best, _ = all_deterministic_values(mdp, reward)
    assert mdp.initial @ V == pytest.approx(best.max(), abs=1e-8)
    pi = cg.plan(mdp, reward)
    assert mdp.initial @ cg.policy_evaluation(mdp, pi, reward) == pytest.approx(best.max(), abs=1e-8)


@pytest.mark.parametrize("seed", range(3))
def test_dense_and_sparse_agree_everywhere(seed):
    dense = random_mdp(7, 3, seed=seed)
    sparse = random_mdp(7, 3, seed=seed, sparse=True)
    rng = np.random.default_rng(seed)
    reward = rng.normal(size=(7, 3))
    pi = rng.dirichlet(np.ones(3), size=7)
    for f in (cg.value_iteration, lambda m, r: cg.soft_value_iteration(m, r, temperature=0.3)):
        (Vd, Qd), (Vs, Qs) = f(dense, reward), f(sparse, reward)
        np.testing.assert_allclose(Vd, Vs, atol=1e-12)
        np.testing.assert_allclose(Qd, Qs, atol=1e-12)
    np.testing.assert_array_equal(cg.plan(dense, reward), cg.plan(sparse, reward))
    np.testing.assert_allclose(
        cg.policy_evaluation(dense, pi, reward), cg.policy_evaluation(sparse, pi, reward)
    )
    np.testing.assert_allclose(cg.occupancy(dense, pi), cg.occupancy(sparse, pi), atol=1e-14)
    np.testing.assert_allclose(
        cg.policy_transitions(dense, pi), cg.policy_transitions(sparse, pi).toarray(), atol=1e-15
    )


def test_iterative_solvers_match_direct(monkeypatch):
    mdp = random_mdp(30, 3, seed=5, sparse=True)
    rng = np.random.default_rng(0)
    pi, reward = rng.dirichlet(np.ones(3), size=30), rng.normal(size=(30, 3))
    V, d = cg.policy_evaluation(mdp, pi, reward), cg.occupancy(mdp, pi)
    monkeypatch.setattr(cg.planning, "DIRECT_SOLVE_MAX_STATES", 0)
    np.testing.assert_allclose(cg.policy_evaluation(mdp, pi, reward), V, rtol=1e-8)
    np.testing.assert_allclose(cg.occupancy(mdp, pi), d, atol=1e-10)


def test_soft_value_iteration_one_state_closed_form():
    # One state looping on itself: V = lambda * logsumexp(r / lambda) / (1 - gamma).
    r = np.array([[1.0, 0.0, -2.0]])
    mdp = cg.TabularMDP(np.ones((1, 3, 1)), np.ones(1), 0.9)
    for lam in (1e-4, 0.5, 1.0, 1e4):
        V, Q = cg.soft_value_iteration(mdp, r, temperature=lam)
        expected = lam * np.log(np.exp((r - r.max()) / lam).sum()) + r.max()
        assert V[0] == pytest.approx(expected / 0.1, rel=1e-8)
        pi = np.exp((Q - V[:, None]) / lam)
        assert pi.sum() == pytest.approx(1.0)
        assert np.all(np.isfinite(Q))


def test_soft_policy_is_the_entropy_regularised_optimum():
    # V_soft(mu0) equals the entropy-regularised value of its own policy and beats others.
    mdp = random_mdp(5, 3, seed=1)
    rng = np.random.default_rng(1)
    reward, lam = rng.normal(size=(5, 3)), 0.7
    V, Q = cg.soft_value_iteration(mdp, reward, temperature=lam)
    pi = np.exp((Q - V[:, None]) / lam)

    def soft_value(policy):
        return mdp.initial @ cg.policy_evaluation(mdp, policy, reward - lam * np.log(policy))

    assert soft_value(pi) == pytest.approx(mdp.initial @ V, rel=1e-8)
    for _ in range(5):
        other = rng.dirichlet(np.ones(3), size=5)
        assert soft_value(other) <= mdp.initial @ V + 1e-9


def test_greedy_and_boltzmann_policies():
    Q = np.array([[1.0, 3.0, 3.0], [0.0, -1.0, -5.0]])
    np.testing.assert_array_equal(cg.greedy_policy(Q), [[0, 1, 0], [1, 0, 0]])  # ties: lowest index
    pi = cg.boltzmann_policy(Q, temperature=2.0)
    np.testing.assert_allclose(pi[1], np.exp(Q[1] / 2) / np.exp(Q[1] / 2).sum())
    huge = cg.boltzmann_policy(Q * 1e6, temperature=1e-3)
    assert np.all(np.isfinite(huge)) and huge[1, 0] == 1.0


def test_support_is_reachability():
    # 0 -> 1 under action 0, 0 -> 2 under action 1, 3 unreachable.
    P = np.zeros((4, 2, 4))
    P[0, 0, 1] = P[0, 1, 2] = 1.0
    P[1, :, 1] = P[2, :, 2] = P[3, :, 3] = 1.0
    mdp = cg.TabularMDP(P, np.eye(4)[0], 0.9)
    pi = np.array([[1.0, 0.0], [0.5, 0.5], [0.5, 0.5], [0.5, 0.5]])
    np.testing.assert_array_equal(cg.support(mdp, pi), [True, True, False, False])
    tiny = np.array([[1 - 1e-300, 1e-300], [0.5, 0.5], [0.5, 0.5], [0.5, 0.5]])
    # A probability of 1e-300 is not zero: its state is in the support.
    np.testing.assert_array_equal(cg.support(mdp, tiny), [True, True, True, False])
    np.testing.assert_array_equal(cg.support(mdp, tiny), cg.occupancy(mdp, tiny).sum(1) > 0)


def test_terminal_states_earn_nothing():
    # 0 -> 1 (terminal). Reward on the terminal state must be ignored.
    P = np.array([[[0.0, 1.0]], [[0.0, 1.0]]])
    mdp = cg.TabularMDP(P, np.eye(2)[0], 0.9, terminal=np.array([False, True]))
    reward = np.array([[1.0], [5.0]])
    V, _ = cg.value_iteration(mdp, reward)
    np.testing.assert_allclose(V, [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(cg.policy_evaluation(mdp, np.ones((2, 1)), reward), [1.0, 0.0])
    Vs, _ = cg.soft_value_iteration(mdp, reward, temperature=1.0)
    np.testing.assert_allclose(Vs, [1.0, 0.0], atol=1e-9)


def test_occupancy_splits_terminal_mass_evenly():
    P = np.array([[[0.0, 1.0], [1.0, 0.0]], [[0.0, 1.0], [0.0, 1.0]]])
    mdp = cg.TabularMDP(P, np.eye(2)[0], 0.5, terminal=np.array([False, True]))
    d = cg.occupancy(mdp, np.array([[1.0, 0.0], [1.0, 0.0]]))
    np.testing.assert_allclose(d, [[0.5, 0.0], [0.25, 0.25]])
    np.testing.assert_array_equal(d, cg.occupancy(mdp, np.array([[1.0, 0.0], [0.0, 1.0]])))


def test_plan_with_a_loose_budget_equals_value_iteration():
    mdp = grid(3, 3)
    reward = np.zeros((9, 5))
    reward[8] = 1.0
    cost = np.random.default_rng(0).random((9, 5))
    V, _ = cg.value_iteration(mdp, reward)
    pi = cg.plan(mdp, reward, cost=cost, budget=1e6)
    assert mdp.initial @ cg.policy_evaluation(mdp, pi, reward) == pytest.approx(mdp.initial @ V, rel=1e-7)


def test_forbidden_cells_get_no_occupancy_and_the_best_feasible_value():
    # 2x3 grid, start (0, 0), goal (0, 2), (0, 1) forbidden: the detour goes below.
    mdp = grid(2, 3, gamma=0.9)
    reward = np.zeros((6, 5))
    reward[2] = 1.0
    forbidden = np.zeros((6, 5))
    forbidden[1] = 1.0
    pi = cg.plan(mdp, reward, cost=forbidden, budget=0.0)
    d = cg.occupancy(mdp, pi)
    assert d[1].sum() <= 1e-9
    values, d_s = all_deterministic_values(mdp, reward)
    feasible = d_s[:, 1] <= 1e-12
    best = values[feasible].max()
    assert mdp.initial @ cg.policy_evaluation(mdp, pi, reward) == pytest.approx(best, abs=1e-7)
    assert best < values.max() - 1e-3  # the constraint binds


def test_stochastic_constrained_policy_meets_its_budget():
    mdp = grid(3, 3, gamma=0.9)
    reward = np.zeros((9, 5))
    reward[8] = 1.0
    cost = np.zeros((9, 5))
    cost[[4, 5, 7]] = 1.0
    budget = 0.5
    pi = cg.plan(mdp, reward, cost=cost, budget=budget)
    spent = mdp.initial @ cg.policy_evaluation(mdp, pi, cost)
    assert spent <= budget + 1e-7
    free = cg.plan(mdp, reward)
    assert mdp.initial @ cg.policy_evaluation(mdp, free, cost) > budget  # it binds
    assert spent == pytest.approx(budget, abs=1e-6)


def test_infeasible_budget_is_a_clear_error():
    mdp = grid(2, 2)
    cost = np.zeros((4, 5))
    cost[0] = 1.0  # the start cell itself
    expected = "budget 0 is infeasible: no policy has an expected discounted cost below 1"
    with pytest.raises(ValueError, match=expected):
        cg.plan(mdp, np.zeros((4, 5)), cost=cost, budget=0.0)


@pytest.mark.parametrize(
    ("call", "exc", "fragment"),
    [
        (lambda m: cg.plan(m, np.zeros((4, 4))), ValueError, "reward must have shape (4, 5)"),
        (lambda m: cg.value_iteration(m, np.full((4, 5), np.nan)), ValueError, "reward must be finite"),
        (lambda m: cg.plan(m, np.zeros((4, 5)), cost=np.zeros((4, 5))), ValueError, "cost without a budget"),
        (lambda m: cg.plan(m, np.zeros((4, 5)), budget=1.0), ValueError, "budget without a cost"),
        (lambda m: cg.plan(m, np.zeros((4, 5)), cost=-np.ones((4, 5)), budget=1.0), ValueError,
         "cost must be non-negative"),
        (lambda m: cg.plan(m, np.zeros((4, 5)), cost=np.zeros((4, 5)), budget=-1.0), ValueError,
         "budget must be a finite number >= 0"),
        (lambda m: cg.soft_value_iteration(m, np.zeros((4, 5)), temperature=0.0), ValueError,
         "temperature must be a finite number > 0"),
        (lambda m: cg.policy_evaluation(m, np.ones((4, 5)), np.zeros((4, 5))), ValueError,
         "each state of policy must sum to 1"),
        (lambda m: cg.occupancy(m, np.ones((3, 5)) / 5), ValueError, "policy must have shape (4, 5)"),
        (lambda m: cg.value_iteration(m, np.zeros((4, 5)), max_iter=0), ValueError, "max_iter must be"),
    ],
)
def test_bad_input(call, exc, fragment):
    with pytest.raises(exc) as info:
        call(grid(2, 2))
    assert fragment in str(info.value)


@pytest.mark.parametrize(
    "call",
    [
        lambda: cg.value_iteration("mdp", np.zeros((2, 2))),
        lambda: cg.soft_value_iteration(None, np.zeros((2, 2)), temperature=1.0),
        lambda: cg.policy_evaluation({}, np.ones((2, 1)), np.zeros((2, 1))),
        lambda: cg.occupancy(np.eye(2), np.ones((2, 1))),
        lambda: cg.support(3, np.ones((2, 1))),
        lambda: cg.plan([1], np.zeros((2, 2))),
    ],
)
def test_planners_refuse_what_is_not_an_mdp(call):
    with pytest.raises(TypeError, match="mdp must be a TabularMDP"):
        call()


def test_non_convergence_warns():
    mdp = grid(3, 3, gamma=0.99)
    reward = np.zeros((9, 5))
    reward[8] = 1.0
    with pytest.warns(cg.ConvergenceWarning, match="did not converge in max_iter=3"):
        cg.value_iteration(mdp, reward, max_iter=3)
    with pytest.warns(cg.ConvergenceWarning, match="did not converge in max_iter=3"):
        cg.soft_value_iteration(mdp, reward, temperature=0.5, max_iter=3)


@pytest.mark.parametrize("tol", [1e-2, 1e-5, 1e-9])
@pytest.mark.parametrize("terminal", [False, True])
def test_the_tolerance_is_a_guarantee(tol, terminal):
    # |V - V*| <= tol * max(1, max|V*|), for hard and soft value iteration, with and
    # without terminal states (which switch soft VI to the plain contraction bound).
    mdp = random_mdp(12, 3, seed=3, gamma=0.97, sparse=True)
    if terminal:
        P = mdp.dense_transitions().copy()
        P[[0, 5]] = 0.0
        P[0, :, 0] = P[5, :, 5] = 1.0
        mdp = cg.TabularMDP(P, mdp.initial, mdp.gamma, terminal=np.isin(np.arange(12), [0, 5]))
    reward = np.random.default_rng(3).normal(size=(12, 3)) * 10
    def soft(m, r, **kw):
        return cg.soft_value_iteration(m, r, temperature=0.3, **kw)

    for solver in (cg.value_iteration, soft):
        V_star, _ = solver(mdp, reward, tol=1e-13)
        V, _ = solver(mdp, reward, tol=tol)
        assert np.abs(V - V_star).max() <= tol * max(1.0, np.abs(V_star).max())
