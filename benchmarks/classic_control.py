"""Classic-control transfer under shifted physics: discretised and learned centroids.

    .venv/bin/python benchmarks/classic_control.py           # 3 seeds, 15k PPO steps per agent
    .venv/bin/python benchmarks/classic_control.py --quick   # 1 seed, 5k steps
    .venv/bin/python benchmarks/classic_control.py --replot  # the figure again, from the saved JSON

Writes ``benchmarks/results/classic_control.md`` (or ``classic_control_quick.md``), the
PNG and a JSON of every per-seed figure beside it, and prints the table.

For each pair of ``centroid_envs.CLASSIC_PAIRS`` (CartPole: a pole twice as long and
three times as heavy in ``M'``; MountainCar: 80% of the engine's force), the expert is a
known controller (``centroid_envs.cartpole_controller``, ``mountain_car_controller``)
with 10% uniform noise, so its policy is stochastic and the MCE model fits it. Its
demonstrations in the source ``M`` (raw observations and actions,
``collect_observations``) give two MCE centroids:

* **discretised**: ``DiscretizeObservation`` (CartPole: quantile bins fitted on the
  demonstrations; MountainCar: uniform bins), counts and ``estimate_centroid``, looked up
  at the bin of each raw observation (``DiscretizeObservation.reward_fn``);
* **learned**: ``LearnedCentroid`` (an MLP classifier, early stopped) on the raw
  observations.

A PPO agent (Stable-Baselines3, the same hyper-parameters everywhere, observations
standardised by the demonstrations' mean and spread, rewards computed on the raw ones)
is trained in the target ``M'`` on each centroid through ``LearnedCentroidReward``, and
on the environment's own reward (the oracle). Baselines: BC transfer (the discretised
expert policy ``N(s, a) / N(s)`` on visited bins, uniform elsewhere, as in appendix
``apx: BC policy``; and the learned classifier's greedy action), the planned policy on
an *empirical* model of ``M'`` (``estimate_model`` from episodes of the controller with
30% noise in ``M'``, ``plan`` with the discretised centroid), the expert itself and the
uniform policy. Every policy is scored by the true undiscounted return of the target
over evaluation episodes; the table gives the mean and standard error over seeds (each
seed redraws the demonstrations, the classifier, the agents and the evaluation starts).
"Acts like the controller" is the share of evaluation steps whose action is the
noise-free controller's at that observation.

Torch runs on one thread: the networks are small and the cores shared.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import centroid_envs as ce
import gymnasium as gym
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import RESULTS_DIR, format_table, save_figure, write_markdown, write_text

import centroid_gym as cg

GAMMA = 0.99
EPSILON = 0.1
EXPLORE_EPSILON = 0.3
PPO_KWARGS: dict[str, Any] = {
    "gamma": GAMMA,
    "n_steps": 256,
    "batch_size": 64,
    "n_epochs": 10,
    "learning_rate": 1e-3,
    "gae_lambda": 0.9,
    "ent_coef": 0.01,
    "policy_kwargs": {"net_arch": [64, 64]},
}


@dataclass(frozen=True)
class PairSetup:
    """How one pair is run."""

    name: str
    """The pair's name in ``centroid_envs.CLASSIC_PAIRS``."""
    controller: Any
    """The noise-free expert ``controller(obs) -> action``."""
    n_actions: int
    """Number of actions."""
    n_demos: int
    """Expert episodes recorded in the source."""
    n_explore: int
    """Episodes of the noisier controller in the target, for the empirical model."""
    bins: tuple[int, ...]
    """Bins per observation dimension."""
    quantile: bool
    """Quantile edges fitted on the demonstrations (else uniform between the space's bounds)."""
    worst: float = 0.0
    """The lowest return possible (the bars of the figure start there)."""


SETUPS = {
    "cartpole": PairSetup("cartpole", ce.cartpole_controller, 2, 20, 30, (3, 3, 6, 6), quantile=True),
    "mountaincar": PairSetup(
        "mountaincar", ce.mountain_car_controller, 3, 30, 60, (12, 12), quantile=False, worst=-200.0
    ),
}

METHODS = [
    ("expert", "expert (noise-free controller)"),
    ("demonstrator", f"demonstrator (controller, {EPSILON:.0%} noise)"),
    ("uniform", "uniform policy"),
    ("bc_disc", "BC transfer (discretised)"),
    ("bc_learned", "BC (learned classifier, greedy)"),
    ("plan_disc", "plan on empirical M' (discretised centroid)"),
    ("ppo_disc", "PPO on discretised centroid"),
    ("ppo_disc_conv", "PPO on discretised centroid, termination earning 0"),
    ("ppo_learned", "PPO on learned centroid"),
    ("ppo_oracle", "PPO on true reward (oracle)"),
]


def evaluate(env_id: str, policy: Any, n_episodes: int, seed: int, controller: Any) -> tuple[float, float]:
    """Mean true return over ``n_episodes`` and the share of steps acting like ``controller``."""
    data, returns = cg.collect_observations(gym.make(env_id), policy, n_episodes=n_episodes, seed=seed)
    agree = float(np.mean(controller(data.observations) == data.actions))
    return float(returns.mean()), agree


def table_policy(disc: ce.DiscretizeObservation, pi: np.ndarray, seed: int, *, greedy: bool) -> Any:
    """A raw-observation policy reading an ``(S, A)`` table at the bin of the observation."""
    rng = np.random.default_rng(seed)
    cum = np.cumsum(pi, axis=1)

    def act(obs: Any) -> int:
        s = disc.index(obs)
        if greedy:
            return int(np.argmax(pi[s]))
        return int(min(np.searchsorted(cum[s], rng.random(), side="right"), pi.shape[1] - 1))

    return act


def run_seed(setup: PairSetup, seed: int, steps: int, n_eval: int) -> tuple[dict, dict]:
    """``{method: (mean return, agreement)}`` and facts about the data, for one seed."""
    src_id, tgt_id = ce.CLASSIC_PAIRS[setup.name]
    expert = ce.noisy(setup.controller, setup.n_actions, EPSILON, seed=seed)
    data, src_returns = cg.collect_observations(gym.make(src_id), expert, n_episodes=setup.n_demos, seed=seed)

    # The discretised centroid.
    base = gym.make(src_id)
    if setup.quantile:
        disc = ce.DiscretizeObservation(
            base, edges=ce.quantile_edges(data.observations, setup.bins), terminal_state=True
        )
    else:
        disc = ce.DiscretizeObservation(base, bins=setup.bins, terminal_state=True)
    demos = data.discretize(disc.index, disc.n_states, terminal_state=disc.terminal_index)
    centroid = cg.estimate_centroid(demos, model="mce")
    # The learned centroid.
    t0 = time.perf_counter()
    learned = cg.LearnedCentroid(model="mce", hidden=(64, 64), max_epochs=100, patience=5, seed=seed)
    learned.fit(data.observations, data.actions, n_actions=setup.n_actions)
    fit_seconds = time.perf_counter() - t0

    # Terminations the expert never produced (CartPole's failures) are absorbing states
    # outside its support; the expert's own (MountainCar's goal) keep the convention's 0.
    end = 0.0 if data.terminated.any() else cg.termination_penalty(pi_min=centroid.pi_min, gamma=GAMMA)
    eval_seed = 10_000 + 100 * seed
    out: dict[str, tuple[float, float]] = {}

    def score(key: str, policy: Any) -> None:
        out[key] = evaluate(tgt_id, policy, n_eval, eval_seed, setup.controller)

    score("expert", setup.controller)
    score("demonstrator", ce.noisy(setup.controller, setup.n_actions, EPSILON, seed=seed + 1))
    rng = np.random.default_rng(seed)
    score("uniform", lambda obs: int(rng.integers(setup.n_actions)))
    bc = np.where(
        centroid.support[:, None],
        centroid.counts / np.maximum(1, centroid.counts.sum(1))[:, None],
        1.0 / setup.n_actions,
    )
    score("bc_disc", table_policy(disc, bc, seed, greedy=False))
    score("bc_learned", learned.predict)

    # Plan on an empirical model of M' estimated from noisier play of the controller there.
    explorer = ce.noisy(setup.controller, setup.n_actions, EXPLORE_EPSILON, seed=seed + 2)
    explore, _ = cg.collect_observations(
        gym.make(tgt_id), explorer, n_episodes=setup.n_explore, seed=seed + 7
    )
    model = cg.estimate_model(
        explore.discretize(disc.index, disc.n_states, terminal_state=disc.terminal_index), gamma=GAMMA
    )
    # The lump sum of a terminating step, folded into the expected reward of each pair.
    p_end = np.asarray(model.mdp.sparse_transitions()[:, [disc.terminal_index]].todense()).reshape(-1)
    planned = cg.plan(model.mdp, centroid.reward + end * p_end.reshape(centroid.reward.shape))
    score("plan_disc", table_policy(disc, planned, seed, greedy=True))

    # Every agent sees observations standardised by the demonstrations' statistics (a fixed
    # affine map: MountainCar's velocities are about 0.01 otherwise); rewards see raw ones.
    mean, scale = data.observations.mean(axis=0), data.observations.std(axis=0) + 1e-8

    def standardise(obs: Any) -> np.ndarray:
        return ((np.asarray(obs, dtype=np.float64) - mean) / scale).astype(np.float32)

    box = gym.spaces.Box(-np.inf, np.inf, shape=mean.shape, dtype=np.float32)
    train_seconds = {}
    runs = [
        ("ppo_disc", disc.reward_fn(centroid), end),
        ("ppo_disc_conv", disc.reward_fn(centroid), 0.0),
        ("ppo_learned", learned, end),
        ("ppo_oracle", None, 0.0),
    ]
    for key, reward, end_reward in runs:
        if key == "ppo_disc_conv" and end == 0.0:  # the same agent as ppo_disc
            out[key] = out["ppo_disc"]
            continue
        env = gym.make(tgt_id)
        if reward is not None:
            env = cg.LearnedCentroidReward(env, reward, termination_reward=end_reward)
        env = gym.wrappers.TransformObservation(env, standardise, box)
        t0 = time.perf_counter()
        agent = cg.train_sb3("ppo", env, total_timesteps=steps, seed=seed, **PPO_KWARGS)
        train_seconds[key] = time.perf_counter() - t0
        score(key, lambda obs, agent=agent: agent.predict(standardise(obs), deterministic=True)[0])
        print(f"  {setup.name} seed {seed} {key}: {out[key][0]:.1f} ({train_seconds[key]:.0f} s)", flush=True)
    facts = {
        "n_episodes": len(data),
        "n_transitions": data.n_transitions,
        "source_return": float(src_returns.mean()),
        "n_states": disc.n_states,
        "visited_states": int(centroid.support.sum()),
        "fit_seconds": fit_seconds,
        "fit_epochs": learned.n_epochs_,
        "train_seconds": train_seconds,
        "explore_transitions": explore.n_transitions,
        "model_seen_pairs": int(model.seen.sum()),
        "termination_reward": end,
        "demos_terminated": int(data.terminated.sum()),
    }
    return out, facts


def mean_se(values: list[float]) -> tuple[float, float | None]:
    arr = np.asarray(values, dtype=np.float64)
    se = float(arr.std(ddof=1) / np.sqrt(arr.size)) if arr.size > 1 else None
    return float(arr.mean()), se


def fmt(m: float, se: float | None) -> str:
    return f"{m:.1f}" if se is None else f"{m:.1f} ± {se:.1f}"


def clearly_above(a: tuple[float, float | None], b: tuple[float, float | None]) -> bool:
    """Whether mean ``a`` exceeds mean ``b`` by more than two standard errors of the difference."""
    return a[0] - b[0] > 2.0 * float(np.hypot(a[1] or 0.0, b[1] or 0.0)) + 1e-9


def prose(
    name: str,
    stats: dict[str, tuple[float, float | None]],
    agree: dict[str, float],
    has_conv: bool,
    seeds: dict[str, list[float]],
) -> str:
    """What the figures of one pair say, in words."""
    e, o, bc = stats["expert"][0], stats["ppo_oracle"][0], stats["bc_disc"][0]
    conv = stats["ppo_disc_conv"][0]
    d, lrn = stats["ppo_disc"][0], stats["ppo_learned"][0]
    u = stats["uniform"][0]
    span = max(abs(e - u), 1e-9)
    parts = [
        f"**{name}.** In the target the noise-free controller scores {e:.1f} and the uniform policy "
        f"{u:.1f}. PPO on the discretised centroid reaches {d:.1f} ({(d - u) / span:.0%} of the way from "
        f"uniform to the expert), on the learned centroid {lrn:.1f} ({(lrn - u) / span:.0%}), and on the "
        f"true reward {o:.1f} ({(o - u) / span:.0%}), all with the same budget."
    ]
    best = "ppo_learned" if lrn >= d else "ppo_disc"
    worst_c = "ppo_disc" if best == "ppo_learned" else "ppo_learned"
    if clearly_above(stats[best], stats["ppo_oracle"]):
        parts.append(
            "A centroid-trained agent beats the oracle by more than two standard errors: the centroid is a "
            "dense reward (every step says how expert-like the action was) where the true reward is sparse "
            "or slow to credit, so within a short budget imitation is the easier problem."
        )
    elif clearly_above(stats["ppo_oracle"], stats[worst_c]):
        parts.append("The oracle learns more from the same budget than at least one centroid-trained agent.")
    else:
        parts.append("Centroid-trained agents and the oracle are within two standard errors of each other.")
    parts.append(
        f"The centroid-trained agents act like the controller on {agree['ppo_disc']:.0%} (discretised) and "
        f"{agree['ppo_learned']:.0%} (learned) of their steps, against {agree['ppo_oracle']:.0%} for the "
        "oracle: the centroid rewards replaying the expert's actions, so it transfers as well as the "
        f"expert's behaviour survives the new physics (the controller itself scores {e:.1f} in M')."
    )
    if bc >= max(d, lrn):
        parts.append(
            f"BC transfer, which needs no training in M' at all, scores {bc:.1f}: the centroid-trained "
            "agents add nothing over replaying the expert here, as expected when the shift leaves the "
            "expert's actions good."
        )
    else:
        parts.append(
            f"BC transfer (no training in M') scores {bc:.1f}, below the best centroid-trained agent: BC "
            "replays the demonstrator's noisy action frequencies bin by bin (uniform in unvisited bins), "
            "where PPO's greedy policy keeps only the most rewarded action and generalises across bins."
        )

    def per_seed(key: str) -> str:
        return ", ".join(f"{v:.1f}" for v in seeds[key])

    if has_conv and clearly_above(stats["ppo_disc"], stats["ppo_disc_conv"]):
        parts.append(
            f"With the library's convention instead (termination earning 0), the same agent scores "
            f"{conv:.1f} and acts like the controller on {agree['ppo_disc_conv']:.0%} of its steps: every "
            "centroid reward is <= 0, so under that convention ending the episode is never worse than "
            "imitating, and the agent drifts towards it."
        )
    elif has_conv:
        parts.append(
            "With the library's convention instead (termination earning 0) the same agent scores "
            f"{conv:.1f}, within two standard errors of it, so the mean shows no clear difference; per "
            f"seed it scores {per_seed('ppo_disc_conv')} against {per_seed('ppo_disc')} with the penalty "
            f"(the uniform policy scores {u:.1f})."
        )
    return " ".join(parts)


def plot_results(results: dict[str, Any], pairs: list[str], *, steps: int, path: Path) -> None:
    """One panel per pair: each policy's true return in M' as a bar from the lowest
    possible return (mean ± SE over seeds), its value written beside it. A bar at that
    floor (MountainCar's uniform policy never reaches the goal: -200) has no length, so it
    is drawn as a marker on the floor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_seeds = len(results[pairs[0]]["per_seed"])
    seeds_text = f"{n_seeds} seed{'s' if n_seeds > 1 else ''}"
    fig, axes = plt.subplots(1, len(pairs), figsize=(6.2 * len(pairs), 4.2), squeeze=False)
    colours = {
        "expert": "black",
        "demonstrator": "0.4",
        "uniform": "0.6",
        "bc_disc": "tab:olive",
        "bc_learned": "tab:green",
        "plan_disc": "tab:purple",
        "ppo_disc": "tab:blue",
        "ppo_disc_conv": "lightsteelblue",
        "ppo_learned": "tab:cyan",
        "ppo_oracle": "tab:red",
    }
    keys = [k for k, _ in METHODS]
    for ax, pair in zip(axes[0], pairs, strict=True):
        stats = results[pair]["stats"]
        means = np.array([stats[k][0] for k in keys])
        errs = [stats[k][1] or 0.0 for k in keys]
        worst = SETUPS[pair].worst
        span = max(means.max(), worst + 1.0) - worst
        y = np.arange(len(keys))
        ax.barh(y, means - worst, left=worst, xerr=errs, color=[colours[k] for k in keys], capsize=3)
        floor = means - worst <= 0.01 * span
        for i in np.flatnonzero(floor):
            ax.plot(means[i], y[i], marker="D", markersize=6, color=colours[keys[i]], markeredgecolor="black",
                    markeredgewidth=0.6, clip_on=False, zorder=4)
        for yi, (m, e, at_floor) in enumerate(zip(means, errs, floor, strict=True)):
            text = f"{m:.1f}" + (" (the lowest return possible)" if at_floor else "")
            ax.text(m + e + (0.04 if at_floor else 0.015) * span, yi, text, va="center", fontsize=7)
        ax.set_xlim(worst - 0.03 * span, worst + 1.18 * span)
        ax.set_yticks(y, [label for _, label in METHODS], fontsize=8)
        ax.invert_yaxis()
        ax.set_xlabel("true return in the target M' (higher is better)")
        ax.set_title(f"{pair}: {ce.CLASSIC_PAIRS[pair][1].split('/')[1]}", fontsize=10)
        ax.axvline(stats["expert"][0], color="black", ls=":", lw=1)
        ax.axvline(worst, color="0.3", lw=0.8)
    fig.suptitle(f"Transfer under shifted physics ({seeds_text}, PPO {steps:,} steps; bars: mean ± SE)")
    fig.tight_layout()
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="1 seed, 5k steps per agent, 3 evaluation episodes"
    )
    parser.add_argument("--pairs", nargs="+", default=list(SETUPS), choices=list(SETUPS))
    parser.add_argument("--seeds", type=int, default=None, help="number of seeds (default 3, quick 1)")
    parser.add_argument(
        "--steps", type=int, default=None, help="PPO steps per agent (default 15000, quick 5000)"
    )
    parser.add_argument(
        "--replot", action="store_true",
        help="redraw the figure from the saved JSON of the last run (no training)",
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    n_seeds = args.seeds or (1 if args.quick else 3)
    steps = args.steps or (5_000 if args.quick else 15_000)
    name = "classic_control_quick" if args.quick else "classic_control"
    if args.replot:
        saved = json.loads((RESULTS_DIR / f"{name}.json").read_text())
        pairs = [p for p in args.pairs if p in saved]
        plot_results(saved, pairs, steps=steps, path=RESULTS_DIR / f"{name}.png")
        print(f"redrew {RESULTS_DIR / f'{name}.png'} from {name}.json")
        return 0
    n_eval = 3 if args.quick else 10
    t_start = time.perf_counter()

    results: dict[str, Any] = {}
    sections = []
    rows = []
    for name in args.pairs:
        setup = SETUPS[name]
        per_seed = [run_seed(setup, seed, steps, n_eval) for seed in range(n_seeds)]
        stats = {k: mean_se([r[k][0] for r, _ in per_seed]) for k, _ in METHODS}
        agree = {k: float(np.mean([r[k][1] for r, _ in per_seed])) for k, _ in METHODS}
        facts = per_seed[0][1]
        results[name] = {"per_seed": [{"returns": r, "facts": f} for r, f in per_seed]}
        src_id, tgt_id = ce.CLASSIC_PAIRS[name]
        shift = {
            k: v
            for k, v in ce.physics_of(gym.make(tgt_id)).items()
            if ce.physics_of(gym.make(src_id))[k] != v
        }
        penalised = any(f["termination_reward"] != 0.0 for _, f in per_seed)
        for key, label in METHODS:
            budget = f"{steps:,}" if key.startswith("ppo") else "-"
            if key == "ppo_disc_conv" and not penalised:
                label += " (the agent above: no penalty here)"
            rows.append([name, label, fmt(*stats[key]), f"{agree[key]:.0%}", budget])
        sections.append(
            (
                f"{name}: {src_id} -> {tgt_id}",
                f"Physics changed in M': {shift}. Demonstrations: {facts['n_episodes']} episodes "
                f"({facts['n_transitions']:,} transitions, mean source return "
                f"{facts['source_return']:.1f}, seed 0). Discretisation: {setup.bins} "
                f"{'quantile' if setup.quantile else 'uniform'} bins + 1 terminal state = "
                f"{facts['n_states']} "
                f"states, {facts['visited_states']} visited. Learned centroid: MLP (64, 64), "
                f"{facts['fit_epochs']} epochs, {facts['fit_seconds']:.1f} s. Empirical M': "
                f"{facts['explore_transitions']:,} transitions, {facts['model_seen_pairs']} (s, a) pairs "
                "seen. "
                f"Demonstrations ending by termination: {facts['demos_terminated']} of "
                f"{facts['n_episodes']}, so "
                f"a terminating step earns {facts['termination_reward']:.1f} on top of the centroid "
                "(termination_penalty when the expert never terminated, else 0; see How to read it). "
                f"PPO training time per agent (seed 0): "
                + ", ".join(f"{k} {v:.0f} s" for k, v in facts["train_seconds"].items())
                + ".\n\n"
                + prose(
                    name, stats, agree, penalised, {k: [r[k][0] for r, _ in per_seed] for k, _ in METHODS}
                ),
            )
        )
        results[name]["stats"] = stats
        results[name]["agree"] = agree

    headers = [
        "pair",
        "policy",
        "true return in M' (mean ± SE over seeds)",
        "acts like the controller",
        "PPO steps",
    ]
    table = format_table(headers, rows)
    total = time.perf_counter() - t_start
    print(table)
    seeds_text = f"{n_seeds} seed{'s' if n_seeds > 1 else ''}"
    write_markdown(
        RESULTS_DIR / f"{name}.md",
        [
            (f"Transfer table ({seeds_text}, {n_eval} evaluation episodes per policy and seed)", table),
            *sections,
            (
                "How to read it",
                "Returns are the target's true undiscounted returns (CartPole: +1 per step up to 500; "
                "MountainCar: -1 per step until the goal, at most 200 steps). SE is the standard error over "
                "seeds (none with one seed). The discretised and learned centroids are both MCE centroids of "
                "the same demonstrations: log max(pi_min, pi_hat) with pi_hat the bin counts or the "
                "classifier "
                "(an extension beyond the paper's tabular theorems: the bins make the process only "
                "approximately Markov, and the classifier has no notion of support; see the classic-control "
                "page of the docs). Every centroid reward is <= 0, so under the library's termination "
                "convention (terminal states earn 0) ending an episode is never worse for an agent than "
                "imitating (the row 'termination earning 0' measures what that does). A termination the "
                "expert never produced "
                "is, in the paper's infinite-horizon model, an absorbing state outside its support earning "
                "log pi_min forever, which is what termination_penalty adds at the terminating step; "
                "MountainCar's expert does terminate (at the goal), so there it stays 0. The centroid's "
                "optimum replays the expert's action distribution; under shifted physics that is what the "
                "true reward wants only insofar as the expert's controller still works in M' (the 'expert' "
                "row says how well it does).",
            ),
            (
                "Notes",
                f"PPO ({PPO_KWARGS}) on standardised observations for every agent; one torch thread; "
                f"total run time "
                f"{total / 60:.1f} min on a shared 2-core machine (times indicative only).",
            ),
        ],
        title="Classic control under shifted physics: discretised and learned centroids",
    )
    write_text(RESULTS_DIR / f"{name}.json", json.dumps(results, indent=1, default=float))

    plot_results(results, args.pairs, steps=steps, path=RESULTS_DIR / f"{name}.png")
    print(f"total {total / 60:.1f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
