"""Agents trained on the recovered reward in the paper's reversed-dynamics grid.

    .venv/bin/python benchmarks/sb3_transfer.py           # 10x10 grid, 60k steps per agent
    .venv/bin/python benchmarks/sb3_transfer.py --quick   # 5x5 grid, 15k steps per agent

Writes ``benchmarks/results/sb3_transfer.md`` (or ``sb3_transfer_quick.md``) and the
PNG beside it, and prints the table.

The scenario (section ``sec: experiments``): the expert acts optimally in ``M``
(``centroid_gym/GridWorld-v0``, start top-left, reward 1 in the bottom-right cell,
ties to the lowest action index, so it walks right along the top row, then down). Its
demonstrations (``collect``, 20 episodes) give the OPT centroid (``estimate_centroid``;
with a deterministic expert it equals the exact one). The target ``M'`` reverses the
four arrows and starts at a cell *outside* the expert's support, so the agent must
first navigate back to it. DQN and PPO (Stable-Baselines3, through ``train_sb3`` on
``CentroidReward(Monitor(M'), centroid)``) and tabular ``QLearning`` learn from the
centroid alone; each learned policy is read back as a table (``sb3_policy_table``)
and scored *exactly* (``policy_evaluation`` on the tabular model of ``M'``, discount
0.95) under the centroid reward and under the expert's true reward, against the policy
planned on the centroid (``plan``) and the uniform policy. Target: each agent reaches
at least 90% of the planned policy's centroid return.

As the design notes warn, under reversed dynamics the centroid policy replays the
expert's actions (moving along the top row into the wall) and never reaches the true
goal: its true return is about 0, like every agent trained on the same reward. The
table reports that too; it is a property of the method, not of the agents.

Torch runs on one thread: the networks are small and the cores shared.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import centroid_envs  # noqa: F401  (registers the grid ids)
import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.monitor import Monitor

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import RESULTS_DIR, format_table, save_figure, write_markdown

import centroid_gym as cg

GAMMA = 0.95


def value(mdp: cg.TabularMDP, policy: np.ndarray, reward: np.ndarray) -> float:
    return float(cg.policy_evaluation(mdp, policy, reward) @ mdp.initial)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5x5 grid, fewer steps")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    size, steps = (5, 15_000) if args.quick else (10, 60_000)
    start = (size // 2 + 1, size // 5)  # below the top row, left of the last column: off-support

    source = gym.make("centroid_gym/GridWorld-v0", size=size)
    mdp, true_reward, _ = cg.TabularMDP.from_env(source, gamma=GAMMA)
    expert = cg.expert_policy(mdp, true_reward, model="opt")
    demos = cg.collect(source, expert, n_episodes=20, seed=args.seed)
    centroid = cg.estimate_centroid(demos, model="opt")
    assert np.array_equal(centroid.reward, cg.exact_centroid(mdp, expert, model="opt").reward)

    def make_target() -> gym.Env:
        return gym.make("centroid_gym/GridWorld-reversed-v0", size=size, start=start)

    target, target_true, _ = cg.TabularMDP.from_env(make_target(), gamma=GAMMA)
    assert not centroid.support[int(np.flatnonzero(target.initial)[0])]
    planned = cg.plan(target, centroid)
    uniform = np.full((target.n_states, target.n_actions), 1.0 / target.n_actions)
    v_plan, v_unif = value(target, planned, centroid.reward), value(target, uniform, centroid.reward)

    agents = {
        "DQN": lambda env: cg.sb3_policy_table(
            cg.train_sb3(
                "dqn", env, total_timesteps=steps, seed=args.seed, gamma=GAMMA, learning_rate=1e-3,
                buffer_size=50_000, learning_starts=1_000, exploration_fraction=0.3,
                exploration_final_eps=0.05, target_update_interval=500, train_freq=4,
                policy_kwargs={"net_arch": [64, 64]},
            ),
            env,
        ),
        "PPO": lambda env: cg.sb3_policy_table(
            cg.train_sb3(
                "ppo", env, total_timesteps=steps, seed=args.seed, gamma=GAMMA, n_steps=1_024,
                batch_size=64, n_epochs=10, ent_coef=0.01, learning_rate=3e-4,
                policy_kwargs={"net_arch": [64, 64]},
            ),
            env,
        ),
        "QLearning": lambda env: cg.QLearning(gamma=GAMMA, initial_q=1.0 / (1 - GAMMA))
        .learn(env, steps, seed=args.seed)
        .policy(),
    }
    rows = [
        ["planned (plan on centroid)", "-", f"{v_plan:.3f}", "100.0%", "1.000",
         f"{value(target, planned, target_true):.3f}", "-", "-"],
        ["uniform", "-", f"{v_unif:.3f}", f"{v_unif / v_plan:.1%}", "0.000",
         f"{value(target, uniform, target_true):.3f}", "-", "-"],
    ]
    scores = {}
    for name, train in agents.items():
        monitor = Monitor(make_target())
        env = cg.CentroidReward(monitor, centroid)
        t = time.perf_counter()
        pi = train(env)
        seconds = time.perf_counter() - t
        v = value(target, pi, centroid.reward)
        ratio = v / v_plan
        scores[name] = ratio
        true_returns = monitor.get_episode_rewards()
        rows.append(
            [
                f"{name} on CentroidReward",
                f"{steps:,}",
                f"{v:.3f}",
                f"{ratio:.1%}",
                f"{(v - v_unif) / (v_plan - v_unif):.3f}",
                f"{value(target, pi, target_true):.3f}",
                f"{np.mean(true_returns[-20:]):.2f}" if true_returns else "-",
                f"{seconds:.0f} s",
            ]
        )
        print(f"{name}: {ratio:.1%} of the planned centroid return ({seconds:.0f} s)", flush=True)
    headers = [
        "policy", "steps", "V centroid", "of planned", "normalised", "V true",
        "Monitor true return (last 20)", "train time",
    ]
    table = format_table(headers, rows)
    met = all(r >= 0.9 for r in scores.values())
    verdict = (
        f"Target (every agent >= 90% of the planned policy's centroid return): "
        f"{'met' if met else 'NOT met'} ({', '.join(f'{k} {v:.1%}' for k, v in scores.items())})."
    )
    print(table, "", verdict, sep="\n")

    name = "sb3_transfer_quick" if args.quick else "sb3_transfer"
    write_markdown(
        RESULTS_DIR / f"{name}.md",
        [
            (
                f"{size}x{size} grid, M' reversed, start {start} (off the expert's support), gamma {GAMMA}",
                table + "\n\n" + verdict,
            ),
            (
                "How to read it",
                "V centroid and V true are exact discounted values from the start of M' (policy "
                "evaluation on the tabular model) of the agent's greedy policy. 'normalised' is "
                "(V - V uniform) / (V planned - V uniform). The Monitor column is the true "
                "undiscounted return of the last 20 training episodes, logged by SB3's Monitor "
                "placed inside the reward wrapper (exploration included). Under reversed dynamics "
                "the centroid replays the expert's actions and the true goal is never reached, "
                "by any policy that optimises the centroid (a property of the method).",
            ),
            (
                "Notes",
                f"Seed {args.seed}; one torch thread; measured on a shared 2-core machine, so the "
                "training times are indicative only.",
            ),
        ],
        title="Agents on the recovered reward: reversed-dynamics grid",
    )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    names = ["uniform", *scores]
    ax.bar(names, [v_unif / v_plan, *scores.values()], color=["tab:gray"] + ["tab:blue"] * len(scores))
    ax.axhline(1.0, color="black", lw=1, label="planned on the centroid")
    ax.axhline(0.9, color="tab:red", ls="--", lw=1, label="target 90%")
    ax.set_ylabel("centroid return / planned")
    ax.set_title(f"{size}x{size} reversed grid, {steps:,} steps per agent")
    ax.legend(loc="lower right")
    save_figure(fig, RESULTS_DIR / f"{name}.png")
    return 0 if met else 1


if __name__ == "__main__":
    raise SystemExit(main())
