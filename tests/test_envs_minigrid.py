"""MiniGridTabular: the exact model of fixed-layout MiniGrid environments."""

from __future__ import annotations

import centroid_envs as ce
import gymnasium as gym
import minigrid  # noqa: F401  (registers the MiniGrid ids)
import numpy as np
import pytest
from centroid_envs import MiniGridTabular
from gymnasium.utils.env_checker import check_env
from minigrid.envs import EmptyEnv
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import centroid_gym as cg

FORWARD = 2
LAYOUTS = {
    "MiniGrid-Empty-8x8-v0": None,
    "MiniGrid-DistShift1-v0": None,
    "MiniGrid-DistShift2-v0": None,
    "MiniGrid-LavaGapS7-v0": 0,
    "MiniGrid-FourRooms-v0": 0,
    "MiniGrid-DoorKey-5x5-v0": 0,
}


def _tabular(env_id: str) -> MiniGridTabular:
    return MiniGridTabular(gym.make(env_id), seed=LAYOUTS[env_id])


@pytest.mark.parametrize("env_id", LAYOUTS)
def test_model_matches_steps_on_every_pair(env_id):
    env = _tabular(env_id)
    # Deterministic: every reachable live (s, a) stepped once must land where the model says.
    pairs = 1500 if env_id == "MiniGrid-FourRooms-v0" else None
    ce.check_tabular_model(env, pairs=pairs, seed=0)
    mdp, reward, cost = env.tabular_model(gamma=0.9)
    base = env.unwrapped
    # Terminal states are exactly the agent on a goal or lava cell; reward 1 only on
    # stepping forward into the goal.
    cells = [base.grid.get(int(x), int(y)) for x, y in env.agent_pos]
    on_end = np.array([c is not None and c.type in ("goal", "lava") for c in cells])
    np.testing.assert_array_equal(mdp.terminal, on_end)
    into_goal = np.zeros_like(reward, dtype=bool)
    nxt = env.next_state
    goal = np.array([c is not None and c.type == "goal" for c in cells])
    into_goal[~mdp.terminal] = goal[nxt[~mdp.terminal]]
    np.testing.assert_array_equal(reward == 1.0, into_goal)
    assert set(np.unique(reward).tolist()) <= {0.0, 1.0} and not cost.any()
    # The optimum reaches the goal.
    V, _ = cg.value_iteration(mdp, reward)
    assert V[env.start_state] > 0


def test_distshift_policy_transfers_and_is_scored_by_the_target_model():
    gamma = 0.95
    source, target = _tabular("MiniGrid-DistShift1-v0"), _tabular("MiniGrid-DistShift2-v0")
    np.testing.assert_array_equal(source.agent_pos, target.agent_pos)  # shared state indices
    np.testing.assert_array_equal(source.agent_dir, target.agent_dir)
    m1, m2 = source.tabular_model(gamma=gamma), target.tabular_model(gamma=gamma)
    V1, Q1 = cg.value_iteration(m1.mdp, m1.reward)
    policy = cg.greedy_policy(Q1)

    def rollout(env):
        s, _ = env.reset(seed=0)
        ret, discount = 0.0, 1.0
        for _ in range(50):
            s, r, terminated, truncated, _ = env.step(int(policy[s].argmax()))
            ret += discount * r
            discount *= gamma
            if terminated or truncated:
                return ret, terminated, env.unwrapped.grid.get(*env.unwrapped.agent_pos)
        raise AssertionError("the policy did not end the episode in 50 steps")

    ret1, done1, cell1 = rollout(source)
    assert done1 and cell1.type == "goal"
    assert ret1 == pytest.approx(V1[source.start_state], abs=1e-12)
    ret2, _, _ = rollout(target)
    V2_pi = cg.policy_evaluation(m2.mdp, policy, m2.reward)
    assert ret2 == pytest.approx(V2_pi[target.start_state], abs=1e-12)
    # The detour around DistShift1's lava is longer than DistShift2's optimum needs.
    V2, _ = cg.value_iteration(m2.mdp, m2.reward)
    assert V2[target.start_state] > V2_pi[target.start_state] + 1e-6


def test_doors_and_keys_are_part_of_the_state():
    env = _tabular("MiniGrid-DoorKey-5x5-v0")
    base = env.unwrapped
    n_cells = sum(o is None or o.type != "wall" for o in base.grid.grid)
    assert env.observation_space.n > 4 * n_cells  # more than cells x directions
    mdp, reward, _ = env.tabular_model(gamma=0.9)
    _, Q = cg.value_iteration(mdp, reward)
    policy = cg.greedy_policy(Q)
    s, _ = env.reset(seed=3)
    actions = []
    for _ in range(40):
        a = int(policy[s].argmax())
        actions.append(a)
        s, r, terminated, _, _ = env.step(a)
        if terminated:
            break
    assert terminated and r == 1.0
    assert {3, 5} <= set(actions)  # picked up the key, opened the door


def test_fourrooms_model_is_fast_and_a_random_layout_needs_a_seed():
    with pytest.raises(ValueError, match="pass seed="):
        MiniGridTabular(gym.make("MiniGrid-FourRooms-v0"))
    a, b = (MiniGridTabular(gym.make("MiniGrid-FourRooms-v0"), seed=k) for k in (0, 1))
    assert a.observation_space.n > 900
    assert a.reset(seed=5)[0] == a.reset(seed=6)[0] == a.start_state  # the layout seed wins
    assert (a.start_state, a.observation_space.n) != (
        b.start_state,
        b.observation_space.n,
    ) or not np.array_equal(a.next_state, b.next_state)


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
@pytest.mark.parametrize(
    "env_id", ["MiniGrid-DistShift1-v0", "MiniGrid-FourRooms-v0", "MiniGrid-DoorKey-5x5-v0"]
)
def test_env_checkers_pass(env_id):
    check_env(_tabular(env_id), skip_render_check=True)
    sb3_check_env(_tabular(env_id), warn=True)


def test_recreated_from_spec_and_set_state_restarts_the_step_count():
    env = _tabular("MiniGrid-DoorKey-5x5-v0")
    again = gym.make(env.spec)
    np.testing.assert_array_equal(again.get_wrapper_attr("next_state"), env.next_state)
    env.reset(seed=0)
    for _ in range(10):
        env.step(0)
    env.set_state(env.start_state)
    assert env.unwrapped.step_count == 0


@pytest.mark.parametrize(
    ("make", "error", "match"),
    [
        (
            lambda: MiniGridTabular(gym.make("MiniGrid-DoorKey-6x6-v0"), seed=0, max_states=100),
            ValueError,
            "max_states",
        ),
        (lambda: MiniGridTabular(gym.make("MiniGrid-UnlockPickup-v0"), seed=0), ValueError, "'box'"),
        (
            lambda: MiniGridTabular(_DoneEnds(size=5)),
            ValueError,
            "termination convention",
        ),
        (lambda: MiniGridTabular(gym.make("MiniGrid-Empty-5x5-v0"), seed=-1), ValueError, "seed must be"),
        (
            lambda: MiniGridTabular(gym.make("MiniGrid-Empty-5x5-v0"), max_states=0),
            ValueError,
            "max_states must",
        ),
        (lambda: MiniGridTabular(gym.make("FrozenLake-v1")), TypeError, "MiniGrid environment"),
    ],
    ids=["too-many-states", "box", "terminating-done", "seed", "max-states-arg", "not-minigrid"],
)
def test_refusals_are_clear(make, error, match):
    # _DoneEnds terminates on "done", which leaves the agent where it is: that state is
    # then entered both by terminating and by ordinary steps.
    with pytest.raises(error, match=match):
        make()


class _DoneEnds(EmptyEnv):
    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward, terminated or int(action) == 6, truncated, info


def test_an_env_that_terminates_on_a_door_is_modelled():
    # Unlock ends when the door opens: the open-door state is terminal, entered only so.
    env = MiniGridTabular(gym.make("MiniGrid-Unlock-v0"), seed=0)
    mdp, reward, _ = env.tabular_model(gamma=0.9)
    assert mdp.terminal.sum() >= 1
    assert (reward[~mdp.terminal].max(axis=1) > 0).sum() >= 1
    ce.check_tabular_model(env, pairs=500, seed=0)
