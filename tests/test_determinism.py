"""Determinism: the same seed gives byte-identical saved demonstrations, identical
rewards and identical benchmark tables, in this process and in a fresh one; another
seed gives other bytes (so the checks can fail)."""

from __future__ import annotations

import hashlib
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import centroid_gym as cg
from centroid_gym import experiments
from centroid_gym.feasible import sample_feasible_rewards

ROOT = Path(__file__).resolve().parents[1]

# Collect stochastic (MCE) demonstrations on slippery FrozenLake and save them; print the
# file's SHA-256. Run here and in a fresh interpreter.
SCRIPT = """
import sys, hashlib, gymnasium as gym, centroid_gym as cg
env = gym.make("FrozenLake-v1", is_slippery=True)
model = cg.TabularMDP.from_env(env, gamma=0.9)
pi = cg.expert_policy(model.mdp, model.reward, model="mce", temperature=0.5)
demos = cg.collect(env, pi, n_episodes=40, horizon=30, seed=int(sys.argv[2]))
demos.save(sys.argv[1])
print(hashlib.sha256(open(sys.argv[1], "rb").read()).hexdigest())
"""


def _collect(path: Path, seed: int) -> str:
    env = gym.make("FrozenLake-v1", is_slippery=True)
    model = cg.TabularMDP.from_env(env, gamma=0.9)
    pi = cg.expert_policy(model.mdp, model.reward, model="mce", temperature=0.5)
    cg.collect(env, pi, n_episodes=40, horizon=30, seed=seed).save(path)
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_same_seed_gives_byte_identical_datasets(tmp_path):
    first = _collect(tmp_path / "a.npz", 7)
    assert _collect(tmp_path / "b.npz", 7) == first
    assert _collect(tmp_path / "c.npz", 8) != first
    # A fresh interpreter with another hash seed writes the same bytes.
    env = dict(os.environ, PYTHONHASHSEED="12345")
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path / "d.npz"), "7"],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        cwd=ROOT,
    )
    assert out.stdout.strip().splitlines()[-1] == first
    # Saving a loaded dataset gives the same bytes again.
    cg.Demonstrations.load(tmp_path / "a.npz").save(tmp_path / "e.npz")
    assert (tmp_path / "e.npz").read_bytes() == (tmp_path / "a.npz").read_bytes()


def test_same_seed_gives_identical_rewards(tmp_path):
    _collect(tmp_path / "a.npz", 3)
    _collect(tmp_path / "b.npz", 3)
    a, b = cg.Demonstrations.load(tmp_path / "a.npz"), cg.Demonstrations.load(tmp_path / "b.npz")
    for model in ("opt", "mce", "birl"):
        for first_visit in (False, True):
            ra = cg.estimate_centroid(a, model=model, first_visit=first_visit).reward
            rb = cg.estimate_centroid(b, model=model, first_visit=first_visit).reward
            assert ra.tobytes() == rb.tobytes()
    env = gym.make("FrozenLake-v1", is_slippery=True)
    model = cg.TabularMDP.from_env(env, gamma=0.9)
    pi = cg.expert_policy(model.mdp, model.reward, model="birl", temperature=0.5)
    draws = [
        sample_feasible_rewards(
            model.mdp, pi, model="birl", n=20, rng=np.random.default_rng(seed), temperature=0.5
        )
        for seed in (5, 5, 6)
    ]
    assert draws[0].tobytes() == draws[1].tobytes()
    assert draws[0].tobytes() != draws[2].tobytes()


def _verify_theory():
    """``benchmarks/verify_theory.py`` as a module (registered, as dataclasses need)."""
    name = "centroid_gym_benchmarks_verify_theory"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / "verify_theory.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


def _table_without_times(rows: list[dict]) -> list[tuple]:
    """The rows of a scenario summary without the wall-time columns (NaN-safe to compare)."""
    return [tuple((k, repr(v)) for k, v in row.items() if not k.startswith("seconds")) for row in rows]


def test_same_seed_gives_identical_benchmark_tables():
    scenario = experiments.get_scenario("opt-reversed")
    methods = ["centroid-opt", "centroid-birl", "mimic", "bc", "best-case", "oracle"]
    runs = [experiments.run_scenario(scenario, seed=s, methods=methods, n_feasible=20) for s in (4, 4, 5)]
    tables = [_table_without_times(experiments.summarize([r])) for r in runs]
    assert tables[0] == tables[1]
    # The seed reaches the random draws: another seed gives another table (the OPT
    # expert's demonstrations on the deterministic grid are the same for every seed,
    # the feasible rewards scoring them are not).
    assert tables[0] != tables[2]
    expected = [[r.expected_suboptimality for r in run.results] for run in runs]
    assert expected[0] == expected[1] and expected[0] != expected[2]
    # The theory report's tables (brute-force Monte Carlo) are a function of the seed too.
    vt = _verify_theory()
    reports = []
    for seed in (1, 1, 2):
        lines: list[str] = []
        vt.check_flats(2_000, np.random.default_rng(seed), lines, [], gamma=0.5)
        reports.append(lines)
    assert reports[0] == reports[1]
    assert reports[0] != reports[2]
