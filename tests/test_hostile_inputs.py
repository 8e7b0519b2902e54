"""Hostile inputs against the newer public surfaces: each test here failed before its fix
(silent wrong answers first, then lost work, resources and consistency)."""

from __future__ import annotations

import json
import math
import tracemalloc
import zipfile
from pathlib import Path

import centroid_envs as ce
import gymnasium as gym
import numpy as np
import pytest
from _sweep_jobs import mutate, not_a_number, square
from gymnasium import spaces

import centroid_gym as cg
from centroid_gym._archive import MAX_HEADER_VALUES, DatasetError, write_archive
from centroid_gym.cli import main
from centroid_gym.experiments.sweep import job_key, run_sweep


def _fitted(d: int = 2) -> cg.LearnedCentroid:
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(40, d))
    return cg.LearnedCentroid(hidden=(), max_epochs=2, val_fraction=0).fit(obs, (obs[:, 0] > 0).astype(int))


# -- 1. the learned centroid never returns NaN for a finite observation ------------------
def test_learned_centroid_refuses_what_float32_and_float64_cannot_hold():
    lc = _fitted()
    with pytest.raises(ValueError, match=r"float32"):
        lc.reward_table(np.array([[1e39, 0.0]]))
    with pytest.raises(ValueError, match=r"float32"):
        lc.reward(np.array([0.0, 1e39]), 1)
    env = cg.LearnedCentroidReward(ce.CartPolePhysics(), lambda obs, a: np.full(len(a), np.nan))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"returned nan"):
        env.step(0)
    actions = np.array([0, 1] * 10)
    with pytest.raises(ValueError, match=r"column 0 .*beyond float64"):  # the mean overflows
        cg.LearnedCentroid(hidden=(), max_epochs=1, val_fraction=0).fit(np.full((20, 1), 1.7e308), actions)
    spread = np.where(np.arange(20) % 2, 1e200, -1e200)[:, None]  # the variance overflows
    with pytest.raises(ValueError, match=r"column 0 .*beyond float64"):
        cg.LearnedCentroid(hidden=(), max_epochs=1, val_fraction=0).fit(spread, actions)


# -- 2. a budget next to costs of other sizes --------------------------------------------
def _one_state(cost: list[float], reward: list[float]) -> tuple[cg.TabularMDP, np.ndarray, np.ndarray]:
    A = len(cost)
    P = np.zeros((1, A, 1))
    P[0, :, 0] = 1.0
    return cg.TabularMDP(P, [1.0], 0.9), np.array([reward]), np.array([cost])


def test_a_small_budget_is_met_or_refused_with_the_true_minimum():
    # Every action costs at least 1e-8 per step: no policy costs less than 1e-8 / (1 - 0.9).
    mdp, reward, cost = _one_state([1e-8, 1.0], [0.0, 1.0])
    for budget in (5e-8, 1e-9):
        with pytest.raises(ValueError, match=r"infeasible: .* cost below 1e-07 "):
            cg.plan(mdp, reward, cost=cost, budget=budget)
    # Feasible, on the boundary: half of the 1e-8 action meets 5e-8 exactly.
    mdp, reward, cost = _one_state([0.0, 1e-8, 1.0], [0.0, 1.0, 2.0])
    pi = cg.plan(mdp, reward, cost=cost, budget=5e-8)
    spent = float(mdp.initial @ cg.policy_evaluation(mdp, pi, cost))
    assert spent <= 5e-8 * (1 + 1e-6)
    assert cg.policy_value(mdp, pi, reward) == pytest.approx(5.0, rel=1e-4)  # 0.5 / (1 - 0.9)


# -- 3. and 10. the documented form of a centroid ----------------------------------------
def _fields(**change: object) -> dict:
    fields: dict = dict(
        reward=np.array([[0.0, -1.0], [-0.5, -0.5]]), model="opt", support=np.array([True, False]),
        policy=np.array([[1.0, 0.0], [0.5, 0.5]]), counts=np.array([[3, 0], [0, 0]]), pi_min=1e-6,
        first_visit=False, exact=False, n_episodes=3,
    )
    fields.update(change)
    return fields


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"reward": [[5.0, -1.0], [-0.5, -0.5]]}, r"must lie in \[-1, 0\], got 5"),
        ({"reward": [[0.0, -1e300], [-0.5, -0.5]]}, r"must lie in \[-1, 0\], got -1e\+300"),
        ({"reward": [[-0.5, -1.0], [-0.5, -0.5]]}, "exactly 0 on the best action .* state 0"),
        ({"policy": [[0.0, 0.0], [0.5, 0.5]]}, "must sum to 1, got 0 in state 0"),
        ({"policy": [[1.0, 1.0], [0.5, 0.5]]}, "must sum to 1, got 2 in state 0"),
        ({"exact": True, "n_episodes": 0}, "exact=True.* zero counts"),
        ({"model": "mce", "reward": [[0.0, -20.0], [-13.8, -13.8]], "policy": [[1.0, 1e-6], [1e-6, 1e-6]]},
         r"must lie in \[-13.8155, 0\], got -20"),
        ({"model": "mce", "reward": [[0.0, math.log(1e-6)], [math.log(1e-6)] * 2],
          "policy": [[1, 1e-6], [0.5, 0.5]]},
         "outside the support"),
        ({"reward": np.zeros((0, 2)), "policy": np.zeros((0, 2)), "support": np.zeros(0, bool),
          "counts": np.zeros((0, 2), int)}, "at least one state"),
    ],
)
def test_centroid_refuses_values_outside_its_documented_form(change, needle):
    with pytest.raises(ValueError, match=needle):
        cg.Centroid(**_fields(**change))


def _rewrite(path: Path, header_change: dict, arrays_change: dict, drop: tuple[str, ...] = ()) -> None:
    """Write ``path`` again with its header and arrays changed (a forged or older file)."""
    with zipfile.ZipFile(path) as z:
        header = json.loads(z.read("header.json"))
        arrays = {n[:-4]: np.load(z.open(n)) for n in z.namelist() if n.endswith(".npy")}
    header.update(header_change)
    for key in ("members", *drop):
        header.pop(key)
    arrays.update(arrays_change)
    write_archive(path, header, arrays)


def test_centroid_load_refuses_a_file_outside_the_form(tmp_path):
    path = tmp_path / "c.npz"
    cg.Centroid(**_fields()).save(path)
    _rewrite(path, {}, {"reward": np.array([[5.0, -1.0], [-0.5, -0.5]])})
    with pytest.raises(DatasetError, match=r"invalid centroid: reward .* got 5"):
        cg.Centroid.load(path)


# -- 4. the source environment travels with the centroid ---------------------------------
def test_the_centroid_file_records_its_source_and_transfer_warns_on_another_one(tmp_path, capsys):
    data, cent = str(tmp_path / "d.npz"), str(tmp_path / "c.npz")
    assert main(["collect", "FrozenLake-v1", "--episodes", "5", "--out", data]) == 0
    assert main(["estimate", data, "--model", "opt", "--out", cent]) == 0
    source = cg.Centroid.load(cent).source
    assert source == {"env_id": "FrozenLake-v1", "env_kwargs": {"map_name": "4x4"}}
    capsys.readouterr()
    assert main(["transfer", "--centroid", cent, "--target", "FrozenLake-v1"]) == 0
    assert "warning" not in capsys.readouterr().err  # its own environment
    two_by_eight = json.dumps({"desc": ["SFFFFFFF", "FFFFFFFG"]})
    argv = ["transfer", "--centroid", cent, "--target", "FrozenLake-v1"]
    assert main([*argv, "--target-kwargs", two_by_eight]) == 0
    err = capsys.readouterr().err
    assert "warning: the centroid" in err and '"map_name": "4x4"' in err and "SFFFFFFF" in err
    assert main(["transfer", "--demos", data, "--model", "opt", "--target", "CliffWalking-v1"]) == 2  # S=48
    # A file of schema version 1 (no source) still loads, with an empty source.
    _rewrite(Path(cent), {"schema_version": 1}, {}, drop=("source",))
    assert cg.Centroid.load(cent).source == {}


# -- 5. and 14. counts: overflow, impossible tables, sum() ---------------------------------
def test_counts_refuse_overflow_and_impossible_tables():
    big = cg.Counts(every_visit=[[2**62, 0]], first_visit=[[1, 0]], n_episodes=1)
    with pytest.raises(ValueError, match=r"counts of \(s, a\) = \(0, 0\) overflow int64"):
        cg.Counts.total([big] * 4)
    with pytest.raises(ValueError, match=r"overflow int64"):
        big + big
    many = cg.Counts(every_visit=[[1, 0]], first_visit=[[1, 0]], n_episodes=2**62)
    with pytest.raises(ValueError, match=r"episodes in all, more than int64"):
        sum([many] * 4)
    with pytest.raises(ValueError, match=r"first_visit never counts its first visit"):
        cg.Counts(every_visit=[[5, 0]], first_visit=[[0, 0]], n_episodes=0)
    with pytest.raises(ValueError, match=r"int64"):
        cg.Counts(every_visit=[[2**62, 2**62]], first_visit=[[1, 0]], n_episodes=1)  # T = 2^63


def test_counts_sum_and_transfer_take_counts():
    rng = np.random.default_rng(3)
    demos = cg.Demonstrations(states=rng.integers(0, 3, 30), actions=rng.integers(0, 2, 30),
                              episode_starts=[0, 10, 30], n_states=3, n_actions=2)
    c = cg.Counts.from_demonstrations(demos)
    assert sum([c, c]) == c + c
    P = np.full((3, 2, 3), 1 / 3)
    mdp = cg.TabularMDP(P, [1.0, 0.0, 0.0], 0.9)
    np.testing.assert_array_equal(cg.transfer(c, mdp, model="mce"), cg.transfer(demos, mdp, model="mce"))


# -- 6. and 8. the sweep runner's records ---------------------------------------------------
def test_resume_validates_its_records(tmp_path):
    out = tmp_path / "out"
    job = {"x": 2}
    record = out / f"{job_key(job)}.json"
    run_sweep(square, [job], out_dir=out)
    good = json.loads(record.read_text())
    bad = (("result", "x"), ("result", None), ("seconds", "abc"), ("result", {"y": float("nan")}))
    for field, value in bad:
        record.write_text(json.dumps({**good, field: value}))
        with pytest.warns(RuntimeWarning, match=rf"{record.name}.* run again"):
            (res,) = run_sweep(square, [job], out_dir=out)
        assert res.result == {"x": 2, "y": 4} and not res.resumed
    record.write_text(json.dumps({**good, "version": 99}))
    with pytest.raises(ValueError, match=rf"{record.name}.*version 99"):
        run_sweep(square, [job], out_dir=out)


def test_a_function_that_mutates_its_job_resumes(tmp_path):
    jobs = [{"x": 1}, {"x": 2}]
    first = run_sweep(mutate, jobs, out_dir=tmp_path)
    again = run_sweep(mutate, jobs, out_dir=tmp_path)
    assert jobs == [{"x": 1}, {"x": 2}] and [r.job for r in first] == jobs
    assert all(r.resumed for r in again) and [r.result for r in again] == [{"y": 2}, {"y": 3}]


def test_a_nan_result_fails_instead_of_writing_non_standard_json(tmp_path):
    (res,) = run_sweep(not_a_number, [{"x": 1}], out_dir=tmp_path)
    assert not res.ok and "standard JSON" in res.error
    assert not list(tmp_path.glob("*.json"))


def test_an_address_without_a_cluster_is_a_refused_input(monkeypatch, tmp_path, capsys):
    import ray

    def no_cluster(*args: object, **kwargs: object) -> None:
        raise ConnectionError("Could not find any running Ray instance")

    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", no_cluster)
    with pytest.raises(ValueError, match=r"address='auto' reaches no Ray cluster"):
        run_sweep(square, [{"x": 1}], backend="ray", address="auto")
    argv = ["collect", "FrozenLake-v1", "--episodes", "2", "--out", str(tmp_path / "d.npz"),
            "--backend", "ray", "--address", "auto"]
    assert main(argv) == 2  # as a malformed address is
    assert "reaches no Ray cluster" in capsys.readouterr().err


# -- 7. discretisation ---------------------------------------------------------------------
class _Box(gym.Env):
    def __init__(self, d: int) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, (d,))
        self.action_space = spaces.Discrete(2)


@pytest.mark.parametrize(("d", "bins"), [(20, 10), (63, 2)])
def test_a_grid_that_int64_cannot_number_is_refused(d, bins):
    with pytest.raises(ValueError, match=rf"has {bins ** d} cells.*more than a Discrete space"):
        ce.DiscretizeObservation(_Box(d), bins=bins)
    assert ce.DiscretizeObservation(_Box(18), bins=10).n_states == 10**18


def test_edges_below_float_precision_are_refused_and_constant_columns_get_one_bin():
    with pytest.raises(ValueError, match=r"dimension 0 cannot be cut into 1000 bins"):
        ce.DiscretizeObservation(_Box(1), bins=1000, low=[1e9], high=[1e9 + 1e-6])
    obs = np.column_stack([np.full(6, 1e17), np.arange(6.0)])
    edges = ce.quantile_edges(obs, 3)
    assert np.all(np.diff(edges[0]) > 0) and edges[0][0] < 1e17 < edges[0][-1]


# -- 9. output paths are checked before the work ------------------------------------------
def test_the_command_line_checks_where_results_go_before_working(tmp_path, monkeypatch, capsys):
    import centroid_gym.recording

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("the work started before the output path was checked")

    cent = tmp_path / "c.npz"
    env = gym.make("FrozenLake-v1")
    model = cg.TabularMDP.from_env(env, gamma=0.9)
    demos = cg.collect(env, cg.plan(model.mdp, model.reward), n_episodes=3)
    cg.estimate_centroid(demos, model="opt").save(cent)
    monkeypatch.setattr(centroid_gym.recording, "collect", never)
    monkeypatch.setattr(cg, "train_sb3", never)
    capsys.readouterr()
    nowhere = str(tmp_path / "no" / "x.npz")
    assert main(["collect", "FrozenLake-v1", "--episodes", "3000", "--out", nowhere]) == 2
    assert "--out" in capsys.readouterr().err
    argv = ["transfer", "--centroid", str(cent), "--target", "FrozenLake-v1", "--agent", "dqn"]
    assert main([*argv, "--save-policy", "/dev/null"]) == 2
    err = capsys.readouterr().err
    assert "--save-policy" in err and "character device" in err
    assert main(["estimate", str(cent), "--model", "opt", "--out", str(tmp_path)]) == 2  # a folder


# -- 11. an episode that could never end ----------------------------------------------------
def test_collect_needs_a_horizon_where_the_env_has_no_time_limit():
    env = gym.make("CliffWalking-v1")  # no TimeLimit; always "up" never reaches the goal
    up = np.eye(4)[np.zeros(48, dtype=int)]
    for workers in (None, 1):
        with pytest.raises(ValueError, match=r"horizon must be given .*'CliffWalking-v1'"):
            cg.collect(env, up, n_episodes=1, workers=workers)
    assert cg.collect(env, up, n_episodes=2, horizon=5).n_transitions == 10


# -- 12. and 13. bounded loading --------------------------------------------------------------
def test_metadata_is_bounded_in_values_in_memory_and_on_load(tmp_path):
    many = {"m": [{}] * (MAX_HEADER_VALUES + 1000)}
    with pytest.raises(ValueError, match=rf"at most {MAX_HEADER_VALUES} values"):
        cg.Counts(every_visit=[[1]], first_visit=[[1]], n_episodes=1, metadata=many)
    path = tmp_path / "c.npz"
    cg.Counts(every_visit=[[1]], first_visit=[[1]], n_episodes=1).save(path)
    _rewrite(path, {"metadata": many}, {})
    assert path.stat().st_size < 2 * 2**20  # a small file
    with pytest.raises(DatasetError, match=r"header.json holds 1010[0-9]{2} JSON values, more than"):
        cg.Counts.load(path)


def test_counts_load_peaks_within_max_bytes(tmp_path):
    S, A = 20_000, 25
    every = np.zeros((S, A), dtype=np.int64)
    every[::7, 3] = 2
    first = np.minimum(every, 1)
    path = tmp_path / "c.npz"
    cg.Counts(every_visit=every, first_visit=first, n_episodes=1).save(path, compress=True)
    max_bytes = 2 * 8 * S * A  # exactly the two tables as int64
    tracemalloc.start()
    try:
        back = cg.Counts.load(path, max_bytes=max_bytes)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert back.n_transitions == int(every.sum())
    assert peak <= max_bytes + 2**20, (peak, max_bytes)  # the tables, and a read buffer


# -- 14. the learned centroid on an empty batch -----------------------------------------------
def test_learned_reward_of_an_empty_batch_is_empty():
    lc = _fitted()
    out = lc.reward(np.zeros((0, 2)), np.zeros(0, dtype=np.int64))
    assert out.shape == (0,) and out.dtype == np.float64
