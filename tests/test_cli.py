"""The command line, run in-process on tiny problems in a temporary folder."""

from __future__ import annotations

import json

import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym.centroids import estimate_centroid
from centroid_gym.cli import main

GRID3 = json.dumps({"size": 3, "start": [0, 0], "reward": [[2, 2]]})
GRID3_REV = json.dumps({"size": 3, "start": [0, 0], "reward": [[2, 2]], "reversed": True})


def test_demo_writes_table_and_figure(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    table = (tmp_path / "demo" / "table.md").read_text()
    assert (tmp_path / "demo" / "policies.png").read_bytes()[:4] == b"\x89PNG"
    rows = [line.split("|") for line in table.splitlines() if line.startswith("| opt-reversed")]
    by_method = {(r[2].strip(), r[3].strip()): r for r in rows}
    # The centroid's suboptimality is in the table, as a number, for both target discounts.
    for g in ("0.7", "0.95"):
        subopt = float(by_method[(g, "centroid-opt")][4])
        assert 0.0 <= subopt <= 2.0
        assert float(by_method[(g, "oracle")][4]) == 0.0
        # The exact centroid is the best for the criterion it minimises (expected regret
        # under the paper's prior: exact values, so no method can beat it even by noise).
        prior = {m: float(r[5].split()[0]) for (g2, m), r in by_method.items() if g2 == g}
        assert prior["centroid-exact"] == min(prior.values())
    assert "centroid-opt" in out


def test_collect_estimate_transfer_round_trip(tmp_path, capsys):
    data = tmp_path / "demos.npz"
    code = main(["collect", "centroid_gym/GridWorld-v0", "--env-kwargs", GRID3, "--episodes", "3",
                 "--horizon", "6", "--gamma", "0.9", "--out", str(data)])
    assert code == 0
    demos = cg.Demonstrations.load(data)
    assert len(demos) == 3 and demos.n_transitions == 18 and (demos.n_states, demos.n_actions) == (9, 5)
    # The OPT expert goes right, right, down, down, then stays: every episode is the same.
    np.testing.assert_array_equal(demos.episode(0)[0], [0, 1, 2, 5, 8, 8])

    reward_file = tmp_path / "reward.npz"
    assert main(["estimate", str(data), "--model", "birl", "--out", str(reward_file)]) == 0
    with np.load(reward_file, allow_pickle=False) as z:
        np.testing.assert_array_equal(z["reward"], estimate_centroid(demos, model="birl").reward)
        assert json.loads(str(z["metadata"]))["model"] == "birl"

    table = tmp_path / "t.md"
    code = main(["transfer", "--source", "centroid_gym/GridWorld-v0", "--source-kwargs", GRID3,
                 "--target", "centroid_gym/GridWorld-v0", "--target-kwargs", GRID3_REV, "--model", "opt",
                 "--gamma", "0.9", "--episodes", "2", "--horizon", "6", "--methods", "centroid-opt",
                 "oracle", "--n-feasible", "20", "--out", str(table)])
    assert code == 0
    text = table.read_text()
    assert text in capsys.readouterr().out
    rows = {r.split("|")[3].strip(): r.split("|") for r in text.splitlines() if r.startswith("| custom")}
    assert set(rows) == {"centroid-opt", "oracle"} and float(rows["oracle"][4]) == 0.0


def test_plot_writes_panels(tmp_path):
    out = tmp_path / "panels.png"
    assert main(["plot", "--scenario", "opt-reversed", "--methods", "centroid", "--out", str(out)]) == 0
    from matplotlib.image import imread

    img = imread(out)
    assert img.shape[1] > 2.5 * img.shape[0]  # expert + one panel per target discount
    assert img.std() > 0.05


def test_bench_runs_a_benchmark_script(tmp_path):
    out = tmp_path / "results"
    assert main(["bench", "sample-complexity", "--quick", "--out", str(out)]) == 0
    table = (out / "sample_complexity.md").read_text()
    assert (out / "sample_complexity.png").read_bytes()[:4] == b"\x89PNG"
    rows = [r.split("|") for r in table.splitlines() if r.startswith("| MCE")]
    # The measured error stays below the theorem's bound at every N.
    assert rows and all(float(r[3]) < float(r[4]) for r in rows)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["estimate", "missing.npz", "--model", "opt", "--out", "r.npz"], "missing.npz"),
        (["collect", "NoSuchEnv-v0", "--out", "d.npz"], "NoSuchEnv-v0"),
        (["collect", "centroid_gym/GridWorld-v0", "--env-kwargs", "{size: 3}", "--out", "d.npz"],
         "--env-kwargs"),
        (["collect", "centroid_gym/GridWorld-v0", "--policy", "nope.npy", "--out", "d.npz"], "--policy"),
        (["transfer", "--source", "centroid_gym/GridWorld-v0"], "--scenario"),
        (["collect", "centroid_gym/GridWorld-v0", "--episodes", "0", "--out", "d.npz"], "n_episodes"),
        (["transfer", "--scenario", "opt-reversed", "--seeds", "0"], "--seeds"),
        (["transfer", "--scenario", "opt-reversed", "--source", "FrozenLake-v1", "--budget", "0"],
         "--source, --budget"),
        (["transfer", "--source", "FrozenLake-v1", "--target", "FrozenLake-v1", "--model", "opt",
          "--episodes", "0"], "n_episodes"),
    ],
)
def test_errors_are_one_line_and_exit_1(tmp_path, monkeypatch, capsys, argv, needle):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"centroid-gym {argv[0]}: error:") and needle in err
    assert "Traceback" not in err


COMMANDS = [[], ["collect"], ["estimate"], ["transfer"], ["plot"], ["bench"], ["demo"]]


@pytest.mark.parametrize("command", COMMANDS)
def test_help_everywhere(capsys, command):
    with pytest.raises(SystemExit) as exc:
        main([*command, "--help"])
    assert exc.value.code == 0
    assert "usage: centroid-gym" in capsys.readouterr().out
