"""Every registered id: the checkers of Gymnasium and SB3, and model/step agreement;
the toy-text pairs differ where they should; make_pair."""

from __future__ import annotations

import centroid_envs as ce
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import centroid_gym as cg


def test_every_id_is_registered_under_the_namespace_and_registering_again_is_harmless():
    assert len(ce.ENV_IDS) == 10
    assert all(i.startswith("centroid_gym/") and i in gym.registry for i in ce.ENV_IDS)
    before = dict(gym.registry)
    ce.register_envs()
    assert dict(gym.registry) == before


@pytest.mark.parametrize("env_id", ce.ENV_IDS)
def test_env_checkers_pass(env_id):
    check_env(gym.make(env_id).unwrapped)
    sb3_check_env(gym.make(env_id), warn=True)


@pytest.mark.parametrize("env_id", ce.ENV_IDS)
def test_model_matches_steps(env_id):
    env = gym.make(env_id)
    model = cg.TabularMDP.from_env(env, gamma=0.9)
    assert model.mdp.n_states == env.observation_space.n
    assert model.mdp.n_actions == env.action_space.n
    # Deterministic models are checked on every pair exactly; stochastic ones on a fixed
    # random subset of pairs, within 5 standard errors (seeded: the same draws every run).
    ce.check_tabular_model(env, samples=300, pairs=120, seed=1)


def test_the_check_catches_a_model_that_is_wrong():
    env = gym.make("centroid_gym/FrozenLake-target-v0")
    P = env.unwrapped.P
    # Swap two successors' probabilities in the table the model is read from, not in the steps.
    original = P[0][1]
    P[0][1] = [(0.8, *original[0][1:]), (0.1, *original[1][1:]), (0.1, *original[2][1:])]
    steps = list(original)
    env.unwrapped.step = lambda a: _step_with(env.unwrapped, steps, a)
    with pytest.raises(AssertionError, match=r"\(s, a\) = \(0, 1\)"):
        ce.check_tabular_model(env, samples=300, seed=0)


def _step_with(base, transitions_of_0_1, a):
    table = transitions_of_0_1 if (base.s, a) == (0, 1) else base.P[base.s][a]
    i = int(base.np_random.choice(len(table), p=[t[0] for t in table]))
    _, s, r, t = table[i]
    base.s = s
    return int(s), r, t, False, {}


def test_frozen_lake_pair_differs_in_the_success_rate_only():
    (src, _, _), (tgt, _, _) = (cg.TabularMDP.from_env(gym.make(i)) for i in ce.PAIRS["frozenlake"])
    P, Q = src.dense_transitions(), tgt.dense_transitions()
    np.testing.assert_array_equal(src.terminal, tgt.terminal)
    assert set(np.unique(P).tolist()) == {0.0, 1.0}
    # Slippery: from (0, 0) "right" goes right, down or up (the wall: stays) with 1/3 each.
    np.testing.assert_allclose(Q[0, 2, [0, 1, 4]], [1 / 3, 1 / 3, 1 / 3])


def test_frozen_lake_map_pair_moves_the_holes():
    (src, _, _), (tgt, _, _) = (cg.TabularMDP.from_env(gym.make(i)) for i in ce.PAIRS["frozenlake-map"])
    assert np.flatnonzero(src.terminal).tolist() == [5, 7, 11, 12, 15]
    assert np.flatnonzero(tgt.terminal).tolist() == [5, 6, 9, 12, 15]


def test_cliff_walking_and_taxi_targets_are_stochastic_versions_of_the_sources():
    for name in ("cliffwalking", "taxi"):
        (src, _, _), (tgt, _, _) = (cg.TabularMDP.from_env(gym.make(i)) for i in ce.PAIRS[name])
        assert (src.n_states, src.n_actions) == (tgt.n_states, tgt.n_actions)
        assert np.diff(src.sparse_transitions().indptr).max() == 1  # deterministic
        assert np.diff(tgt.sparse_transitions().indptr).max() > 1  # stochastic
        np.testing.assert_array_equal(src.initial, tgt.initial)


def test_optimal_policy_of_the_deterministic_lake_reaches_the_goal_in_six_steps():
    gamma = 0.9
    mdp, reward, _ = cg.TabularMDP.from_env(gym.make("centroid_gym/FrozenLake-source-v0"), gamma=gamma)
    V, _ = cg.value_iteration(mdp, reward)
    # The last of six moves earns 1: V(start) = gamma^5.
    assert V[0] == pytest.approx(gamma**5)


def test_make_pair_returns_environments_with_shared_indices():
    source, target = ce.make_pair("gridworld", size=4)
    assert source.observation_space == target.observation_space == gym.spaces.Discrete(16)
    assert target.unwrapped.reversed and not source.unwrapped.reversed
    s1, s2 = ce.make_pair("distshift")
    assert s1.observation_space == s2.observation_space
    with pytest.raises(ValueError, match="name must be one of"):
        ce.make_pair("nope")
