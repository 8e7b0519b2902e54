"""Fast Monte Carlo checks of the paper's theorems.

The brute force lives in ``benchmarks/verify_theory.py`` (plain numpy: enumeration of
deterministic policies with exact linear solves, its own value iteration), which shares
no code with the library; the full-size runs and their figures are that script's
report. Seeds are fixed, so these checks are deterministic; the tolerances are a few
Monte Carlo standard errors.
"""

from __future__ import annotations

import functools
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import ks_2samp

import centroid_gym as cg
from centroid_gym.feasible import sample_feasible_rewards

_NAME = "centroid_gym_benchmarks_verify_theory"
if _NAME not in sys.modules:
    _SPEC = importlib.util.spec_from_file_location(
        _NAME, Path(__file__).resolve().parents[1] / "benchmarks" / "verify_theory.py"
    )
    sys.modules[_NAME] = importlib.util.module_from_spec(_SPEC)
    _SPEC.loader.exec_module(sys.modules[_NAME])
vt = sys.modules[_NAME]

Z = 4.0  # tolerance in standard errors

GAMMA = 0.5
C1_OPT = (1 + GAMMA) / (1 - GAMMA)  # the smallest constants of prop: rel hypercube
C2_OPT = 4 * C1_OPT  # a larger C2 keeps more of the box (any C2 > 0 is allowed)

OPT_CASES = {
    # name: (transitions, initial, deterministic expert)
    "two states, full support": (vt.two_state_mdp(), np.array([1.0, 0.0]), np.array([1, 0])),
    "three states, S_E = {0, 1}": (vt.three_state_mdp(), np.array([1.0, 0.0, 0.0]), np.array([0, 0, 1])),
    "three actions, S_E = {0}": (vt.three_action_mdp(), np.array([1.0, 0.0]), np.array([0, 2])),
}

STOCHASTIC_EXPERTS = {
    "two states": (vt.two_state_mdp(), np.array([[0.3, 0.7], [0.6, 0.4]])),
    "three states": (vt.three_state_full_mdp(), np.array([[0.3, 0.7], [0.6, 0.4], [0.15, 0.85]])),
}


@functools.cache
def _opt_sample(name: str):
    """The brute-force sample of the expert's OPT feasible set in R^OPT_M (shared by two tests)."""
    P, initial, expert = OPT_CASES[name]
    return vt.sample_opt_set(
        P,
        GAMMA,
        c1=C1_OPT,
        c2=C2_OPT,
        n=400_000,
        rng=np.random.default_rng(5),
        initial=initial,
        expert=expert,
    )


@functools.cache
def _flat_sample(model: str, name: str, temperature: float):
    """The brute-force sample of the MCE / BIRL feasible flat in R^m_M (shared by two tests)."""
    P, pi = STOCHASTIC_EXPERTS[name]
    c1, c2 = _flat_constants(model, temperature, pi, pi.shape[1])
    return vt.sample_flat_set(
        P,
        GAMMA,
        pi,
        model=model,
        temperature=temperature,
        c1=c1,
        c2=c2,
        n=60_000,
        rng=np.random.default_rng(6),
    )


def _exact_rescaling(library: np.ndarray, closed: np.ndarray) -> tuple[float, float]:
    """``(a, b)`` with ``library == a * closed + b`` entry by entry and ``a > 0``: the
    library may return any rescaling of the theorem's form (its footnote), no other."""
    (a, b), *_ = np.linalg.lstsq(np.stack([closed.ravel(), np.ones(closed.size)], axis=1), library.ravel())
    assert a > 0
    np.testing.assert_allclose(library, a * closed + b, rtol=0, atol=1e-12)
    return float(a), float(b)


def _within(mean: np.ndarray, expected: np.ndarray, se: np.ndarray) -> None:
    z = np.abs(mean - expected) / se
    assert z.max() <= Z, f"Monte Carlo mean off by {z.max():.2f} standard errors:\n{mean}\nvs\n{expected}"


def test_counterexample_opt_hypercube_gives_always_a1_volume_8_over_3():
    """prop: counterexample OPT: under [-1, 1]^4 (gamma -> 1), "a1 everywhere" gets 8/3 of 16, not 4."""
    sample = vt.sample_opt_set(
        vt.counterexample_mdp(),
        0.9999,
        c1=1.0,
        c2=1.0,
        n=300_000,
        rng=np.random.default_rng(1),
        box="hypercube",
    )
    assert len(sample.rewards) == sample.n_drawn  # every reward has an optimal policy
    index = sample.policies @ np.array([2, 1])  # (a(s1), a(s2)) -> row of deterministic_policies
    counts = np.bincount(index, minlength=4)
    p = counts / sample.n_drawn
    se = np.sqrt(p * (1 - p) / sample.n_drawn) * 16
    # Exact limits: a1 in s1 needs r11 >= r21 >= r22 (8/3, the appendix's integral); a2
    # in s1 needs r11 <= max(r21, r22) (2/3 of the volume), split evenly over s2's action.
    expected = np.array([8 / 3, 8 / 3, 16 / 3, 16 / 3])
    _within(16 * p, expected, se)
    assert 4 - 16 * p[0] > 20 * se[0]  # biased: clearly not the uniform 16 / 4


@pytest.mark.parametrize("name", ["two states", "three states"])
def test_same_vol_opt_every_deterministic_policy_gets_the_same_volume(name):
    """prop: same vol OPT: each of the A^S policies gets 2^S C1^S C2^(S(A-1)) of R^OPT_M."""
    P = OPT_CASES["two states, full support" if name == "two states" else "three states, S_E = {0, 1}"][0]
    S, A, _ = P.shape
    sample = vt.sample_opt_set(P, GAMMA, c1=C1_OPT, c2=C2_OPT, n=200_000, rng=np.random.default_rng(2))
    index = sample.policies @ (A ** np.arange(S - 1, -1, -1))
    n_kept = len(index)
    p = np.bincount(index, minlength=A**S) / n_kept
    _within(p, np.full(A**S, 1.0 / A**S), np.sqrt(p * (1 - p) / n_kept))
    per_policy = 2**S * C1_OPT**S * C2_OPT ** (S * (A - 1))
    _within(np.array(sample.volume), np.array(A**S * per_policy), np.array(sample.volume_se))


def test_hypercube_would_fail_same_vol_on_the_counterexample():
    """The contrast of the two propositions on one MDP: R^OPT_M is unbiased where [-1, 1]^4 is not."""
    P = vt.counterexample_mdp()
    gamma = 0.9
    c = (1 + gamma) / (1 - gamma)
    ours = vt.sample_opt_set(P, gamma, c1=c, c2=c, n=200_000, rng=np.random.default_rng(3))
    cube = vt.sample_opt_set(P, gamma, c1=c, c2=c, n=200_000, rng=np.random.default_rng(4), box="hypercube")
    for sample, unbiased in ((ours, True), (cube, False)):
        p = np.bincount(sample.policies @ np.array([2, 1]), minlength=4) / len(sample.policies)
        z = np.abs(p - 0.25) / np.sqrt(p * (1 - p) / len(sample.policies))
        assert (z.max() <= Z) == unbiased


@pytest.mark.parametrize("name", list(OPT_CASES))
def test_centroid_opt_theorem_by_brute_force(name):
    """thr: centroid OPT: the mean of R^OPT_M within the expert's feasible set is the closed form,
    rescaled by exactly C2 / 2 (x - 1): 0 on the expert's actions, -C2/2 on the others,
    -(A-1)/A C2/2 outside S_E (the mean of the uniform advantage, averaged over extensions)."""
    P, initial, expert = OPT_CASES[name]
    S, A, _ = P.shape
    sample = _opt_sample(name)
    on_support = vt.reachable_states(P, np.eye(A)[expert], initial)
    assert len(sample.rewards) > 10_000
    mean, se = vt.mean_and_se(sample.rewards)
    closed = vt.opt_centroid_closed_form(on_support, expert, A)
    _within(mean, C2_OPT / 2 * (closed - 1), se)
    library = cg.exact_centroid(cg.TabularMDP(P, initial, GAMMA), np.eye(A)[expert], model="opt")
    np.testing.assert_array_equal(library.support, on_support)
    a, b = _exact_rescaling(library.reward, closed)
    _within(mean, C2_OPT / 2 * ((library.reward - b) / a - 1), se)
    # Every extension of pi_E off S_E has the same volume: vol = A^(S-|S_E|) 2^S C1^S C2^S(A-1).
    vol = A ** (S - on_support.sum()) * 2**S * C1_OPT**S * C2_OPT ** (S * (A - 1))
    _within(np.array(sample.volume), np.array(vol), np.array(sample.volume_se))


def _flat_constants(model: str, temperature: float, pi: np.ndarray, A: int) -> tuple[float, float]:
    """C1, C2 of prop: rel hypercube, with C2 large enough for the centroid theorems."""
    if model == "mce":
        c1 = (2 + temperature * np.log(A)) / (1 - GAMMA)
    else:
        c1 = 1 / (1 - GAMMA)
    return c1, max(c1, temperature * np.log(1 / pi.min()))


@pytest.mark.parametrize("model", ["mce", "birl"])
@pytest.mark.parametrize("name", list(STOCHASTIC_EXPERTS))
def test_centroid_mce_birl_theorems_by_brute_force(model, name):
    """thr: centroid MCE / thr: centroid BIRL on the S-dimensional flats of Props B.2-B.3:
    the mean is lambda log pi_E (MCE) or beta log(pi_E / max pi_E) (BIRL), no shift."""
    P, pi = STOCHASTIC_EXPERTS[name]
    temperature = 0.7
    sample = _flat_sample(model, name, temperature)
    assert sample.policy_error < 1e-8  # every point of the flat makes the expert (soft-)optimal
    assert len(sample.rewards) > 1_000
    mean, se = vt.mean_and_se(sample.rewards)
    if model == "mce":
        closed = np.log(pi)
    else:
        closed = np.log(pi / pi.max(axis=1, keepdims=True))
    _within(mean, temperature * closed, se)
    library = cg.exact_centroid(cg.TabularMDP(P, np.eye(len(P))[0], GAMMA), pi, model=model)
    assert library.support.all()
    a, b = _exact_rescaling(library.reward, closed)
    _within(mean, temperature * (library.reward - b) / a, se)


@pytest.mark.parametrize("model", ["mce", "birl"])
def test_same_vol_mce_birl_two_experts_get_the_same_volume(model):
    """prop: same vol MCE / prop: same vol BIRL: with C2 >= temperature log(1/pi_min), two
    experts' feasible sets in R^m_M have the same S-dimensional volume, the proof's
    sqrt(det(J^T J)) (2 C1)^S (J = E - gamma P), measured in an orthonormal frame."""
    P = vt.two_state_mdp()
    S, A, _ = P.shape
    experts = [np.array([[0.3, 0.7], [0.6, 0.4]]), np.array([[0.5, 0.5], [0.1, 0.9]])]
    temperature = 0.7
    c1 = (2 + temperature * np.log(A)) / (1 - GAMMA) if model == "mce" else 1 / (1 - GAMMA)
    c2 = max(c1, temperature * np.log(1 / min(pi.min() for pi in experts)))
    J = (np.eye(S)[:, None, :] - GAMMA * P).reshape(S * A, S)
    expected = np.sqrt(np.linalg.det(J.T @ J)) * (2 * c1) ** S
    for i, pi in enumerate(experts):
        s = vt.sample_flat_set(
            P,
            GAMMA,
            pi,
            model=model,
            temperature=temperature,
            c1=c1,
            c2=c2,
            n=30_000,
            rng=np.random.default_rng(20 + i),
        )
        _within(np.array(s.volume), np.array(expected), np.array(s.volume_se))


def test_birl_condition_of_the_paper_on_c2_is_not_sufficient():
    """thr: centroid BIRL asks C2 >= beta log(1 / (A pi_min)); but A*(s, a) = beta log(pi / max pi)
    reaches -beta log(max pi / pi_min), which is larger in size when max pi > 1/A. With
    pi = (0.1, 0.9): |A*| = log 9 > log 5, so no reward of R^BIRL_M makes pi Boltzmann-optimal.
    C2 >= beta log(1 / pi_min) is sufficient."""
    P = vt.two_state_mdp()
    pi = np.array([[0.1, 0.9], [0.5, 0.5]])
    beta, c1 = 1.0, 1 / (1 - GAMMA)
    paper = beta * np.log(1 / (2 * pi.min()))
    sufficient = beta * np.log(1 / pi.min())
    empty = vt.sample_flat_set(
        P, GAMMA, pi, model="birl", temperature=beta, c1=c1, c2=paper, n=20_000, rng=np.random.default_rng(7)
    )
    full = vt.sample_flat_set(
        P,
        GAMMA,
        pi,
        model="birl",
        temperature=beta,
        c1=c1,
        c2=sufficient,
        n=20_000,
        rng=np.random.default_rng(7),
    )
    assert len(empty.rewards) == 0
    assert len(full.rewards) > 500


def test_rel_hypercube_unit_cube_lies_in_every_new_set_with_c2_doubled():
    """prop: rel hypercube: [-1, 1]^(SA) lies inside R^OPT_M, R^MCE_M and R^BIRL_M, with the
    proposition's C1 and, for OPT and BIRL, C2 = 2 / (1 - gamma) (see the next test);
    and the box this file samples R^OPT_M from lies inside the proposition's outer box."""
    P = vt.three_state_full_mdp()
    S, A, _ = P.shape
    lam = 0.5
    r = np.random.default_rng(8).uniform(-1, 1, size=(20_000, S, A))
    c1_opt, c2 = (1 + GAMMA) / (1 - GAMMA), 2 / (1 - GAMMA)
    # OPT: |V*| <= C1 k_pi* and |A*| <= C2.
    V = vt.optimal_values(P, GAMMA, r)
    adv = vt.q_from_values(P, GAMMA, r, V) - V[..., None]
    pols = vt.deterministic_policies(S, A)
    k = np.array([vt.k_factor(P, GAMMA, pi) for pi in pols])[
        adv.argmax(axis=2) @ (A ** np.arange(S - 1, -1, -1))
    ]
    assert (np.abs(V) <= c1_opt * k[:, None]).all() and (np.abs(adv) <= c2).all()
    # BIRL: |V*| <= 1 / (1 - gamma), |A*| <= C2.
    assert (np.abs(V) <= 1 / (1 - GAMMA)).all()
    # MCE: |V*_lambda|, |A*_lambda| <= (2 + lambda log A) / (1 - gamma), as stated.
    Vs = vt.value_iteration_batch(P, GAMMA, r, soft=lam)
    adv_s = vt.q_from_values(P, GAMMA, r, Vs) - Vs[..., None]
    c_mce = (2 + lam * np.log(A)) / (1 - GAMMA)
    assert (np.abs(Vs) <= c_mce).all() and (np.abs(adv_s) <= c_mce).all()
    lo, hi = vt.opt_box(P, GAMMA, c1_opt, c1_opt)
    outer = (1 + GAMMA) / (1 - GAMMA) * c1_opt
    assert (lo >= -outer - c1_opt).all() and (hi <= outer).all()


@pytest.mark.parametrize("gamma", [0.5, 0.9])
def test_rel_hypercube_stated_c2_is_too_small_for_opt_and_birl(gamma):
    """The proof of prop: rel hypercube bounds the advantage by r_max / (1 - gamma); it can reach
    2 r_max / (1 - gamma): on corner_mdp, r = (+1 toward s1, -1 toward s2) is in the unit cube
    and has A*(s0, a1) = -2 / (1 - gamma), beyond C2 = (1 + gamma) / (1 - gamma) (OPT) and
    1 / (1 - gamma) (BIRL). MCE's bound (2 + lambda log A) / (1 - gamma) already has the 2."""
    P = vt.corner_mdp()
    r = np.array([[[1.0, -1.0], [1.0, 1.0], [-1.0, -1.0]]])
    V = vt.optimal_values(P, gamma, r)
    adv = vt.q_from_values(P, gamma, r, V) - V[..., None]
    assert adv.min() == pytest.approx(-2 / (1 - gamma))
    assert -adv.min() > (1 + gamma) / (1 - gamma) > 1 / (1 - gamma)


@pytest.mark.parametrize("constrained", [False, True])
def test_bound_diff_r_on_random_instances(constrained):
    """prop: bound diff r: |max V(r_hat) - max V(r)| <= ||r_hat - r||_inf / (1 - gamma')."""
    gaps, bounds = vt.bound_diff_r_gaps(
        12 if constrained else 30, np.random.default_rng(9), constrained=constrained
    )
    assert (gaps <= bounds * (1 + 1e-7) + 1e-9).all()
    assert (gaps > 0).all()  # the instances are not degenerate


def test_bound_diff_r_is_attained_by_a_constant_shift():
    """Adding eps everywhere adds exactly eps / (1 - gamma) to every policy's value, so the
    planned value moves by the bound itself (under a budget too)."""
    rng = np.random.default_rng(10)
    P = vt.random_mdp(rng, 6, 3)
    gamma, initial = 0.8, rng.dirichlet(np.ones(6))
    mdp = cg.TabularMDP(P, initial, gamma)
    r, cost, eps = rng.uniform(-1, 1, size=(6, 3)), rng.uniform(0, 1, size=(6, 3)), 0.37
    uniform_cost = vt.start_value(P, gamma, initial, np.full((6, 3), 1 / 3), cost)
    for kwargs in ({}, {"cost": cost, "budget": uniform_cost}):
        v = vt.start_value(P, gamma, initial, cg.plan(mdp, r, **kwargs), r)
        v_hat = vt.start_value(P, gamma, initial, cg.plan(mdp, r + eps, **kwargs), r + eps)
        assert v_hat - v == pytest.approx(eps / (1 - gamma), rel=1e-7)


def _same_distribution(brute: np.ndarray, library: np.ndarray) -> None:
    """Two samples of rewards ``(n, S, A)``: equal means (two-sample z) and, entry by entry,
    no Kolmogorov-Smirnov evidence of different distributions."""
    z = np.abs(brute.mean(0) - library.mean(0)) / np.sqrt(
        brute.var(0) / len(brute) + library.var(0) / len(library)
    )
    assert z.max() <= Z
    p = [ks_2samp(brute[:, s, a], library[:, s, a]).pvalue for s, a in np.ndindex(brute.shape[1:])]
    assert min(p) > 1e-4, p


@pytest.mark.parametrize("name", list(OPT_CASES))
def test_library_feasible_sampler_opt_matches_brute_force(name):
    """centroid_gym.feasible draws (V, A) through Prop. B.1 and picks the completion off S_E
    uniformly (prop: same vol OPT): the same distribution as rejection from the box."""
    P, initial, expert = OPT_CASES[name]
    A = P.shape[1]
    brute = _opt_sample(name).rewards
    library = sample_feasible_rewards(
        cg.TabularMDP(P, initial, GAMMA),
        np.eye(A)[expert],
        model="opt",
        n=len(brute),
        rng=np.random.default_rng(11),
        value_bound=C1_OPT,
        advantage_bound=C2_OPT,
    )
    _same_distribution(brute, library)


@pytest.mark.parametrize("model", ["mce", "birl"])
@pytest.mark.parametrize("name", list(STOCHASTIC_EXPERTS))
def test_library_feasible_sampler_mce_birl_matches_brute_force(model, name):
    P, pi = STOCHASTIC_EXPERTS[name]
    temperature = 0.7
    c1, c2 = _flat_constants(model, temperature, pi, pi.shape[1])
    brute = _flat_sample(model, name, temperature).rewards
    library = sample_feasible_rewards(
        cg.TabularMDP(P, np.eye(len(P))[0], GAMMA),
        pi,
        model=model,
        n=len(brute),
        rng=np.random.default_rng(12),
        temperature=temperature,
        value_bound=c1,
        advantage_bound=c2,
    )
    _same_distribution(brute, library)


def test_sample_opt_bound_recovers_the_exact_centroid():
    """thr: sample OPT: N = sample_bound(model="opt") trajectories give the exact OPT centroid
    in at least 1 - delta of independent batches, while a single trajectory often does not;
    and visit_probability (p_min^H) matches this file's own trajectory sampler."""
    P, initial, expert = vt.sample_opt_mdp()
    gamma, horizon = 0.9, 12
    mdp, pi = cg.TabularMDP(P, initial, gamma), np.eye(P.shape[1])[expert]
    p = cg.visit_probability(mdp, pi, horizon=horizon)
    states, _ = vt.sample_paths(P, pi, initial, n=50_000, horizon=horizon, rng=np.random.default_rng(30))
    freq = vt.visit_frequency(states, len(P))
    live = p < 1
    _within(freq[live], p[live], np.sqrt(p[live] * (1 - p[live]) / len(states)))
    np.testing.assert_array_equal(freq[~live], 1.0)
    repeats = 200
    for delta in (0.1, 0.3):
        N = cg.sample_bound(mdp, pi, model="opt", horizon=horizon, delta=delta)
        fails = vt.opt_recovery_failures(
            P,
            gamma,
            initial,
            expert,
            horizon=horizon,
            n_trajectories=N,
            repeats=repeats,
            rng=np.random.default_rng(31),
        )
        assert fails / repeats <= delta
    one = vt.opt_recovery_failures(
        P,
        gamma,
        initial,
        expert,
        horizon=horizon,
        n_trajectories=1,
        repeats=repeats,
        rng=np.random.default_rng(32),
    )
    assert one / repeats > 0.3
