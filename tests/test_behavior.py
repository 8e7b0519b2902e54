"""The three models of behaviour (eq. OPT, MCE, BIRL) on MDPs whose answer is known."""

import gymnasium as gym
import numpy as np
import pytest

import centroid_gym as cg


def random_mdp(seed: int, S: int = 7, A: int = 3, gamma: float = 0.9) -> tuple[cg.TabularMDP, np.ndarray]:
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S) * 0.5, size=(S, A))
    return cg.TabularMDP(P, np.full(S, 1.0 / S), gamma), rng.normal(size=(S, A))


def chain() -> cg.TabularMDP:
    """State 0: action 0 stays, action 1 moves to 1. State 1: both actions stay."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[0, 1, 1] = P[1, 0, 1] = P[1, 1, 1] = 1.0
    return cg.TabularMDP(P, [1.0, 0.0], 0.9)


def test_opt_hand_computed_chain() -> None:
    # Reward only for action 1 in state 1: the expert moves right, then takes action 1.
    reward = np.array([[0.0, 0.0], [0.0, 1.0]])
    pi = cg.expert_policy(chain(), reward, model="opt")
    np.testing.assert_array_equal(pi, [[0.0, 1.0], [0.0, 1.0]])


def test_opt_ties_go_to_lowest_index() -> None:
    reward = np.zeros((2, 2))  # every action optimal everywhere
    np.testing.assert_array_equal(cg.expert_policy(chain(), reward, model="opt"), [[1, 0], [1, 0]])
    reward = np.array([[0.0, 0.0], [1.0, 1.0]])  # state 1: both optimal; state 0: move
    np.testing.assert_array_equal(cg.expert_policy(chain(), reward, model="opt"), [[0, 1], [1, 0]])


@pytest.mark.parametrize("seed", range(4))
def test_opt_is_optimal_and_is_what_planning_returns(seed: int) -> None:
    mdp, reward = random_mdp(seed)
    pi = cg.expert_policy(mdp, reward, model="opt")
    assert set(np.unique(pi)) <= {0.0, 1.0} and np.all(pi.sum(axis=1) == 1.0)
    np.testing.assert_array_equal(pi, cg.plan(mdp, reward))
    V_star, _ = cg.value_iteration(mdp, reward)
    np.testing.assert_allclose(cg.policy_evaluation(mdp, pi, reward), V_star, atol=1e-8)


@pytest.mark.parametrize("temperature", [0.05, 1.0, 7.0])
def test_mce_and_birl_on_a_bandit_are_softmax(temperature: float) -> None:
    # One state, gamma = 0: Q = r and both models are softmax(r / temperature).
    mdp = cg.TabularMDP(np.ones((1, 4, 1)), [1.0], 0.0)
    r = np.array([[0.3, -1.0, 2.0, 0.0]])
    expected = np.exp(r / temperature) / np.exp(r / temperature).sum()
    for model in ("mce", "birl"):
        np.testing.assert_allclose(cg.expert_policy(mdp, r, model=model, temperature=temperature), expected,
                                   rtol=1e-10)


@pytest.mark.parametrize("seed", range(3))
def test_mce_is_the_fixed_point_of_the_entropy_regularised_bellman_equation(seed: int) -> None:
    # Independent check: evaluate pi under the entropy-regularised reward r - lam log pi by a
    # linear solve, then pi must be exp((Q - V) / lam) for that Q and V (eq. MCE).
    mdp, reward = random_mdp(seed)
    lam = 0.7
    pi = cg.expert_policy(mdp, reward, model="mce", temperature=lam)
    np.testing.assert_allclose(pi.sum(axis=1), 1.0, atol=1e-12)
    V = cg.policy_evaluation(mdp, pi, reward - lam * np.log(pi))
    Q = reward + mdp.gamma * mdp.expected_next(V)
    np.testing.assert_allclose(pi, np.exp((Q - V[:, None]) / lam), atol=1e-8)


@pytest.mark.parametrize("seed", range(3))
def test_birl_log_ratios_are_q_star_differences(seed: int) -> None:
    mdp, reward = random_mdp(seed)
    beta = 0.4
    pi = cg.expert_policy(mdp, reward, model="birl", temperature=beta)
    _, Q = cg.value_iteration(mdp, reward)
    np.testing.assert_allclose(np.log(pi) - np.log(pi[:, :1]), (Q - Q[:, :1]) / beta, atol=1e-8)
    # BIRL uses the hard Q*, so it differs from MCE at the same temperature.
    assert not np.allclose(pi, cg.expert_policy(mdp, reward, model="mce", temperature=beta), atol=1e-3)


def test_cold_birl_and_mce_approach_opt() -> None:
    mdp, reward = random_mdp(11)
    opt = cg.expert_policy(mdp, reward, model="opt")
    for model in ("mce", "birl"):
        cold = cg.expert_policy(mdp, reward, model=model, temperature=1e-4)
        np.testing.assert_allclose(cold, opt, atol=1e-6)


def test_terminal_states_get_uniform_rows_on_frozenlake() -> None:
    mdp, reward, _ = cg.TabularMDP.from_env(gym.make("FrozenLake-v1"), gamma=0.95)
    for model in ("opt", "mce", "birl"):
        pi = cg.expert_policy(mdp, reward, model=model, temperature=0.5)
        cg._checks.check_policy(pi, mdp.n_states, mdp.n_actions)
        if model != "opt":
            np.testing.assert_allclose(pi[mdp.terminal], 0.25)


def test_bad_input_names_the_argument() -> None:
    mdp, reward = random_mdp(0)
    with pytest.raises(ValueError, match="model"):
        cg.expert_policy(mdp, reward, model="maxent")
    with pytest.raises(ValueError, match="temperature"):
        cg.expert_policy(mdp, reward, model="mce", temperature=0.0)
    with pytest.raises(TypeError, match="temperature"):
        cg.expert_policy(mdp, reward, model="birl", temperature="hot")
    with pytest.raises(ValueError, match="reward"):
        cg.expert_policy(mdp, reward[:, :2], model="opt")
    with pytest.raises(TypeError, match="mdp"):
        cg.expert_policy(np.zeros((7, 3, 7)), reward, model="opt")
