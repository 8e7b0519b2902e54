"""The Ray backend of the sweep runner and of parallel collection, against serial.

Ray starts once for this module (about 10 s here, two CPUs); the module is one xdist
group, so ``make test`` (``--dist loadgroup``) never starts two Ray instances. The job
functions live in ``_sweep_jobs`` and the workers import them (this folder is put on
their PYTHONPATH)."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

ray = pytest.importorskip("ray")

from _sweep_jobs import always_die, die_once, estimate, fail, nap, square  # noqa: E402

import centroid_gym as cg  # noqa: E402
from centroid_gym.experiments.sweep import run_sweep  # noqa: E402

pytestmark = pytest.mark.xdist_group("ray")


@pytest.fixture(scope="module", autouse=True)
def ray_session():
    here = str(Path(__file__).resolve().parent)
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = here if not old else here + os.pathsep + old  # workers inherit it
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()
    if old is None:
        os.environ.pop("PYTHONPATH", None)
    else:
        os.environ["PYTHONPATH"] = old


def table(results) -> bytes:
    """A written table: what a benchmark builds from the results."""
    return "\n".join(f"{r.key} {r.status} {r.result!r}" for r in results).encode()


def test_serial_and_ray_write_the_same_table_and_the_same_records(tmp_path):
    jobs = [{"seed": s, "model": m} for s in range(4) for m in ("mce", "birl")]
    serial = run_sweep(estimate, jobs, out_dir=tmp_path / "serial")
    on_ray = run_sweep(estimate, jobs, out_dir=tmp_path / "ray", backend="ray", workers=2)
    assert table(serial) == table(on_ray)
    assert table(run_sweep(estimate, jobs, backend="ray", batch=3)) == table(serial)  # 3 jobs a task
    for r in serial:
        a = (tmp_path / "serial" / f"{r.key}.json").read_text()
        b = (tmp_path / "ray" / f"{r.key}.json").read_text()
        assert a.split('"seconds"')[0] == b.split('"seconds"')[0]  # all but the timing


def test_a_killed_worker_is_retried_and_failures_are_reported(tmp_path):
    marks = tmp_path / "calls"
    marks.mkdir()
    jobs = [{"x": x, "dir": str(tmp_path), "calls": str(marks)} for x in range(2)]
    res = run_sweep(die_once, jobs, backend="ray", max_retries=2)
    assert [r.result for r in res] == [{"x": x} for x in range(2)]
    assert len(list(marks.iterdir())) == 4  # each job: one attempt killed, one retry
    failed = run_sweep(always_die, [{"x": 0, "calls": str(marks)}], backend="ray", max_retries=1)
    assert failed[0].status == "failed" and "max_retries=1" in failed[0].error
    assert "Worker" in failed[0].error or "worker" in failed[0].error
    assert len(list(marks.glob("0-*"))) == 2 + 2  # one attempt + one retry
    raised = run_sweep(fail, [{"x": 5}, {"x": 6}], backend="ray")
    assert [r.error for r in raised] == ["ValueError: boom 5", "ValueError: boom 6"]


def test_workers_bounds_the_jobs_running_at_a_time():
    res = run_sweep(nap, [{"s": 0.1, "i": i} for i in range(4)], backend="ray", workers=1)
    spans = sorted((r.result["start"], r.result["end"]) for r in res)
    assert all(b[0] >= a[1] for a, b in itertools.pairwise(spans))  # never two at once


def test_a_ray_sweep_resumes_from_the_records_of_another_run(tmp_path):
    marks = tmp_path / "calls"
    marks.mkdir()
    jobs = [{"x": x, "calls": str(marks)} for x in range(4)]
    run_sweep(square, jobs[:2], out_dir=tmp_path / "out")
    res = run_sweep(square, jobs, out_dir=tmp_path / "out", backend="ray")
    assert [r.resumed for r in res] == [True, True, False, False]
    assert sorted(p.name.split("-")[0] for p in marks.iterdir()) == ["0", "1", "2", "3"]
    assert [r.result["y"] for r in res] == [0, 1, 4, 9]


def test_collect_is_the_same_for_every_worker_count_and_backend():
    env = gym.make("FrozenLake-v1")  # slippery: the environment's own stream matters
    pi = np.full((16, 4), 0.25)
    opts = {"n_episodes": 90, "seed": 11, "episodes_per_shard": 20}
    serial = cg.collect_shards(env, pi, **opts)
    assert len(serial) == 90 and serial.metadata["n_shards"] == 5
    for workers in (1, 2):
        assert cg.collect_shards(env, pi, backend="ray", workers=workers, **opts) == serial
    counts = cg.collect_counts(env, pi, backend="ray", workers=2, **opts)
    assert counts == cg.Counts(**{**vars(cg.Counts.from_demonstrations(serial)), "metadata": serial.metadata})
    assert cg.collect(env, pi, n_episodes=30, seed=2, backend="ray") == cg.collect(
        env, pi, n_episodes=30, seed=2, workers=3
    )


def test_collect_refuses_an_environment_its_spec_cannot_rebuild():
    class Plain(gym.Wrapper):  # not RecordConstructorArgs: the spec does not know it
        pass

    env = Plain(gym.make("FrozenLake-v1"))
    with pytest.raises(ValueError, match="re-creates the environment on each worker"):
        cg.collect(env, np.full((16, 4), 0.25), n_episodes=5, backend="ray")


def test_the_transfer_benchmark_writes_the_same_tables_on_both_backends(tmp_path):
    # The transfer benchmark's jobs (a small scenario, two seeds) through both backends:
    # the written tables must be the same bytes (only the times file may differ).
    import importlib.util

    root = Path(__file__).resolve().parent.parent
    spec = importlib.util.spec_from_file_location("transfer_bench", root / "benchmarks" / "transfer.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    # Two rounds of HMC's chains (a chain continued on another worker), at a budget that runs quickly.
    bench.QUICK_HMC_BUDGET = {"warmup": 2, "n_draws": 4, "max_draws": 8}
    args = ["--quick", "--scenarios", "start-shift-opt", "--seeds", "2"]
    assert bench.main([*args, "--out", str(tmp_path / "serial")]) == 0
    assert bench.main([*args, "--out", str(tmp_path / "ray"), "--backend", "ray", "--workers", "2"]) == 0
    for name in ("transfer_quick.md", "transfer_summary_quick.md", "transfer_quick.json"):
        assert (tmp_path / "serial" / name).read_bytes() == (tmp_path / "ray" / name).read_bytes(), name
    assert "start-shift-opt" in (tmp_path / "serial" / "transfer_quick.md").read_text()
