"""argparse's refusals in one line, naming the command that refused and its --help."""

from __future__ import annotations

import pytest

from centroid_gym.cli import main


@pytest.mark.parametrize(
    ("argv", "prog", "needle"),
    [
        # A misplaced option: the subcommand's parser refuses it, not the top-level one.
        (["collect", "FrozenLake-v1", "--out", "d.npz", "--model", "opt"], "centroid-gym collect",
         "unrecognized arguments: --model opt"),
        (["estimate", "d.npz", "--model", "opt", "--out", "c.npz", "--target", "X"], "centroid-gym estimate",
         "unrecognized arguments: --target X"),
        (["transfer", "--scenario", "opt-reversed", "--gamma", "2"], "centroid-gym transfer",
         "argument --gamma: must be a number in [0, 1)"),
        (["transfer", "--centroid"], "centroid-gym transfer", "argument --centroid: expected one argument"),
        (["bench", "nope"], "centroid-gym bench", "argument name: invalid choice: 'nope'"),
        (["frobnicate"], "centroid-gym", "argument COMMAND: invalid choice: 'frobnicate'"),
        ([], "centroid-gym", "the following arguments are required: COMMAND"),
    ],
)
def test_argparse_errors_are_one_line_with_the_commands_help(capsys, argv, prog, needle):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err  # no usage block
    assert lines[0].startswith(f"{prog}: error: ") and needle in lines[0]
    assert lines[0].endswith(f"(see '{prog} --help')")


def test_bench_passes_out_jobs_to_the_scripts_that_resume(tmp_path, monkeypatch, capsys):
    import subprocess

    calls = []
    monkeypatch.setattr(subprocess, "call", lambda cmd, env: calls.append(cmd) or 0)
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "sb3-transfer", "--quick", "--out-jobs", "jobs"]) == 0
    (cmd,) = calls
    i = cmd.index("--out-jobs")
    assert cmd[i + 1] == str(tmp_path / "jobs")  # absolute: the script may run elsewhere
    # A benchmark without per-job records refuses it before starting.
    assert main(["bench", "speed", "--out-jobs", "jobs"]) == 2
    assert "--out-jobs is for the benchmarks that keep per-job records" in capsys.readouterr().err
    assert len(calls) == 1


def test_collect_of_a_continuous_env_points_to_the_discretisation(capsys):
    assert main(["collect", "CartPole-v1", "--out", "d.npz"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has no tabular model" in err
    assert "centroid_envs.DiscretizeObservation" in err and "cg.LearnedCentroid" in err
