"""collect -> estimate -> transfer on files alone, on registered tabular environments."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym.cli import main

GRID3 = {"size": 3, "start": [0, 0], "reward": [[2, 2]]}
GRID = "centroid_gym/GridWorld-v0"

PAIRS = [
    ("centroid_gym/GridWorld-v0", GRID3, "centroid_gym/GridWorld-v0", {**GRID3, "reversed": True}, "opt"),
    ("centroid_gym/FrozenLake-source-v0", {}, "centroid_gym/FrozenLake-target-v0", {}, "birl"),
    ("centroid_gym/CliffWalking-source-v0", {}, "centroid_gym/CliffWalking-target-v0", {}, "mce"),
]


def _rows(table: str) -> dict[tuple[str, str], list[float]]:
    """``(gamma', policy) -> [value under the centroid, value under the env, suboptimality]``."""
    rows = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[(cells[0], cells[1])] = [float(c) for c in cells[2:]]
    return rows


def _chain(t, source, skw, model, episodes=5, horizon=30):
    data, cent = t / "demos.npz", t / "centroid.npz"
    assert main(["collect", source, "--env-kwargs", json.dumps(skw), "--episodes", str(episodes),
                 "--horizon", str(horizon), "--gamma", "0.9", "--out", str(data)]) == 0
    assert main(["estimate", str(data), "--model", model, "--out", str(cent)]) == 0
    return data, cent


@pytest.mark.parametrize(("source", "skw", "target", "tkw", "model"), PAIRS, ids=[p[0] for p in PAIRS])
def test_chain_on_files_reports_exact_values(tmp_path, capsys, source, skw, target, tkw, model):
    data, cent = _chain(tmp_path, source, skw, model)
    demos = cg.Demonstrations.load(data)
    centroid = cg.Centroid.load(cent)
    np.testing.assert_array_equal(centroid.reward, cg.estimate_centroid(demos, model=model).reward)

    table, policy_file = tmp_path / "t.md", tmp_path / "pi.npy"
    assert main(["transfer", "--centroid", str(cent), "--target", target, "--target-kwargs", json.dumps(tkw),
                 "--target-gamma", "0.8", "--out", str(table), "--save-policy", str(policy_file)]) == 0
    rows = _rows(table.read_text())
    # The numbers are the library's exact values of the planned policy in the target.
    target_model = cg.TabularMDP.from_env(gym.make(target, **tkw), gamma=0.8)
    mdp = target_model.mdp
    policy = cg.plan(mdp, centroid.reward)
    np.testing.assert_array_equal(np.load(policy_file), policy)
    v_c, v_true, _ = rows[("0.8", "plan")]
    assert f"{v_c:.4g}" == f"{cg.policy_value(mdp, policy, centroid.reward):.4g}"
    assert f"{v_true:.4g}" == f"{cg.policy_value(mdp, policy, target_model.reward):.4g}"
    # Planning on the centroid is optimal for the centroid; the oracle, for the env's reward.
    oracle, uniform = rows[("0.8", "optimal (env reward)")], rows[("0.8", "uniform")]
    assert v_c >= oracle[0] - 1e-3 * abs(oracle[0]) and v_c >= uniform[0] - 1e-3 * abs(uniform[0])
    assert oracle[1] >= v_true - 1e-3 * abs(v_true) and oracle[2] == 0.0 and uniform[2] == 1.0

    # transfer --demos estimates the same centroid and prints the same table.
    capsys.readouterr()
    assert main(["transfer", "--demos", str(data), "--model", model, "--target", target, "--target-kwargs",
                 json.dumps(tkw), "--target-gamma", "0.8"]) == 0
    assert table.read_text() in capsys.readouterr().out


def test_saved_policy_replays_through_collect(tmp_path):
    _, cent = _chain(tmp_path, "centroid_gym/GridWorld-v0", GRID3, "opt")
    assert main(["transfer", "--centroid", str(cent), "--target", GRID, "--target-kwargs",
                 json.dumps(GRID3), "--save-policy", str(tmp_path / "pi.npy")]) == 0
    assert main(["collect", "centroid_gym/GridWorld-v0", "--env-kwargs", json.dumps(GRID3), "--policy",
                 str(tmp_path / "pi.npy"), "--episodes", "1", "--horizon", "6", "--out",
                 str(tmp_path / "again.npz")]) == 0
    # Planned on the source itself, the centroid's policy walks the expert's path to the goal.
    np.testing.assert_array_equal(cg.Demonstrations.load(tmp_path / "again.npz").episode(0)[0],
                                  [0, 1, 2, 5, 8, 8])


def test_qlearning_agent_is_the_library_learner(tmp_path):
    _, cent = _chain(tmp_path, "centroid_gym/GridWorld-v0", GRID3, "opt")
    kw = json.dumps(GRID3)
    assert main(["transfer", "--centroid", str(cent), "--target", GRID, "--target-kwargs",
                 kw, "--agent", "qlearning", "--steps", "3000", "--seed", "4", "--save-policy",
                 str(tmp_path / "pi.npy"), "--out", str(tmp_path / "t.md")]) == 0
    env = cg.CentroidReward(gym.make("centroid_gym/GridWorld-v0", **GRID3), cg.Centroid.load(cent))
    expected = cg.QLearning(gamma=0.9).learn(env, 3000, seed=4).policy()
    np.testing.assert_array_equal(np.load(tmp_path / "pi.npy"), expected)
    assert ("0.9", "qlearning") in _rows((tmp_path / "t.md").read_text())


def test_dqn_agent_values_are_those_of_its_policy(tmp_path):
    _, cent = _chain(tmp_path, "centroid_gym/GridWorld-v0", GRID3, "opt")
    assert main(["transfer", "--centroid", str(cent), "--target", GRID, "--target-kwargs",
                 json.dumps(GRID3), "--agent", "dqn", "--steps", "150", "--save-policy",
                 str(tmp_path / "pi.npy"), "--out", str(tmp_path / "t.md")]) == 0
    pi = np.load(tmp_path / "pi.npy")
    assert pi.shape == (9, 5) and np.all(pi.sum(axis=1) == 1.0) and set(np.unique(pi)) <= {0.0, 1.0}
    mdp = cg.TabularMDP.from_env(gym.make("centroid_gym/GridWorld-v0", **GRID3), gamma=0.9)
    v_c, v_true, _ = _rows((tmp_path / "t.md").read_text())[("0.9", "dqn")]
    assert f"{v_c:.4g}" == f"{cg.policy_value(mdp.mdp, pi, cg.Centroid.load(cent).reward):.4g}"
    assert f"{v_true:.4g}" == f"{cg.policy_value(mdp.mdp, pi, mdp.reward):.4g}"


def test_seeded_minigrid_layout_through_the_chain(tmp_path, capsys):
    data, cent = tmp_path / "d.npz", tmp_path / "c.npz"
    common = ["--minigrid", "--layout-seed", "1"]
    assert main(["collect", "MiniGrid-FourRooms-v0", *common, "--episodes", "2", "--out", str(data)]) == 0
    assert main(["estimate", str(data), "--model", "opt", "--out", str(cent)]) == 0
    assert main(["transfer", "--centroid", str(cent), "--target", "MiniGrid-FourRooms-v0", *common,
                 "--out", str(tmp_path / "t.md")]) == 0
    demos = cg.Demonstrations.load(data)
    assert demos.metadata["layout_seed"] == 1 and demos.n_states == cg.Centroid.load(cent).n_states
    # The expert is optimal in its own layout, and so is planning on its centroid there.
    assert _rows((tmp_path / "t.md").read_text())[("0.9", "plan")][2] == 0.0



README = Path(__file__).resolve().parent.parent / "README.md"


def _readme_chain() -> tuple[list[list[str]], list[str]]:
    """The README's three-command chain (its ``bash`` block that starts with ``centroid-gym
    collect``) and the failure case its text gives after it, each command as argv without
    the program name."""
    text = README.read_text(encoding="utf-8")
    blocks = re.findall(r"```bash\n(.*?)```", text, flags=re.S)
    (block,) = [b for b in blocks if b.startswith("centroid-gym collect")]
    chain = [shlex.split(c)[1:] for c in block.replace("\\\n", " ").strip().splitlines()]
    (failure,) = re.findall(r"`(centroid-gym transfer [^`]*GridWorld-reversed-v0[^`]*)`", text)
    return chain, shlex.split(failure)[1:]


def _plan_score(out: str) -> float:
    rows = _rows(out.split("\n\n")[1])
    (score,) = [v[2] for (_, policy), v in rows.items() if policy == "plan"]
    return score


def test_readme_chain_prints_the_score_the_readme_quotes(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (collect, estimate, transfer), failure = _readme_chain()
    assert main(collect) == 0 and main(estimate) == 0
    capsys.readouterr()
    assert main(transfer) == 0
    # The method works on this pair: close to optimal under the grid's own reward, and the
    # README quotes the very number printed.
    score = _plan_score(capsys.readouterr().out)
    assert score < 0.1 and f"suboptimality **{score:.3f}**" in README.read_text(encoding="utf-8")
    # The failure case it points to afterwards: reversed arrows, no better than uniform.
    assert main(failure) == 0
    score = _plan_score(capsys.readouterr().out)
    assert score >= 1.0 and f"it prints {score:.3f}" in README.read_text(encoding="utf-8")
