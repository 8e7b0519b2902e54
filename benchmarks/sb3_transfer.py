"""Agents trained on the recovered reward: a grid where the centroid transfers, and the
reversed grid where it does not.

    .venv/bin/python benchmarks/sb3_transfer.py           # 10x10 grid, 60k steps per agent
    .venv/bin/python benchmarks/sb3_transfer.py --quick   # 5x5 grid, 15k steps per agent
    .venv/bin/python benchmarks/sb3_transfer.py --steps 20000   # another budget per agent

Writes ``benchmarks/results/sb3_transfer.md`` (or ``sb3_transfer_quick.md``) and the
PNG beside it, and prints the table.

The source ``M`` (section ``sec: experiments``): ``centroid_gym/GridWorld-v0``, start
top-left, reward 1 in the bottom-right cell; the OPT expert acts optimally (ties to the
lowest action index, so it walks right along the top row, then down the last column),
the BIRL expert is Boltzmann in ``Q*`` with temperature 0.1 (it splits between the tied
shortest moves and visits nearly every cell). Their demonstrations (``collect``: 20
episodes for OPT, 200 for BIRL) give the centroid (``estimate_centroid``; with the
deterministic expert it equals the exact one). Two targets ``M'``:

* **start shift + slip (the centroid transfers)**: the start moves to the middle of the
  top row and every action slips to a random one with probability 0.2. The agent is
  knocked off the demonstrated path and must find its way back; the centroid rewards
  exactly that, and its optimum is close to the true optimum in ``M'``.
* **reversed arrows (the failure case)**: the four arrows move the other way and the
  start lies off the OPT expert's path. As the design notes warn, the centroid's optimum
  replays the expert's actions (into the wall) and never reaches the true goal: a
  property of the method, which every agent that optimises the centroid shares.

DQN and PPO (Stable-Baselines3, through ``train_sb3`` on ``CentroidReward(Monitor(M'),
centroid)``) and tabular ``QLearning`` learn from the centroid alone; each learned policy
is read back as a table (``sb3_policy_table``) and scored *exactly* (``policy_evaluation``
on the tabular model of ``M'``, discount 0.95) under the centroid and under the expert's
true reward, against the policy planned on the centroid (``plan``), the policy planned on
the true reward (the oracle) and the uniform policy. Two scores, each 0 for the uniform
policy: the centroid score ``(V - V_uniform) / (V_planned - V_uniform)`` under the
centroid (1 = as good as planning on it), and the true score under the true reward
(1 = the oracle; one minus the normalised suboptimality). Target: every agent's centroid
score is at least 0.9 (and, for OPT, 90% of the planned policy's return in the theorem's
printed form, ``1 / 0 / 1/A``, which on these grids without terminal states is the
library's value plus ``1 / (1 - gamma)``).

Torch runs on one thread: the networks are small and the cores shared. Each (target,
model, agent) triple is one job of the sweep runner (``centroid_gym.experiments.sweep``):
``--backend ray [--address ADDR] [--workers K]`` trains the agents in parallel on Ray, and ``--out-jobs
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


#: Target name -> (label, whether the centroid is expected to transfer).
TARGETS = {
    "shift": ("start shift + slip 0.2", True),
    "reversed": ("reversed arrows (the failure case)", False),
}
SLIP = 0.2


def target_kwargs(target: str, size: int) -> dict:
    """Options of ``centroid_gym/GridWorld-v0`` for the target ``M'``."""
    if target == "shift":  # the middle of the top row: on the OPT expert's path
        return {"size": size, "start": (0, size // 2), "slip": SLIP}
    return {"size": size, "start": (size // 2 + 1, size // 5), "reversed": True}  # off the OPT path


def scenario(target: str, model: str, size: int, seed: int) -> dict:
    """The expert's centroid and the target: everything but the agents' training."""
    importlib.import_module("centroid_envs")  # registers the ids on a Ray worker too
    source = gym.make("centroid_gym/GridWorld-v0", size=size)
    mdp, true_reward, _ = cg.TabularMDP.from_env(source, gamma=GAMMA)
    expert = cg.expert_policy(mdp, true_reward, model=model, temperature=0.1)
    demos = cg.collect(source, expert, n_episodes=20 if model == "opt" else 200, seed=seed)
    centroid = cg.estimate_centroid(demos, model=model)
    if model == "opt":  # deterministic expert: the estimate is the exact centroid
        assert np.array_equal(centroid.reward, cg.exact_centroid(mdp, expert, model="opt").reward)
    kwargs = target_kwargs(target, size)

    def make_target() -> gym.Env:
        return gym.make("centroid_gym/GridWorld-v0", **kwargs)

    target_mdp, target_true, _ = cg.TabularMDP.from_env(make_target(), gamma=GAMMA)
    on_support = bool(centroid.support[int(np.flatnonzero(target_mdp.initial)[0])])
    # The OPT expert's support is its path: the shifted start lies on it, the reversed
    # grid's start off it. The BIRL expert visits nearly every cell, both starts included.
    assert model != "opt" or on_support == (target == "shift")
    assert not target_mdp.terminal.any()  # so the printed form is the library's + 1 / (1 - gamma)
    return {"centroid": centroid, "make_target": make_target, "target": target_mdp,
            "target_true": target_true, "on_support": on_support, "start": kwargs["start"]}


def agent_job(job: dict) -> dict:
    """One job of the sweep: agent ``job["agent"]`` trained on the centroid reward of
    ``job["model"]`` in target ``job["target"]``; its exact values and the Monitor's returns."""
    torch.set_num_threads(1)  # on every worker: the networks are small and the cores shared
    sc = scenario(job["target"], job["model"], job["size"], job["seed"])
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
    target: str, model: str, size: int, steps: int, seed: int, results: dict
) -> tuple[list[list[str]], dict, float]:
    """Rows of the table, ``{agent: (ratio or None, centroid score, true score)}`` and the
    planned policy's true score, for one (target, model), from the agents' ``results``
    (``{agent: agent_job result}``)."""
    sc = scenario(target, model, size, seed)
    centroid, mdp, true = sc["centroid"], sc["target"], sc["target_true"]
    label = f"{TARGETS[target][0]}: {model.upper()} (start {'on' if sc['on_support'] else 'off'} support)"
    # Value of the theorem's printed form minus the library's (OPT only; BIRL is unshifted).
    shift = 1.0 / (1.0 - GAMMA) if model == "opt" else 0.0
    planned = cg.plan(mdp, centroid)
    oracle = cg.plan(mdp, true)
    uniform = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    v_plan, v_unif = value(mdp, planned, centroid.reward), value(mdp, uniform, centroid.reward)
    t_oracle, t_unif = value(mdp, oracle, true), value(mdp, uniform, true)

    def ratio_cell(v: float) -> tuple[float | None, str]:
        if model != "opt":  # negative values: a ratio means nothing, the normalised score does
            return None, "-"
        r = (v + shift) / (v_plan + shift)
        return r, f"{r:.1%}"

    def row(name: str, budget: str, v: float, v_true: float, monitor: str) -> list[str]:
        return [label, name, budget, f"{v:.3f}", f"{v + shift:.3f}", ratio_cell(v)[1],
                f"{(v - v_unif) / (v_plan - v_unif):.3f}", f"{v_true:.3f}",
                f"{(v_true - t_unif) / (t_oracle - t_unif):.3f}", monitor]

    rows = [
        row("planned (plan on centroid)", "-", v_plan, value(mdp, planned, true), "-"),
        row("oracle (plan on true reward)", "-", value(mdp, oracle, centroid.reward), t_oracle, "-"),
        row("uniform", "-", v_unif, t_unif, "-"),
    ]
    scores = {}
    for name, res in results.items():
        ratio, ratio_text = ratio_cell(res["v"])
        normalised = (res["v"] - v_unif) / (v_plan - v_unif)
        true_score = (res["v_true"] - t_unif) / (t_oracle - t_unif)
        scores[name] = (ratio, normalised, true_score)
        monitor = "-" if res["monitor_last20"] is None else f"{res['monitor_last20']:.2f}"
        rows.append(row(f"{name} on CentroidReward", f"{steps:,}", res["v"], res["v_true"], monitor))
        print(f"{target} {model} {name}: of planned {ratio_text}, centroid score {normalised:.3f}, "
              f"true score {true_score:.3f} (trained in {res['seconds']:.0f} s)", flush=True)
    return rows, scores, (value(mdp, planned, true) - t_unif) / (t_oracle - t_unif)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5x5 grid, fewer steps")
    parser.add_argument("--steps", type=int, default=None,
                        help="environment steps per agent (default 60000, quick 15000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--targets", nargs="+", default=list(TARGETS), choices=list(TARGETS))
    parser.add_argument("--models", nargs="+", default=["opt", "birl"], choices=["opt", "mce", "birl"])
    parser.add_argument("--out", default=str(RESULTS_DIR), help="results folder")
    parser.add_argument("--out-jobs", default=None, help="folder of per-job records (resumable)")
    add_sweep_arguments(parser)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    size, default_steps = (5, 15_000) if args.quick else (10, 60_000)
    steps = args.steps or default_steps
    budget = "the default" if steps == default_steps else f"--steps {steps}; the default is {default_steps:,}"

    # One job per (target, model, agent): independent runs, on this process or on Ray.
    names = list(agents(steps, args.seed))
    jobs = [{"target": g, "model": m, "agent": a, "size": size, "steps": steps, "seed": args.seed}
            for g in args.targets for m in args.models for a in names]
    results = run_sweep(agent_job, jobs, out_dir=args.out_jobs, progress=sys.stderr.isatty(),
                        **sweep_options(args))
    for r in results:
        if not r.ok:
            print(f"job {r.job} failed: {r.error}", file=sys.stderr)
    if not all(r.ok for r in results):
        return 1
    rows, all_scores, planned_true = [], {}, {}
    for target in args.targets:
        for model in args.models:
            done = {r.job["agent"]: r.result for r in results
                    if r.job["model"] == model and r.job["target"] == target}
            model_rows, scores, planned_true[target, model] = run_model(
                target, model, size, steps, args.seed, done
            )
            rows += model_rows
            all_scores.update({(target, model, k): v for k, v in scores.items()})
    headers = [
        "target M'", "policy", "steps", "V centroid", "V printed form", "of planned", "centroid score",
        "V true", "true score", "Monitor true return (last 20)",
    ]
    table = format_table(headers, rows)
    met = all((r is None or r >= 0.9) and n >= 0.9 for r, n, _ in all_scores.values())
    verdict = (
        "Target (every agent's centroid score >= 0.9, and for OPT >= 90% of the planned policy's "
        "return in the printed form): "
        f"{'met' if met else 'NOT met'} ("
        + ", ".join(
            f"{TARGETS[g][0].split(' (')[0]} {m.upper()} {k} {'' if r is None else f'{r:.1%} / '}{n:.3f}"
            for (g, m, k), (r, n, _) in all_scores.items()
        )
        + ")."
    )
    print(table, "", verdict, sep="\n")

    def score_range(target: str, which: int) -> str:
        vals = [f"{v[which]:.3f}" for (g, _, _), v in all_scores.items() if g == target]
        lo, hi = min(vals, key=float), max(vals, key=float)
        return f"{lo} for every agent" if lo == hi else f"{lo} to {hi}"

    def true_range(target: str) -> str:
        return score_range(target, 2)

    outcome = []
    if "shift" in args.targets:
        outcome.append(
            f"**Where the centroid transfers** (start moved to {target_kwargs('shift', size)['start']}, slip "
            f"{SLIP}): the agents trained on the centroid alone score {true_range('shift')} of the way from "
            "the uniform policy (0) to the oracle that plans with the true reward (1), under the true "
            "reward they never saw."
        )
    if "reversed" in args.targets:
        outcome.append(
            f"**The failure case** (reversed arrows, start {target_kwargs('reversed', size)['start']}): "
            f"the agents' centroid score is {score_range('reversed', 1)} (1 = as good as planning on "
            f"it), and the true score {true_range('reversed')}: no better than the uniform policy. The "
            "centroid replays the "
            "expert's actions, which under reversed dynamics lead away from the goal (a property of the "
            "method, not of the agents; see the transfer benchmark's reversed scenarios)."
        )
    name = "sb3_transfer_quick" if args.quick else "sb3_transfer"
    write_markdown(
        Path(args.out) / f"{name}.md",
        [
            (f"{size}x{size} grid, gamma {GAMMA}, {steps:,} steps per agent", table + "\n\n" + verdict),
            ("What it shows", "\n\n".join(outcome)),
            (
                "How to read it",
                "V centroid and V true are exact discounted values from the start of M' (policy "
                "evaluation on the tabular model) of the agent's greedy policy; 'V printed form' is "
                "the value under the theorem's printed form (OPT: 1 / 0 / 1/A, the library's + 1, "
                "so V centroid + 1 / (1 - gamma) since M' has no terminal states; BIRL: unshifted); "
                "'of planned' is its ratio to the planned policy's (OPT only: BIRL's values are "
                "negative). 'centroid score' is (V - V uniform) / (V planned - V uniform) under the "
                "centroid; 'true score' the same under the true reward with the oracle in place of "
                "the planned policy (1 - the normalised suboptimality). The OPT expert is "
                "deterministic (20 episodes); the BIRL expert is Boltzmann in Q* with temperature 0.1 "
                "(200 episodes), and its centroid is estimated from them. The Monitor column is the "
                "true undiscounted return of the last 20 training episodes, logged by SB3's Monitor "
                "placed inside the reward wrapper (exploration included).",
            ),
            (
                "Notes",
                f"Seed {args.seed}; {steps:,} steps per agent ({budget}); one torch thread per agent; "
                f"{len(jobs)} agents, "
                f"{sum(r.result['seconds'] for r in results) / 60:.0f} min of training in all (the sum "
                "of the jobs' times) on a shared, loaded 2-core machine (indicative only). Each agent "
                "is one job of the sweep runner, so this table is the same whether the agents trained "
                "one after the other or in parallel on Ray.",
            ),
        ],
        title="Agents on the recovered reward: where the centroid transfers, and where it fails",
    )
    plot(all_scores, planned_true, args.targets, size, steps, Path(args.out) / f"{name}.png")
    return 0 if met else 1


def plot(all_scores: dict, planned_true: dict, targets: list[str], size: int, steps: int, path: Path) -> None:
    """One panel per target: per (model, agent), the centroid score beside the true score,
    and the true score of the policy planned on the centroid (what optimising it gives)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(targets), figsize=(5.6 * len(targets), 4.0), squeeze=False, sharey=True)
    colours = {"centroid": "tab:blue", "true": "tab:orange"}
    for ax, target in zip(axes[0], targets, strict=True):
        keys = [k for k in all_scores if k[0] == target]
        x = np.arange(len(keys), dtype=np.float64)
        cent = np.array([all_scores[k][1] for k in keys])
        true = np.array([all_scores[k][2] for k in keys])
        for dx, vals, key, text in ((-0.2, cent, "centroid", "centroid return (1 = planned on the centroid)"),
                                    (0.2, true, "true", "true return in M' (1 = the oracle)")):
            ax.bar(x + dx, vals, 0.4, color=colours[key], label=text)
            near = np.abs(vals) < 0.02  # a bar too short to see: mark its value
            ax.plot(x[near] + dx, vals[near], "D", color=colours[key], markeredgecolor="black",
                    markeredgewidth=0.6, markersize=5, zorder=4)
        ax.hlines([planned_true[target, m] for _, m, _ in keys], x + 0.02, x + 0.38, color="black", lw=2,
                  zorder=5, label="true return of the policy planned on the centroid")
        ax.axhline(1.0, color="black", lw=0.8)
        ax.axhline(0.0, color="0.3", lw=0.8)
        ax.axhline(0.9, color="tab:red", ls="--", lw=0.8, label="target 0.9 (centroid return)")
        ax.set_xticks(x, [f"{m.upper()}\n{a}" for _, m, a in keys], fontsize=8)
        label, works = TARGETS[target]
        ax.set_title(f"{label}:\nthe centroid {'transfers' if works else 'does not reach the true goal'}",
                     fontsize=10, color="black" if works else "tab:red")
        ax.set_ylim(-0.1, 1.15)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("score (0 = uniform policy)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle(f"Agents trained on the centroid alone, {size}x{size} grid, {steps:,} steps each",
                 fontsize=11)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    save_figure(fig, path)


if __name__ == "__main__":
    raise SystemExit(main())
