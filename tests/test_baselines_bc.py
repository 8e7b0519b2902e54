"""BC transfer: the expert's policy on its support, uniform elsewhere; a broken budget is
reported, not hidden."""

from __future__ import annotations

import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym.baselines import bc_transfer


def chain(gamma: float = 0.5, start: int = 0) -> cg.TabularMDP:
    """States 0..3 on a line; action 0 steps right, action 1 stays."""
    P = np.zeros((4, 2, 4))
    for s in range(4):
        P[s, 0, min(s + 1, 3)] = 1.0
        P[s, 1, s] = 1.0
    return cg.TabularMDP(P, np.eye(4)[start], gamma)


def test_policy_is_the_expert_on_its_support_and_uniform_elsewhere():
    source = chain()
    pi = np.array([[0.0, 1.0], [0.3, 0.7], [1.0, 0.0], [0.0, 1.0]])  # stays in state 0
    res = bc_transfer(chain(start=2), pi, source=source)
    np.testing.assert_array_equal(res.support, [True, False, False, False])
    np.testing.assert_array_equal(res.policy, [[0.0, 1.0], [0.5, 0.5], [0.5, 0.5], [0.5, 0.5]])
    assert res.expected_cost is None and res.within_budget is None


def test_from_demonstrations_is_the_empirical_policy():
    demos = cg.Demonstrations([0, 0, 0, 1, 0], [0, 1, 1, 0, 1], [0, 3, 5], 4, 2)
    res = bc_transfer(chain(), demos)
    np.testing.assert_allclose(res.policy, [[0.25, 0.75], [1.0, 0.0], [0.5, 0.5], [0.5, 0.5]])
    np.testing.assert_array_equal(res.support, [True, True, False, False])


def test_a_broken_budget_is_reported():
    source = chain()
    pi = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])  # walk right to 2, stay
    cost = np.zeros((4, 2))
    cost[2] = 1.0
    target = chain(gamma=0.5)
    res = bc_transfer(target, pi, source=source, cost=cost, budget=0.1)
    # Hand computed: reaches state 2 at t = 2 and stays: sum_{t>=2} 0.5^t = 0.5.
    assert res.expected_cost == pytest.approx(0.5)
    assert res.within_budget is False
    ok = bc_transfer(target, pi, source=source, cost=cost, budget=0.5)
    assert ok.within_budget is True
    np.testing.assert_array_equal(ok.policy, res.policy)  # never adjusted


def test_bad_inputs():
    demos = cg.Demonstrations([0], [0], [0, 1], 5, 2)
    with pytest.raises(ValueError, match=r"disagree.*\(5, 2\).*\(4, 2\)"):
        bc_transfer(chain(), demos)
    with pytest.raises(TypeError, match="source must be the TabularMDP"):
        bc_transfer(chain(), np.full((4, 2), 0.5))
    with pytest.raises(ValueError, match="cost without a budget"):
        bc_transfer(chain(), np.full((4, 2), 0.5), source=chain(), cost=np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"source and target disagree: \(S, A\) = \(4, 2\) vs \(3, 2\)"):
        bc_transfer(cg.TabularMDP(np.full((3, 2, 3), 1 / 3), [1.0, 0, 0], 0.5), np.full((3, 2), 0.5),
                    source=chain())
    empty = cg.Demonstrations([], [], [0, 0], 4, 2)
    with pytest.raises(ValueError, match="at least one transition"):
        bc_transfer(chain(), empty)
