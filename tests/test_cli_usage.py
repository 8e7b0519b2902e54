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
