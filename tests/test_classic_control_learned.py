"""LearnedCentroid: it reduces to the count-based estimate on a one-hot tabular encoding,
its rewards have the centroid's form, it is seeded and early stopped, and its reward
wrapper passes the checkers."""

from __future__ import annotations

import math

import centroid_envs as ce
import gymnasium as gym
import numpy as np
import pytest
import torch
from _mdps import grid
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import centroid_gym as cg


@pytest.fixture(scope="module")
def tabular():
    """A stochastic MCE expert on a 3x3 grid, its demonstrations and their one-hot codes."""
    mdp = grid(3, 3, slip=0.1, start=None)
    reward = np.zeros((9, 5))
    reward[8] = 1.0
    expert = cg.expert_policy(mdp, reward, model="mce", temperature=0.3)
    demos = cg.sample_demonstrations(mdp, expert, n_episodes=100, horizon=20, seed=0)
    return demos, np.eye(9)[demos.states]


@pytest.mark.parametrize("model", ["mce", "birl"])
def test_one_hot_linear_classifier_reduces_to_the_count_estimate(tabular, model):
    demos, onehot = tabular
    counted = cg.estimate_centroid(demos, model=model)
    learned = cg.LearnedCentroid(
        model=model, hidden=(), val_fraction=0.0, max_epochs=300, batch_size=4096, learning_rate=0.1
    ).fit(onehot, demos.actions, n_actions=5)
    visited = counted.support
    assert visited.all()
    freq = counted.counts / counted.counts.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(learned.predict_proba(np.eye(9)), freq, atol=0.01)
    # the rewards agree wherever the count probability is not tiny (log is steep near 0)
    table = learned.reward_table(np.eye(9))
    big = freq > 0.05
    np.testing.assert_allclose(table[big], counted.reward[big], atol=0.05)


def test_rewards_have_the_centroid_form(tabular):
    demos, onehot = tabular
    for model in ("mce", "birl"):
        lc = cg.LearnedCentroid(model=model, hidden=(8,), max_epochs=20, pi_min=1e-2).fit(
            onehot, demos.actions
        )
        table = lc.reward_table(np.eye(9))
        assert table.min() >= math.log(1e-2) and table.max() <= 0.0
        if model == "birl":
            np.testing.assert_array_equal(table.max(axis=1), 0.0)
        else:
            np.testing.assert_allclose(table, np.maximum(np.log(lc.predict_proba(np.eye(9))), math.log(1e-2)))
        # Batched and single calls agree to float32 round-off: the network runs in float32,
        # and its matrix products on a batch of 2, 1 or 9 rows take kernels (and summation
        # orders) that depend on the shape and the CPU, so the logits may differ by a few
        # float32 ulps; the log-softmax (float64) passes that on about twice.
        tol = 16 * float(np.finfo(np.float32).eps) * max(1.0, float(np.abs(table).max()))
        r = lc.reward(np.eye(9)[[2, 5]], np.array([1, 3]))
        np.testing.assert_allclose(r, table[[2, 5], [1, 3]], rtol=0, atol=tol)
        assert lc.reward(np.eye(9)[5], 3) == pytest.approx(table[5, 3], abs=tol)
        assert (lc.predict(np.eye(9)) == table.argmax(axis=1)).all()


def test_same_seed_same_bytes_and_the_global_torch_state_is_left_alone(tabular):
    demos, onehot = tabular
    state, threads = torch.random.get_rng_state(), torch.get_num_threads()
    fits = [
        cg.LearnedCentroid(hidden=(8,), max_epochs=5, seed=s).fit(onehot, demos.actions) for s in (3, 3, 4)
    ]
    assert torch.equal(torch.random.get_rng_state(), state) and torch.get_num_threads() == threads
    a, b, c = (f.log_policy(np.eye(9)) for f in fits)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_early_stopping_keeps_the_best_epoch_when_labels_carry_no_signal():
    rng = np.random.default_rng(0)
    obs, actions = rng.normal(size=(300, 5)), rng.integers(2, size=300)
    lc = cg.LearnedCentroid(hidden=(64,), max_epochs=200, patience=5, learning_rate=1e-2).fit(obs, actions)
    assert lc.n_epochs_ < 200 and lc.n_epochs_ == lc.best_epoch_ + 5
    assert lc.val_loss_[lc.best_epoch_ - 1] == lc.val_loss_.min()
    assert lc.train_loss_[-1] < lc.train_loss_[0]  # it overfits the training split meanwhile


@pytest.mark.parametrize(
    ("obs", "actions", "kwargs", "error", "match"),
    [
        (
            [[0.0, np.nan]] * 4,
            [0, 1, 0, 1],
            {},
            ValueError,
            r"obs must be finite, got nan at row 0, column 1",
        ),
        ([0.0, 1.0], [0, 1], {}, ValueError, r"obs must be a \(T, d\) array"),
        ([[0.0]] * 4, [0, 1, 0], {}, ValueError, "one entry per row of obs"),
        ([[0.0]] * 4, [0, 1, 0, 2], {"n_actions": 2}, ValueError, r"actions must lie in \[0, 2\)"),
        ([[0.0]] * 2, [0, 1], {}, ValueError, "need at least one row in each split"),
        ([[0.0]] * 4, [0.5, 1, 0, 1], {}, TypeError, "actions must hold integers"),
    ],
)
def test_bad_inputs_are_refused(obs, actions, kwargs, error, match):
    with pytest.raises(error, match=match):
        cg.LearnedCentroid(val_fraction=0.2, max_epochs=1).fit(obs, actions, **kwargs)


def test_bad_options_and_unfitted_use_are_refused():
    with pytest.raises(ValueError, match="model must be one of 'mce', 'birl'"):
        cg.LearnedCentroid(model="opt")
    with pytest.raises(ValueError, match=r"pi_min must lie in \(0, 1\]"):
        cg.LearnedCentroid(pi_min=2.0)
    with pytest.raises(ValueError, match=r"val_fraction must be a number in \[0, 1\)"):
        cg.LearnedCentroid(val_fraction=1.0)
    with pytest.raises(RuntimeError, match="needs fit"):
        cg.LearnedCentroid().reward(np.zeros((1, 2)), np.zeros(1, dtype=int))


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_reward_wrapper_pays_the_reward_of_the_observation_the_action_was_taken_at():
    def reward(obs, action):
        return 100.0 * obs[:, 0] + action

    env = cg.LearnedCentroidReward(gym.make("centroid_gym/MountainCar-target-v0"), reward)
    obs, _ = env.reset(seed=0)
    for a in (2, 0, 1):
        nxt, r, _, _, info = env.step(a)
        assert r == pytest.approx(100.0 * obs[0] + a) and info["original_reward"] == -1.0
        obs = nxt
    check_env(cg.LearnedCentroidReward(gym.make("MountainCar-v0"), reward), skip_render_check=True)
    sb3_check_env(cg.LearnedCentroidReward(gym.make("MountainCar-v0"), reward), warn=True)
    with pytest.raises(TypeError, match="reward must be a LearnedCentroid or a callable"):
        cg.LearnedCentroidReward(gym.make("MountainCar-v0"), 3.0)
    with pytest.raises(RuntimeError, match="before reset"):
        cg.LearnedCentroidReward(gym.make("MountainCar-v0"), reward).step(0)


def test_observation_datasets_record_the_controller_and_discretise_consistently():
    env = gym.make("centroid_gym/CartPole-source-v0")
    data, returns = cg.collect_observations(env, ce.cartpole_controller, n_episodes=2, seed=0)
    assert returns.tolist() == [500.0, 500.0] and data.n_transitions == 1000
    np.testing.assert_array_equal(data.actions, ce.cartpole_controller(data.observations))
    assert not data.terminated.any()  # both truncated at the time limit
    disc = ce.DiscretizeObservation(env, bins=4, low=[-2.4, -2, -0.21, -2], high=[2.4, 2, 0.21, 2])
    demos = data.discretize(disc.index, disc.n_states)
    np.testing.assert_array_equal(demos.states, disc.index(data.observations))
    assert len(demos) == 2 and demos.final_states.tolist() == disc.index(data.final_observations).tolist()
    # a learned centroid of the controller imitates it (BC) and rewards its actions
    lc = cg.LearnedCentroid(hidden=(16,), max_epochs=30, learning_rate=1e-2).fit(
        data.observations, data.actions
    )
    assert (lc.predict(data.observations) == data.actions).mean() > 0.95
    env_r = cg.LearnedCentroidReward(gym.make("centroid_gym/CartPole-target-v0"), lc)
    obs, _ = env_r.reset(seed=0)
    _, r, *_ = env_r.step(ce.cartpole_controller(obs))
    assert r == pytest.approx(lc.reward(obs, ce.cartpole_controller(obs))) and r > -0.7


def test_termination_reward_is_added_on_terminating_steps_only():
    penalty = cg.termination_penalty(pi_min=1e-6, gamma=0.99)
    assert penalty == pytest.approx(0.99 * math.log(1e-6) / 0.01)  # log pi_min forever, one step on

    def reward(obs, action):
        return np.full(len(obs), -0.5)

    env = cg.LearnedCentroidReward(
        gym.make("centroid_gym/CartPole-source-v0"), reward, termination_reward=penalty
    )
    env.reset(seed=0)
    rewards, terminated = [], False
    while not terminated:  # pushing right drops the pole within a few dozen steps
        _, r, terminated, truncated, _ = env.step(1)
        rewards.append(r)
        assert not truncated
    assert rewards[:-1] == [-0.5] * (len(rewards) - 1) and rewards[-1] == pytest.approx(-0.5 + penalty)
    with pytest.raises(ValueError, match="termination_reward must be finite"):
        cg.LearnedCentroidReward(gym.make("CartPole-v1"), reward, termination_reward=float("nan"))
    with pytest.raises(ValueError, match=r"gamma must be in \[0, 1\)"):
        cg.termination_penalty(pi_min=1e-6, gamma=1.0)
