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
    saved = cg.Centroid.load(reward_file)
    np.testing.assert_array_equal(saved.reward, estimate_centroid(demos, model="birl").reward)
    assert saved.model == "birl" and saved.n_episodes == 3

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
    assert img.shape[1] > 2 * img.shape[0]  # expert + one panel per target discount, side by side
    assert img.std() > 0.05


def test_bench_runs_a_benchmark_script(tmp_path):
    out = tmp_path / "results"
    assert main(["bench", "sample-complexity", "--quick", "--out", str(out)]) == 0
    table = (out / "sample_complexity_quick.md").read_text()
    assert (out / "sample_complexity_quick.png").read_bytes()[:4] == b"\x89PNG"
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
        (["collect", "centroid_gym/GridWorld-v0", "--episodes", "0", "--out", "d.npz"], "--episodes"),
        (["transfer", "--scenario", "opt-reversed", "--seeds", "0"], "--seeds"),
        (["transfer", "--scenario", "opt-reversed", "--source", "FrozenLake-v1", "--budget", "0"],
         "--source"),
        (["transfer", "--scenario", "opt-reversed", "--budget", "0"], "--budget"),
        (["transfer", "--source", "FrozenLake-v1", "--target", "FrozenLake-v1", "--model", "opt",
          "--episodes", "0"], "--episodes"),
    ],
)
def test_errors_are_one_line_and_exit_2(tmp_path, monkeypatch, capsys, argv, needle):
    monkeypatch.chdir(tmp_path)
    try:
        status = main(argv)
    except SystemExit as exc:  # refused by argparse: usage line, then the error line
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"centroid-gym {argv[0]}: error:") and needle in last
    assert "Traceback" not in err


COMMANDS = [[], ["collect"], ["estimate"], ["transfer"], ["plot"], ["bench"], ["demo"]]


@pytest.mark.parametrize("command", COMMANDS)
def test_help_everywhere(capsys, command):
    with pytest.raises(SystemExit) as exc:
        main([*command, "--help"])
    assert exc.value.code == 0
    assert "usage: centroid-gym" in capsys.readouterr().out


def test_help_shows_every_default_and_every_option_has_help(monkeypatch):
    import argparse

    from centroid_gym.cli import _parser

    monkeypatch.setenv("COLUMNS", "1000")  # no line breaks inside "(default: ...)"

    parser = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        text = p.format_help()
        for action in p._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help text"
            if action.default not in (None, False, argparse.SUPPRESS) and action.option_strings:
                assert f"(default: {action.default})" in " ".join(text.split()), (name, action.dest)


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"centroid-gym {cg.__version__}"


# -- the defects of the hardening audit: one line, the right status, no traceback ---------
def _absurd_dataset(t):
    from centroid_gym._archive import write_archive

    header = {"format": "centroid-gym.demonstrations", "schema_version": 1, "n_states": 10**12,
              "n_actions": 10**3, "n_episodes": 1, "n_transitions": 1, "metadata": {}}
    arrays = {"states": np.zeros(1, np.uint8), "actions": np.zeros(1, np.uint8),
              "episode_starts": np.array([0, 1], np.uint8)}
    write_archive(t / "absurd.npz", header, arrays)
    return str(t / "absurd.npz")


def _a_file(t):
    (t / "plain").write_text("not a folder")
    return str(t / "plain" / "results")


CLI_DEFECTS = [
    ("unknown env id", lambda t: ["transfer", "--source", "NoSuchEnv-v0", "--target", "FrozenLake-v1",
                                  "--model", "opt"], 2, "cannot make environment 'NoSuchEnv-v0'"),
    ("deprecated env id", lambda t: ["collect", "CliffWalking-v0", "--out", str(t / "d.npz")], 2,
     "'CliffWalking-v0' is deprecated"),
    ("source and target spaces differ", lambda t: ["transfer", "--source", "FrozenLake-v1", "--target",
                                                   "CliffWalking-v1", "--model", "opt"], 2,
     "source and target have different state or action spaces: FrozenLake-v1 has 16 states"),
    ("bench into a folder that cannot exist", lambda t: ["bench", "sample-complexity", "--quick", "--out",
                                                         _a_file(t)], 2, "is not a writable folder"),
    ("sweep options for a benchmark not on the sweep runner",
     lambda t: ["bench", "speed", "--workers", "2", "--out", str(t)], 2,
     "--workers is for the benchmarks on the sweep runner (transfer, sample-complexity, sb3-transfer, "
     "bench-distributed), got 'speed'"),
    ("dataset with absurd sizes", lambda t: ["estimate", _absurd_dataset(t), "--model", "opt", "--out",
                                             str(t / "c.npz")], 2, "count table"),
    ("MiniGrid without --minigrid", lambda t: ["collect", "MiniGrid-Empty-5x5-v0", "--out", str(t / "d.npz")],
     2, "add --minigrid"),
    ("random layout without a seed", lambda t: ["collect", "MiniGrid-FourRooms-v0", "--minigrid", "--out",
                                                str(t / "d.npz")], 2, "pass --layout-seed N"),
    ("layout seed without MiniGrid", lambda t: ["collect", "FrozenLake-v1", "--layout-seed", "1", "--out",
                                                str(t / "d.npz")], 2, "--layout-seed"),
    ("an archive given as a policy", lambda t: ["collect", "FrozenLake-v1", "--policy", _absurd_dataset(t),
                                                "--out", str(t / "d.npz")], 2, "is an .npz archive"),
    ("a dataset given as a centroid", lambda t: ["transfer", "--centroid", _absurd_dataset(t), "--target",
                                                 "FrozenLake-v1"], 2, "is not a centroid file"),
    ("--demos without --model", lambda t: ["transfer", "--demos", "d.npz", "--target", "FrozenLake-v1"], 2,
     "--demos needs --model"),
    ("a learner under a budget", lambda t: ["transfer", "--centroid", "c.npz", "--target", "FrozenLake-v1",
                                            "--agent", "qlearning", "--budget", "1"], 2, "--budget needs"),
    ("scenario options with a file", lambda t: ["transfer", "--centroid", "c.npz", "--target",
                                                "FrozenLake-v1", "--seeds", "3"], 2,
     "cannot be combined with --seeds"),
]


@pytest.mark.parametrize(("argv", "status", "needle"), [c[1:] for c in CLI_DEFECTS],
                         ids=[c[0] for c in CLI_DEFECTS])
def test_cli_defects_give_one_line(tmp_path, monkeypatch, capsys, argv, status, needle):
    monkeypatch.chdir(tmp_path)
    assert main(argv(tmp_path)) == status
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith("centroid-gym ") and ": error: " in err and needle in err
    assert "Traceback" not in err and "\x1b[" not in err


def test_memory_error_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    import centroid_gym.centroids

    cg.Demonstrations(states=[0], actions=[0], episode_starts=[0, 1], n_states=2, n_actions=2).save(
        tmp_path / "d.npz"
    )

    def boom(*args, **kwargs):
        raise MemoryError("Unable to allocate 7.28 TiB for an array")

    monkeypatch.setattr(centroid_gym.centroids, "estimate_centroid", boom)
    assert main(["estimate", str(tmp_path / "d.npz"), "--model", "opt", "--out", str(tmp_path / "c")]) == 1
    assert capsys.readouterr().err == (
        "centroid-gym estimate: error: out of memory: Unable to allocate 7.28 TiB for an array\n"
    )


def test_bench_quick_never_writes_the_full_results(tmp_path, monkeypatch):
    import subprocess

    from centroid_gym import cli

    calls = []
    monkeypatch.setattr(subprocess, "call", lambda cmd, env: calls.append((cmd, env)) or 0)
    assert main(["bench", "transfer", "--quick", "--no-progress"]) == 0
    cmd, env = calls[0]
    results = cli._benchmarks_dir() / "results"
    assert cmd[-2] == "--out" and cmd[-1] == str((results / "quick").resolve()) and "--quick" in cmd
    assert env["TQDM_DISABLE"] == "1"  # the scripts' bars follow --no-progress
    assert main(["bench", "transfer"]) == 0
    assert calls[1][0][-1] == str(results.resolve()) and "--quick" not in calls[1][0]


def test_bench_failure_and_missing_source_tree(tmp_path, monkeypatch, capsys):
    import subprocess

    from centroid_gym import cli

    monkeypatch.setattr(subprocess, "call", lambda cmd, env: 3)
    assert main(["bench", "speed", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err.endswith("error: speed.py failed with exit status 3 (its messages are above)\n")
    # An installed package without the source tree says so in one line.
    monkeypatch.setattr(cli, "__file__", str(tmp_path / "site-packages" / "centroid_gym" / "cli.py"))
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "speed"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "source tree" in err and "clone the repository" in err
