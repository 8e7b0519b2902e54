"""ExpertRecorder and collect: faithful recording, termination and truncation, seeding,
convergence to the expert's policy, bad input."""

import warnings
from pathlib import Path
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest
import scipy.sparse as sp
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env

import centroid_gym as cg


class OffsetChain(gym.Env):
    """A Discrete env whose observations start at 10 and actions at -1: action -1 stays,
    0 moves right, 1 moves right with probability 0.5; the last state terminates."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, n: int = 6) -> None:
        self.n = n
        self.observation_space = spaces.Discrete(n, start=10)
        self.action_space = spaces.Discrete(3, start=-1)
        self._s = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._s = int(self.np_random.integers(0, 2))
        return self._s + 10, {"start": self._s}

    def step(self, action):
        a = int(action)
        if a == 0 or (a == 1 and self.np_random.random() < 0.5):
            self._s = min(self._s + 1, self.n - 1)
        terminated = self._s == self.n - 1
        return self._s + 10, float(terminated), terminated, False, {"s": self._s}


def independent_loop(make, seed: int, n_episodes: int, action_seed: int):
    """What a plain reset/step loop sees: (states, actions, starts, finals, terminated)."""
    env = make()
    rng = np.random.default_rng(action_seed)
    start = int(env.observation_space.start)
    states, actions, starts, finals, terms = [], [], [0], [], []
    for ep in range(n_episodes):
        obs, _ = env.reset(seed=seed if ep == 0 else None)
        while True:
            a = int(rng.integers(env.action_space.n)) + int(env.action_space.start)
            states.append(int(obs) - start)
            actions.append(a - int(env.action_space.start))
            obs, _, term, trunc, _ = env.step(a)
            if term or trunc:
                break
        starts.append(len(states))
        finals.append(int(obs) - start)
        terms.append(bool(term))
    return states, actions, starts, finals, terms


ENVS = {
    "frozenlake": lambda: gym.make("FrozenLake-v1", is_slippery=True),
    "cliffwalking": lambda: gym.make("CliffWalking-v1", max_episode_steps=30),
    "custom": lambda: gym.wrappers.TimeLimit(OffsetChain(), max_episode_steps=8),
}


@pytest.mark.parametrize("name", sorted(ENVS))
def test_recorder_sees_what_an_independent_loop_sees(name: str) -> None:
    expected = independent_loop(ENVS[name], seed=7, n_episodes=25, action_seed=3)
    states, actions, starts, finals, terms = expected
    recorder = cg.ExpertRecorder(ENVS[name]())
    rng = np.random.default_rng(3)
    space = recorder.action_space
    for ep in range(25):
        recorder.reset(seed=7 if ep == 0 else None)
        while True:
            a = int(rng.integers(space.n)) + int(space.start)
            _, _, term, trunc, _ = recorder.step(a)
            if term or trunc:
                break
    d = recorder.demonstrations()
    assert d.states.tolist() == states and d.actions.tolist() == actions
    assert d.episode_starts.tolist() == starts and d.final_states.tolist() == finals
    assert d.terminated.tolist() == terms
    assert d.metadata["seed"] == 7 and d.n_states == recorder.observation_space.n
    if name != "custom":
        assert d.metadata["env_id"] == recorder.spec.id
        assert gym.envs.registration.EnvSpec.from_json(d.metadata["env_spec"]).id == recorder.spec.id


def test_recorder_passes_everything_through_unchanged() -> None:
    plain, wrapped = OffsetChain(), cg.ExpertRecorder(OffsetChain())
    assert plain.reset(seed=4) == wrapped.reset(seed=4)
    for a in [1, 1, -1, 0, 1, 1, 0, 0]:
        out_plain, out_wrapped = plain.step(a), wrapped.step(a)
        assert out_plain == out_wrapped
        if out_plain[2]:
            break
    assert wrapped.observation_space == plain.observation_space and wrapped.action_space == plain.action_space


def test_recorder_passes_check_env() -> None:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*different from the unwrapped version")
        check_env(cg.ExpertRecorder(OffsetChain()), skip_render_check=True)
        check_env(cg.ExpertRecorder(gym.make("FrozenLake-v1").unwrapped), skip_render_check=True)
    # RecordConstructorArgs: the spec re-creates the recorder.
    env = cg.ExpertRecorder(gym.make("FrozenLake-v1"))
    assert isinstance(gym.make(env.spec), cg.ExpertRecorder)


def test_termination_and_truncation_follow_the_convention() -> None:
    # FrozenLake 4x4, not slippery: down, down goes 0 -> 4 -> 8; right from 4 falls into hole 5.
    rec = cg.ExpertRecorder(gym.make("FrozenLake-v1", is_slippery=False, max_episode_steps=3))
    rec.reset(seed=0)
    rec.step(1)
    _, _, term, _, _ = rec.step(2)  # 4 -> 5, a hole: terminated
    assert term
    rec.reset()
    for _ in range(3):
        _, _, term, trunc, _ = rec.step(0)  # left into the wall: stays at 0, truncated at 3
    assert trunc and not term
    rec.reset()
    rec.step(1)
    rec.reset()  # a reset in the middle ends the episode as truncated
    rec.reset()  # no step taken: no episode
    rec.step(2)
    d = rec.demonstrations()  # the running episode is included, truncated where it stands
    assert d.states.tolist() == [0, 4, 0, 0, 0, 0, 0]
    assert d.actions.tolist() == [1, 2, 0, 0, 0, 1, 2]
    assert d.episode_starts.tolist() == [0, 2, 5, 6, 7]
    assert d.final_states.tolist() == [5, 0, 4, 1]  # the hole is not a transition
    assert d.terminated.tolist() == [True, False, False, False]
    assert rec.n_episodes == 3 and rec.n_transitions == 7
    rec.clear()
    assert rec.demonstrations().n_transitions == 0


class Huge(gym.Env):
    """2^62 states: recording codes s * A + a exceed int64 and take the exact slow path."""

    observation_space = spaces.Discrete(2**62)
    action_space = spaces.Discrete(4)

    def reset(self, *, seed=None, options=None):
        self._s = 2**62 - 1
        return self._s, {}

    def step(self, action):
        self._s -= int(action) + 1
        return self._s, 0.0, self._s < 2**62 - 10, False, {}


def test_recorder_on_a_huge_state_space_is_exact() -> None:
    rec = cg.ExpertRecorder(Huge())
    rec.reset()
    for a in [3, 0, 2, 3]:
        rec.step(a)
    d = rec.demonstrations()
    top = 2**62 - 1
    assert d.states.tolist() == [top, top - 4, top - 5, top - 8] and d.actions.tolist() == [3, 0, 2, 3]
    assert d.final_states.tolist() == [top - 12] and d.terminated.tolist() == [True]


def test_recorder_bad_input() -> None:
    with pytest.raises(TypeError, match="state_fn"):
        cg.ExpertRecorder(gym.make("CartPole-v1"))
    rec = cg.ExpertRecorder(OffsetChain())
    with pytest.raises(ResetNeeded):
        rec.step(0)
    rec.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must be in the Discrete action space \[-1, 2\)"):
        rec.step(2)
    with pytest.raises(TypeError, match="action must be an integer"):
        rec.step(0.5)
    assert rec.n_transitions == 0  # nothing was recorded, nothing was stepped
    bad = cg.ExpertRecorder(gym.make("FrozenLake-v1"), state_fn=lambda env, obs: int(obs) + 16)
    with pytest.raises(ValueError, match="state_fn returned state 16"):
        bad.reset(seed=0)
    with pytest.raises(TypeError, match="state_fn must return an integer"):
        cg.ExpertRecorder(gym.make("FrozenLake-v1"), state_fn=lambda env, obs: "a").reset(seed=0)
    with pytest.raises(TypeError, match="n_states"):
        cg.ExpertRecorder(gym.make("CartPole-v1"), state_fn=lambda env, obs: 0)
    with pytest.raises(ValueError, match="n_states must equal"):
        cg.ExpertRecorder(gym.make("FrozenLake-v1"), n_states=17)


def test_recorder_with_a_state_fn_on_minigrid() -> None:
    import minigrid  # noqa: F401  (registers the environments)

    def state_fn(env, obs) -> int:
        u = env.unwrapped
        x, y = u.agent_pos
        return int((y * u.width + x) * 4 + u.agent_dir)

    env = gym.make("MiniGrid-Empty-5x5-v0")
    rec = cg.ExpertRecorder(env, state_fn=state_fn, n_states=5 * 5 * 4)
    rec.reset(seed=1)
    seen = []
    for a in [2, 1, 2, 0, 2]:  # forward, right, forward, left, forward
        u = env.unwrapped
        seen.append((u.agent_pos[1] * 5 + u.agent_pos[0]) * 4 + u.agent_dir)
        rec.step(a)
    d = rec.demonstrations()
    assert d.states.tolist() == seen and d.actions.tolist() == [2, 1, 2, 0, 2] and d.n_states == 100


# -- collect --------------------------------------------------------------------------------
def frozenlake_expert(model: str = "mce", temperature: float = 0.05):
    env = gym.make("FrozenLake-v1", is_slippery=True)
    mdp, reward, _ = cg.TabularMDP.from_env(env, gamma=0.95)
    return env, mdp, cg.expert_policy(mdp, reward, model=model, temperature=temperature)


def test_collect_same_seed_same_bytes(tmp_path: Path) -> None:
    env, _, pi = frozenlake_expert()
    a = cg.collect(env, pi, n_episodes=50, seed=11)
    b = cg.collect(gym.make("FrozenLake-v1", is_slippery=True), pi, n_episodes=50, seed=11, progress=True)
    a.save(tmp_path / "a.npz")
    b.save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert cg.collect(env, pi, n_episodes=50, seed=12) != a
    meta = a.metadata
    assert meta["seed"] == 11 and meta["n_episodes"] == 50 and meta["horizon"] is None
    assert meta["env_id"] == "FrozenLake-v1" and meta["expert"] == "policy array (16, 4)"
    assert meta["library_version"] == cg.__version__


def test_collect_deterministic_policy_matches_a_plain_loop() -> None:
    env, _, pi = frozenlake_expert(model="opt")
    d = cg.collect(env, pi, n_episodes=30, seed=5)
    plain = gym.make("FrozenLake-v1", is_slippery=True)
    states = []
    for ep in range(30):
        obs, _ = plain.reset(seed=5 if ep == 0 else None)
        done = False
        while not done:
            states.append(obs)
            obs, _, term, trunc, _ = plain.step(int(np.argmax(pi[obs])))
            done = term or trunc
    assert d.states.tolist() == states
    np.testing.assert_array_equal(d.actions, np.argmax(pi[d.states], axis=1))
    # The same expert as a callable gives the same episodes.
    again = cg.collect(env, lambda obs: int(np.argmax(pi[obs])), n_episodes=30, seed=5)
    assert again.states.tolist() == states


def test_collect_maps_indices_to_spaces_with_offsets() -> None:
    # Policy index 1 is the env's action 0 (start -1): always move right, 0..5 or 1..5.
    pi = np.zeros((6, 3))
    pi[:, 1] = 1.0
    d = cg.collect(OffsetChain(), pi, n_episodes=20, seed=2, horizon=100)  # no time limit: H is required
    assert np.all(d.actions == 1) and np.all(d.final_states == 5) and d.terminated.all()
    for states, _ in d:
        assert states.tolist() == list(range(states[0], 5)) and states[0] in (0, 1)


def test_empirical_action_frequencies_converge_to_the_expert() -> None:
    env, _, pi = frozenlake_expert(model="birl", temperature=0.02)
    d = cg.collect(env, pi, n_episodes=3000, seed=0)
    S, A = pi.shape
    counts = np.bincount(d.states * A + d.actions, minlength=S * A).reshape(S, A).astype(float)
    n_s = counts.sum(axis=1)
    visited = n_s >= 500
    assert visited.sum() >= 5
    # Hoeffding with a union bound over all (s, a): each |p_hat - p| is within this with
    # probability >= 1 - 1e-3; a sampler off by even a few percent fails it.
    delta = 1e-3
    bound = np.sqrt(np.log(2 * S * A / delta) / (2 * n_s[visited]))
    err = np.abs(counts[visited] / n_s[visited, None] - pi[visited])
    assert np.all(err <= bound[:, None])
    assert np.all(bound < 0.08)
    assert np.all(counts[pi == 0] == 0)  # an action of probability zero is never taken
    # The policy is far from uniform where visited, so the test has power.
    assert np.abs(pi[visited] - 0.25).max() > 0.3


def test_collect_horizon_truncates() -> None:
    env, _, pi = frozenlake_expert()
    d = cg.collect(env, pi, n_episodes=200, horizon=4, seed=1)
    lengths = d.episode_lengths
    assert lengths.max() == 4 and len(d) == 200
    assert not d.terminated[lengths == 4][~np.isin(d.final_states[lengths == 4], [5, 7, 11, 12, 15])].any()
    assert np.all(d.terminated[lengths < 4])
    assert d.metadata["horizon"] == 4
    # Truncating at H keeps exactly the first H steps of the same episodes.
    full = cg.collect(env, pi, n_episodes=1, seed=1)
    first = cg.collect(env, pi, n_episodes=1, seed=1, horizon=2)
    assert first.states.tolist() == full.states[:2].tolist()


def test_collect_with_an_sb3_model() -> None:
    from stable_baselines3 import PPO

    env = gym.make("FrozenLake-v1")
    model = PPO("MlpPolicy", env, seed=0, device="cpu", n_steps=64, batch_size=32)
    d = cg.collect(env, model, n_episodes=10, seed=3)
    table = model.predict(np.arange(16), deterministic=True)[0]
    np.testing.assert_array_equal(d.actions, table[d.states])
    assert "PPO" in d.metadata["expert"]
    s1 = cg.collect(env, model, n_episodes=40, seed=3, deterministic=False)
    s2 = cg.collect(env, model, n_episodes=40, seed=3, deterministic=False)
    assert s1 == s2 and len(np.unique(s1.actions)) > 1


def test_collect_bad_input_names_the_argument() -> None:
    env, _, pi = frozenlake_expert()
    with pytest.raises(ValueError, match="n_episodes"):
        cg.collect(env, pi, n_episodes=0)
    with pytest.raises(ValueError, match=r"policy must have shape \(16, 4\)"):
        cg.collect(env, pi[:, :3], n_episodes=1)
    bad = pi.copy()
    bad[3] = [0.5, 0.5, 0.5, 0.0]
    with pytest.raises(ValueError, match="each state of policy must sum to 1"):
        cg.collect(env, bad, n_episodes=1)
    with pytest.raises(TypeError, match="policy must be"):
        cg.collect(env, "expert", n_episodes=1)
    with pytest.raises(ValueError, match="action must be in"):
        cg.collect(env, lambda obs: 4, n_episodes=1)
    with pytest.raises(ValueError, match="horizon"):
        cg.collect(env, pi, n_episodes=1, horizon=0)
    with pytest.raises(TypeError, match="state_fn"):
        cg.collect(gym.make("CartPole-v1"), lambda obs: 0, n_episodes=1)
    with pytest.raises(TypeError, match="metadata"):
        cg.collect(env, pi, n_episodes=1, metadata={"x": {1, 2}})


# -- sample_demonstrations -----------------------------------------------------------------
def small_stochastic_mdp(*, sparse: bool = False) -> tuple[cg.TabularMDP, np.ndarray]:
    """4 states, 3 actions, random transitions with some zeros; a policy with a zero."""
    rng = np.random.default_rng(11)
    S, A = 4, 3
    P = rng.dirichlet(np.ones(S), size=(S, A))
    P[P < 0.1] = 0.0
    P /= P.sum(axis=2, keepdims=True)
    transitions = sp.csr_array(P.reshape(S * A, S)) if sparse else P
    pi = rng.dirichlet(np.ones(A), size=S)
    pi[0] = [0.7, 0.0, 0.3]
    return cg.TabularMDP(transitions, [0.1, 0.2, 0.3, 0.4], 0.9), pi


def next_states(demos: cg.Demonstrations) -> np.ndarray:
    """``(T,)`` the state after each transition: the next one of its episode, else the final state."""
    nxt = np.roll(demos.states, -1)
    ends = demos.episode_starts[1:][np.diff(demos.episode_starts) > 0] - 1
    nxt[ends] = demos.final_states[np.diff(demos.episode_starts) > 0]
    return nxt


def test_sample_demonstrations_same_seed_same_bytes() -> None:
    mdp, pi = small_stochastic_mdp()
    sparse, _ = small_stochastic_mdp(sparse=True)
    a = cg.sample_demonstrations(mdp, pi, n_episodes=50, horizon=20, seed=4)
    b = cg.sample_demonstrations(mdp, pi, n_episodes=50, horizon=20, seed=4)
    c = cg.sample_demonstrations(sparse, pi, n_episodes=50, horizon=20, seed=4)
    d = cg.sample_demonstrations(mdp, pi, n_episodes=50, horizon=20, seed=5)
    for field in ("states", "actions", "episode_starts", "final_states", "terminated"):
        assert getattr(a, field).tobytes() == getattr(b, field).tobytes()
        assert getattr(a, field).tobytes() == getattr(c, field).tobytes()  # dense and CSR alike
    assert a.states.tobytes() != d.states.tobytes()
    assert a.metadata["seed"] == 4 and a.metadata["horizon"] == 20 and a.metadata["n_episodes"] == 50


@pytest.mark.parametrize("sparse", [False, True])
def test_sample_demonstrations_frequencies_converge_to_the_model(sparse: bool) -> None:
    mdp, pi = small_stochastic_mdp(sparse=sparse)
    S, A = mdp.n_states, mdp.n_actions
    demos = cg.sample_demonstrations(mdp, pi, n_episodes=4000, horizon=10, seed=0)
    assert len(demos) == 4000 and demos.states.size == 40_000 and not demos.terminated.any()
    # Five binomial standard deviations at worst (p = 1/2), per state or state-action.
    starts = np.bincount(demos.states[demos.episode_starts[:-1]], minlength=S) / 4000
    assert np.abs(starts - mdp.initial).max() < 5 * np.sqrt(0.25 / 4000)
    counts = np.zeros((S, A))
    np.add.at(counts, (demos.states, demos.actions), 1)
    n_s = counts.sum(axis=1, keepdims=True)
    assert np.all(np.abs(counts / n_s - pi) < 5 * np.sqrt(0.25 / n_s))
    assert counts[0, 1] == 0  # probability zero: never drawn
    moves = np.zeros((S * A, S))
    np.add.at(moves, (demos.states * A + demos.actions, next_states(demos)), 1)
    n_sa = moves.sum(axis=1, keepdims=True)
    seen = n_sa[:, 0] > 0
    P = mdp.dense_transitions().reshape(S * A, S)
    assert seen.sum() == S * A - 1  # every pair but (0, 1)
    assert np.all(np.abs(moves[seen] / n_sa[seen] - P[seen]) < 5 * np.sqrt(0.25 / n_sa[seen]))
    assert np.all(moves[P == 0] == 0)


def test_sample_demonstrations_terminal_states_end_episodes() -> None:
    # Chain 0 -> 1 -> 2 -> 3 under action 1 ("right"), action 0 stays; 3 is terminal.
    S = 4
    P = np.zeros((S, 2, S))
    P[np.arange(S), 0, np.arange(S)] = 1.0
    P[np.arange(S), 1, np.minimum(np.arange(S) + 1, S - 1)] = 1.0
    terminal = np.arange(S) == S - 1
    right = np.tile([0.0, 1.0], (S, 1))
    mdp = cg.TabularMDP(P, np.eye(S)[0], 0.9, terminal=terminal)
    ended = cg.sample_demonstrations(mdp, right, n_episodes=3, horizon=10)
    np.testing.assert_array_equal(ended.episode_starts, [0, 3, 6, 9])
    np.testing.assert_array_equal(ended.states, [0, 1, 2] * 3)
    np.testing.assert_array_equal(ended.final_states, [3, 3, 3])
    np.testing.assert_array_equal(ended.terminated, [True, True, True])
    cut = cg.sample_demonstrations(mdp, right, n_episodes=2, horizon=2)
    np.testing.assert_array_equal(cut.states, [0, 1, 0, 1])
    np.testing.assert_array_equal(cut.final_states, [2, 2])
    np.testing.assert_array_equal(cut.terminated, [False, False])
    # Ending on the last step allowed is still termination; a terminal start is an empty episode.
    exact = cg.sample_demonstrations(mdp, right, n_episodes=1, horizon=3)
    assert exact.states.size == 3 and exact.terminated.tolist() == [True]
    empty = cg.sample_demonstrations(mdp.with_initial(S - 1), right, n_episodes=2, horizon=5)
    np.testing.assert_array_equal(empty.episode_starts, [0, 0, 0])
    np.testing.assert_array_equal(empty.final_states, [3, 3])
    assert empty.terminated.all()
    # Stochastic: random stops; no terminal state is ever a transition's state.
    half = np.full((S, 2), 0.5)
    mixed = cg.sample_demonstrations(mdp, half, n_episodes=300, horizon=6, seed=2)
    lengths = np.diff(mixed.episode_starts)
    assert not terminal[mixed.states].any()
    np.testing.assert_array_equal(mixed.terminated, terminal[mixed.final_states])
    assert np.all(lengths[~mixed.terminated] == 6) and mixed.terminated.any() and not mixed.terminated.all()


def test_sample_demonstrations_bad_input_names_the_argument() -> None:
    mdp, pi = small_stochastic_mdp()
    with pytest.raises(TypeError, match="mdp"):
        cg.sample_demonstrations(mdp.dense_transitions(), pi, n_episodes=2, horizon=3)
    with pytest.raises(ValueError, match="policy"):
        cg.sample_demonstrations(mdp, pi[:, :2], n_episodes=2, horizon=3)
    with pytest.raises(ValueError, match="policy"):
        cg.sample_demonstrations(mdp, pi * 2, n_episodes=2, horizon=3)
    with pytest.raises(ValueError, match="n_episodes"):
        cg.sample_demonstrations(mdp, pi, n_episodes=0, horizon=3)
    with pytest.raises(ValueError, match="horizon"):
        cg.sample_demonstrations(mdp, pi, n_episodes=2, horizon=0)
    with pytest.raises(TypeError, match="seed"):
        cg.sample_demonstrations(mdp, pi, n_episodes=2, horizon=3, seed=1.5)
