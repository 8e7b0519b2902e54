"""Hard constraints (``budget=0``): masked value iteration, exact and optimal from every
state; the LP for ``budget > 0``; constrained planning independent of the reward's scale."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp

import centroid_gym as cg
import centroid_gym.lp as lp_module
from centroid_gym.lp import constrained_plan
from centroid_gym.planner import _safe_states


def random_mdp(S: int, A: int, rng: np.random.Generator, *, k: int = 2, gamma: float = 0.85) -> cg.TabularMDP:
    """``k`` random successors per pair (sparse pattern, so traps can form)."""
    rows = np.repeat(np.arange(S * A), k)
    cols = rng.integers(0, S, S * A * k)
    P = sp.csr_array((rng.random(S * A * k) + 0.05, (rows, cols)), shape=(S * A, S))
    P.sum_duplicates()
    P = sp.csr_array(sp.diags_array(1.0 / P.sum(axis=1)) @ P)
    return cg.TabularMDP(P, np.eye(S)[0], gamma)


def authors_grid() -> tuple[cg.TabularMDP, np.ndarray, np.ndarray]:
    """The authors' 10x10 grid: right/left/up/down/stay, start (4, 3), goal (3, 6),
    gamma 0.8, forbidden cells column 5 rows 0-5 (cost 1 on each of their actions)."""
    n = 10
    S = n * n
    r, c = np.divmod(np.arange(S), n)
    P = np.zeros((S, 5, S))
    for a, (dr, dc) in enumerate([(0, 1), (0, -1), (-1, 0), (1, 0), (0, 0)]):
        P[np.arange(S), a, np.clip(r + dr, 0, n - 1) * n + np.clip(c + dc, 0, n - 1)] = 1.0
    reward = np.zeros((S, 5))
    reward[3 * n + 6] = 1.0
    cost = np.zeros((S, 5))
    cost[np.arange(6) * n + 5] = 1.0
    return cg.TabularMDP(P, np.eye(S)[4 * n + 3], 0.8), reward, cost


def start_value(mdp: cg.TabularMDP, pi: np.ndarray, reward: np.ndarray) -> float:
    return float(mdp.initial @ cg.policy_evaluation(mdp, pi, reward))


def test_authors_grid_avoids_the_wall_with_the_lp_value_and_is_deterministic():
    mdp, reward, cost = authors_grid()
    pi = cg.plan(mdp, reward, cost=cost, budget=0)
    lp = constrained_plan(mdp, reward, cost, 0)
    assert set(np.unique(pi)) == {0.0, 1.0}
    assert cg.occupancy(mdp, pi)[cost > 0].sum() == 0.0  # exactly: the wall is never entered
    assert start_value(mdp, pi, reward) == pytest.approx(start_value(mdp, lp, reward), abs=1e-9)
    # The detour around the wall (rows 0-5 of column 5 blocked) is longer than the free path.
    free = cg.plan(mdp, reward)
    assert start_value(mdp, pi, reward) < start_value(mdp, free, reward) - 1e-3


@pytest.mark.parametrize("seed", range(6))
def test_same_start_value_as_the_lp_on_random_mdps(seed):
    rng = np.random.default_rng(seed)
    S, A = 15, 3
    mdp = random_mdp(S, A, rng)
    reward = rng.normal(size=(S, A))
    cost = (rng.random((S, A)) < 0.35).astype(np.float64) * rng.random((S, A))
    cost[0] = 0.0  # the start can always stay cost-free for one step at least
    safe, _ = _safe_states(mdp, cost == 0)
    if not safe[0]:
        with pytest.raises(ValueError, match="budget 0 is infeasible"):
            cg.plan(mdp, reward, cost=cost, budget=0)
        with pytest.raises(ValueError, match="budget 0 is infeasible"):
            constrained_plan(mdp, reward, cost, 0)
        return
    pi = cg.plan(mdp, reward, cost=cost, budget=0)
    lp = constrained_plan(mdp, reward, cost, 0)
    assert start_value(mdp, pi, reward) == pytest.approx(start_value(mdp, lp, reward), abs=1e-7)
    # Zero in exact arithmetic; the linear solve may leave round-off of the size of
    # eps * S * max(cost) / (1 - gamma) in states it mixes with costly ones.
    assert abs(mdp.initial @ cg.policy_evaluation(mdp, pi, cost)) <= 1e-12


def test_some_random_mdp_has_unsafe_states_and_some_a_feasible_start():
    # Guards the test above: its seeds exercise both the feasible and the trap cases.
    outcomes = set()
    for seed in range(6):
        rng = np.random.default_rng(seed)
        mdp = random_mdp(15, 3, rng)
        rng.normal(size=(15, 3))
        cost = (rng.random((15, 3)) < 0.35).astype(np.float64) * rng.random((15, 3))
        cost[0] = 0.0
        safe, _ = _safe_states(mdp, cost == 0)
        outcomes.add((bool(safe[0]), bool(safe.all())))
    assert (True, False) in outcomes  # feasible, with unsafe states to steer around


def brute_force_safe_values(mdp: cg.TabularMDP, reward: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """Per state, the best value over deterministic policies that never pay a cost from
    it (``-inf`` where none exists). Deterministic policies suffice for a per-state optimum."""
    S, A = reward.shape
    best = np.full(S, -np.inf)
    P = mdp.dense_transitions()
    for acts in itertools.product(range(A), repeat=S):
        pi = np.eye(A)[list(acts)]
        V = cg.policy_evaluation(mdp, pi, reward)
        P_pi = np.einsum("sa,sat->st", pi, P) > 0
        reach = np.eye(S, dtype=bool)
        for _ in range(S):
            reach = reach | ((reach.astype(int) @ P_pi.astype(int)) > 0)
        pays = cost[np.arange(S), list(acts)] > 0
        clean = ~(reach & pays[None, :]).any(axis=1)
        best = np.where(clean, np.maximum(best, V), best)
    return best


@pytest.mark.parametrize("seed", range(3))
def test_optimal_from_every_state_by_brute_force(seed):
    rng = np.random.default_rng(100 + seed)
    S, A = 6, 3
    mdp = random_mdp(S, A, rng, gamma=0.9)
    reward = rng.normal(size=(S, A))
    cost = (rng.random((S, A)) < 0.3).astype(np.float64)
    cost[0] = 0.0
    best = brute_force_safe_values(mdp, reward, cost)
    safe, _ = _safe_states(mdp, cost == 0)
    np.testing.assert_array_equal(safe, np.isfinite(best))  # the fixed point is the right set
    assert safe[0]  # the seeds are chosen so that the start can avoid cost
    pi = cg.plan(mdp, reward, cost=cost, budget=0)
    V = cg.policy_evaluation(mdp, pi, cost)
    np.testing.assert_allclose(V[safe], 0.0, rtol=0, atol=1e-12)  # no cost from any safe state (to round-off)
    np.testing.assert_allclose(cg.policy_evaluation(mdp, pi, reward)[safe], best[safe], atol=1e-8)


def test_lp_is_optimal_only_from_the_start_but_the_fast_path_from_every_state():
    mdp, reward, cost = authors_grid()
    pi = cg.plan(mdp, reward, cost=cost, budget=0)
    lp = constrained_plan(mdp, reward, cost, 0)
    V_pi, V_lp = cg.policy_evaluation(mdp, pi, reward), cg.policy_evaluation(mdp, lp, reward)
    safe, _ = _safe_states(mdp, cost == 0)
    assert np.all(V_pi[safe] >= V_lp[safe] - 1e-9)
    assert np.any(V_pi[safe] > V_lp[safe] + 1e-3)  # uniform where the LP puts no mass
    # Every safe state as a start: the fast path's value there is the LP's optimum.
    for s in (0, 9, 77, 99):
        lp_s = constrained_plan(mdp.with_initial(s), reward, cost, 0)
        assert V_pi[s] == pytest.approx(cg.policy_evaluation(mdp, lp_s, reward)[s], abs=1e-8)


def test_trap_states_are_avoided_recursively():
    # Chain 0 -> 1 -> 2: state 2 has only costly actions; from 1, action 0 goes to 2 with
    # probability 0.5 (cost-free, but unsafe); action 1 goes back to 0. Reward lures to 1-2.
    S, A = 4, 2
    P = np.zeros((S, A, S))
    P[0, 0, 1] = 1.0
    P[0, 1, 3] = 1.0
    P[1, 0, [2, 3]] = 0.5
    P[1, 1, 0] = 1.0
    P[2, :, 2] = 1.0
    P[3, :, 3] = 1.0
    mdp = cg.TabularMDP(P, np.eye(S)[0], 0.9)
    cost = np.zeros((S, A))
    cost[2] = 1.0
    reward = np.zeros((S, A))
    reward[1, 0] = 10.0
    reward[0, 0] = 1.0
    safe, keep = _safe_states(mdp, cost == 0)
    np.testing.assert_array_equal(safe, [True, True, False, True])
    np.testing.assert_array_equal(keep, [[True, True], [False, True], [False, False], [True, True]])
    pi = cg.plan(mdp, reward, cost=cost, budget=0)
    assert pi[1, 1] == 1.0  # never the risky cost-free action
    # Started in the trap's only entry, the start cannot avoid cost: a clear error.
    with pytest.raises(ValueError, match=r"budget 0 is infeasible.*below 10 .*\(first: state 2\)"):
        cg.plan(mdp.with_initial(2), reward, cost=cost, budget=0)


def test_terminal_states_earn_and_cost_nothing():
    # 0 -> 1 (terminal, cost on it ignored) or stay in 0 with reward 0.5.
    P = np.zeros((2, 2, 2))
    P[0, 0, 1] = 1.0
    P[0, 1, 0] = 1.0
    P[1, :, 1] = 1.0
    mdp = cg.TabularMDP(P, np.eye(2)[0], 0.9, terminal=np.array([False, True]))
    cost = np.array([[0.0, 0.0], [5.0, 5.0]])
    reward = np.array([[1.0, 0.5], [100.0, 100.0]])
    pi = cg.plan(mdp, reward, cost=cost, budget=0)
    # Entering the terminal state is allowed (its cost is zero by convention); its
    # reward is zero too, so staying (0.5 / (1 - 0.9) = 5) beats leaving (1).
    np.testing.assert_array_equal(pi[0], [0.0, 1.0])
    reward[0, 1] = 0.05
    np.testing.assert_array_equal(cg.plan(mdp, reward, cost=cost, budget=0)[0], [1.0, 0.0])


def test_fast_path_ignores_the_scale_of_the_reward():
    mdp, reward, cost = authors_grid()
    pi = cg.plan(mdp, reward, cost=cost, budget=0)
    for factor in (1e-12, 1e-9, 1e9, 1e12):
        np.testing.assert_array_equal(cg.plan(mdp, reward * factor, cost=cost, budget=0), pi)


def test_budget_above_zero_keeps_the_lp():
    # A constraint that needs a stochastic policy: the masked path could not produce it.
    mdp, reward, cost = authors_grid()
    pi = cg.plan(mdp, reward, cost=cost, budget=0.05)
    np.testing.assert_array_equal(pi, constrained_plan(mdp, reward, cost, 0.05))
    assert mdp.initial @ cg.policy_evaluation(mdp, pi, cost) == pytest.approx(0.05, abs=1e-7)
    assert ((pi > 1e-9) & (pi < 1 - 1e-9)).any()


def test_constrained_plan_ignores_the_scale_of_reward_and_cost():
    rng = np.random.default_rng(0)
    S, A = 100, 4
    mdp = random_mdp(S, A, rng, k=3, gamma=0.9)
    reward, cost = rng.random((S, A)), 10 * rng.random((S, A))
    base = start_value(mdp, cg.plan(mdp, reward, cost=cost, budget=30), reward)
    for r_scale, c_scale in ((1e9, 1.0), (1e-9, 1.0), (1.0, 1e8)):
        pi = cg.plan(mdp, reward * r_scale, cost=cost * c_scale, budget=30 * c_scale)
        assert start_value(mdp, pi, reward) == pytest.approx(base, rel=1e-7)
        assert mdp.initial @ cg.policy_evaluation(mdp, pi, cost) <= 30 * (1 + 1e-7)


def test_solver_failure_is_a_clear_error(monkeypatch):
    from types import SimpleNamespace

    def failing(*args, **kwargs):
        return SimpleNamespace(status=4, message="Numerical difficulties", x=None)

    monkeypatch.setattr(lp_module, "linprog", failing)
    mdp, reward, cost = authors_grid()
    with pytest.raises(RuntimeError, match=r"occupancy LP failed \(scipy status 4: Numerical difficulties\)"):
        cg.plan(mdp, reward, cost=cost, budget=1.0)


def test_masked_path_validates_cost_and_tol():
    mdp, reward, cost = authors_grid()
    with pytest.raises(ValueError, match="cost must be non-negative"):
        cg.plan(mdp, reward, cost=-cost, budget=0)
    with pytest.raises(ValueError, match="tol"):
        cg.plan(mdp, reward, cost=cost, budget=0, tol=0.0)
