"""exact_centroid on a given support (the authors' truncated Boltzmann expert), and
its fast reachability step."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from _mdps import grid

import centroid_gym as cg
from centroid_gym.centroids import _reachable_support
from centroid_gym.planning import support as reach_support


def authors_source() -> tuple[cg.TabularMDP, np.ndarray]:
    """The authors' 10x10 grid (start (4, 3), goal (3, 6), gamma 0.8) and its goal reward."""
    mdp = grid(10, 10, gamma=0.8, start=4 * 10 + 3)
    reward = np.zeros((100, 5))
    reward[3 * 10 + 6] = 1.0
    return mdp, reward


def truncated_boltzmann(mdp: cg.TabularMDP, reward: np.ndarray, *, scale: int = 1000):
    """The Boltzmann expert (beta 0.5) on its occupancy thresholded at 1e-4, with the
    policy rounded to counts out of ``scale`` so that counts proportional to it exist."""
    _, Q = cg.value_iteration(mdp, reward)
    pi = cg.boltzmann_policy(Q, temperature=0.5)
    mask = cg.occupancy(mdp, pi).max(axis=1) >= 1e-4
    counts = np.where(mask[:, None], np.rint(pi * scale), 0).astype(np.int64)
    assert (counts.sum(axis=1)[mask] > 0).all()
    pi_q = np.where(mask[:, None], counts / np.maximum(1, counts.sum(axis=1, keepdims=True)), 0.2)
    return pi_q, mask, counts


def demos_from_counts(counts: np.ndarray) -> cg.Demonstrations:
    S, A = counts.shape
    pairs = np.repeat(np.arange(S * A), counts.ravel())
    return cg.Demonstrations(
        states=pairs // A,
        actions=pairs % A,
        episode_starts=np.array([0, pairs.size]),
        n_states=S,
        n_actions=A,
    )


@pytest.mark.parametrize("model", ["mce", "birl"])
def test_truncated_expert_on_its_support_is_the_estimate_from_proportional_counts(model):
    mdp, reward = authors_source()
    pi_q, mask, counts = truncated_boltzmann(mdp, reward)
    exact = cg.exact_centroid(mdp, pi_q, model=model, support=mask)
    est = cg.estimate_centroid(demos_from_counts(counts), model=model)
    np.testing.assert_array_equal(exact.support, mask)
    np.testing.assert_array_equal(exact.support, est.support)
    np.testing.assert_allclose(exact.reward, est.reward, rtol=0, atol=1e-12)
    np.testing.assert_allclose(exact.policy, est.policy, rtol=0, atol=1e-15)
    # The paper's default support (everything the Boltzmann expert can reach) is larger
    # and gives another centroid: the option is not a no-op here.
    default = cg.exact_centroid(mdp, pi_q, model=model)
    assert default.support.sum() > mask.sum()
    assert np.abs(default.reward - est.reward).max() > 1.0


def test_opt_on_a_given_support_and_the_agnostic_value_outside():
    mdp, reward = authors_source()
    pi = cg.plan(mdp, reward)
    mask = np.zeros(100, dtype=bool)
    mask[[43, 44, 45]] = True  # a few states of the expert's path only
    c = cg.exact_centroid(mdp, pi, model="opt", support=mask)
    np.testing.assert_array_equal(c.support, mask)
    np.testing.assert_array_equal(c.reward[mask], pi[mask] - 1.0)
    np.testing.assert_array_equal(c.reward[~mask], np.full((97, 5), 1 / 5 - 1))
    # Counts of one visit per support state give the same estimate.
    counts = np.where(mask[:, None], pi, 0).astype(np.int64)
    est = cg.estimate_centroid(demos_from_counts(counts), model="opt")
    np.testing.assert_array_equal(c.reward, est.reward)
    # A stochastic row outside the given support does not matter for OPT.
    pi2 = pi.copy()
    pi2[0] = 0.2
    np.testing.assert_array_equal(cg.exact_centroid(mdp, pi2, model="opt", support=mask).reward, c.reward)
    with pytest.raises(ValueError, match=r"deterministic on the support.*state 0"):
        cg.exact_centroid(mdp, pi2, model="opt", support=mask | (np.arange(100) == 0))


def test_terminal_states_stay_outside_a_given_support():
    P = np.zeros((2, 2, 2))
    P[0, :, 1] = 1.0
    P[1, :, 1] = 1.0
    mdp = cg.TabularMDP(P, np.eye(2)[0], 0.9, terminal=np.array([False, True]))
    pi = np.array([[0.7, 0.3], [0.5, 0.5]])
    c = cg.exact_centroid(mdp, pi, model="mce", support=np.array([True, True]))
    np.testing.assert_array_equal(c.support, [True, False])
    np.testing.assert_allclose(c.reward[1], np.log(1e-6))


def test_support_is_validated():
    mdp, reward = authors_source()
    pi = cg.plan(mdp, reward)
    expected = r"support must be a bool array of shape \(100,\), got "
    with pytest.raises(TypeError, match=expected + "array .* int64"):
        cg.exact_centroid(mdp, pi, model="opt", support=np.ones(100, dtype=np.int64))
    with pytest.raises(ValueError, match=expected + r"shape \(99,\)"):
        cg.exact_centroid(mdp, pi, model="opt", support=np.ones(99, dtype=bool))
    with pytest.raises(TypeError, match="support must be a bool array"):
        cg.exact_centroid(mdp, pi, model="opt", support=np.ones(100))
    assert cg.exact_centroid(mdp, pi, model="opt", support=[True] * 100).support.all()  # a list of bools
    mask = np.ones(100, dtype=bool)
    c = cg.exact_centroid(mdp, pi, model="opt", support=mask)
    mask[:] = False  # the centroid keeps its own copy
    assert c.support.all()


@pytest.mark.parametrize("sparse", [False, True])
def test_fast_reachability_equals_the_planning_support(sparse):
    rng = np.random.default_rng(3)
    S, A = 40, 3
    P = (rng.random((S, A, S)) < 0.04) * rng.random((S, A, S))
    P[np.arange(S), :, np.arange(S)] += 1e-3  # every row non-empty
    P /= P.sum(axis=2, keepdims=True)
    P[5, 1, :] = 0.0
    P[5, 1, 7] = 1.0 - 1e-300
    P[5, 1, 8] = 1e-300  # a tiny but positive edge counts: patterns, not thresholds
    if sparse:
        P = sp.csr_array(P.reshape(S * A, S))
    init = np.zeros(S)
    init[[0, 5]] = 0.5
    mdp = cg.TabularMDP(P, init, 0.9)
    for _ in range(5):
        pi = rng.random((S, A)) * (rng.random((S, A)) < 0.5)
        pi[:, 0] += 1e-200  # tiny probabilities are still edges
        pi[5] = [0.0, 1.0, 0.0]
        pi /= pi.sum(axis=1, keepdims=True)
        got = _reachable_support(mdp, pi)
        np.testing.assert_array_equal(got, reach_support(mdp, pi))
        assert got[8]
