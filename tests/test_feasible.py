"""Feasible-set sampling: every draw is feasible (checked with the planners), the draws
respect the paper's bounds, and their mean is the closed-form centroid."""

from __future__ import annotations

import numpy as np
import pytest
from _mdps import grid

import centroid_gym as cg
from centroid_gym.feasible import default_bounds, sample_feasible_rewards, sample_hypercube_rewards


def goal_expert(mdp: cg.TabularMDP, goal: int) -> np.ndarray:
    reward = np.zeros((mdp.n_states, mdp.n_actions))
    reward[goal] = 1.0
    return cg.plan(mdp, reward)


def soft_expert(mdp: cg.TabularMDP, seed: int, temperature: float) -> np.ndarray:
    r = np.random.default_rng(seed).uniform(-1, 1, (mdp.n_states, mdp.n_actions))
    _, Q = cg.soft_value_iteration(mdp, r, temperature=temperature)
    return cg.boltzmann_policy(Q, temperature=temperature)


def test_opt_draws_make_the_expert_optimal_on_its_support():
    mdp = grid(3, 4)
    pi = goal_expert(mdp, goal=6)  # walks from (0, 0) to (1, 2): a partial support
    on = cg.support(mdp, pi)
    assert 1 < on.sum() < mdp.n_states
    R = sample_feasible_rewards(mdp, pi, model="opt", n=40, rng=np.random.default_rng(0))
    for r in R:
        V, Q = cg.value_iteration(mdp, r)
        adv = Q - V[:, None]
        assert np.all(adv <= 1e-8)
        # The expert's action is optimal on its support.
        np.testing.assert_allclose(adv[on][pi[on] > 0], 0.0, atol=1e-8)
        # Everywhere exactly one optimal action off the support, with the others below it.
        assert np.all((np.abs(adv) < 1e-8).sum(axis=1)[~on] == 1)


def test_opt_bounds_of_the_paper_prior_hold():
    mdp = grid(3, 3, gamma=0.8)
    pi = goal_expert(mdp, goal=8)
    c1, c2 = default_bounds("opt", gamma=0.8, n_actions=5)
    assert c1 == pytest.approx(1.8 / 0.2)
    R = sample_feasible_rewards(mdp, pi, model="opt", n=30, rng=np.random.default_rng(1))
    for r in R:
        V, Q = cg.value_iteration(mdp, r)
        opt = cg.greedy_policy(Q)
        k = abs(np.linalg.det(np.eye(9) - 0.8 * np.einsum("sa,sat->st", opt, mdp.dense_transitions())))
        assert np.abs(V).max() <= c1 * k ** (-1 / 9) + 1e-9
        assert (Q - V[:, None]).min() >= -c2 - 1e-9


def test_mean_of_opt_draws_is_the_centroid():
    """Theorem thr: centroid OPT: 1 on the expert's action, 0 off it, 1/A off the support."""
    mdp = grid(3, 4)
    pi = goal_expert(mdp, goal=6)
    on = cg.support(mdp, pi)
    n, c2 = 6000, 0.5
    R = sample_feasible_rewards(
        mdp, pi, model="opt", n=n, rng=np.random.default_rng(2), value_bound=1.0, advantage_bound=c2
    )
    centroid = np.where(on[:, None], pi, 1.0 / mdp.n_actions)
    rescaled = 1.0 + R.mean(axis=0) * (2.0 / c2)  # E r = -c2/2 (1 - centroid)
    se = R.std(axis=0) * (2.0 / c2) / np.sqrt(n)
    assert np.all(np.abs(rescaled - centroid) <= 5 * se + 1e-12)


@pytest.mark.parametrize("model", ["mce", "birl"])
def test_mce_and_birl_draws_reproduce_the_expert(model):
    mdp = grid(3, 3)
    lam = 0.7
    pi = soft_expert(mdp, seed=3, temperature=1.3)
    R = sample_feasible_rewards(mdp, pi, model=model, n=15, rng=np.random.default_rng(4), temperature=lam)
    for r in R:
        if model == "mce":
            V, Q = cg.soft_value_iteration(mdp, r, temperature=lam)
            got = np.exp((Q - V[:, None]) / lam)
        else:
            _, Q = cg.value_iteration(mdp, r)
            got = cg.boltzmann_policy(Q, temperature=lam)
        np.testing.assert_allclose(got, pi, atol=1e-8)
    # The draws differ only through V: the V-part spans the shaping directions.
    assert np.ptp(R, axis=0).max() > 0.1


def test_terminal_states_get_zero_value_and_reward():
    P = np.zeros((3, 2, 3))
    P[0, 0, 1] = P[0, 1, 2] = 1.0
    P[1, :, 0] = 1.0
    P[2, :, 2] = 1.0
    mdp = cg.TabularMDP(P, [1.0, 0.0, 0.0], 0.9, terminal=[False, False, True])
    pi = np.array([[1.0, 0.0], [1.0, 0.0], [0.5, 0.5]])  # loops 0 -> 1 -> 0, never ends
    R = sample_feasible_rewards(mdp, pi, model="opt", n=20, rng=np.random.default_rng(5))
    assert np.all(R[:, 2] == 0.0)
    for r in R:
        _, Q = cg.value_iteration(mdp, r)
        assert Q[0, 0] >= Q[0, 1] - 1e-9 and Q[1, 0] >= Q[1, 1] - 1e-9


def test_same_seed_same_bytes_and_hypercube():
    mdp = grid(2, 3)
    pi = goal_expert(mdp, goal=5)
    a = sample_feasible_rewards(mdp, pi, model="opt", n=5, rng=np.random.default_rng(7))
    b = sample_feasible_rewards(mdp, pi, model="opt", n=5, rng=np.random.default_rng(7))
    assert a.tobytes() == b.tobytes()
    H = sample_hypercube_rewards(mdp, n=2000, rng=np.random.default_rng(8))
    assert H.shape == (2000, 6, 5) and H.min() >= -1 and H.max() <= 1
    assert abs(H.mean()) < 0.02 and abs(H.var() - 1 / 3) < 0.02


def test_bad_inputs():
    mdp = grid(2, 2)
    rng = np.random.default_rng(0)
    pi = goal_expert(mdp, goal=3)
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        sample_feasible_rewards(mdp, pi, model="opt", n=0, rng=rng)
    with pytest.raises(ValueError, match="model must be one of"):
        sample_feasible_rewards(mdp, pi, model="maxent", n=1, rng=rng)
    with pytest.raises(ValueError, match="temperature must be a finite number > 0"):
        sample_feasible_rewards(mdp, pi, model="mce", n=1, rng=rng, temperature=0.0)
    with pytest.raises(ValueError, match=r"positive on every action .* pi\("):
        sample_feasible_rewards(mdp, pi, model="mce", n=1, rng=rng)
    soft = np.full((4, 5), 0.2)
    soft[:, 0], soft[:, 1] = 0.001, 0.399
    with pytest.raises(ValueError, match=r"advantage_bound=0\.1 is below"):
        sample_feasible_rewards(mdp, soft, model="birl", n=1, rng=rng, advantage_bound=0.1)
    with pytest.raises(TypeError, match=r"rng must be a numpy\.random\.Generator"):
        sample_feasible_rewards(mdp, pi, model="opt", n=1, rng=0)
    with pytest.raises(ValueError, match="expert_policy must have shape"):
        sample_feasible_rewards(mdp, pi[:3], model="opt", n=1, rng=rng)
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        sample_hypercube_rewards(mdp, n=0, rng=rng)


def test_mean_of_mce_draws_is_the_centroid_and_sparse_equals_dense():
    """Theorem thr: centroid MCE: the mean is lambda log pi_E (E V = 0)."""
    import scipy.sparse as sp

    mdp = grid(2, 3)
    lam = 0.5
    pi = soft_expert(mdp, seed=9, temperature=1.0)
    R = sample_feasible_rewards(mdp, pi, model="mce", n=4000, rng=np.random.default_rng(10), temperature=lam)
    se = R.std(axis=0) / np.sqrt(4000)
    assert np.all(np.abs(R.mean(axis=0) - lam * np.log(pi)) <= 5 * se)
    sparse = cg.TabularMDP(sp.csr_array(mdp.dense_transitions().reshape(30, 6)), mdp.initial, mdp.gamma)
    for model in ("opt", "birl"):
        a = sample_feasible_rewards(mdp, pi if model == "birl" else goal_expert(mdp, 5), model=model, n=3,
                                    rng=np.random.default_rng(11))
        b = sample_feasible_rewards(sparse, pi if model == "birl" else goal_expert(mdp, 5), model=model, n=3,
                                    rng=np.random.default_rng(11))
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_value_box_is_scaled_by_k_pi_of_each_draws_own_completion():
    """Eq. our sets of rewards: |V| <= C1 k_pi, k_pi = |det W_{p,pi}|^(-1/S) for the
    optimal policy of that draw (off the support, the completion the draw picked)."""
    mdp = grid(3, 4, gamma=0.8)
    pi = goal_expert(mdp, goal=6)
    assert not cg.support(mdp, pi).all()
    kw = dict(model="opt", n=25, value_bound=1.0, advantage_bound=0.5)
    scaled = sample_feasible_rewards(mdp, pi, rng=np.random.default_rng(12), **kw)
    plain = sample_feasible_rewards(mdp, pi, rng=np.random.default_rng(12), scale_by_det=False, **kw)
    P = mdp.dense_transitions()
    ratios = []
    for r_scaled, r_plain in zip(scaled, plain, strict=True):
        V_s, Q = cg.value_iteration(mdp, r_scaled, tol=1e-12)
        V_p, _ = cg.value_iteration(mdp, r_plain, tol=1e-12)
        opt = cg.greedy_policy(Q)
        k = abs(np.linalg.det(np.eye(12) - 0.8 * np.einsum("sa,sat->st", opt, P))) ** (-1 / 12)
        np.testing.assert_allclose(V_s, k * V_p, rtol=1e-7, atol=1e-9)
        ratios.append(k)
    assert np.ptp(ratios) > 1e-3  # the draws' completions differ, and so do their k_pi


def test_default_bounds_closed_forms_and_bad_inputs():
    g, A, lam = 0.5, 4, 2.0
    assert default_bounds("opt", gamma=g, n_actions=A) == pytest.approx((3.0, 3.0))
    c = (2 + lam * np.log(A)) / (1 - g)
    assert default_bounds("mce", gamma=g, n_actions=A, temperature=lam) == pytest.approx((c, c))
    assert default_bounds("birl", gamma=g, n_actions=A, temperature=lam) == pytest.approx((2.0, 2.0))
    with pytest.raises(ValueError, match=r"gamma must be in \[0, 1\), got 1.0"):
        default_bounds("opt", gamma=1.0, n_actions=A)
    with pytest.raises(ValueError, match="n_actions must be an integer >= 1"):
        default_bounds("mce", gamma=g, n_actions=0)
    with pytest.raises(ValueError, match="temperature must be a finite number > 0"):
        default_bounds("mce", gamma=g, n_actions=A, temperature=float("nan"))


def test_bad_mdp_and_support_mask():
    mdp = grid(2, 2)
    pi = goal_expert(mdp, goal=3)
    rng = np.random.default_rng(0)
    with pytest.raises(TypeError, match="mdp must be a TabularMDP"):
        sample_feasible_rewards(mdp.dense_transitions(), pi, model="opt", n=1, rng=rng)
    with pytest.raises(ValueError, match=r"support_mask must be a bool array of shape \(4,\)"):
        sample_feasible_rewards(mdp, pi, model="opt", n=1, rng=rng, support_mask=np.ones(4))
    with pytest.raises(ValueError, match="value_bound must be a finite number > 0"):
        sample_feasible_rewards(mdp, pi, model="opt", n=1, rng=rng, value_bound=0.0)
