"""Reward centroids: the closed forms, the estimators, the sample-complexity tools."""

from __future__ import annotations

import math

import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym import centroids as cmod
from centroid_gym import counts as kmod

# -- helpers -------------------------------------------------------------------------------


def random_mdp(rng: np.random.Generator, S: int, A: int, *, gamma: float = 0.9, k: int | None = None):
    """A random MDP; with ``k``, each (s, a) has at most ``k`` successors."""
    P = rng.random((S, A, S))
    if k is not None:
        keep = np.argsort(rng.random((S, A, S)), axis=2) < k
        P = np.where(keep, P, 0.0)
    P /= P.sum(axis=2, keepdims=True)
    mu0 = np.zeros(S)
    mu0[0] = 1.0
    return cg.TabularMDP(P, mu0, gamma)


def chain_mdp(S: int = 4, *, gamma: float = 0.9) -> cg.TabularMDP:
    """Deterministic chain: action 0 stays, action 1 moves right (the last state stays)."""
    P = np.zeros((S, 2, S))
    P[np.arange(S), 0, np.arange(S)] = 1.0
    P[np.arange(S), 1, np.minimum(np.arange(S) + 1, S - 1)] = 1.0
    return cg.TabularMDP(P, np.eye(S)[0], gamma)


def sample_demos(mdp: cg.TabularMDP, policy: np.ndarray, *, n: int, horizon: int, seed: int):
    """``n`` trajectories of ``horizon`` steps, sampled vectorised over trajectories (a
    reference sampler independent of the recorder)."""
    rng = np.random.default_rng(seed)
    P = mdp.dense_transitions()
    S, A = mdp.n_states, mdp.n_actions
    cum_mu = np.cumsum(mdp.initial)
    s = np.minimum(np.searchsorted(cum_mu, rng.random(n), side="right"), S - 1)
    states = np.empty((n, horizon), dtype=np.int64)
    actions = np.empty((n, horizon), dtype=np.int64)
    cum_pi = np.cumsum(policy, axis=1)
    cum_P = np.cumsum(P, axis=2)
    for t in range(horizon):
        a = (rng.random(n)[:, None] >= cum_pi[s]).sum(axis=1).clip(max=A - 1)
        states[:, t], actions[:, t] = s, a
        s = (rng.random(n)[:, None] >= cum_P[s, a]).sum(axis=1).clip(max=S - 1)
    return cg.Demonstrations(
        states=states.ravel(),
        actions=actions.ravel(),
        episode_starts=np.arange(0, n * horizon + 1, horizon),
        n_states=S,
        n_actions=A,
    )


def demos_from(episodes, S, A):
    states = [s for ep in episodes for s, _ in ep]
    actions = [a for ep in episodes for _, a in ep]
    starts = np.concatenate([[0], np.cumsum([len(ep) for ep in episodes])])
    return cg.Demonstrations(
        states=np.array(states, dtype=np.int64),
        actions=np.array(actions, dtype=np.int64),
        episode_starts=starts,
        n_states=S,
        n_actions=A,
    )


def first_visit_reference(demos: cg.Demonstrations) -> np.ndarray:
    """Equation eq: def N sa, literally."""
    counts = np.zeros((demos.n_states, demos.n_actions), dtype=np.int64)
    for states, actions in demos:
        seen = set()
        for s, a in zip(states.tolist(), actions.tolist(), strict=True):
            if s not in seen:
                seen.add(s)
                counts[s, a] += 1
    return counts


# -- exact centroids -----------------------------------------------------------------------


def test_exact_opt_matches_theorem_on_chain():
    mdp = chain_mdp(4)
    # Expert: move right in 0 and 1, stay in 2; state 3 is never reached.
    pi = np.array([[0, 1], [0, 1], [1, 0], [0, 1]], dtype=float)
    c = cg.exact_centroid(mdp, pi, model="opt")
    theorem = np.array([[0, 1], [0, 1], [1, 0], [0.5, 0.5]])  # as printed: 1 / 0 / 1/A
    np.testing.assert_array_equal(c.reward, theorem - 1.0)  # the shift of the termination convention
    np.testing.assert_array_equal(c.support, [True, True, True, False])
    assert c.exact and c.partial_support and c.n_episodes == 0
    assert c.counts.dtype == np.int64 and not c.counts.any()


def test_exact_mce_and_birl_formulas_full_support():
    rng = np.random.default_rng(0)
    mdp = random_mdp(rng, 6, 3)
    r_E = rng.normal(size=(6, 3))
    pi_mce = cg.expert_policy(mdp, r_E, model="mce", temperature=1.0)
    c = cg.exact_centroid(mdp, pi_mce, model="mce")
    assert c.support.all() and not c.partial_support
    np.testing.assert_allclose(c.reward, np.log(pi_mce), rtol=0, atol=1e-12)
    pi_birl = cg.expert_policy(mdp, r_E, model="birl", temperature=0.5)
    b = cg.exact_centroid(mdp, pi_birl, model="birl")
    np.testing.assert_allclose(b.reward, np.log(pi_birl / pi_birl.max(axis=1, keepdims=True)), atol=1e-12)
    # The largest entry of each visited state is exactly 0, the others negative.
    assert np.all(b.reward.max(axis=1) == 0.0)
    assert np.all(b.reward <= 0.0)


def test_exact_partial_support_gets_log_pi_min_and_clipping():
    mdp = chain_mdp(4)
    pi = np.array([[0.5, 0.5], [1.0, 0.0], [0.5, 0.5], [0.5, 0.5]])  # state 1 stays: 2, 3 unreached
    for model in ("mce", "birl"):
        c = cg.exact_centroid(mdp, pi, model=model, pi_min=1e-4)
        assert c.partial_support
        np.testing.assert_array_equal(c.support, [True, True, False, False])
        np.testing.assert_allclose(c.reward[2:], math.log(1e-4))
        # The zero probability is clipped to pi_min: finite reward log(pi_min).
        assert c.reward[1, 1] == pytest.approx(math.log(1e-4))
        assert np.all(np.isfinite(c.reward))
    assert cg.exact_centroid(mdp, pi, model="mce").reward[0, 0] == pytest.approx(math.log(0.5))
    assert cg.exact_centroid(mdp, pi, model="birl").reward[0, 0] == 0.0


def test_terminal_states_are_outside_the_support():
    P = np.zeros((3, 2, 3))
    P[0, :, 1] = 1.0
    P[1, 0, 2] = 1.0  # action 0 in state 1 ends the episode in state 2
    P[1, 1, 0] = 1.0
    P[2, :, 2] = 1.0
    mdp = cg.TabularMDP(P, np.eye(3)[0], 0.9, terminal=np.array([False, False, True]))
    pi = np.array([[1, 0], [1, 0], [0, 1]], dtype=float)
    c = cg.exact_centroid(mdp, pi, model="opt")
    np.testing.assert_array_equal(c.support, [True, True, False])
    np.testing.assert_array_equal(c.reward[2], [-0.5, -0.5])
    # The estimate from the recorded episodes (no action at the terminal state) agrees.
    demos = demos_from([[(0, 0), (1, 0)]] * 3, 3, 2)
    np.testing.assert_array_equal(cg.estimate_centroid(demos, model="opt").reward, c.reward)


def test_opt_requires_a_deterministic_expert():
    mdp = chain_mdp(3)
    with pytest.raises(ValueError, match=r"deterministic.*state 0"):
        cg.exact_centroid(mdp, np.full((3, 2), 0.5), model="opt")


@pytest.mark.parametrize("model", ["opt", "mce", "birl"])
def test_prop_int_il_planning_on_exact_centroid_is_optimal(model):
    """Proposition prop: int IL on random small MDPs (one of them with a terminal state)."""
    for seed in range(4):
        rng = np.random.default_rng(seed)
        mdp = random_mdp(rng, 7, 3, gamma=0.85, k=3)
        if seed == 3:  # make state 6 terminal
            P = mdp.dense_transitions().copy()
            P[6] = 0.0
            P[6, :, 6] = 1.0
            mdp = cg.TabularMDP(P, mdp.initial, mdp.gamma, terminal=np.eye(7, dtype=bool)[6])
        r_E = rng.normal(size=(7, 3))
        pi_E = cg.expert_policy(mdp, r_E, model=model, temperature=1.0)
        c = cg.exact_centroid(mdp, pi_E, model=model)
        pi_star = cg.plan(mdp, c)
        V_star = cg.value_iteration(mdp, r_E)[0] @ mdp.initial
        V_pi = cg.policy_evaluation(mdp, pi_star, r_E) @ mdp.initial
        assert V_pi == pytest.approx(V_star, abs=1e-7), (seed, model)


# -- estimators ----------------------------------------------------------------------------


def test_estimate_opt_equals_exact_once_support_is_seen():
    rng = np.random.default_rng(1)
    mdp = random_mdp(rng, 8, 3, k=2)
    pi = cg.expert_policy(mdp, rng.normal(size=(8, 3)), model="opt")
    exact = cg.exact_centroid(mdp, pi, model="opt")
    demos = sample_demos(mdp, pi, n=200, horizon=20, seed=2)
    est = cg.estimate_centroid(demos, model="opt")
    assert np.array_equal(est.support, exact.support)  # every support state was seen
    np.testing.assert_array_equal(est.reward, exact.reward)
    assert est.counts.sum() == demos.n_transitions and est.n_episodes == 200
    # With too few trajectories the support is not yet complete, and the two differ.
    few = cg.estimate_centroid(demos.select([0]), model="opt")
    if not np.array_equal(few.support, exact.support):
        assert not np.array_equal(few.reward, exact.reward)


@pytest.mark.parametrize("model,constant,logs", [("mce", 16.0, (4, 2)), ("birl", 33.0, (8, 4))])
def test_estimator_converges_within_the_theorem_bound(model, constant, logs):
    """The sup-norm error falls with N and stays below epsilon(N) of thr: sample MCE /
    thr: sample BIRL (first-visit counting, delta = 0.05, fixed seed)."""
    rng = np.random.default_rng(3)
    S, A, H, delta = 4, 3, 6, 0.05
    mdp = random_mdp(rng, S, A, gamma=0.8)
    pi = cg.expert_policy(mdp, rng.normal(size=(S, A)), model=model, temperature=2.0)
    pi_min = float(pi.min())
    exact = cg.exact_centroid(mdp, pi, model=model, pi_min=pi_min)
    p = cg.visit_probability(mdp, pi, horizon=H).min()
    demos = sample_demos(mdp, pi, n=40_000, horizon=H, seed=4)
    errors = []
    for n in (100, 1_000, 10_000, 40_000):
        est = cg.estimate_centroid(demos.select(np.arange(n)), model=model, pi_min=pi_min, first_visit=True)
        err = np.abs(est.reward - exact.reward).max()
        bound = math.sqrt(
            constant * math.log(logs[0] * S * A / delta) * math.log(logs[1] * S * A / delta)
            / (n * p * pi_min)
        )
        errors.append(err)
        assert err <= bound, (n, err, bound)
        # And sample_bound at that epsilon asks for at most these n trajectories.
        if bound < 1:
            assert cg.sample_bound(mdp, pi, model=model, horizon=H, delta=delta, epsilon=bound) <= n + 1
    assert errors[-1] < errors[0] / 5


def test_first_visit_agrees_without_repeats_and_differs_with_them():
    no_repeat = demos_from([[(0, 1), (1, 0), (2, 1)], [(1, 1), (0, 0)]], 3, 2)
    for model in ("opt", "mce", "birl"):
        a = cg.estimate_centroid(no_repeat, model=model)
        b = cg.estimate_centroid(no_repeat, model=model, first_visit=True)
        np.testing.assert_array_equal(a.reward, b.reward)
        np.testing.assert_array_equal(a.counts, b.counts)
        assert b.first_visit and not a.first_visit
    repeat = demos_from([[(0, 0), (1, 1), (0, 1), (0, 1)], [(0, 1)]], 3, 2)
    every = cg.estimate_centroid(repeat, model="mce")
    first = cg.estimate_centroid(repeat, model="mce", first_visit=True)
    np.testing.assert_array_equal(every.counts, [[1, 3], [0, 1], [0, 0]])
    np.testing.assert_array_equal(first.counts, [[1, 1], [0, 1], [0, 0]])
    assert every.reward[0, 0] == pytest.approx(math.log(0.25))
    assert first.reward[0, 0] == pytest.approx(math.log(0.5))


def test_first_visit_matches_reference_across_blocks_and_fallback(monkeypatch):
    rng = np.random.default_rng(5)
    lengths = rng.integers(0, 30, size=300)  # includes empty episodes
    T = int(lengths.sum())
    demos = cg.Demonstrations(
        states=rng.integers(0, 12, size=T),
        actions=rng.integers(0, 3, size=T),
        episode_starts=np.concatenate([[0], np.cumsum(lengths)]),
        n_states=12,
        n_actions=3,
    )
    ref = first_visit_reference(demos)
    np.testing.assert_array_equal(cg.estimate_centroid(demos, model="opt", first_visit=True).counts, ref)
    monkeypatch.setattr(kmod, "_FIRST_VISIT_BLOCK", 37)  # many blocks, episodes never split
    monkeypatch.setattr(kmod, "_COUNT_BLOCK", 41)
    np.testing.assert_array_equal(cg.estimate_centroid(demos, model="opt", first_visit=True).counts, ref)
    every = np.zeros((12, 3), dtype=np.int64)
    np.add.at(every, (demos.states, demos.actions), 1)
    np.testing.assert_array_equal(cg.estimate_centroid(demos, model="opt").counts, every)
    monkeypatch.setattr(kmod, "_MAX_KEY_BITS", 0)  # force the lexicographic-sort path
    np.testing.assert_array_equal(cg.estimate_centroid(demos, model="opt", first_visit=True).counts, ref)


def test_estimators_formulas_and_never_nan_or_inf():
    rng = np.random.default_rng(6)
    for trial in range(30):
        S, A = int(rng.integers(1, 6)), int(rng.integers(1, 5))
        T = int(rng.integers(1, 40))
        cut = np.sort(rng.integers(0, T + 1, size=int(rng.integers(0, 4))))
        demos = cg.Demonstrations(
            states=rng.integers(0, S, size=T),
            actions=rng.integers(0, A, size=T),
            episode_starts=np.concatenate([[0], cut, [T]]),
            n_states=S,
            n_actions=A,
        )
        pi_min = float(10.0 ** rng.uniform(-12, 0))
        for model in ("opt", "mce", "birl"):
            for fv in (False, True):
                c = cg.estimate_centroid(demos, model=model, pi_min=pi_min, first_visit=fv)
                assert np.all(np.isfinite(c.reward)), (trial, model)
                N = c.counts
                Ns = N.sum(axis=1)
                visited = Ns > 0
                pi_hat = np.maximum(pi_min, N / np.maximum(1, Ns)[:, None])
                if model == "opt":
                    exp = np.where(visited[:, None], (N > 0).astype(float), 1.0 / A) - 1.0
                elif model == "mce":
                    exp = np.log(pi_hat)
                else:
                    exp = np.where(visited[:, None], np.log(pi_hat / pi_hat.max(axis=1, keepdims=True)),
                                   math.log(pi_min))
                    assert np.all(c.reward[visited].max(axis=1) == 0.0)
                np.testing.assert_allclose(c.reward, exp, rtol=0, atol=1e-12)


def test_centroid_is_read_only_and_array_like():
    c = cg.exact_centroid(chain_mdp(3), np.tile([0.0, 1.0], (3, 1)), model="opt")
    with pytest.raises(ValueError, match="read-only"):
        c.reward[0, 0] = 5.0
    np.testing.assert_array_equal(np.asarray(c), c.reward)
    assert "opt" in repr(c)


# -- sample complexity ---------------------------------------------------------------------


def _visit_reference(mdp: cg.TabularMDP, pi: np.ndarray, H: int) -> np.ndarray:
    """Per target: make it absorbing, and read the mass sitting on it after H-1 steps."""
    S = mdp.n_states
    P_pi = np.einsum("sa,sat->st", pi, mdp.dense_transitions())
    out = np.zeros(S)
    for s in range(S):
        M = P_pi.copy()
        M[s] = 0.0
        M[s, s] = 1.0
        out[s] = (mdp.initial @ np.linalg.matrix_power(M, H - 1))[s]
    return out


def test_visit_probability_matches_absorbing_reference():
    rng = np.random.default_rng(7)
    mdp = random_mdp(rng, 6, 2, k=2)
    pi = rng.dirichlet(np.ones(2), size=6)
    prev = np.zeros(6)
    for H in (1, 2, 3, 7, 15):
        v = cg.visit_probability(mdp, pi, horizon=H)
        np.testing.assert_allclose(v, _visit_reference(mdp, pi, H), atol=1e-12)
        assert np.all(v >= prev - 1e-15)
        prev = v
    np.testing.assert_allclose(cg.visit_probability(mdp, pi, horizon=1), mdp.initial)
    part = cg.visit_probability(mdp, pi, horizon=7, states=[2, 4])
    np.testing.assert_allclose(part[[2, 4]], _visit_reference(mdp, pi, 7)[[2, 4]], atol=1e-12)
    assert part[[0, 1, 3, 5]].sum() == 0.0


def test_visit_probability_on_chain_and_small_blocks(monkeypatch):
    mdp = chain_mdp(5)
    right = np.tile([0.0, 1.0], (5, 1))
    # Deterministic walk: state s is first reached at step s.
    np.testing.assert_array_equal(cg.visit_probability(mdp, right, horizon=3), [1, 1, 1, 0, 0])
    half = np.full((5, 2), 0.5)
    monkeypatch.setattr(cmod, "_VISIT_BLOCK_ENTRIES", 1)
    v = cg.visit_probability(mdp, half, horizon=3)
    # State 1 by step 2: 1 - P(stay, stay) = 3/4; state 2 needs two right moves: 1/4.
    np.testing.assert_allclose(v, [1.0, 0.75, 0.25, 0.0, 0.0])


def test_sample_bound_constants():
    mdp = chain_mdp(4)
    right = np.tile([0.0, 1.0], (4, 1))
    # Deterministic walk covering the 4 states in 4 steps: p_min = 1.
    assert cg.sample_bound(mdp, right, model="opt", horizon=4, delta=0.1) == math.ceil(math.log(4 / 0.1))
    with pytest.raises(ValueError, match="horizon"):
        cg.sample_bound(mdp, right, model="opt", horizon=3, delta=0.1)
    with pytest.raises(ValueError, match=r"policy must be deterministic.*sample OPT.*state 0"):
        cg.sample_bound(mdp, np.full((4, 2), 0.5), model="opt", horizon=4, delta=0.1)
    half = np.full((4, 2), 0.5)
    p = cg.visit_probability(mdp, half, horizon=6).min()
    SA, d, e = 8, 0.05, 0.5
    mce = 16 * math.log(4 * SA / d) * math.log(2 * SA / d) / (e**2 * p * 0.5)
    birl = 33 * math.log(8 * SA / d) * math.log(4 * SA / d) / (e**2 * p * 0.25)
    assert cg.sample_bound(mdp, half, model="mce", horizon=6, delta=d, epsilon=e) == math.ceil(mce)
    assert cg.sample_bound(mdp, half, model="birl", horizon=6, delta=d, epsilon=e, pi_min=0.25) == math.ceil(
        birl
    )


# -- transfer ------------------------------------------------------------------------------


def test_transfer_is_estimate_then_plan():
    rng = np.random.default_rng(8)
    mdp = random_mdp(rng, 6, 3)
    target = random_mdp(rng, 6, 3, gamma=0.95)
    pi = cg.expert_policy(mdp, rng.normal(size=(6, 3)), model="birl")
    demos = sample_demos(mdp, pi, n=50, horizon=10, seed=9)
    for model in ("opt", "mce", "birl"):
        got = cg.transfer(demos, target, model=model)
        want = cg.plan(target, cg.estimate_centroid(demos, model=model).reward)
        np.testing.assert_array_equal(got, want)
    # Forbid state 3 in a target where action 0 stays put (so avoiding it is feasible).
    P = target.dense_transitions().copy()
    P[:, 0, :] = np.eye(6)
    target = cg.TabularMDP(P, target.initial, target.gamma)
    cost = np.zeros((6, 3))
    cost[3] = 1.0
    safe = cg.transfer(demos, target, model="opt", cost=cost, budget=0.0)
    assert cg.occupancy(target, safe)[3].sum() == pytest.approx(0.0, abs=1e-9)


# -- bad input -----------------------------------------------------------------------------


def test_bad_input_is_refused_with_named_arguments():
    mdp = chain_mdp(3)
    pi = np.tile([0.0, 1.0], (3, 1))
    demos = demos_from([[(0, 1), (1, 1)]], 3, 2)
    with pytest.raises(ValueError, match="model"):
        cg.exact_centroid(mdp, pi, model="gail")
    with pytest.raises(ValueError, match="model"):
        cg.estimate_centroid(demos, model="maxent")
    for bad in (0.0, -1e-3, 1.5, float("nan")):
        with pytest.raises(ValueError, match="pi_min"):
            cg.estimate_centroid(demos, model="mce", pi_min=bad)
        with pytest.raises(ValueError, match="pi_min"):
            cg.exact_centroid(mdp, pi, model="mce", pi_min=bad)
    empty = cg.Demonstrations(states=[], actions=[], episode_starts=[0, 0], n_states=3, n_actions=2)
    with pytest.raises(ValueError, match="demos"):
        cg.estimate_centroid(empty, model="opt")
    with pytest.raises(TypeError, match="demos"):
        cg.estimate_centroid(np.zeros((3, 2)), model="opt")
    with pytest.raises(ValueError, match="expert_policy"):
        cg.exact_centroid(mdp, np.ones((3, 3)) / 3, model="mce")
    with pytest.raises(ValueError, match="expert_policy"):
        cg.exact_centroid(mdp, np.full((3, 2), np.nan), model="mce")
    with pytest.raises(ValueError, match="horizon"):
        cg.visit_probability(mdp, pi, horizon=0)
    for d in (0.0, 1.0, 2.0):
        with pytest.raises(ValueError, match="delta"):
            cg.sample_bound(mdp, pi, model="opt", horizon=3, delta=d)
    with pytest.raises(ValueError, match="epsilon"):
        cg.sample_bound(mdp, np.full((3, 2), 0.5), model="mce", horizon=3, delta=0.1)
    with pytest.raises(ValueError, match="epsilon"):
        cg.sample_bound(mdp, np.full((3, 2), 0.5), model="mce", horizon=3, delta=0.1, epsilon=1.0)
    with pytest.raises(ValueError, match="pi_min"):
        cg.sample_bound(mdp, np.full((3, 2), 0.5), model="mce", horizon=3, delta=0.1, epsilon=0.1, pi_min=0.6)
    with pytest.raises(ValueError, match="n_states"):
        cg.transfer(demos, chain_mdp(4), model="opt")


def test_recorded_frozenlake_estimate_matches_exact_with_terminal_holes():
    """End to end with the recorder: FrozenLake's holes and goal are terminal (no action
    recorded there), and the OPT estimate equals the exact centroid once every support
    state has been seen."""
    import gymnasium as gym

    env = gym.make("FrozenLake-v1", is_slippery=True)
    mdp, reward, _ = cg.TabularMDP.from_env(env, gamma=0.95)
    assert mdp.terminal.sum() == 5  # four holes and the goal
    expert = cg.expert_policy(mdp, reward, model="opt")
    exact = cg.exact_centroid(mdp, expert, model="opt")
    assert not exact.support[mdp.terminal].any()
    demos = cg.collect(env, expert, n_episodes=300, seed=0)
    est = cg.estimate_centroid(demos, model="opt")
    np.testing.assert_array_equal(est.support, exact.support)
    np.testing.assert_array_equal(est.reward, exact.reward)
    # Planning on it in M recovers an optimal policy for the true reward (prop: int IL).
    V_star = cg.value_iteration(mdp, reward)[0] @ mdp.initial
    V = cg.policy_evaluation(mdp, cg.plan(mdp, est), reward) @ mdp.initial
    assert V == pytest.approx(V_star, abs=1e-8)
    # Why the OPT form is shifted by -1: with the form as printed (1 / 0 / 1/A, all >= 0)
    # ending an episode forfeits reward, and the planned policy avoids the goal.
    V_printed = cg.policy_evaluation(mdp, cg.plan(mdp, est.reward + 1.0), reward) @ mdp.initial
    assert V_printed < 0.5 * V_star
