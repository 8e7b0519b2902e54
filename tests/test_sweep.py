"""The sweep runner, serial backend: order, records, resume, failures, bad input.
(The Ray backend is tested in test_ray_backend.py, which starts Ray once.)"""

from __future__ import annotations

import builtins
import json

import pytest
from _sweep_jobs import estimate, fail, square

from centroid_gym.experiments import sweep
from centroid_gym.experiments.sweep import job_key, run_sweep


def calls(folder) -> dict[int, int]:
    out: dict[int, int] = {}
    for p in folder.iterdir():
        x = int(p.name.split("-")[0])
        out[x] = out.get(x, 0) + 1
    return out


def test_results_come_back_in_job_order_and_are_recorded(tmp_path):
    jobs = [{"x": x} for x in (3, 1, 2)]
    res = run_sweep(square, jobs, out_dir=tmp_path / "out")
    assert [r.result for r in res] == [{"x": 3, "y": 9}, {"x": 1, "y": 1}, {"x": 2, "y": 4}]
    assert all(r.ok and not r.resumed and r.error is None for r in res)
    record = json.loads((tmp_path / "out" / f"{job_key({'x': 3})}.json").read_text())
    assert record["job"] == {"x": 3} and record["result"] == {"x": 3, "y": 9}
    assert record["fn"] == "_sweep_jobs:square"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(f"{r.key}.json" for r in res)


def test_keys_are_stable_canonical_hashes_or_explicit():
    assert job_key({"a": 1, "b": [1, 2]}) == job_key({"b": [1, 2], "a": 1})
    assert job_key({"a": 1}) != job_key({"a": 2})
    assert job_key({"a": 1, "key": "run-7"}) == "run-7"
    with pytest.raises(ValueError, match="job\\['key'\\] must be"):
        job_key({"key": "../escape"})
    with pytest.raises(ValueError, match="same key"):
        run_sweep(square, [{"x": 1}, {"x": 1}])


def test_an_interrupted_sweep_resumes_without_rerunning_done_jobs(tmp_path):
    out, marks, stop = tmp_path / "out", tmp_path / "calls", tmp_path / "stop"
    marks.mkdir()
    stop.mkdir()
    (stop / "stop").touch()
    jobs = [{"x": x, "calls": str(marks), "stop": str(stop)} for x in range(6)]
    with pytest.raises(KeyboardInterrupt):
        run_sweep(square, jobs, out_dir=out)
    assert calls(marks) == {0: 1, 1: 1, 2: 1, 3: 1}  # 0-2 done and recorded, 3 interrupted
    assert len(list(out.glob("*.json"))) == 3
    (stop / "stop").unlink()
    res = run_sweep(square, jobs, out_dir=out)
    assert calls(marks) == {0: 1, 1: 1, 2: 1, 3: 2, 4: 1, 5: 1}
    assert [r.resumed for r in res] == [True, True, True, False, False, False]
    assert [r.result["y"] for r in res] == [x * x for x in range(6)]
    run_sweep(square, jobs, out_dir=out)  # everything done: nothing runs
    assert sum(calls(marks).values()) == 7


def test_failures_are_reported_with_their_error_and_not_recorded(tmp_path):
    res = run_sweep(fail, [{"x": 1}, {"x": 2}], out_dir=tmp_path)
    assert [r.status for r in res] == ["failed", "failed"]
    assert res[1].error == "ValueError: boom 2" and "raise ValueError" in res[1].traceback
    assert res[0].result is None and not list(tmp_path.glob("*.json"))  # a rerun tries again


def test_a_record_of_another_sweep_is_refused(tmp_path):
    run_sweep(square, [{"x": 2}], out_dir=tmp_path)
    with pytest.raises(ValueError, match="another sweep"):
        run_sweep(estimate, [{"x": 2}], out_dir=tmp_path)


def test_bad_arguments_name_themselves():
    with pytest.raises(TypeError, match="top-level function"):
        run_sweep(lambda job: job, [{"x": 1}])
    with pytest.raises(ValueError, match="backend must be one of"):
        run_sweep(square, [{"x": 1}], backend="dask")
    with pytest.raises(ValueError, match="address is for backend='ray'"):
        run_sweep(square, [{"x": 1}], address="auto")
    with pytest.raises(ValueError, match="workers"):
        run_sweep(square, [{"x": 1}], workers=0)
    with pytest.raises(TypeError, match=r"jobs\[1\] must be JSON-able"):
        run_sweep(square, [{"x": 1}, {"x": object()}])
    with pytest.raises(TypeError, match="jobs must be a list"):
        run_sweep(square, {"x": 1})
    res = run_sweep(sweep.job_key, [{"x": 1}])  # returns a str, not a dict
    assert res[0].error.startswith("TypeError: the job function must return a dict")


def test_without_ray_serial_works_and_ray_says_how_to_install(monkeypatch):
    real = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("No module named 'ray'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    assert run_sweep(square, [{"x": 4}])[0].result == {"x": 4, "y": 16}
    with pytest.raises(ImportError, match=r"pip install 'centroid-gym\[distributed\]'"):
        run_sweep(square, [{"x": 4}], backend="ray")


def test_cli_bench_passes_the_sweep_options_on_only_when_given(monkeypatch):
    from centroid_gym import cli

    seen = []
    monkeypatch.setattr(cli.subprocess, "call", lambda cmd, **kwargs: seen.append(cmd) or 0)
    assert cli.main(["bench", "sample-complexity", "--quick", "--backend", "ray", "--address", "auto",
                     "--workers", "3"]) == 0
    assert "--quick" in seen[-1]
    assert seen[-1][-6:] == ["--backend", "ray", "--address", "auto", "--workers", "3"]
    assert cli.main(["bench", "transfer", "--quick"]) == 0
    assert not {"--backend", "--address", "--workers"} & set(seen[-1])
