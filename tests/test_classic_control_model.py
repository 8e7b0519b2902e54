"""estimate_model: the maximum-likelihood model by hand, its rules (self-loops,
termination, mixed states), and convergence to the exact model of toy-text envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import centroid_gym as cg


def test_counts_self_loops_and_terminal_states_by_hand():
    # S = 3, A = 2: (0,0) seen 3 times (to 1, 1, 0); (1,1) seen once, terminating in 2.
    data = ([0, 0, 0, 1], [0, 0, 0, 1], [1, 1, 0, 2], np.array([False, False, False, True]))
    model = cg.estimate_model(data, gamma=0.9, n_states=3, n_actions=2, initial=0)
    P = model.mdp.dense_transitions()
    np.testing.assert_allclose(P[0, 0], [1 / 3, 2 / 3, 0])
    np.testing.assert_array_equal(P[0, 1], [1, 0, 0])  # unseen: self-loop
    np.testing.assert_array_equal(P[1, 0], [0, 1, 0])  # unseen: self-loop
    np.testing.assert_array_equal(P[1, 1], [0, 0, 1])
    np.testing.assert_array_equal(P[2], [[0, 0, 1], [0, 0, 1]])  # terminal: self-loops
    assert model.mdp.terminal.tolist() == [False, False, True]
    assert model.seen.tolist() == [[True, False], [False, True], [False, False]]
    assert model.visits.tolist() == [[3, 0], [0, 1], [0, 0]]
    assert model.counts.toarray()[0].tolist() == [1, 2, 0]
    np.testing.assert_array_equal(model.mdp.initial, [1, 0, 0])


def test_next_states_and_start_distribution_come_from_the_episodes():
    demos = cg.Demonstrations(
        states=[0, 1, 2, 1],
        actions=[1, 0, 1, 1],
        episode_starts=[0, 3, 3, 4],
        n_states=4,
        n_actions=2,
        final_states=[3, 2, 0],
        terminated=np.array([True, False, False]),
    )
    steps = cg.transitions_from_demonstrations(demos)
    assert steps.next_states.tolist() == [1, 2, 3, 0]
    assert steps.terminated.tolist() == [False, False, True, False]
    model = cg.estimate_model(demos, gamma=0.5)
    # first states: 0 (episode 0), 2 (the empty episode's reset state), 1 (episode 2)
    np.testing.assert_allclose(model.mdp.initial, [1 / 3, 1 / 3, 1 / 3, 0])
    assert model.mdp.terminal.tolist() == [False, False, False, True]
    no_final = cg.Demonstrations(states=[0], actions=[0], episode_starts=[0, 1], n_states=2, n_actions=1)
    with pytest.raises(ValueError, match="final_states and terminated"):
        cg.estimate_model(no_final, gamma=0.5)


def test_a_state_entered_both_ways_is_refused_unless_a_rule_is_chosen():
    data = ([0, 0, 1], [0, 0, 0], [1, 1, 0], np.array([True, False, False]))
    kw = {"gamma": 0.9, "n_states": 2, "n_actions": 1, "initial": 0}
    with pytest.raises(ValueError, match=r"state 1 is entered by 1 terminating and 1 non-terminating"):
        cg.estimate_model(data, **kw)
    as_terminal = cg.estimate_model(data, mixed="terminal", **kw)
    assert as_terminal.mdp.terminal.tolist() == [False, True] and as_terminal.mixed.tolist() == [False, True]
    np.testing.assert_array_equal(as_terminal.mdp.dense_transitions()[1, 0], [0, 1])  # its action ignored
    going_on = cg.estimate_model(data, mixed="continue", **kw)
    assert not going_on.mdp.terminal.any()
    np.testing.assert_array_equal(going_on.mdp.dense_transitions()[1, 0], [1, 0])


@pytest.mark.parametrize(
    ("data", "kwargs", "error", "match"),
    [
        (([0], [0], [3], np.array([False])), {}, ValueError, r"next_states must lie in \[0, 2\), got 3"),
        (([0], [0], [1], [0]), {}, TypeError, "terminated must be a bool array"),
        (([0, 1], [0], [1, 0], np.array([False, False])), {}, ValueError, "actions must have the shape"),
        (([0], [0], [1], np.array([False])), {"mixed": "drop"}, ValueError, "mixed must be one of"),
        ("nope", {}, TypeError, "data must be a Demonstrations or a tuple"),
    ],
)
def test_bad_inputs_name_the_argument(data, kwargs, error, match):
    with pytest.raises(error, match=match):
        cg.estimate_model(data, gamma=0.9, n_states=2, n_actions=1, initial=0, **kwargs)


def test_on_a_deterministic_env_every_seen_row_is_exact():
    mdp, _, _ = cg.TabularMDP.from_env(gym.make("centroid_gym/CliffWalking-source-v0"), gamma=0.9)
    uniform = np.full((mdp.n_states, mdp.n_actions), 0.25)
    demos = cg.sample_demonstrations(mdp, uniform, n_episodes=50, horizon=200, seed=0)
    model = cg.estimate_model(demos, gamma=0.9)
    seen = model.seen
    assert seen.sum() > 100
    np.testing.assert_array_equal(model.mdp.dense_transitions()[seen], mdp.dense_transitions()[seen])


def test_the_estimate_converges_to_the_exact_model_of_slippery_frozenlake():
    env = gym.make("centroid_gym/FrozenLake-target-v0")
    mdp, reward, _ = cg.TabularMDP.from_env(env, gamma=0.9)
    uniform = np.full((mdp.n_states, mdp.n_actions), 0.25)
    P = mdp.dense_transitions()
    errors = []
    for n in (200, 5000):
        demos = cg.sample_demonstrations(mdp, uniform, n_episodes=n, horizon=100, seed=1)
        model = cg.estimate_model(demos, gamma=0.9)
        # every state the walk can reach is visited, with the exact terminal set
        live = ~mdp.terminal
        assert model.seen[live].all()
        np.testing.assert_array_equal(model.mdp.terminal, mdp.terminal)
        Ph = model.mdp.dense_transitions()
        # every entry within 5 standard errors of its count
        se = np.sqrt(P * (1 - P) / np.maximum(model.visits, 1)[:, :, None])
        assert np.all(np.abs(Ph - P)[live] <= 5 * se[live] + 1e-12)
        errors.append(np.abs(Ph - P)[live].max())
    assert errors[1] < errors[0] / 3  # about sqrt(25) = 5 times smaller
    # and planning on the estimate gives the optimal policy of the true model
    best = cg.policy_evaluation(mdp, cg.plan(mdp, reward), reward) @ mdp.initial
    planned = cg.plan(model.mdp, reward)
    assert cg.policy_evaluation(mdp, planned, reward) @ mdp.initial == pytest.approx(best, abs=1e-3)
