"""The bad-input audit: every public boundary refuses bad input with a clear error.

One table of bad calls across the public API (constructors, planners, estimators,
wrappers, loaders, command line), each with the exception type expected and a fragment
its message must contain (naming the argument, the expectation or the value given).
Then a fuzz test of the dataset loader: random bytes, truncated and bit-flipped files
only ever raise the project's :class:`~centroid_gym.DatasetError`, or (a flip in bytes
that carry no data) load the very dataset that was saved: never a wrong answer quietly.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import zipfile
from collections.abc import Callable
from pathlib import Path

import centroid_envs as ce
import gymnasium as gym
import numpy as np
import pytest
import scipy.sparse as sp

import centroid_gym as cg
from centroid_gym.cli import main as cli_main

P2 = np.zeros((2, 2, 2))
P2[:, :, 0] = 1.0  # every (s, a) goes to state 0
MDP = cg.TabularMDP(P2, [1.0, 0.0], 0.9)
ZERO = np.zeros((2, 2))
HALF = np.full((2, 2), 0.5)
DEMOS = cg.Demonstrations(
    states=[0, 1, 0], actions=[1, 0, 1], episode_starts=[0, 2, 3], n_states=2, n_actions=2
)
EMPTY = cg.Demonstrations(states=[], actions=[], episode_starts=[0, 0], n_states=2, n_actions=2)


class CLIFailure(Exception):
    """The command line exited with a non-zero status; the message is its stderr."""


def cli(*argv: str) -> None:
    """Run ``centroid-gym argv``; raise :class:`CLIFailure` with stderr when it fails."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            status = cli_main(list(argv))
        except SystemExit as exc:  # argparse refuses the arguments themselves
            status = exc.code
    if status != 0:
        raise CLIFailure(err.getvalue())


def frozen_lake() -> gym.Env:
    return gym.make("FrozenLake-v1")


def from_minari_in(folder: Path, dataset_or_id: object) -> cg.Demonstrations:
    """``Demonstrations.from_minari`` with Minari's dataset folder set to ``folder``."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(folder)
    try:
        return cg.Demonstrations.from_minari(dataset_or_id)
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _not_a_dataset(tmp: Path) -> Path:
    path = tmp / "notes.npz"
    path.write_bytes(b"these are not demonstrations")
    return path


# (id, call taking the tmp folder, exception type, fragment of the message)
CASES: list[tuple[str, Callable[[Path], object], type[BaseException], str]] = [
    # -- TabularMDP --------------------------------------------------------------------
    (
        "mdp rows do not sum to 1",
        lambda t: cg.TabularMDP(np.full((2, 2, 2), 0.3), [1, 0], 0.9),
        ValueError,
        "(s, a) = (0, 0) sums to 0.6",
    ),
    (
        "mdp negative probability",
        lambda t: cg.TabularMDP(np.array([[[1.5, -0.5], [1, 0]], [[1, 0], [1, 0]]]), [1, 0], 0.9),
        ValueError,
        "must be non-negative",
    ),
    (
        "mdp NaN probability",
        lambda t: cg.TabularMDP(np.array([[[np.nan, 1], [1, 0]], [[1, 0], [1, 0]]]), [1, 0], 0.9),
        ValueError,
        "must be finite",
    ),
    (
        "mdp 2-D dense transitions",
        lambda t: cg.TabularMDP(np.eye(2), [1, 0], 0.9),
        ValueError,
        "shape (S, A, S)",
    ),
    (
        "mdp sparse wrong shape",
        lambda t: cg.TabularMDP(sp.csr_array(np.full((3, 2), 0.5)), [1, 0], 0.9),
        ValueError,
        "shape (S*A, S)",
    ),
    (
        "mdp gamma = 1",
        lambda t: cg.TabularMDP(P2, [1, 0], 1.0),
        ValueError,
        "gamma must be in [0, 1), got 1.0",
    ),
    ("mdp gamma as text", lambda t: cg.TabularMDP(P2, [1, 0], "0.9"), TypeError, "gamma"),
    ("mdp initial not a distribution", lambda t: cg.TabularMDP(P2, [0.5, 0.4], 0.9), ValueError, "sum 0.9"),
    ("mdp initial wrong length", lambda t: cg.TabularMDP(P2, [1, 0, 0], 0.9), ValueError, "shape (2,)"),
    (
        "mdp terminal state that does not loop",
        lambda t: cg.TabularMDP(P2, [1, 0], 0.9, terminal=[False, True]),
        ValueError,
        "terminal state 1 must loop on itself",
    ),
    ("with_initial out of range", lambda t: MDP.with_initial(5), ValueError, "in [0, 2), got 5"),
    (
        "from_env without a model",
        lambda t: cg.TabularMDP.from_env(gym.make("CartPole-v1")),
        TypeError,
        "tabular model",
    ),
    # -- planners ------------------------------------------------------------------------
    (
        "reward wrong shape",
        lambda t: cg.value_iteration(MDP, np.zeros((3, 2))),
        ValueError,
        "reward must have shape (2, 2), got shape (3, 2)",
    ),
    (
        "reward with NaN",
        lambda t: cg.plan(MDP, np.array([[np.nan, 0], [0, 0]])),
        ValueError,
        "reward must be finite",
    ),
    (
        "tol = 0",
        lambda t: cg.value_iteration(MDP, ZERO, tol=0),
        ValueError,
        "tol must be a finite number > 0",
    ),
    (
        "max_iter = 0",
        lambda t: cg.value_iteration(MDP, ZERO, max_iter=0),
        ValueError,
        "max_iter must be an integer >= 1",
    ),
    (
        "soft temperature 0",
        lambda t: cg.soft_value_iteration(MDP, ZERO, temperature=0),
        ValueError,
        "temperature",
    ),
    (
        "boltzmann temperature negative",
        lambda t: cg.boltzmann_policy(ZERO, temperature=-1),
        ValueError,
        "temperature must be a finite number > 0, got -1",
    ),
    ("greedy of a 1-D Q", lambda t: cg.greedy_policy(np.zeros(3)), ValueError, "Q must have shape (S, A)"),
    (
        "greedy with a negative atol (would pick action 0 whatever Q)",
        lambda t: cg.greedy_policy(np.array([[0.0, 5.0]]), atol=-1),
        ValueError,
        "atol must be a number >= 0, got -1",
    ),
    (
        "greedy of a Q with NaN (would pick action 0)",
        lambda t: cg.greedy_policy(np.array([[np.nan, 1.0]])),
        ValueError,
        "Q must not hold NaN, got NaN at (s, a) = (0, 0)",
    ),
    (
        "boltzmann of a Q with NaN (would return NaN)",
        lambda t: cg.boltzmann_policy(np.array([[1.0, np.nan]]), temperature=1.0),
        ValueError,
        "Q must be finite, got nan at (s, a) = (0, 1)",
    ),
    (
        "policy rows not summing to 1",
        lambda t: cg.policy_evaluation(MDP, np.full((2, 2), 0.4), ZERO),
        ValueError,
        "state 0 sums to 0.8",
    ),
    (
        "negative policy",
        lambda t: cg.occupancy(MDP, np.array([[1.5, -0.5], [1, 0]])),
        ValueError,
        "policy must be non-negative",
    ),
    ("policy as text", lambda t: cg.support(MDP, "uniform"), TypeError, "policy must be an array of numbers"),
    ("cost without budget", lambda t: cg.plan(MDP, ZERO, cost=ZERO), ValueError, "cost without a budget"),
    (
        "negative budget",
        lambda t: cg.plan(MDP, ZERO, cost=np.ones((2, 2)), budget=-1.0),
        ValueError,
        "budget must be a finite number >= 0",
    ),
    (
        "budget no policy meets",
        lambda t: cg.plan(MDP, ZERO, cost=np.ones((2, 2)), budget=0.0),
        ValueError,
        "infeasible",
    ),
    (
        "cost wrong shape",
        lambda t: cg.plan(MDP, ZERO, cost=np.ones((3, 2)), budget=1.0),
        ValueError,
        "cost must have shape (2, 2)",
    ),
    # -- experts and demonstrations ----------------------------------------------------------
    (
        "expert unknown model",
        lambda t: cg.expert_policy(MDP, ZERO, model="softmax"),
        ValueError,
        "model must be one of 'opt', 'mce', 'birl'",
    ),
    (
        "expert temperature 0",
        lambda t: cg.expert_policy(MDP, ZERO, model="mce", temperature=0),
        ValueError,
        "temperature",
    ),
    (
        "demos actions shorter than states",
        lambda t: cg.Demonstrations(
            states=[0, 1], actions=[0], episode_starts=[0, 2], n_states=2, n_actions=2
        ),
        ValueError,
        "actions must have the length of states (2)",
    ),
    (
        "demos state out of range",
        lambda t: cg.Demonstrations(
            states=[0, 2], actions=[0, 0], episode_starts=[0, 2], n_states=2, n_actions=2
        ),
        ValueError,
        "states must lie in [0, 2), got 2 at transition 1",
    ),
    (
        "demos offsets not from 0",
        lambda t: cg.Demonstrations(
            states=[0, 1], actions=[0, 0], episode_starts=[1, 2], n_states=2, n_actions=2
        ),
        ValueError,
        "episode_starts must run from 0",
    ),
    (
        "demos offsets decreasing",
        lambda t: cg.Demonstrations(
            states=[0, 1, 1], actions=[0, 0, 0], episode_starts=[0, 2, 1, 3], n_states=2, n_actions=2
        ),
        ValueError,
        "non-decreasing",
    ),
    (
        "demos fractional states",
        lambda t: cg.Demonstrations(
            states=[0.5, 1], actions=[0, 0], episode_starts=[0, 2], n_states=2, n_actions=2
        ),
        TypeError,
        "states must hold integers",
    ),
    (
        "demos metadata not JSON",
        lambda t: cg.Demonstrations(
            states=[0], actions=[0], episode_starts=[0, 1], n_states=2, n_actions=2, metadata={"f": object()}
        ),
        TypeError,
        "metadata must be JSON",
    ),
    (
        "subsample more than there are",
        lambda t: DEMOS.subsample(5, rng=np.random.default_rng(0)),
        ValueError,
        "at most the number of episodes (2), got 5",
    ),
    (
        "subsample with an int seed as rng",
        lambda t: DEMOS.subsample(1, rng=0),
        TypeError,
        "rng must be a numpy.random.Generator",
    ),
    (
        "concat of different sizes",
        lambda t: cg.Demonstrations.concat(
            [
                DEMOS,
                cg.Demonstrations(states=[0], actions=[0], episode_starts=[0, 1], n_states=3, n_actions=2),
            ]
        ),
        ValueError,
        "must share n_states and n_actions",
    ),
    (
        "load a missing file",
        lambda t: cg.Demonstrations.load(t / "missing.npz"),
        FileNotFoundError,
        "no demonstrations file",
    ),
    (
        "load a file that is not a dataset",
        lambda t: cg.Demonstrations.load(_not_a_dataset(t)),
        cg.DatasetError,
        "is not a demonstrations file",
    ),
    (
        "from_minari of an id not stored locally",
        lambda t: from_minari_in(t, "nothere/dataset-v0"),
        FileNotFoundError,
        "not found locally",
    ),
    (
        "from_minari of a number",
        lambda t: from_minari_in(t, 42),
        TypeError,
        "dataset_or_id must be a MinariDataset or a local dataset id, got 42",
    ),
    (
        "recorder on a Box observation space",
        lambda t: cg.ExpertRecorder(gym.make("CartPole-v1")),
        TypeError,
        "state_fn is required",
    ),
    (
        "collect zero episodes",
        lambda t: cg.collect(frozen_lake(), np.full((16, 4), 0.25), n_episodes=0),
        ValueError,
        "n_episodes must be an integer >= 1",
    ),
    (
        "collect with a policy of the wrong shape",
        lambda t: cg.collect(frozen_lake(), np.full((15, 4), 0.25), n_episodes=1),
        ValueError,
        "policy must have shape (16, 4)",
    ),
    # -- centroids ----------------------------------------------------------------------
    (
        "estimate unknown model",
        lambda t: cg.estimate_centroid(DEMOS, model="maxent"),
        ValueError,
        "got 'maxent'",
    ),
    (
        "estimate pi_min = 0",
        lambda t: cg.estimate_centroid(DEMOS, model="mce", pi_min=0),
        ValueError,
        "pi_min",
    ),
    (
        "estimate pi_min > 1",
        lambda t: cg.estimate_centroid(DEMOS, model="birl", pi_min=2),
        ValueError,
        "pi_min must lie in (0, 1], got 2",
    ),
    (
        "estimate from an array",
        lambda t: cg.estimate_centroid(np.zeros(3), model="opt"),
        TypeError,
        "demos must be a Demonstrations",
    ),
    (
        "estimate from no transitions",
        lambda t: cg.estimate_centroid(EMPTY, model="opt"),
        ValueError,
        "at least one transition",
    ),
    (
        "first_visit as text",
        lambda t: cg.estimate_centroid(DEMOS, model="opt", first_visit="yes"),
        TypeError,
        "first_visit must be a bool",
    ),
    (
        "exact OPT of a stochastic expert",
        lambda t: cg.exact_centroid(MDP, HALF, model="opt"),
        ValueError,
        "deterministic on the support",
    ),
    (
        "exact centroid of an array MDP",
        lambda t: cg.exact_centroid(P2, HALF, model="mce"),
        TypeError,
        "mdp must be a TabularMDP",
    ),
    (
        "sample_bound delta > 1",
        lambda t: cg.sample_bound(MDP, HALF, model="opt", horizon=5, delta=1.5),
        ValueError,
        "delta must lie in (0, 1)",
    ),
    (
        "sample_bound without epsilon",
        lambda t: cg.sample_bound(MDP, HALF, model="mce", horizon=5, delta=0.1),
        ValueError,
        "epsilon is required",
    ),
    (
        "visit_probability horizon 0",
        lambda t: cg.visit_probability(MDP, HALF, horizon=0),
        ValueError,
        "horizon must be an integer >= 1",
    ),
    (
        "transfer to an MDP of another size",
        lambda t: cg.transfer(DEMOS, cg.TabularMDP(np.full((3, 2, 3), 1 / 3), [1, 0, 0], 0.9), model="opt"),
        ValueError,
        "must agree",
    ),
    # -- wrappers -----------------------------------------------------------------------
    (
        "CentroidReward of the wrong shape",
        lambda t: cg.CentroidReward(frozen_lake(), np.zeros((15, 4))),
        ValueError,
        "(16, 4) to match the environment, got shape (15, 4)",
    ),
    (
        "CentroidReward with NaN",
        lambda t: cg.CentroidReward(frozen_lake(), np.full((16, 4), np.nan)),
        ValueError,
        "reward must be finite",
    ),
    (
        "CentroidReward on a Box action space",
        lambda t: cg.CentroidReward(gym.make("MountainCarContinuous-v0"), np.zeros((2, 2))),
        TypeError,
        "Discrete action space",
    ),
    (
        "CentroidReward step before reset",
        lambda t: cg.CentroidReward(frozen_lake(), np.zeros((16, 4))).step(0),
        RuntimeError,
        "before reset()",
    ),
    (
        "DynamicsShift with a repeated action",
        lambda t: ce.DynamicsShift(frozen_lake(), action_permutation=[0, 0, 1, 2]),
        ValueError,
        "must be a permutation of 0..3",
    ),
    (
        "DynamicsShift slip > 1",
        lambda t: ce.DynamicsShift(frozen_lake(), slip=1.5),
        ValueError,
        "slip must be in [0, 1], got 1.5",
    ),
    (
        "CostConstraint negative cost",
        lambda t: ce.CostConstraint(frozen_lake(), cost=-np.ones((16, 4)), budget=1.0),
        ValueError,
        "cost must be non-negative",
    ),
    # -- command line -------------------------------------------------------------------
    (
        "cli collect 0 episodes",
        lambda t: cli("collect", "FrozenLake-v1", "--episodes", "0", "--out", str(t / "d.npz")),
        CLIFailure,
        "argument --episodes: must be an integer >= 1, got '0'",
    ),
    (
        "cli collect unknown env",
        lambda t: cli("collect", "NoSuchEnv-v0", "--out", str(t / "d.npz")),
        CLIFailure,
        "cannot make environment 'NoSuchEnv-v0'",
    ),
    (
        "cli collect unknown policy",
        lambda t: cli("collect", "FrozenLake-v1", "--policy", "nonsense", "--out", str(t / "d.npz")),
        CLIFailure,
        "--policy must be",
    ),
    (
        "cli collect env-kwargs not an object",
        lambda t: cli("collect", "FrozenLake-v1", "--env-kwargs", "[1, 2]", "--out", str(t / "d.npz")),
        CLIFailure,
        "--env-kwargs must be a JSON object",
    ),
    (
        "cli estimate a file that is not a dataset",
        lambda t: cli("estimate", str(_not_a_dataset(t)), "--model", "opt", "--out", str(t / "r.npz")),
        CLIFailure,
        "is not a demonstrations file",
    ),
    (
        "cli estimate unknown model",
        lambda t: cli("estimate", str(t / "d.npz"), "--model", "maxent", "--out", str(t / "r.npz")),
        CLIFailure,
        "invalid choice: 'maxent'",
    ),
    ("cli transfer with nothing to transfer", lambda t: cli("transfer"), CLIFailure, "give --scenario NAME"),
]



# -- the hardening audit: silent changes of the caller's data, numerics, files ------------
def _stepped(env: gym.Env, action: object) -> object:
    """Reset ``env`` and take one step with ``action``."""
    env.reset(seed=0)
    return env.step(action)


def _centroid(**change: object) -> cg.Centroid:
    """A valid 2-state, 2-action Centroid with ``change`` applied to its fields."""
    fields: dict = dict(
        reward=np.array([[0.0, -1.0], [-0.5, -0.5]]), model="opt", support=np.array([True, False]),
        policy=np.array([[1.0, 0.0], [0.5, 0.5]]), counts=np.array([[3, 0], [0, 0]]), pi_min=1e-6,
        first_visit=False, exact=False, n_episodes=3,
    )
    fields.update(change)
    return cg.Centroid(**fields)


def _nested(depth: int) -> dict:
    root: dict = {}
    node = root
    for _ in range(depth):
        node["a"] = {}
        node = node["a"]
    return root


def _cyclic() -> dict:
    d: dict = {}
    d["self"] = d
    return d


def _complex_policy_file(t: Path) -> str:
    np.save(t / "p.npy", np.full((16, 4), 0.25 + 0.1j))
    return str(t / "p.npy")


COMPLEX_2x2 = np.array([[1 + 1j, 0], [0, 1]])

CASES += [
    # Complex numbers are refused, never cast to their real part.
    (
        "mdp complex dense transitions",
        lambda t: cg.TabularMDP(np.ones((2, 2, 2)) * (0.5 + 0.1j), [1, 0], 0.9),
        TypeError,
        "transitions must hold real numbers",
    ),
    (
        "mdp complex sparse transitions",
        lambda t: cg.TabularMDP(sp.csr_array(np.array([[1 + 1j, 0], [1, 0], [1, 0], [1, 0]])), [1, 0], 0.9),
        TypeError,
        "transitions must hold real numbers",
    ),
    ("value_iteration complex reward", lambda t: cg.value_iteration(MDP, COMPLEX_2x2), TypeError,
     "reward must hold real numbers"),
    (
        "policy_evaluation complex policy",
        lambda t: cg.policy_evaluation(MDP, HALF * (1 + 0j) + [[0.1j, 0], [0, 0]], ZERO),
        TypeError,
        "policy must hold real numbers",
    ),
    ("greedy_policy complex Q", lambda t: cg.greedy_policy(COMPLEX_2x2), TypeError,
     "Q must hold real numbers"),
    ("boltzmann complex Q", lambda t: cg.boltzmann_policy(COMPLEX_2x2, temperature=1.0), TypeError,
     "Q must hold real numbers"),
    (
        "CentroidReward complex reward",
        lambda t: cg.CentroidReward(frozen_lake(), np.full((16, 4), 1j)),
        TypeError,
        "reward must hold real numbers",
    ),
    ("Centroid complex reward", lambda t: _centroid(reward=COMPLEX_2x2), TypeError, "reward must hold real"),
    (
        "collect complex policy list",
        lambda t: cg.collect(frozen_lake(), [[0.25 + 0j] * 4] * 16, n_episodes=1),
        TypeError,
        "policy must hold real numbers",
    ),
    (
        "cli collect complex policy file",
        lambda t: cli(
            "collect", "FrozenLake-v1", "--policy", _complex_policy_file(t), "--out", str(t / "d.npz")
        ),
        CLIFailure,
        "must hold real numbers",
    ),
    # Actions: integers only, as everywhere else.
    ("DynamicsShift float action", lambda t: _stepped(ce.DynamicsShift(frozen_lake()), 1.7), TypeError,
     "action must be an integer"),
    (
        "CostConstraint float action",
        lambda t: _stepped(ce.CostConstraint(frozen_lake(), cost=np.ones((16, 4)), budget=1.0), 2.9),
        TypeError,
        "action must be an integer",
    ),
    (
        "DynamicsShift numpy float action",
        lambda t: _stepped(ce.DynamicsShift(frozen_lake(), slip=0.5), np.float64(1.0)),
        TypeError,
        "got float64",
    ),
    (
        "CentroidReward bool action",
        lambda t: _stepped(cg.CentroidReward(frozen_lake(), np.zeros((16, 4))), True),
        TypeError,
        "action must be an integer of the Discrete space, got True",
    ),
    ("ExpertRecorder bool action", lambda t: _stepped(cg.ExpertRecorder(frozen_lake()), True), TypeError,
     "action must be an integer of the Discrete action space, got True"),
    # Centroid: every field validated.
    ("Centroid NaN policy", lambda t: _centroid(policy=[[np.nan, 1], [0.5, 0.5]]), ValueError,
     "policy must be finite"),
    ("Centroid policy above 1", lambda t: _centroid(policy=[[2.0, 0], [0.5, 0.5]]), ValueError,
     "policy must hold probabilities in [0, 1], got 2.0 at (s, a) = (0, 0)"),
    ("Centroid float counts", lambda t: _centroid(counts=[[0.7, 0], [0, 0]]), TypeError,
     "counts must hold integers"),
    ("Centroid negative counts", lambda t: _centroid(counts=[[3, -1], [0, 0]]), ValueError,
     "counts must be non-negative, got -1 at (0, 1)"),
    ("Centroid float support", lambda t: _centroid(support=[0.3, 0.0]), TypeError,
     "support must be a bool array"),
    ("Centroid first_visit as text", lambda t: _centroid(first_visit="no"), TypeError,
     "first_visit must be True or False, got 'no'"),
    ("Centroid exact as int", lambda t: _centroid(exact=1), TypeError, "exact must be True or False"),
    # Numerics: options checked, overflow refused.
    ("occupancy max_iter = 0", lambda t: cg.occupancy(MDP, HALF, max_iter=0), ValueError,
     "max_iter must be an integer >= 1, got 0"),
    ("occupancy tol = -1", lambda t: cg.occupancy(MDP, HALF, tol=-1), ValueError,
     "tol must be a finite number > 0, got -1"),
    ("policy_evaluation tol as text", lambda t: cg.policy_evaluation(MDP, HALF, ZERO, tol="tight"), TypeError,
     "tol must be a positive number, got 'tight'"),
    ("policy_evaluation max_iter float", lambda t: cg.policy_evaluation(MDP, HALF, ZERO, max_iter=10.0),
     TypeError, "max_iter must be an integer"),
    ("boltzmann infinite Q", lambda t: cg.boltzmann_policy(np.array([[np.inf, 0.0]]), temperature=1.0),
     ValueError, "Q must be finite, got inf at (s, a) = (0, 0)"),
    ("value_iteration rewards that overflow", lambda t: cg.value_iteration(MDP, np.full((2, 2), 1e307)),
     ValueError, "beyond what float64 computes safely"),
    ("policy_evaluation rewards that overflow",
     lambda t: cg.policy_evaluation(MDP, HALF, np.full((2, 2), 1e307)), ValueError,
     "beyond what float64 computes safely"),
    ("soft_value_iteration huge temperature",
     lambda t: cg.soft_value_iteration(MDP, ZERO, temperature=1e308), ValueError, "temperature * log A"),
    ("Demonstrations deeply nested metadata", lambda t: DEMOS.__class__(
        states=[0], actions=[0], episode_starts=[0, 1], n_states=2, n_actions=2, metadata=_nested(5000)),
     ValueError, "metadata must nest at most 64"),
    ("Demonstrations metadata that contains itself", lambda t: DEMOS.__class__(
        states=[0], actions=[0], episode_starts=[0, 1], n_states=2, n_actions=2, metadata=_cyclic()),
     ValueError, "or it contains itself"),
    ("MiniGridTabular max_states on an empty room",
     lambda t: ce.MiniGridTabular(gym.make("MiniGrid-Empty-5x5-v0"), max_states=3), ValueError,
     "more than max_states=3"),
    # Files.
    ("save compress as text", lambda t: DEMOS.save(t / "d.npz", compress="yes"), TypeError,
     "compress must be a bool or a zlib level 1-9, got 'yes'"),
    ("save to the empty path", lambda t: DEMOS.save(""), ValueError, "path must name a file"),
    ("save in a missing folder", lambda t: DEMOS.save(t / "no" / "d.npz"), FileNotFoundError,
     "does not exist"),
    ("save onto a folder", lambda t: DEMOS.save(t), ValueError, "it is a folder"),
]


# -- the review of this round's public names ----------------------------------------------
def _fitted(d: int = 2) -> cg.LearnedCentroid:
    """A tiny fitted LearnedCentroid on ``d`` features and 2 actions."""
    x = np.random.default_rng(0).normal(size=(20, d))
    return cg.LearnedCentroid(hidden=(), max_epochs=1, val_fraction=0).fit(x, (x[:, 0] > 0).astype(int))


def _learned_step(action: object) -> object:
    """One step of CartPole under a LearnedCentroidReward, taking ``action``."""
    return _stepped(cg.LearnedCentroidReward(gym.make("CartPole-v1"), _fitted(4)), action)


def _mountain_car_bins(**kw: object) -> ce.DiscretizeObservation:
    return ce.DiscretizeObservation(gym.make("MountainCar-v0"), bins=3, **kw)


def _table_fn() -> Callable:
    """The lookup of a (9, 3) reward table through MountainCar's 3 x 3 bins."""
    return _mountain_car_bins().reward_fn(np.arange(27.0).reshape(9, 3))


def _sweep_job(job: dict) -> dict:
    return dict(job)


COUNTS = cg.Counts(every_visit=[[1, 0], [0, 1]], first_visit=[[1, 0], [0, 1]], n_episodes=1)

CASES += [
    # A negative action would index another action's reward; a float or bool action be cast.
    ("LearnedCentroid.reward negative action", lambda t: _fitted().reward(np.zeros(2), -1), ValueError,
     "action must lie in [0, 2), got -1"),
    ("LearnedCentroidReward float action", lambda t: _learned_step(1.7), TypeError,
     "action must be an integer of the Discrete action space, got 1.7"),
    ("LearnedCentroidReward bool action", lambda t: _learned_step(True), TypeError,
     "action must be an integer of the Discrete action space, got True"),
    ("DiscretizeObservation float action", lambda t: _stepped(_mountain_car_bins(), 1.7), TypeError,
     "action must be an integer of the Discrete action space, got 1.7"),
    ("DiscretizeObservation bool action", lambda t: _stepped(_mountain_car_bins(), True), TypeError,
     "action must be an integer of the Discrete action space, got True"),
    ("reward_fn negative action (would wrap to the last)", lambda t: _table_fn()(np.array([-0.5, 0.0]), -1),
     ValueError, "action must lie in [0, 3), got -1"),
    ("reward_fn float action (would be truncated)", lambda t: _table_fn()(np.array([-0.5, 0.0]), 1.7),
     TypeError, "action must be 1 integer(s), one per observation, got 1.7"),
    # Complex observations are refused, never cast to their real part.
    ("LearnedCentroid.fit complex obs",
     lambda t: cg.LearnedCentroid().fit(np.ones((4, 2)) + 1j, [0, 1, 0, 1]), TypeError,
     "obs must hold real numbers"),
    ("LearnedCentroid.fit text obs", lambda t: cg.LearnedCentroid().fit([["1.0", "2"]], [0]), TypeError,
     "obs must be an array of numbers"),
    ("LearnedCentroid.predict complex obs", lambda t: _fitted().predict(np.ones(2) + 1j), TypeError,
     "obs must hold real numbers"),
    ("LearnedCentroid.predict infinite obs", lambda t: _fitted().predict(np.array([np.inf, 0.0])),
     ValueError, "obs must be finite (not hold NaN or inf), got inf"),
    ("LearnedCentroid hidden of bools", lambda t: cg.LearnedCentroid(hidden=(True,)), TypeError,
     "hidden must be a sequence of ints >= 1, got (True,)"),
    ("LearnedCentroid NaN weight_decay", lambda t: cg.LearnedCentroid(weight_decay=float("nan")),
     ValueError, "weight_decay must be a finite number >= 0, got nan"),
    ("DiscretizeObservation complex low", lambda t: _mountain_car_bins(low=[-1 + 1j, -0.07]), TypeError,
     "low must hold real numbers"),
    ("DiscretizeObservation complex edges", lambda t: ce.DiscretizeObservation(
        gym.make("MountainCar-v0"), edges=[[0, 1 + 1j], [0, 1]]), TypeError,
     "edges[0] must hold real numbers"),
    ("DiscretizeObservation.index complex", lambda t: _mountain_car_bins().index(np.array([0.1 + 1j, 0.0])),
     TypeError, "observations must hold real numbers"),
    ("DiscretizeObservation.reward_fn complex",
     lambda t: _mountain_car_bins().reward_fn(np.zeros((9, 3)) + 1j), TypeError,
     "reward must hold real numbers"),
    ("quantile_edges complex", lambda t: ce.quantile_edges(np.zeros((3, 1)) + 1j, 2), TypeError,
     "observations must hold real numbers"),
    # Truthy strings and truncated numbers.
    ("Counts.table first_visit as text", lambda t: COUNTS.table(first_visit="yes"), TypeError,
     "first_visit must be True or False, got 'yes'"),
    ("collect_shards deterministic as text",
     lambda t: cg.collect_shards(frozen_lake(), np.full((16, 4), 0.25), n_episodes=1, deterministic="no"),
     TypeError, "deterministic must be True or False, got 'no'"),
    ("collect_shards progress as text",
     lambda t: cg.collect_shards(frozen_lake(), np.full((16, 4), 0.25), n_episodes=1, progress="yes"),
     TypeError, "progress must be True, False or None (automatic), got 'yes'"),
    ("evaluate_returns deterministic as text",
     lambda t: cg.evaluate_returns(_fitted(), frozen_lake(), deterministic="no"), TypeError,
     "deterministic must be True or False, got 'no'"),
    ("evaluate_returns float seed", lambda t: cg.evaluate_returns(_fitted(), frozen_lake(), seed=1.5),
     TypeError, "seed must be an integer, got 1.5"),
    ("noisy fractional n_actions (would be truncated)",
     lambda t: ce.noisy(ce.cartpole_controller, 2.7, 0.1, seed=0), TypeError,
     "n_actions must be an integer, got 2.7"),
    ("noisy controller not callable", lambda t: ce.noisy(3, 2, 0.1, seed=0), TypeError,
     "controller must be a callable"),
    ("control_variate_mean x_mean as text", lambda t: cg.control_variate_mean([1.0, 2.0], [1.0, 3.0], "2"),
     TypeError, "x_mean must be a number, got '2'"),
    ("control_variate_mean NaN x_mean", lambda t: cg.control_variate_mean([1.0, 2.0], [1.0, 3.0], np.nan),
     ValueError, "x_mean must be finite, got nan"),
    ("normalized_regret value as text", lambda t: cg.normalized_regret("1", 0.0, 2.0, 0.1), TypeError,
     "value must be a number, got '1'"),
    ("optimal_values tol = 0", lambda t: cg.optimal_values(MDP, np.zeros((1, 2, 2)), tol=0), ValueError,
     "tol must be a finite number > 0, got 0"),
    ("optimal_values max_iter = 0", lambda t: cg.optimal_values(MDP, np.zeros((1, 2, 2)), max_iter=0),
     ValueError, "max_iter must be an integer >= 1, got 0"),
    # Sweeps: a non-string key would become a string (1 and "1" would merge), out_dir named.
    ("Centroid.load of a number", lambda t: cg.Centroid.load(3), TypeError,
     "path must be a str or os.PathLike, got int 3"),
    ("Counts.load of a number", lambda t: cg.Counts.load(3), TypeError,
     "path must be a str or os.PathLike, got int 3"),
    ("collect_observations float action (would be truncated)",
     lambda t: cg.collect_observations(gym.make("CartPole-v1"), lambda obs: 1.7, n_episodes=1), TypeError,
     "policy must return one integer action, got array of shape () and dtype float64"),
    ("ObservationDataset final_observations of another shape (was reshaped)",
     lambda t: cg.ObservationDataset(observations=np.zeros((3, 2)), actions=[0, 1, 0],
                                     episode_starts=[0, 2, 3], final_observations=np.zeros(4),
                                     terminated=np.array([True, False]), n_actions=2),
     ValueError, "final_observations must be a finite (2, 2) array (one row per episode), got array"),
    ("ObservationDataset complex observations",
     lambda t: cg.ObservationDataset(observations=np.zeros((1, 2)) + 1j, actions=[0], episode_starts=[0, 1],
                                     final_observations=np.zeros((1, 2)), terminated=np.array([True]),
                                     n_actions=2),
     TypeError, "observations must hold real numbers"),
    ("exact_centroid of an empty support (the policy would be ignored)",
     lambda t: cg.exact_centroid(MDP, HALF, model="mce", support=[False, False]), ValueError,
     "support must hold at least one non-terminal state (where the expert is defined), got 0 state(s)"),
    ("run_sweep job with an int key", lambda t: cg.run_sweep(_sweep_job, [{1: "a"}]), TypeError,
     "jobs[0] must be JSON-able with str keys, got the key 1"),
    ("run_sweep nested int key", lambda t: cg.run_sweep(_sweep_job, [{"x": [{2: 0}]}]), TypeError,
     "got the key 2"),
    ("run_sweep out_dir a number", lambda t: cg.run_sweep(_sweep_job, [{}], out_dir=3), TypeError,
     "out_dir must be None or a folder path (str or os.PathLike), got 3"),
    ("run_sweep out_dir a file", lambda t: cg.run_sweep(_sweep_job, [{}], out_dir=_not_a_dataset(t)),
     ValueError, "out_dir must be a folder"),
]

def test_the_audit_covers_at_least_30_bad_inputs():
    assert len(CASES) >= 30
    assert len({case[0] for case in CASES}) == len(CASES)


@pytest.mark.parametrize(("call", "error", "fragment"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_refused_with_a_clear_error(call, error, fragment, tmp_path):
    with pytest.raises(error, match=re.escape(fragment)):
        call(tmp_path)


# -- fuzzing the dataset loader -----------------------------------------------------------
def _saved(tmp_path: Path) -> tuple[cg.Demonstrations, bytes]:
    rng = np.random.default_rng(0)
    lengths = rng.integers(0, 12, size=7)
    demos = cg.Demonstrations(
        states=rng.integers(0, 9, size=lengths.sum()),
        actions=rng.integers(0, 4, size=lengths.sum()),
        episode_starts=np.concatenate([[0], np.cumsum(lengths)]),
        n_states=9,
        n_actions=4,
        metadata={"env_id": "FrozenLake-v1", "seed": 0},
        final_states=rng.integers(0, 9, size=7),
        terminated=rng.random(7) < 0.5,
    )
    path = tmp_path / "good.npz"
    demos.save(path)
    return demos, path.read_bytes()


def _load_bytes(tmp_path: Path, data: bytes, name: str = "fuzz.npz"):
    path = tmp_path / name
    path.write_bytes(data)
    return cg.Demonstrations.load(path)


def test_loader_refuses_random_bytes_with_dataset_error(tmp_path):
    rng = np.random.default_rng(1)
    _, good = _saved(tmp_path)
    for size in [0, 1, 3, 22, 100, 1000, 5000]:
        for _ in range(5):
            with pytest.raises(cg.DatasetError):
                _load_bytes(tmp_path, rng.bytes(size))
    # Random bytes behind a real zip signature, and a zip's end record with random content.
    for _ in range(20):
        with pytest.raises(cg.DatasetError):
            _load_bytes(tmp_path, b"PK\x03\x04" + rng.bytes(int(rng.integers(0, 2000))))
        with pytest.raises(cg.DatasetError):
            _load_bytes(tmp_path, rng.bytes(int(rng.integers(0, 500))) + good[-22:])


def test_loader_refuses_every_truncation_with_dataset_error(tmp_path):
    _, good = _saved(tmp_path)
    for n in range(len(good)):
        with pytest.raises(cg.DatasetError):
            _load_bytes(tmp_path, good[:n])


def test_loader_bit_flips_raise_dataset_error_or_give_back_the_same_dataset(tmp_path):
    demos, good = _saved(tmp_path)
    rng = np.random.default_rng(2)
    positions = np.unique(
        np.concatenate([rng.integers(0, len(good) * 8, size=1500), np.arange(0, len(good) * 8, 37)])
    )
    refused = 0
    for bit in positions.tolist():
        data = bytearray(good)
        data[bit // 8] ^= 1 << (bit % 8)
        try:
            loaded = _load_bytes(tmp_path, bytes(data))
        except cg.DatasetError:
            refused += 1
            continue
        assert loaded == demos, f"flipping bit {bit} gave a different dataset without an error"
    assert refused > 0.5 * len(positions)  # most bytes carry data and checksums


def test_loader_refuses_foreign_and_newer_files_with_dataset_error(tmp_path):
    np.savez(tmp_path / "other.npz", states=np.arange(3))
    with pytest.raises(cg.DatasetError, match=r"header\.json"):
        cg.Demonstrations.load(tmp_path / "other.npz")
    _, good = _saved(tmp_path)
    src = zipfile.ZipFile(io.BytesIO(good))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zf:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "header.json":
                header = json.loads(data)
                header["schema_version"] += 1
                data = json.dumps(header).encode()
            zf.writestr(info.filename, data)
    with pytest.raises(cg.DatasetError, match="schema version"):
        _load_bytes(tmp_path, out.getvalue())


def test_recorder_data_is_unchanged_by_a_step_that_returns_a_bad_observation():
    class Escapes(gym.Env):
        """Three states; the second step returns observation 7, outside Discrete(3)."""

        observation_space = gym.spaces.Discrete(3)
        action_space = gym.spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.t = 0
            return 0, {}

        def step(self, action):
            self.t += 1
            return (1 if self.t == 1 else 7), 0.0, False, False, {}

    rec = cg.ExpertRecorder(Escapes())
    rec.reset(seed=0)
    rec.step(1)
    before = rec.demonstrations()
    with pytest.raises(ValueError, match="7"):
        rec.step(0)
    after = rec.demonstrations()
    assert after == before and after.n_transitions == 1 and after.final_states.tolist() == [1]
    assert rec.n_transitions == 1
    with pytest.raises(gym.error.ResetNeeded):  # the recorder no longer knows the state
        rec.step(0)
    rec.reset()  # recording goes on cleanly: the bad step left no trace
    rec.step(1)
    assert rec.demonstrations().episode_starts.tolist() == [0, 1, 2]


def test_sample_demonstrations_memory_follows_the_transitions_produced():
    import tracemalloc

    P = np.zeros((2, 2, 2))
    P[:, :, 1] = 1.0  # state 1 is terminal: every episode is one step long
    mdp = cg.TabularMDP(P, [1.0, 0.0], 0.9, terminal=[False, True])
    tracemalloc.start()
    try:
        d = cg.sample_demonstrations(mdp, HALF, n_episodes=1000, horizon=10**5, seed=0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert d.n_transitions == 1000 and d.episode_lengths.tolist() == [1] * 1000
    assert peak < 2**22, peak  # the old sampler reserved 1000 * 10^5 int64 twice: 1.6 GB
