"""The exchange with the peer library (benchmarks/peers), without the peer library: the
problem files round-trip what the peer side reads, and a reward handed back is scored as
the transfer benchmark scores a policy."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym.data import Demonstrations

PEERS = Path(__file__).resolve().parent.parent / "benchmarks" / "peers"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"peers_{name}", PEERS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


exchange = _load("exchange")
peer_side = _load("peer_side")  # imports numpy alone at module level


def _chain(gamma: float = 0.9) -> cg.TabularMDP:
    """4 states in a row, actions left/right/stay; state 3 is terminal (a self-loop) and
    the start is spread over states 0 and 1; right slips left with probability 0.1."""
    S, A = 4, 3
    P = np.zeros((S, A, S))
    for s in range(3):
        P[s, 0, max(s - 1, 0)] = 1.0
        P[s, 1, s + 1] = 0.9
        P[s, 1, max(s - 1, 0)] += 0.1
        P[s, 2, s] = 1.0
    P[3, :, 3] = 1.0
    terminal = np.array([False, False, False, True])
    return cg.TabularMDP(P, [0.25, 0.75, 0.0, 0.0], gamma, terminal=terminal)


def _demos() -> Demonstrations:
    # Episode 0 terminates in state 3 after 3 steps; episode 1 is cut at H = 5.
    return Demonstrations(
        states=[0, 1, 2, 1, 1, 0, 1, 2],
        actions=[1, 1, 1, 2, 0, 1, 1, 0],
        episode_starts=[0, 3, 8],
        n_states=4,
        n_actions=3,
        final_states=[3, 1],
        terminated=[True, False],
    )


def test_a_problem_round_trips_through_the_file_the_peer_side_reads(tmp_path):
    mdp, demos, H = _chain(gamma=0.8), _demos(), 5
    path = tmp_path / "problem.npz"
    written = exchange.export_problem(path, mdp, demos, horizon=H, name="chain", seed=3)
    got = peer_side.load_problem(path)
    assert set(exchange.PROBLEM_KEYS) == set(peer_side.PROBLEM_KEYS)
    # Exact: the same float64 bytes written and read back, no arithmetic in between.
    np.testing.assert_array_equal(got["P"], mdp.dense_transitions())
    np.testing.assert_array_equal(got["initial"], mdp.initial)
    assert got["gamma"] == 0.8 and got["horizon"] == H
    assert (got["name"], got["seed"]) == ("chain", 3)
    np.testing.assert_array_equal(got["terminal"], mdp.terminal)
    for key in ("states", "actions", "episode_starts", "final_states", "terminated"):
        np.testing.assert_array_equal(got[key], getattr(demos, key), err_msg=key)
    np.testing.assert_array_equal(got["state_occupancy"], written["state_occupancy"])
    # A problem exported from one MDP rebuilds that MDP.
    back = cg.TabularMDP(got["P"], got["initial"], got["gamma"], terminal=got["terminal"])
    np.testing.assert_array_equal(back.dense_transitions(), mdp.dense_transitions())


def test_the_state_occupancy_is_imitations_over_h_plus_one_steps():
    # Written out by hand: sum_{t=0}^{H} gamma^t 1{s_t = s}, the final observation
    # included, a terminated episode staying in its final state until t = H.
    g, H = 0.8, 5
    occ = exchange.imitation_state_occupancy(_demos(), gamma=g, horizon=H)
    ep0 = [0, 1, 2, 3, 3, 3]  # terminated in 3 after 3 steps
    ep1 = [1, 1, 0, 1, 2, 1]  # cut at H, final state 1
    want = np.zeros(4)
    for ep in (ep0, ep1):
        for t, s in enumerate(ep):
            want[s] += g**t
    np.testing.assert_allclose(occ, want / 2, rtol=1e-12)
    # Every episode spans the horizon, so the total is imitation's sum_{t<=H} gamma^t.
    np.testing.assert_allclose(occ.sum(), sum(g**t for t in range(H + 1)), rtol=1e-12)
    with pytest.raises(ValueError, match="horizon must be at least the longest episode"):
        exchange.imitation_state_occupancy(_demos(), gamma=g, horizon=4)


def test_a_returned_reward_is_scored_as_the_benchmark_scores_a_plan(tmp_path):
    run = _load("run")
    mdp = _chain()
    true = np.zeros((4, 3))
    true[2, 1] = 1.0  # stepping right from state 2 into the terminal goal pays 1
    oracle = cg.plan(mdp, true)
    # A peer's state-only reward, all on the absorbing goal (the peer's model has no
    # terminal states), handed back in a file.
    reward = np.array([0.0, 0.1, 0.0, 1.0])
    out = tmp_path / "job.npz"
    np.savez(out, reward=reward)
    pair = run.Pair("chain", 0, cg.TabularModel(mdp, true, np.zeros((4, 3))), oracle, tmp_path / "p.npz", [])
    record = {
        "out": str(out),
        "method": "imitation-mce",
        "pair": "chain",
        "seed": 0,
        "seconds": 1.5,
        "iterations": 7,
    }
    (row,) = run.score_peer(pair, record)
    # Directly: plan the broadcast reward with state 3 absorbing, score in the true target.
    absorbing = cg.TabularMDP(mdp.dense_transitions(), mdp.initial, mdp.gamma)
    direct = cg.normalized_suboptimality(mdp, cg.plan(absorbing, np.repeat(reward[:, None], 3, 1)), true)
    np.testing.assert_allclose(row["score"], direct, rtol=1e-12, atol=1e-12)
    assert row["score"] == pytest.approx(0.0, abs=1e-12)  # it walks to the goal
    assert (row["method"], row["seconds"], row["iterations"]) == ("imitation-mce", 1.5, 7)
    # Under the library's own convention the goal's reward would be lost (terminal
    # states earn nothing), and the plan would stay by the 0.1 in state 1 instead.
    lost = exchange.score_reward(mdp, true, reward, absorbing=False)
    assert lost > 0.5
    # A policy handed back (AIRL's table, float32 rows) is renormalised and scored as is.
    pi = np.full((4, 3), 1 / 3, dtype=np.float32)
    assert exchange.score_policy(mdp, true, pi) == pytest.approx(1.0, rel=1e-6)
    with pytest.raises(ValueError, match="reward must be a finite"):
        exchange.score_reward(mdp, true, np.zeros(5))


def test_aggregate_gives_mean_standard_error_and_median_time():
    run = _load("run")
    rows = [
        {"method": "m", "pair": "p", "score": s, "seconds": t}
        for s, t in ((0.1, 1.0), (0.3, 5.0), (0.5, 2.0))
    ]
    (a,) = run.aggregate(rows).values()
    assert a["score"] == pytest.approx(0.3)
    assert a["se"] == pytest.approx(0.2 / np.sqrt(3))
    assert a["seconds"] == 2.0 and a["n"] == 3
    json.dumps({k: v for k, v in a.items() if k != "rows"})  # plain numbers
