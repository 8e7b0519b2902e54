"""TabularMDP: validation, derived MDPs, and the model built from Gymnasium environments."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import scipy.sparse as sp

import centroid_gym as cg


def chain(p: float = 0.5, gamma: float = 0.9) -> cg.TabularMDP:
    """Two states, one action: 0 -> 1 with probability p, 1 absorbing."""
    P = np.array([[[1 - p, p]], [[0.0, 1.0]]])
    return cg.TabularMDP(P, np.array([1.0, 0.0]), gamma)


def test_properties_and_both_storages_agree():
    mdp = chain()
    assert (mdp.n_states, mdp.n_actions, mdp.gamma) == (2, 1, 0.9)
    sparse = cg.TabularMDP(sp.csr_array(mdp.P), mdp.initial, mdp.gamma)
    assert sparse.is_sparse and not mdp.is_sparse
    np.testing.assert_array_equal(sparse.dense_transitions(), mdp.dense_transitions())
    np.testing.assert_array_equal(mdp.sparse_transitions().toarray(), sparse.P.toarray())


def test_with_initial_and_gamma_share_transitions():
    mdp = chain()
    moved = mdp.with_initial(1)
    np.testing.assert_array_equal(moved.initial, [0.0, 1.0])
    assert moved.P is mdp.P and moved.gamma == mdp.gamma
    faster = mdp.with_gamma(0.5)
    assert faster.P is mdp.P and faster.gamma == 0.5 and mdp.gamma == 0.9
    np.testing.assert_array_equal(mdp.with_initial([0.25, 0.75]).initial, [0.25, 0.75])


def test_arrays_are_read_only():
    mdp = chain()
    with pytest.raises(ValueError):
        mdp.initial[0] = 0.5
    with pytest.raises(ValueError):
        mdp.P[0, 0] = 0.5


def test_the_model_does_not_alias_the_callers_array():
    P = np.array([[[0.5, 0.5]], [[0.0, 1.0]]])
    mdp = cg.TabularMDP(P, np.array([1.0, 0.0]), 0.9)
    P[0, 0] = [1.0, 0.0]
    np.testing.assert_array_equal(mdp.dense_transitions()[0, 0], [0.5, 0.5])


GOOD_P = np.array([[[0.5, 0.5], [1.0, 0.0]], [[0.0, 1.0], [0.3, 0.7]]])
GOOD_MU = np.array([1.0, 0.0])


@pytest.mark.parametrize(
    ("transitions", "initial", "gamma", "exc", "fragment"),
    [
        (np.ones((2, 2)), GOOD_MU, 0.9, ValueError, "shape (S, A, S)"),
        (np.ones((2, 2, 3)) / 3, GOOD_MU, 0.9, ValueError, "shape (S, A, S)"),
        (np.where(np.isclose(GOOD_P, 0.3), np.nan, GOOD_P), GOOD_MU, 0.9, ValueError, "finite"),
        (GOOD_P * np.array([1, -1])[None, None, :], GOOD_MU, 0.9, ValueError, "non-negative"),
        (np.array([[[0.5, 0.5], [1.0, 0.0]], [[0.0, 1.0], [0.3, 0.6]]]), GOOD_MU, 0.9, ValueError,
         "(s, a) = (1, 1) sums to 0.9"),
        (GOOD_P, np.array([0.5, 0.6]), 0.9, ValueError, "probability vector"),
        (GOOD_P, np.array([1.0, 0.0, 0.0]), 0.9, ValueError, "initial must be a distribution of shape (2,)"),
        (GOOD_P, GOOD_MU, 1.0, ValueError, "gamma must be in [0, 1)"),
        (GOOD_P, GOOD_MU, -0.1, ValueError, "gamma must be in [0, 1)"),
        (GOOD_P, GOOD_MU, "0.9", TypeError, "gamma must be a float"),
        ("abc", GOOD_MU, 0.9, TypeError, "transitions must be an array of numbers"),
        (sp.csr_array(np.ones((3, 2)) / 2), GOOD_MU, 0.9, ValueError, "(S*A, S)"),
        (sp.csr_array(np.array([[0.5, 0.5], [1.2, -0.2]])), np.array([1.0, 0.0]), 0.9, ValueError,
         "non-negative"),
        (sp.csr_array(np.array([[0.5, 0.4], [1.0, 0.0]])), np.array([1.0, 0.0]), 0.9, ValueError,
         "(s, a) = (0, 0) sums to 0.9"),
    ],
)
def test_validation_names_the_argument(transitions, initial, gamma, exc, fragment):
    with pytest.raises(exc) as info:
        cg.TabularMDP(transitions, initial, gamma)
    assert fragment in str(info.value)


def test_terminal_states_must_loop():
    with pytest.raises(ValueError, match="terminal state 0 must loop on itself"):
        cg.TabularMDP(GOOD_P, GOOD_MU, 0.9, terminal=np.array([True, False]))
    with pytest.raises(ValueError, match="terminal must be a bool array"):
        cg.TabularMDP(GOOD_P, GOOD_MU, 0.9, terminal=np.array([1, 0]))
    ok = cg.TabularMDP(np.array([[[1.0, 0.0]], [[0.0, 1.0]]]), GOOD_MU, 0.9, terminal=np.array([True, False]))
    assert ok.terminal.tolist() == [True, False]


def test_with_initial_validates():
    with pytest.raises(ValueError, match=r"initial state must be in \[0, 2\)"):
        chain().with_initial(2)
    with pytest.raises(TypeError, match="initial must be a state index"):
        chain().with_initial(1.0)
    with pytest.raises(ValueError, match="gamma must be in"):
        chain().with_gamma(1.0)


def test_env_without_tabular_model_is_refused():
    env = gym.make("CartPole-v1")
    with pytest.raises(TypeError, match="env must have a tabular model"):
        cg.TabularMDP.from_env(env)


# -- from_env on the toy-text environments ---------------------------------------------
TOY_TEXT = [
    ("FrozenLake-v1", {"is_slippery": True}),
    ("FrozenLake-v1", {"is_slippery": False}),
    ("CliffWalking-v1", {}),
    ("Taxi-v4", {}),
]


@pytest.mark.parametrize(("env_id", "kwargs"), TOY_TEXT)
def test_from_env_matches_the_p_table(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    mdp, reward, cost = cg.TabularMDP.from_env(env, gamma=0.95)
    table = env.unwrapped.P
    P = mdp.dense_transitions()
    assert P.shape == (len(table), len(table[0]), len(table))
    np.testing.assert_array_equal(cost, 0.0)
    for s in range(mdp.n_states):
        for a in range(mdp.n_actions):
            if mdp.terminal[s]:
                assert P[s, a, s] == 1.0 and reward[s, a] == 0.0
                continue
            expected = np.zeros(mdp.n_states)
            r = 0.0
            for prob, nxt, rew, _ in table[s][a]:
                expected[nxt] += prob
                r += prob * rew
            np.testing.assert_allclose(P[s, a], expected, atol=1e-12)
            assert reward[s, a] == pytest.approx(r)
    np.testing.assert_allclose(mdp.initial, env.unwrapped.initial_state_distrib)


def _rollout_returns(env, policy, gamma, n_episodes, horizon, rng):
    returns = np.empty(n_episodes)
    for i in range(n_episodes):
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        total, discount = 0.0, 1.0
        for _ in range(horizon):
            action = int(rng.choice(policy.shape[1], p=policy[obs]))
            obs, rew, terminated, _, _ = env.step(action)
            total += discount * rew
            discount *= gamma
            if terminated:
                break
        returns[i] = total
    return returns


@pytest.mark.parametrize(
    ("env_id", "kwargs", "which"),
    [
        ("FrozenLake-v1", {"is_slippery": True}, "optimal"),
        ("FrozenLake-v1", {"is_slippery": True}, "uniform"),
        ("CliffWalking-v1", {"is_slippery": True}, "optimal"),
        ("Taxi-v4", {}, "optimal"),
    ],
)
def test_model_value_matches_rollouts(env_id, kwargs, which):
    gamma = 0.9
    env = gym.make(env_id, max_episode_steps=None, **kwargs).unwrapped
    mdp, reward, _ = cg.TabularMDP.from_env(env, gamma=gamma)
    if which == "uniform":
        policy = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    else:
        policy = cg.plan(mdp, reward)
    value = mdp.initial @ cg.policy_evaluation(mdp, policy, reward)
    rng = np.random.default_rng(0)
    returns = _rollout_returns(env, policy, gamma, 600, 150, rng)  # gamma^150 ~ 1e-7
    stderr = returns.std(ddof=1) / np.sqrt(returns.size)
    assert abs(returns.mean() - value) <= 4 * stderr + 1e-6


def test_sparse_nan_is_refused():
    bad = sp.csr_array(np.array([[0.5, np.nan], [1.0, 0.0]]))
    with pytest.raises(ValueError, match="transitions must be finite"):
        cg.TabularMDP(bad, np.array([1.0, 0.0]), 0.9)


class _ModelEnv(gym.Env):
    """A two-state environment that offers its model through ``tabular_model``."""

    observation_space = gym.spaces.Discrete(2)
    action_space = gym.spaces.Discrete(1)

    def __init__(self, model=None):
        self._model = model

    def tabular_model(self, *, gamma: float = 0.99):
        if self._model is not None:
            return self._model
        mdp = chain(gamma=gamma)
        return cg.TabularModel(mdp, np.array([[1.0], [0.0]]), np.zeros((2, 1)))


def test_from_env_finds_tabular_model_through_wrappers_and_overrides_initial():
    env = gym.wrappers.TimeLimit(gym.wrappers.OrderEnforcing(_ModelEnv()), max_episode_steps=5)
    mdp, reward, _ = cg.TabularMDP.from_env(env, gamma=0.5)
    assert mdp.gamma == 0.5 and reward[0, 0] == 1.0
    moved, _, _ = cg.TabularMDP.from_env(env, gamma=0.5, initial=[0.0, 1.0])
    np.testing.assert_array_equal(moved.initial, [0.0, 1.0])
    with pytest.raises(TypeError, match="must return a TabularModel"):
        cg.TabularMDP.from_env(_ModelEnv(model=(1, 2, 3)))


class _MixedEnv(gym.Env):
    """State 1 is entered by a terminating step from 0 and an ordinary step from 2."""

    observation_space = gym.spaces.Discrete(3)
    action_space = gym.spaces.Discrete(2)

    def __init__(self):
        self.initial_state_distrib = np.array([0.5, 0.0, 0.5])
        self.P = {
            0: {0: [(1.0, 1, 1.0, True)], 1: [(1.0, 0, 0.0, False)]},
            1: {0: [(1.0, 1, 0.0, True)], 1: [(1.0, 1, 0.0, True)]},
            2: {0: [(1.0, 1, 0.0, False)], 1: [(1.0, 2, 0.0, False)]},
        }


def test_a_state_entered_with_and_without_termination_is_refused():
    with pytest.raises(ValueError, match=r"state 1 is entered both by terminating transitions"):
        cg.TabularMDP.from_env(_MixedEnv())
    # The same entry from a state the start cannot reach is harmless (Taxi's case).
    env = _MixedEnv()
    env.initial_state_distrib = np.array([1.0, 0.0, 0.0])
    mdp, reward, _ = cg.TabularMDP.from_env(env)
    assert mdp.terminal.tolist() == [False, True, False] and reward[0, 0] == 1.0
