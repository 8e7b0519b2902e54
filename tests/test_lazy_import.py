"""``import centroid_gym`` is cheap: it loads no heavy library until a name needs it (not
even Gymnasium), still registers the ``centroid_gym/`` ids for ``gym.make``, and the
command line's ``--version`` and ``--help`` load none of the heavy libraries either. Each
check runs in a fresh interpreter (this one has loaded everything)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("scipy", "torch", "stable_baselines3", "matplotlib", "minigrid", "pygame", "centroid_envs")


def _run(code: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


_LOADED = f"json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))"


def test_import_centroid_gym_loads_no_heavy_library_and_registers_the_ids():
    loaded = _run(f"import json, sys, warnings\nimport centroid_gym\nprint({_LOADED})")
    assert loaded == []  # neither pygame nor MiniGrid, nor scipy, torch or matplotlib
    code = "import sys\nprint('gymnasium' in sys.modules, 'numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", "import centroid_gym\n" + code], capture_output=True,
                         text=True, timeout=120, check=True)
    assert out.stdout.split() == ["False", "False"]  # not even Gymnasium or numpy
    # The ids are there whichever of the two is imported first, and the first name used
    # loads its module only.
    pair = ("centroid_gym as cg", "gymnasium as gym")
    for first, second in (pair, pair[::-1]):
        out = _run(
            f"import json, sys\nimport {first}\nimport {second}\n"
            "ids = [i for i in gym.registry if i.startswith('centroid_gym/')]\n"
            "env = gym.make('centroid_gym/FrozenLake-source-v0')\n"
            "cg.Demonstrations\n"
            "print(json.dumps([len(ids), *(f'centroid_gym.{m}' in sys.modules for m in ('data', 'agents'))]))"
        )
        assert out == [16, True, False]


def test_the_ids_make_their_environments_and_importing_the_suite_too_registers_nothing_twice():
    out = _run(
        "import json, warnings\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    import centroid_gym, gymnasium as gym\n"
        "    env = gym.make('centroid_gym/GridWorld-v0')\n"
        "    import centroid_envs\n"
        "    centroid_envs.register_envs()\n"
        "print(json.dumps([type(env.unwrapped).__name__, [str(w.message) for w in caught "
        "if 'verrid' in str(w.message) or 'already' in str(w.message)]]))"
    )
    assert out == ["GridWorldEnv", []]


@pytest.mark.parametrize("argv", [["--version"], ["--help"], ["transfer", "--help"]])
def test_version_and_help_load_no_heavy_library(argv):
    code = (
        "import contextlib, io, json, sys\nfrom centroid_gym.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()) as text:\n"
        "    try:\n"
        f"        main({argv!r})\n"
        "    except SystemExit as exc:\n"
        "        assert exc.code == 0, exc.code\n"
        f"print(json.dumps([{_LOADED}, 'numpy' in sys.modules, len(text.getvalue())]))"
    )
    heavy, numpy, printed = _run(code)
    assert json.loads(heavy) == [] and printed > 10
    # --version is answered before the parser is built: not even numpy.
    assert numpy is (argv != ["--version"])
