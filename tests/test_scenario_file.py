"""Scenario files: the TOML format round-trips every built-in scenario, and bad files are
refused in one line that names the file and the field."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from centroid_gym.cli import main
from centroid_gym.experiments import (
    DATASET_FOOTNOTE,
    FIELDS,
    NO_TRUE_REWARD,
    SCENARIOS,
    EnvConfig,
    Scenario,
    ScenarioFileError,
    apply_references,
    load_scenario,
    markdown_table,
    run_job,
    scenario_from_dict,
    scenario_from_toml,
    scenario_methods,
    scenario_to_dict,
    scenario_to_toml,
    summarize,
    target_model,
)

GOOD = """
name = "tiny"
model = "opt"
gamma = 0.9
target_gammas = [0.9, 0.95]
n_episodes = 5
horizon = 20
grid = [4, 4]
directions = "frozenlake"

[source]
id = "FrozenLake-v1"
[source.kwargs]
is_slippery = false

[target]
id = "FrozenLake-v1"
[target.kwargs]
is_slippery = true
success_rate = 0.6
"""


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_every_builtin_round_trips(name: str) -> None:
    """dump + load gives an equal Scenario, through TOML and through the JSON of a job;
    writing the loaded one again gives the same text."""
    sc = SCENARIOS[name]
    text = scenario_to_toml(sc)
    back = scenario_from_toml(text)
    assert back == sc
    assert scenario_to_toml(back) == text
    assert scenario_from_dict(json.loads(json.dumps(scenario_to_dict(sc)))) == sc


def test_the_format_has_a_field_for_every_field_of_a_scenario() -> None:
    assert set(FIELDS) == {"format"} | set(Scenario.__dataclass_fields__)


def test_a_file_gives_the_scenario_it_says(tmp_path: Path) -> None:
    path = tmp_path / "tiny.toml"
    path.write_text(GOOD)
    sc = load_scenario(path)
    assert (sc.name, sc.title, sc.model, sc.gamma, sc.target_gammas) == (
        "tiny",
        "tiny",
        "opt",
        0.9,
        (0.9, 0.95),
    )
    assert (sc.n_episodes, sc.horizon, sc.grid, sc.budget, sc.target_start) == (5, 20, (4, 4), None, None)
    assert sc.directions == ((0, -1), (1, 0), (0, 1), (-1, 0))
    assert dict(sc.target.kwargs) == {"is_slippery": True, "success_rate": 0.6}
    assert dict(sc.source.kwargs) == {"is_slippery": False}


def _edit(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


BAD = {
    "unknown field": (
        _edit(GOOD, "gamma = 0.9\n", "gama = 0.9\n"),
        "unknown field 'gama' (did you mean 'gamma'?)",
    ),
    "unknown env field": (
        _edit(GOOD, '[source]\nid = "FrozenLake-v1"', '[source]\nid = "FrozenLake-v1"\nkwarg = 1'),
        "unknown field 'source.kwarg'",
    ),
    "wrong type": (
        _edit(GOOD, "n_episodes = 5", 'n_episodes = "5"'),
        'n_episodes: expected an integer >= 1, got "5" (string)',
    ),
    "wrong type in an array": (
        _edit(GOOD, "[0.9, 0.95]", '[0.9, "0.95"]'),
        'target_gammas[1]: expected a number in [0, 1), got "0.95" (string)',
    ),
    "bad model": (
        _edit(GOOD, 'model = "opt"', 'model = "maxent"'),
        "model: expected one of 'opt', 'mce', 'birl', got \"maxent\" (string)",
    ),
    "missing required field": (
        _edit(GOOD, "horizon = 20\n", ""),
        "horizon: missing; expected required integer",
    ),
    "gamma out of range": (
        _edit(GOOD, "gamma = 0.9", "gamma = 1.0"),
        "gamma: expected a number in [0, 1), got 1.0 (number)",
    ),
    "target gamma out of range": (
        _edit(GOOD, "[0.9, 0.95]", "[0.9, 1.5]"),
        "target_gammas[1]: expected a number in [0, 1)",
    ),
    "nonexistent dataset": (
        _edit(GOOD, "grid = [4, 4]", 'grid = [4, 4]\nexpert_dataset = "nowhere/demos.npz"'),
        "expert_dataset: no such dataset file 'nowhere/demos.npz'",
    ),
    "a bool is no integer": (
        _edit(GOOD, "horizon = 20", "horizon = true"),
        "horizon: expected an integer >= 1, got true (bool)",
    ),
    "bad directions": (
        _edit(GOOD, '"frozenlake"', '"hex"'),
        "directions: expected one of 'grid', 'frozenlake'",
    ),
    "layout seed without minigrid": (
        _edit(GOOD, '[target]\nid = "FrozenLake-v1"', '[target]\nid = "FrozenLake-v1"\nlayout_seed = 3'),
        "target.layout_seed: fixes the layout of a MiniGrid environment",
    ),
    "kwargs not a table": (
        _edit(
            GOOD,
            '[target]\nid = "FrozenLake-v1"\n[target.kwargs]\nis_slippery = true\nsuccess_rate = 0.6\n',
            '[target]\nid = "FrozenLake-v1"\nkwargs = 3\n',
        ),
        "target.kwargs: expected a table, got 3 (integer)",
    ),
    "not TOML": (_edit(GOOD, "gamma = 0.9", "gamma 0.9"), "not a valid TOML file"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_files_give_one_line_naming_the_field(tmp_path: Path, case: str) -> None:
    text, expected = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioFileError) as info:
        load_scenario(path, check_envs=False)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: ")
    assert expected in message


ENV_BAD = {
    "unregistered id": (
        _edit(GOOD, '[target]\nid = "FrozenLake-v1"', '[target]\nid = "FrozenPond-v9"'),
        "target.id: 'FrozenPond-v9' is not a registered Gymnasium id",
    ),
    "option the env refuses": (
        _edit(GOOD, "success_rate = 0.6", "succes_rate = 0.6"),
        "target.kwargs: cannot make 'FrozenLake-v1' with these options",
    ),
    "different spaces": (
        _edit(GOOD, "[target.kwargs]", '[target.kwargs]\nmap_name = "8x8"'),
        "target: has 64 states and 4 actions where the source has 16 and 4",
    ),
    "start outside": (
        _edit(GOOD, "grid = [4, 4]", "grid = [4, 4]\ntarget_start = 16"),
        "target_start: expected a state in [0, 16), got 16",
    ),
    "grid of the wrong size": (
        _edit(GOOD, "grid = [4, 4]", "grid = [4, 5]"),
        "grid: expected [rows, cols] with rows * cols = 16",
    ),
    "minigrid unwrapped": (
        GOOD.split("[target]")[0] + '[target]\nid = "MiniGrid-DistShift1-v0"\n',
        "target.minigrid: 'MiniGrid-DistShift1-v0' is a MiniGrid environment: set minigrid = true",
    ),
}


@pytest.mark.parametrize("case", list(ENV_BAD))
def test_files_that_do_not_fit_their_environments(tmp_path: Path, case: str) -> None:
    text, expected = ENV_BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    load_scenario(path, check_envs=False)  # well-formed: only the environments say no
    with pytest.raises(ScenarioFileError) as info:
        load_scenario(path)
    assert "\n" not in str(info.value)
    assert expected in str(info.value)


def test_unreadable_file_names_it(tmp_path: Path) -> None:
    with pytest.raises(ScenarioFileError, match=r"missing\.toml: cannot read the scenario file"):
        load_scenario(tmp_path / "missing.toml")


def test_none_cannot_be_written() -> None:
    sc = SCENARIOS["taxi"]
    bad = sc.with_options(target=sc.target.__class__("Taxi-v4", {"render_mode": None}))
    with pytest.raises(ValueError, match=r"target.kwargs.render_mode: None cannot be written"):
        scenario_to_toml(bad)


# -- an expert from a dataset, the command line ----------------------------------------------
def _lake_dataset(path: Path, n_episodes: int) -> None:
    import gymnasium as gym

    import centroid_gym as cg

    env = gym.make("FrozenLake-v1")
    model = cg.TabularMDP.from_env(env, gamma=0.9)
    expert = cg.expert_policy(model.mdp, model.reward, model="opt")
    cg.collect(env, expert, n_episodes=n_episodes, horizon=40, seed=3).save(path)


DATASET = """
name = "lake-data"
model = "opt"
gamma = 0.9
n_episodes = 25
horizon = 40
expert_dataset = "data/demos.npz"
methods = ["centroid-opt", "mimic", "bc", "best-case", "oracle"]
grid = [4, 4]
directions = "frozenlake"

[source]
id = "FrozenLake-v1"

[target]
id = "FrozenLake-v1"
kwargs = {success_rate = 0.6}
"""


def test_a_dataset_expert_runs_end_to_end(tmp_path: Path) -> None:
    """A scenario whose expert is a recorded dataset runs through the benchmark's jobs: no
    true reward (said in the table), the target environment's reward and the prior
    criterion measured, and the estimated OPT centroid of the whole dataset exactly the
    best policy for that prior (its mean is a positive multiple of the centroid)."""
    (tmp_path / "data").mkdir()
    _lake_dataset(tmp_path / "data" / "demos.npz", 25)
    (tmp_path / "lake.toml").write_text(DATASET)
    sc = load_scenario(tmp_path / "lake.toml")
    assert sc.expert_dataset == str((tmp_path / "data" / "demos.npz").resolve())
    spec = scenario_to_dict(sc)
    jobs = [
        {
            "kind": "reference",
            "scenario": sc.name,
            "target_gamma": 0.9,
            "n_draws": 200,
            "seed": 0,
            "spec": spec,
        }
    ]
    jobs += [
        {
            "kind": "run",
            "scenario": sc.name,
            "seed": s,
            "maxent_iter": 5,
            "policy_walk_samples": 20,
            "spec": spec,
        }
        for s in (0, 1)
    ]
    results = [run_job(job) for job in jobs]
    assert all(r.get("expert") == "dataset" for r in results if r["kind"] == "run")
    assert [row["method"] for row in results[1]["results"]] == list(sc.methods)
    rows = summarize(apply_references(results))
    assert {r["method"] for r in rows} == set(sc.methods)
    for r in rows:
        assert math.isnan(r["suboptimality"])  # no true reward
        assert math.isfinite(r["env_suboptimality"]) and math.isfinite(r["expected_suboptimality"])
    by = {r["method"]: r for r in rows}
    assert by["oracle"]["env_suboptimality"] == 0.0
    best = min(r["expected_suboptimality"] for r in rows)
    assert by["centroid-opt"]["expected_suboptimality"] <= best + 1e-9
    table = markdown_table(rows)
    body = [line for line in table.splitlines() if line.startswith("| lake-data")]
    assert len(body) == len(sc.methods) and all(f"| {NO_TRUE_REWARD} |" in line for line in body)
    assert DATASET_FOOTNOTE in table
    with pytest.raises(ValueError, match="'centroid-exact' needs the expert's policy"):
        scenario_methods(sc, ["centroid-exact"])


def test_dataset_that_does_not_fit(tmp_path: Path) -> None:
    _lake_dataset(tmp_path / "demos.npz", 5)
    (tmp_path / "exact.toml").write_text(
        DATASET.replace("data/demos.npz", "demos.npz").replace(
            '"centroid-opt",', '"centroid-opt", "centroid-exact",'
        )
    )
    with pytest.raises(ScenarioFileError, match=r"methods\[1\]: 'centroid-exact' needs the expert's policy"):
        load_scenario(tmp_path / "exact.toml", check_envs=False)
    (tmp_path / "too-many.toml").write_text(DATASET.replace("data/demos.npz", "demos.npz"))
    with pytest.raises(ScenarioFileError, match="n_episodes: expected at most the 5 episodes of the expert"):
        load_scenario(tmp_path / "too-many.toml")
    (tmp_path / "big.toml").write_text(
        DATASET.replace("data/demos.npz", "demos.npz")
        .replace("n_episodes = 25", "n_episodes = 5")
        .replace('id = "FrozenLake-v1"', 'id = "FrozenLake8x8-v1"')
        .replace("grid = [4, 4]", "grid = [8, 8]")
    )
    with pytest.raises(
        ScenarioFileError,
        match=r"expert_dataset: .* has 16 states and 4 actions where the source has 64 and 4",
    ):
        load_scenario(tmp_path / "big.toml")


@pytest.mark.parametrize("name", ["authors-birl", "minigrid-distshift"])
def test_print_scenario_writes_a_file_that_loads_back(capsys: pytest.CaptureFixture, name: str) -> None:
    assert main(["bench", "transfer", "--print-scenario", name]) == 0
    assert scenario_from_toml(capsys.readouterr().out, check_envs=True) == SCENARIOS[name]


def test_bench_keeps_scenario_files_out_of_the_committed_results(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    (tmp_path / "tiny.toml").write_text(GOOD)
    results = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
    for extra, needle in (
        ([], "--scenario-file needs --out DIR"),
        (["--out", str(results / "mine")], "inside the committed results folder"),
    ):
        assert main(["bench", "transfer", "--scenario-file", str(tmp_path / "tiny.toml"), *extra]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1
    assert not (results / "mine").exists()
    (tmp_path / "bad.toml").write_text(GOOD.replace("horizon = 20", "horizon = 0"))
    assert (
        main(["bench", "transfer", "--scenario-file", str(tmp_path / "bad.toml"), "--out", str(tmp_path)])
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.toml: horizon: expected an integer >= 1, got 0 (integer)" in err


SHIFTED = """
name = "grid-shift"
model = "opt"
gamma = 0.9
n_episodes = 3
horizon = 10
grid = [4, 4]

[source]
id = "centroid_gym/GridWorld-v0"
kwargs = {size = 4, reward = [[3, 3]]}

[target]
id = "centroid_gym/GridWorld-v0"
kwargs = {size = 4, reward = [[3, 3]]}
[target.shift]
action_permutation = [1, 0, 3, 2, 4]
"""


def test_a_dynamics_shift_in_a_file_is_the_shift_it_names() -> None:
    """``[target.shift]`` wraps the target in DynamicsShift: the reversing permutation gives
    the model of the grid's own reversed dynamics; the file round-trips."""
    sc = scenario_from_toml(SHIFTED, check_envs=True)
    assert dict(sc.target.shift) == {"action_permutation": (1, 0, 3, 2, 4)}
    assert scenario_from_toml(scenario_to_toml(sc)) == sc
    shifted = target_model(sc, 0.9)
    reversed_grid = EnvConfig("centroid_gym/GridWorld-v0", {"size": 4, "reward": [[3, 3]], "reversed": True})
    plain = target_model(sc.with_options(target=reversed_grid), 0.9)
    np.testing.assert_array_equal(
        shifted.mdp.sparse_transitions().toarray(), plain.mdp.sparse_transitions().toarray()
    )
    np.testing.assert_array_equal(shifted.reward, plain.reward)
    bad = SHIFTED.replace("action_permutation = [1, 0, 3, 2, 4]", "slip = 2")
    with pytest.raises(ScenarioFileError, match=r"target\.shift\.slip: expected a number in \[0, 1\], got 2"):
        scenario_from_toml(bad)
    bad = SHIFTED.replace("[1, 0, 3, 2, 4]", "[1, 1, 3, 2, 4]")
    with pytest.raises(ScenarioFileError, match=r"<string>: target\.shift: .*permutation"):
        scenario_from_toml(bad, check_envs=True)


def test_a_minari_dataset_is_an_expert_too(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``expert_dataset = "minari:ID"`` reads a local Minari dataset: the same expert, so the
    same run, as the archive it was written from."""
    import gymnasium as gym

    from centroid_gym.data import Demonstrations

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    _lake_dataset(tmp_path / "demos.npz", 25)
    Demonstrations.load(tmp_path / "demos.npz").to_minari("centroid/lake-v0", env=gym.make("FrozenLake-v1"))
    (tmp_path / "file.toml").write_text(DATASET.replace("data/demos.npz", "demos.npz"))
    (tmp_path / "minari.toml").write_text(DATASET.replace("data/demos.npz", "minari:centroid/lake-v0"))
    by_file, by_minari = load_scenario(tmp_path / "file.toml"), load_scenario(tmp_path / "minari.toml")
    assert by_minari.expert_dataset == "minari:centroid/lake-v0"
    job = {"kind": "run", "scenario": "lake-data", "seed": 1, "methods": ["centroid-opt", "bc"]}
    a = run_job(job | {"spec": scenario_to_dict(by_file)})
    b = run_job(job | {"spec": scenario_to_dict(by_minari)})
    def scores(res: dict) -> list[dict]:  # all but the wall times
        return [{k: v for k, v in row.items() if k != "seconds"} for row in res["results"]]

    assert scores(a) == scores(b) and a["n_transitions"] == b["n_transitions"]
    (tmp_path / "gone.toml").write_text(DATASET.replace("data/demos.npz", "minari:centroid/none-v0"))
    with pytest.raises(ScenarioFileError, match=r"expert_dataset: cannot read 'minari:centroid/none-v0'"):
        load_scenario(tmp_path / "gone.toml")
