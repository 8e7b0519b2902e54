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

The library's OPT centroid is the theorem's form shifted by -1 (0 on the expert's
action, -1 on the others, 1/A - 1 off the support; see ``centroid_gym.centroids``), so
its values are negative. The grid has no terminal states, so the theorem's printed form
(1 / 0 / 1/A) gives every policy exactly ``1 / (1 - gamma)`` more: the table shows the
ratio to the planned policy in that printed form (the issue's "90% of the planned
return") and the shift-free normalised score ``(V - V_uniform) / (V_planned - V_uniform)``;
the target is met when both are at least 0.9. A second scenario does the same with a
stochastic BIRL expert (Boltzmann in ``Q*``, temperature 0.1, 200 episodes) and its
estimated BIRL centroid; its values are negative, so only the normalised score counts.
That expert splits between the tied shortest moves (right and down) and visits nearly
every cell, the start of ``M'`` included.

As the design notes warn, under reversed dynamics the centroid policy replays the
expert's actions (moving along the top row into the wall) and never reaches the true
goal: its true return is about 0, like every agent trained on the same reward. The
table reports that too; it is a property of the method, not of the agents.

Torch runs on one thread: the networks are small and the cores shared. Each (model,
agent) pair is one job of the sweep runner (``centroid_gym.experiments.sweep``): ``--backend ray
[--address ADDR] [--workers K]`` trains the agents in parallel on Ray, and ``--out-jobs
DIR`` keeps one record per finished agent (a rerun skips them).
"""

from __future__ import annotations

import argparse
import importlib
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
from centroid_gym.experiments.sweep import add_sweep_arguments, run_sweep, sweep_options

GAMMA = 0.95


def value(mdp: cg.TabularMDP, policy: np.ndarray, reward: np.ndarray) -> float:
    return float(cg.policy_evaluation(mdp, policy, reward) @ mdp.initial)


def agents(steps: int, seed: int) -> dict:
    """Name -> ``train(env) -> (S, A) policy``."""
    return {
        "DQN": lambda env: cg.sb3_policy_table(
            cg.train_sb3(
                "dqn", env, total_timesteps=steps, seed=seed, gamma=GAMMA, learning_rate=1e-3,
                buffer_size=50_000, learning_starts=1_000, exploration_fraction=0.3,
                exploration_final_eps=0.05, target_update_interval=500, train_freq=4,
                policy_kwargs={"net_arch": [64, 64]},
            ),
            env,
        ),
        "PPO": lambda env: cg.sb3_policy_table(
            cg.train_sb3(
                "ppo", env, total_timesteps=steps, seed=seed, gamma=GAMMA, n_steps=1_024,
                batch_size=64, n_epochs=10, ent_coef=0.01, learning_rate=3e-4,
                policy_kwargs={"net_arch": [64, 64]},
            ),
            env,
        ),
        # Every centroid reward is <= 0, so an initial value of 0 is optimistic.
        "QLearning": lambda env: cg.QLearning(gamma=GAMMA, initial_q=0.0)
        .learn(env, steps, seed=seed)
        .policy(),
    }


def scenario(model: str, size: int, seed: int) -> dict:
    """The expert's centroid and the target: everything but the agents' training."""
    importlib.import_module("centroid_envs")  # registers the ids on a Ray worker too
    start = (size // 2 + 1, size // 5)  # off the OPT expert's path (top row, last column)
    source = gym.make("centroid_gym/GridWorld-v0", size=size)
    mdp, true_reward, _ = cg.TabularMDP.from_env(source, gamma=GAMMA)
    expert = cg.expert_policy(mdp, true_reward, model=model, temperature=0.1)
    demos = cg.collect(source, expert, n_episodes=20 if model == "opt" else 200, seed=seed)
    centroid = cg.estimate_centroid(demos, model=model)
    if model == "opt":  # deterministic expert: the estimate is the exact centroid
        assert np.array_equal(centroid.reward, cg.exact_centroid(mdp, expert, model="opt").reward)

    def make_target() -> gym.Env:
        return gym.make("centroid_gym/GridWorld-reversed-v0", size=size, start=start)

    target, target_true, _ = cg.TabularMDP.from_env(make_target(), gamma=GAMMA)
    on_support = bool(centroid.support[int(np.flatnonzero(target.initial)[0])])
    # The OPT expert's support is its path; the BIRL expert splits between the tied
    # shortest moves (right and down) and visits nearly every cell, the start included.
    assert model != "opt" or not on_support
    assert not target.terminal.any()  # so the printed form is the library's + 1 / (1 - gamma)
    return {"centroid": centroid, "make_target": make_target, "target": target, "target_true": target_true,
            "on_support": on_support}


def agent_job(job: dict) -> dict:
    """One job of the sweep: agent ``job["agent"]`` trained on the centroid reward of
    ``job["model"]`` in the reversed grid; its exact values and the Monitor's returns."""
    torch.set_num_threads(1)  # on every worker: the networks are small and the cores shared
    sc = scenario(job["model"], job["size"], job["seed"])
    monitor = Monitor(sc["make_target"]())
    env = cg.CentroidReward(monitor, sc["centroid"])
    t = time.perf_counter()
    pi = agents(job["steps"], job["seed"])[job["agent"]](env)
    seconds = time.perf_counter() - t
    true_returns = monitor.get_episode_rewards()
    return {
        "v": value(sc["target"], pi, sc["centroid"].reward),
        "v_true": value(sc["target"], pi, sc["target_true"]),
        "monitor_last20": float(np.mean(true_returns[-20:])) if true_returns else None,
        "seconds": seconds,
    }


def run_model(
    model: str, size: int, steps: int, seed: int, results: dict
) -> tuple[list[list[str]], dict, tuple]:
    """Rows of the table and ``{agent: (ratio or None, normalised)}`` for one model, from
    the agents' ``results`` (``{agent: agent_job result}``)."""
    sc = scenario(model, size, seed)
    centroid, target, target_true = sc["centroid"], sc["target"], sc["target_true"]
    label = f"{model.upper()} (start {'on' if sc['on_support'] else 'off'} support)"
    # Value of the theorem's printed form minus the library's (OPT only; BIRL is unshifted).
    shift = 1.0 / (1.0 - GAMMA) if model == "opt" else 0.0
    planned = cg.plan(target, centroid)
    uniform = np.full((target.n_states, target.n_actions), 1.0 / target.n_actions)
    v_plan, v_unif = value(target, planned, centroid.reward), value(target, uniform, centroid.reward)

    def ratio_cell(v: float) -> tuple[float | None, str]:
        if model != "opt":  # negative values: a ratio means nothing, the normalised score does
            return None, "-"
        r = (v + shift) / (v_plan + shift)
        return r, f"{r:.1%}"

    rows = [
        [label, "planned (plan on centroid)", "-", f"{v_plan:.3f}", f"{v_plan + shift:.3f}",
         ratio_cell(v_plan)[1], "1.000", f"{value(target, planned, target_true):.3f}", "-"],
        [label, "uniform", "-", f"{v_unif:.3f}", f"{v_unif + shift:.3f}", ratio_cell(v_unif)[1],
         "0.000", f"{value(target, uniform, target_true):.3f}", "-"],
    ]
    scores = {}
    for name, res in results.items():
        v = res["v"]
        ratio, ratio_text = ratio_cell(v)
        normalised = (v - v_unif) / (v_plan - v_unif)
        scores[name] = (ratio, normalised)
        rows.append(
            [
                label,
                f"{name} on CentroidReward",
                f"{steps:,}",
                f"{v:.3f}",
                f"{v + shift:.3f}",
                ratio_text,
                f"{normalised:.3f}",
                f"{res['v_true']:.3f}",
                "-" if res["monitor_last20"] is None else f"{res['monitor_last20']:.2f}",
            ]
        )
        print(f"{model} {name}: of planned {ratio_text}, normalised {normalised:.3f} "
              f"(trained in {res['seconds']:.0f} s)", flush=True)
    return rows, scores, (v_unif, v_plan, shift)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5x5 grid, fewer steps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--models", nargs="+", default=["opt", "birl"], choices=["opt", "mce", "birl"])
    parser.add_argument("--out", default=str(RESULTS_DIR), help="results folder")
    parser.add_argument("--out-jobs", default=None, help="folder of per-job records (resumable)")
    add_sweep_arguments(parser)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    size, steps = (5, 15_000) if args.quick else (10, 60_000)
    start = (size // 2 + 1, size // 5)

    # One job per (model, agent): independent runs, on this process or on Ray.
    names = list(agents(steps, args.seed))
    jobs = [{"model": m, "agent": a, "size": size, "steps": steps, "seed": args.seed}
            for m in args.models for a in names]
    results = run_sweep(agent_job, jobs, out_dir=args.out_jobs, progress=sys.stderr.isatty(),
                        **sweep_options(args))
    for r in results:
        if not r.ok:
            print(f"job {r.job} failed: {r.error}", file=sys.stderr)
    if not all(r.ok for r in results):
        return 1
    rows, all_scores = [], {}
    for model in args.models:
        done = {r.job["agent"]: r.result for r in results if r.job["model"] == model}
        model_rows, scores, _ = run_model(model, size, steps, args.seed, done)
        rows += model_rows
        all_scores.update({(model, k): v for k, v in scores.items()})
    headers = [
        "centroid", "policy", "steps", "V centroid", "V printed form", "of planned", "normalised",
        "V true", "Monitor true return (last 20)",
    ]
    table = format_table(headers, rows)
    met = all((r is None or r >= 0.9) and n >= 0.9 for r, n in all_scores.values())
    verdict = (
        "Target (every agent >= 90% of the planned policy's centroid return in the printed form "
        "(OPT), and normalised score >= 0.9): "
        f"{'met' if met else 'NOT met'} ("
        + ", ".join(
            f"{m.upper()} {k} {'' if r is None else f'{r:.1%} / '}{n:.3f}"
            for (m, k), (r, n) in all_scores.items()
        )
        + ")."
    )
    print(table, "", verdict, sep="\n")

    name = "sb3_transfer_quick" if args.quick else "sb3_transfer"
    write_markdown(
        Path(args.out) / f"{name}.md",
        [
            (
                f"{size}x{size} grid, M' reversed, start {start}, gamma {GAMMA}",
                table + "\n\n" + verdict,
            ),
            (
                "How to read it",
                "V centroid and V true are exact discounted values from the start of M' (policy "
                "evaluation on the tabular model) of the agent's greedy policy; 'V printed form' is "
                "the value under the theorem's printed form (OPT: 1 / 0 / 1/A, the library's + 1, "
                "so V centroid + 1 / (1 - gamma) since M' has no terminal states; BIRL: unshifted); "
                "'of planned' is its ratio to the planned policy's (OPT only: BIRL's values are "
                "negative). 'normalised' is (V - V uniform) / (V planned - V uniform). The OPT "
                "expert is deterministic (20 episodes); the BIRL expert is Boltzmann in Q* with "
                "temperature 0.1 (200 episodes), and its centroid is estimated from them. The "
                "Monitor column is the true undiscounted return of the last 20 training episodes, "
                "logged by SB3's Monitor placed inside the reward wrapper (exploration included). "
                "Under reversed dynamics the centroid replays the expert's actions and the true "
                "goal is never reached, by any policy that optimises the centroid (a property of "
                "the method).",
            ),
            (
                "Notes",
                f"Seed {args.seed}; one torch thread per agent. Each agent is one job of the sweep "
                "runner, so this table is the same whether the agents trained one after the other "
                "or in parallel on Ray; training times are printed by the run, not written here "
                "(they depend on the machine and its load).",
            ),
        ],
        title="Agents on the recovered reward: reversed-dynamics grid",
    )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.2))
    labels = [f"{m.upper()}\n{k}" for m, k in all_scores]
    ax.bar(labels, [n for _, n in all_scores.values()], color="tab:blue")
    ax.axhline(1.0, color="black", lw=1, label="planned on the centroid")
    ax.axhline(0.9, color="tab:red", ls="--", lw=1, label="target 0.9")
    ax.set_ylabel("normalised centroid return\n(0 uniform, 1 planned)")
    ax.set_title(f"{size}x{size} reversed grid, {steps:,} steps per agent")
    ax.legend(loc="lower right")
    save_figure(fig, Path(args.out) / f"{name}.png")
    return 0 if met else 1


if __name__ == "__main__":
    raise SystemExit(main())
