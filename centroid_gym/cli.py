"""The ``centroid-gym`` command line: record experts, estimate centroid rewards, run
transfer scenarios, draw the policy panels, run the benchmarks and the demo.

Every command has ``--help``. Errors print one line (``centroid-gym CMD: error: ...``)
and exit with status 1; argument errors exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from centroid_gym._io import atomic_open
from centroid_gym.behavior import MODELS

__all__ = ["main"]

#: Methods of the demo (the fast ones; the benchmark runs them all).
DEMO_METHODS = ("centroid-opt", "centroid-exact", "mimic", "bc", "best-case", "oracle")


class CLIError(Exception):
    """An error reported to the user as one line, with exit status 1."""


# -- helpers -----------------------------------------------------------------------------
def _json_kwargs(text: str | None, name: str) -> dict[str, Any]:
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CLIError(
            f"{name} must be a JSON object such as '{{\"size\": 5}}', got {text!r} ({exc.msg})"
        ) from None
    if not isinstance(value, dict):
        raise CLIError(f"{name} must be a JSON object such as '{{\"size\": 5}}', got {text!r}")
    return value


def _make(env_id: str, kwargs: dict[str, Any], minigrid: bool) -> Any:
    from centroid_gym.scenarios import EnvConfig, make_env

    try:
        return make_env(EnvConfig(env_id, kwargs, minigrid=minigrid))
    except Exception as exc:  # gymnasium raises many kinds; say which env failed
        raise CLIError(f"cannot make environment {env_id!r} with {kwargs}: {exc}") from None


def _atomic_write(path: str | os.PathLike[str], write: Callable[[Any], None], mode: str = "w") -> None:
    with atomic_open(path, mode) as fh:
        write(fh)


def _progress(total: int, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, leave=False, disable=None, file=sys.stderr)


# -- collect -----------------------------------------------------------------------------
def _collect(args: argparse.Namespace) -> int:
    import centroid_gym as cg
    from centroid_gym.behavior import expert_policy
    from centroid_gym.recording import collect

    env = _make(args.env_id, _json_kwargs(args.env_kwargs, "--env-kwargs"), args.minigrid)
    model = cg.TabularMDP.from_env(env, gamma=args.gamma)
    S, A = model.mdp.n_states, model.mdp.n_actions
    if args.policy in MODELS:
        policy = expert_policy(model.mdp, model.reward, model=args.policy, temperature=args.temperature)
    elif args.policy == "uniform":
        policy = np.full((S, A), 1.0 / A)
    else:
        if not os.path.isfile(args.policy):
            raise CLIError(
                f"--policy must be opt, mce, birl, uniform or a .npy file of shape ({S}, {A}), "
                f"got {args.policy!r} (no such file)"
            )
        try:
            policy = np.load(args.policy, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise CLIError(f"--policy file {args.policy!r} is not a .npy array: {exc}") from None
    demos = collect(
        env,
        policy,
        n_episodes=args.episodes,
        horizon=args.horizon,
        seed=args.seed,
        progress=True,
        metadata={"expert": args.policy, "gamma": args.gamma, "temperature": args.temperature},
        workers=args.workers, backend=args.backend, address=args.address,
    )
    env.close()
    demos.save(args.out)
    print(f"wrote {len(demos)} episodes, {demos.n_transitions} transitions (S={S}, A={A}) to {args.out}")
    return 0


# -- estimate ----------------------------------------------------------------------------
def _estimate(args: argparse.Namespace) -> int:
    from centroid_gym.centroids import estimate_centroid
    from centroid_gym.data import Demonstrations

    demos = Demonstrations.load(args.file)
    c = estimate_centroid(demos, model=args.model, pi_min=args.pi_min, first_visit=args.first_visit)
    meta = {
        "model": c.model,
        "pi_min": c.pi_min,
        "first_visit": c.first_visit,
        "n_episodes": c.n_episodes,
        "source": os.path.abspath(args.file),
    }

    def write(fh: Any) -> None:
        np.savez(
            fh,
            reward=c.reward,
            support=c.support,
            policy=c.policy,
            counts=c.counts,
            metadata=np.array(json.dumps(meta)),
        )

    _atomic_write(args.out, write, "wb")
    print(
        f"{c.model} centroid from {c.n_episodes} episodes: {int(c.support.sum())} of {c.reward.shape[0]} "
        f"states visited, reward in [{c.reward.min():.4g}, {c.reward.max():.4g}]; wrote {args.out}"
    )
    return 0


# -- transfer ----------------------------------------------------------------------------
def _scenario_from_args(args: argparse.Namespace) -> Any:
    from centroid_gym.scenarios import EnvConfig, Scenario, get_scenario

    if args.scenario:
        # Options of a custom pair would be ignored by a built-in scenario: refuse them.
        custom = ("source", "target", "model", "source_kwargs", "target_kwargs", "target_start", "budget")
        given = [f"--{k.replace('_', '-')}" for k in custom if getattr(args, k) is not None]
        if args.minigrid:
            given.append("--minigrid")
        if given:
            raise CLIError(f"--scenario cannot be combined with {', '.join(given)} (custom-pair options)")
        sc = get_scenario(args.scenario)
        changes = {
            k: v
            for k, v in (("n_episodes", args.episodes), ("horizon", args.horizon))
            if v is not None
        }
        if args.target_gamma:
            changes["target_gammas"] = tuple(args.target_gamma)
        return sc.with_options(**changes) if changes else sc
    if not (args.source and args.target and args.model):
        raise CLIError("give --scenario NAME, or all of --source ENV_ID, --target ENV_ID and --model")
    return Scenario(
        name="custom",
        title=f"{args.source} -> {args.target}",
        source=EnvConfig(args.source, _json_kwargs(args.source_kwargs, "--source-kwargs"), args.minigrid),
        target=EnvConfig(args.target, _json_kwargs(args.target_kwargs, "--target-kwargs"), args.minigrid),
        model=args.model,
        temperature=args.temperature,
        gamma=args.gamma,
        target_gammas=tuple(args.target_gamma or [args.gamma]),
        # 0 is refused by Scenario, not replaced by the default.
        n_episodes=100 if args.episodes is None else args.episodes,
        horizon=100 if args.horizon is None else args.horizon,
        target_start=args.target_start,
        budget=args.budget,
    )


def _run_seeds(
    scenario: Any, seeds: Sequence[int], methods: Sequence[str] | None, n_feasible: int, desc: str
) -> list:
    from centroid_gym.scenarios import METHODS, run_scenario

    names = list(methods) if methods else list(METHODS)
    steps = len(seeds) * (3 + len(scenario.target_gammas) * len(names))
    runs = []
    with _progress(steps, desc) as bar:

        def tick(label: str) -> None:
            bar.set_postfix_str(label, refresh=False)
            bar.update(1)

        for seed in seeds:
            runs.append(
                run_scenario(scenario, seed=seed, methods=names, n_feasible=n_feasible, progress=tick)
            )
    return runs


def _transfer(args: argparse.Namespace) -> int:
    from centroid_gym.scenarios import markdown_table, summarize

    if args.seeds < 1:
        raise CLIError(f"--seeds must be an integer >= 1, got {args.seeds}")
    scenario = _scenario_from_args(args)
    runs = _run_seeds(scenario, range(args.seeds), args.methods, args.n_feasible, scenario.name)
    table = markdown_table(summarize(runs))
    print(f"{scenario.title}: {len(runs)} seed(s), N={scenario.n_episodes}, H={scenario.horizon}\n")
    print(table)
    if args.out:
        _atomic_write(args.out, lambda fh: fh.write(table))
        print(f"wrote {args.out}")
    return 0


# -- plot --------------------------------------------------------------------------------
def _plot(args: argparse.Namespace) -> int:
    from centroid_gym.scenarios import get_scenario, plot_run, run_scenario

    sc = get_scenario(args.scenario)  # argparse offers only the scenarios with a grid
    wanted = [f"centroid-{sc.model}" if m == "centroid" else m for m in args.methods]
    run = run_scenario(sc, seed=args.seed, methods=sorted(set(wanted)), n_feasible=2)
    plot_run(run, args.out, methods=wanted)
    print(f"wrote {args.out}")
    return 0


# -- bench -------------------------------------------------------------------------------
def _benchmarks_dir() -> Path:
    for folder in (Path(__file__).resolve().parent.parent / "benchmarks", Path.cwd() / "benchmarks"):
        if folder.is_dir():
            return folder
    raise CLIError("the benchmarks/ folder of the source tree was not found; run from a checkout")


def _bench(args: argparse.Namespace) -> int:
    script = _benchmarks_dir() / f"{args.name.replace('-', '_')}.py"
    if not script.is_file():
        raise CLIError(f"benchmark script {script} is missing")
    cmd = [sys.executable, str(script), *(["--quick"] if args.quick else [])]
    if args.out:
        cmd += ["--out", args.out]
    # Passed on only when given: scripts on the sweep runner accept them.
    for flag in ("backend", "address", "workers"):
        if (value := getattr(args, flag)) is not None:
            cmd += [f"--{flag}", str(value)]
    return subprocess.call(cmd)


# -- demo --------------------------------------------------------------------------------
def _demo(args: argparse.Namespace) -> int:
    from centroid_gym.scenarios import get_scenario, markdown_table, plot_run, summarize

    t0 = time.perf_counter()
    sc = get_scenario("opt-reversed")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (run,) = _run_seeds(sc, [0], DEMO_METHODS, 1000, "demo")
    table = markdown_table(summarize([run]))
    header = (
        f"# {sc.title}\n\nExpert: OPT on the 10x10 grid (gamma {sc.gamma:g}), {sc.n_episodes} "
        f"demonstrations of {sc.horizon} steps ({run.n_transitions} transitions). Target: reversed "
        f"arrows, gamma' in {list(sc.target_gammas)}. Suboptimality: 0 = oracle (plans with the "
        "true reward), 1 = uniform random policy.\n\n"
    )
    _atomic_write(out / "table.md", lambda fh: fh.write(header + table + "\n" + sc.note + "\n"))
    plot_run(run, out / "policies.png", methods=("mimic", "centroid"))
    print(header + table)
    print(sc.note)
    print(f"\nwrote {out / 'table.md'} and {out / 'policies.png'} in {time.perf_counter() - t0:.1f} s")
    return 0


# -- the parser --------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    from centroid_gym.scenarios import METHODS, SCENARIOS

    parser = argparse.ArgumentParser(
        prog="centroid-gym",
        description="Reward centroids for inverse RL and transfer in tabular Gymnasium environments.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("collect", help="record expert demonstrations in an environment",
                       description="Record N episodes of an expert (or any policy) into a dataset file.")
    p.add_argument("env_id", metavar="ENV_ID", help="Gymnasium id, e.g. centroid_gym/GridWorld-v0")
    p.add_argument("--policy", default="opt",
                   help="opt|mce|birl (the expert of the env's own reward), uniform, or a .npy (S, A) array")
    p.add_argument("--episodes", type=int, default=100, help="number of episodes N")
    p.add_argument("--horizon", type=int, default=None, help="truncate episodes after H steps")
    p.add_argument("--gamma", type=float, default=0.99, help="discount of the expert's model")
    p.add_argument("--temperature", type=float, default=1.0, help="lambda (mce) or beta (birl)")
    p.add_argument("--env-kwargs", default=None, help="JSON object of environment options")
    p.add_argument("--minigrid", action="store_true", help="wrap a MiniGrid env in MiniGridTabular")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="dataset file to write")
    p.add_argument("--backend", choices=["serial", "ray"], default="serial", help="where the shards run")
    p.add_argument("--address", default=None, help="Ray cluster: 'auto' or ray://HOST:PORT (default: local)")
    p.add_argument("--workers", type=int, default=None,
                   help="collect in shards, this many at a time (same data for any number)")
    p.set_defaults(func=_collect)

    p = sub.add_parser("estimate", help="estimate the centroid reward from a dataset",
                       description="Estimate the centroid reward (S, A) and save it as .npz.")
    p.add_argument("file", metavar="FILE", help="dataset written by `collect`")
    p.add_argument("--model", required=True, choices=MODELS, help="model of behaviour")
    p.add_argument("--pi-min", type=float, default=1e-6, help="clipping threshold of MCE/BIRL")
    p.add_argument("--first-visit", action="store_true", help="count only first visits per episode")
    p.add_argument("--out", required=True, help="REWARD.npz to write (reward, support, policy, counts)")
    p.set_defaults(func=_estimate)

    p = sub.add_parser("transfer", help="estimate, plan on the target and print the metrics table",
                       description="Run a built-in scenario (--scenario) or a custom source/target pair.")
    p.add_argument("--scenario", choices=list(SCENARIOS), help="a built-in scenario")
    p.add_argument("--source", help="source ENV_ID (custom pair)")
    p.add_argument("--target", help="target ENV_ID (custom pair)")
    p.add_argument("--model", choices=MODELS, help="model of behaviour of the expert (custom pair)")
    p.add_argument("--source-kwargs", default=None, help="JSON options of the source env")
    p.add_argument("--target-kwargs", default=None, help="JSON options of the target env")
    p.add_argument("--minigrid", action="store_true", help="wrap MiniGrid envs in MiniGridTabular")
    p.add_argument("--gamma", type=float, default=0.9, help="discount of the source")
    p.add_argument("--target-gamma", type=float, action="append", help="discount of the target (repeatable)")
    p.add_argument("--temperature", type=float, default=1.0, help="lambda (mce) or beta (birl)")
    p.add_argument("--target-start", type=int, default=None, help="start state of the target")
    p.add_argument("--budget", type=float, default=None, help="budget on the target env's cost")
    p.add_argument("--episodes", type=int, default=None, help="number of demonstrations N")
    p.add_argument("--horizon", type=int, default=None, help="their length H")
    p.add_argument("--methods", nargs="+", choices=list(METHODS), default=None, help="default: all")
    p.add_argument("--seeds", type=int, default=1, help="run seeds 0..SEEDS-1")
    p.add_argument("--n-feasible", type=int, default=1000, help="feasible rewards drawn for E subopt.")
    p.add_argument("--out", default=None, help="also write the markdown table here")
    p.set_defaults(func=_transfer)

    grids = [n for n, s in SCENARIOS.items() if s.grid is not None]
    p = sub.add_parser("plot", help="draw the policy panels of a grid scenario",
                       description="Expert in M, then the chosen methods in M' for each target discount.")
    p.add_argument("--scenario", default="opt-reversed", choices=grids)
    p.add_argument("--methods", nargs="+", default=["mimic", "centroid"],
                   help="methods to draw ('centroid' = the scenario's own model)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="PNG file to write")
    p.set_defaults(func=_plot)

    p = sub.add_parser("bench", help="run a benchmark script of benchmarks/",
                       description="Run benchmarks/NAME.py and write its results under benchmarks/results/.")
    p.add_argument("name", choices=["transfer", "speed", "sample-complexity", "sb3-transfer",
                                     "bench-distributed"])
    p.add_argument("--quick", action="store_true", help="fewer seeds and sizes")
    p.add_argument("--out", default=None, help="results folder (default benchmarks/results)")
    p.add_argument("--backend", choices=["serial", "ray"], default=None, help="run the jobs here or on Ray")
    p.add_argument("--address", default=None, help="Ray cluster: 'auto' or ray://HOST:PORT (default: local)")
    p.add_argument("--workers", type=int, default=None, help="jobs running at a time")
    p.set_defaults(func=_bench)

    p = sub.add_parser("demo", help="the built-in scenario 1 end to end (under a minute)",
                       description="OPT expert on the 10x10 grid, reversed target: table and figure.")
    p.add_argument("--out", default="demo-output", help="folder for table.md and policies.png")
    p.set_defaults(func=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``centroid-gym`` console script; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (CLIError, ValueError, TypeError, OSError, RuntimeError) as exc:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"centroid-gym {args.command}: error: {message}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"centroid-gym {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
