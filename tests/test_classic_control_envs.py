"""Shifted-physics classic control: stock defaults, registered pairs that differ, the
checkers, bad parameters, and the controllers that serve as experts."""

from __future__ import annotations

import centroid_envs as ce
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.classic_control.cartpole import CartPoleEnv
from gymnasium.envs.classic_control.mountain_car import MountainCarEnv
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import centroid_gym as cg


def rollout(env, actions, seed=0):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        out.append(obs)
    return np.array(out)


@pytest.mark.parametrize(
    ("ours", "stock"), [(ce.CartPolePhysics, CartPoleEnv), (ce.MountainCarPhysics, MountainCarEnv)]
)
def test_defaults_are_the_stock_environment_step_for_step(ours, stock):
    actions = np.random.default_rng(0).integers(2, size=8).tolist()
    np.testing.assert_array_equal(rollout(ours(), actions), rollout(stock(), actions))


def test_registered_pairs_share_spaces_and_differ_only_in_physics():
    assert set(ce.CLASSIC_PAIRS) == {"cartpole", "mountaincar", "acrobot"}
    assert not set(ce.CLASSIC_ENV_IDS) & set(ce.ENV_IDS)
    expected = {
        "cartpole": {"length": 1.0, "masspole": 0.3},
        "mountaincar": {"force": 0.0008},
        "acrobot": {"link_mass_2": 1.5},
    }
    for name, (src_id, tgt_id) in ce.CLASSIC_PAIRS.items():
        src, tgt = ce.make_pair(name)
        assert src.spec.id == src_id and tgt.spec.id == tgt_id
        assert src.observation_space == tgt.observation_space and src.action_space == tgt.action_space
        p, q = ce.physics_of(src), ce.physics_of(tgt)
        assert {k: v for k, v in q.items() if p[k] != v} == expected[name]
        actions = [1, 1, 0, 2, 0, 1, 1, 1, 2, 2] if name != "cartpole" else [1, 0] * 5
        assert not np.allclose(rollout(src, actions), rollout(tgt, actions))
        # gym.make(spec) re-creates the target, physics included
        assert ce.physics_of(gym.make(tgt.spec)) == q


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
@pytest.mark.filterwarnings("ignore:.*observation space m.* value is -?infinity")  # CartPole's velocities
@pytest.mark.parametrize(
    "env_id",
    [
        "centroid_gym/CartPole-target-v0",
        "centroid_gym/MountainCar-target-v0",
        "centroid_gym/Acrobot-target-v0",
    ],
)
def test_checkers_pass(env_id):
    check_env(gym.make(env_id).unwrapped, skip_render_check=True)
    sb3_check_env(gym.make(env_id), warn=True)


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (ce.CartPolePhysics, {"length": -1.0}, "length must be a finite number > 0"),
        (ce.CartPolePhysics, {"force_mag": float("nan")}, "force_mag must be a finite number > 0"),
        (ce.MountainCarPhysics, {"gravity": 0}, "gravity must be a finite number > 0"),
        (ce.AcrobotPhysics, {"link_mass_1": "1"}, "link_mass_1 must be a positive number"),
    ],
)
def test_bad_parameters_are_refused_by_name(cls, kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        cls(**kwargs)


def test_controllers_are_experts_in_source_and_target():
    for env_id in ("centroid_gym/CartPole-source-v0", "centroid_gym/CartPole-target-v0"):
        _, returns = cg.collect_observations(gym.make(env_id), ce.cartpole_controller, n_episodes=1, seed=0)
        assert returns.tolist() == [500.0]  # balanced to the time limit
    data, returns = cg.collect_observations(
        gym.make("centroid_gym/MountainCar-source-v0"), ce.mountain_car_controller, n_episodes=2, seed=0
    )
    assert data.terminated.all() and returns.min() > -130  # up the hill; random play never is in 200 steps
    _, returns = cg.collect_observations(
        gym.make("centroid_gym/Acrobot-source-v0"), ce.acrobot_controller, n_episodes=1, seed=0
    )
    assert returns[0] > -200
    # batched calls give what single ones do; noise is seeded
    obs = np.random.default_rng(0).normal(size=(20, 4))
    assert ce.cartpole_controller(obs).tolist() == [ce.cartpole_controller(o) for o in obs]
    a = ce.noisy(ce.cartpole_controller, 2, 0.5, seed=1)(obs)
    b = ce.noisy(ce.cartpole_controller, 2, 0.5, seed=1)(obs)
    assert a.tolist() == b.tolist() and 0 < (a != ce.cartpole_controller(obs)).sum() < 20
    with pytest.raises(ValueError, match=r"shape \(2,\) or \(n, 2\)"):
        ce.mountain_car_controller(np.zeros(4))
