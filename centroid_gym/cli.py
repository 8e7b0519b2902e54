"""The ``centroid-gym`` command line: record experts, estimate centroid rewards, run
transfer scenarios, draw the policy panels, run the benchmarks and the demo.

The chain on files: ``collect ENV_ID --out demos.npz`` records an expert,
``estimate demos.npz --model opt --out centroid.npz`` saves its centroid, and
``transfer --centroid centroid.npz --target ENV_ID`` plans (or trains an agent) on it in a
target environment and reports the policy's value under the centroid and under the
target's own reward.

Every command has ``--help`` (with its defaults). Results go to standard output;
progress bars and messages (``wrote FILE``) to standard error. Exit status: 0 on
success; 2 when the command is refused (a bad option, an unreadable or foreign input
file, an unknown environment id: change the command); 1 when it fails while running
(out of memory, a disk error, a benchmark that failed). Every error is one line,
``centroid-gym CMD: error: ...``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import subprocess
import sys
import tempfile
import textwrap
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from centroid_gym._io import atomic_open, check_writable
from centroid_gym._progress import show_progress
from centroid_gym.behavior import MODELS

__all__ = ["main"]

logger = logging.getLogger("centroid_gym.cli")

#: Methods of the demo (the fast ones; the benchmark runs them all).
DEMO_METHODS = ("centroid-opt", "centroid-exact", "mimic", "bc", "best-case", "oracle")
#: Agents of ``transfer --centroid/--demos``: the planner or a learner on the centroid reward.
AGENTS = ("plan", "qlearning", "dqn", "ppo")
#: The benchmark scripts ``bench`` runs (``benchmarks/NAME.py``, dashes for underscores).
BENCHMARKS = (
    "transfer",
    "speed",
    "sample-complexity",
    "sb3-transfer",
    "classic-control",
    "bench-distributed",
)
#: The benchmarks on the sweep runner: the ones that take ``--backend/--address/--workers``.
SWEEP_BENCHMARKS = ("transfer", "sample-complexity", "sb3-transfer", "bench-distributed")


class CLIError(Exception):
    """A refused command, reported as one line with exit status 2."""


class CLIFailure(Exception):
    """A command that failed while running, reported as one line with exit status 1."""


# -- argument types: refused by argparse itself, naming the option ------------------------
def _int_at_least(minimum: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def _float_in(lo: float, hi: float, *, lo_open: bool, hi_open: bool) -> Callable[[str], float]:
    form = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number in {form}, got {text!r}") from None
        below = value <= lo if lo_open else value < lo
        above = value >= hi if hi_open else value > hi
        if np.isnan(value) or below or above:
            raise argparse.ArgumentTypeError(f"must be a number in {form}, got {text!r}")
        return value

    parse.__name__ = f"number in {form}"
    return parse


_positive_int = _int_at_least(1)
_state = _int_at_least(0)
_gamma = _float_in(0.0, 1.0, lo_open=False, hi_open=True)
_probability = _float_in(0.0, 1.0, lo_open=True, hi_open=False)
_positive = _float_in(0.0, np.inf, lo_open=True, hi_open=True)
_non_negative = _float_in(0.0, np.inf, lo_open=False, hi_open=True)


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


def _make(env_id: str, kwargs: dict[str, Any], minigrid: bool, layout_seed: int | None = None) -> Any:
    """``gym.make(env_id, **kwargs)``, wrapped in ``MiniGridTabular`` with ``minigrid``;
    every failure is one line naming the id."""
    import centroid_envs  # noqa: F401  (registers the centroid_gym/ ids)
    import gymnasium as gym

    if layout_seed is not None and not minigrid:
        raise CLIError("--layout-seed fixes the layout of a MiniGrid env: it needs --minigrid")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", DeprecationWarning)
            env = gym.make(env_id, **kwargs)
    except gym.error.DeprecatedEnv as exc:
        raise CLIError(f"environment {env_id!r} is deprecated: {exc}") from None
    except Exception as exc:  # gymnasium raises many kinds; say which env failed
        raise CLIError(f"cannot make environment {env_id!r} with {kwargs}: {exc}") from None
    for w in caught:  # one line each (gymnasium's are coloured and two lines long)
        logger.warning("warning: %s", re.sub(r"\x1b\[[0-9;]*m", "", str(w.message)).strip())
    from minigrid.minigrid_env import MiniGridEnv

    is_minigrid = isinstance(env.unwrapped, MiniGridEnv)
    if not minigrid:
        if is_minigrid:
            raise CLIError(f"{env_id!r} is a MiniGrid environment: add --minigrid (and --layout-seed if "
                           "its layout is drawn at random, as in FourRooms)")
        return env
    if not is_minigrid:
        raise CLIError(f"--minigrid needs a MiniGrid environment, got {env_id!r}")
    from centroid_envs import MiniGridTabular

    try:
        return MiniGridTabular(env, seed=layout_seed)
    except ValueError as exc:
        text = str(exc).replace("pass seed= to", "pass --layout-seed N to")
        raise CLIError(f"cannot model {env_id!r} as a tabular env: {text}") from None


def _tabular(env: Any, env_id: str, gamma: float) -> Any:
    """The env's exact tabular model, or a one-line error naming ``env_id``."""
    import centroid_gym as cg

    try:
        return cg.TabularMDP.from_env(env, gamma=gamma)
    except TypeError as exc:
        raise CLIError(f"{env_id!r} has no tabular model: {exc}") from None


def _progress(total: int, desc: str, progress: bool | None) -> Any:
    from centroid_gym._progress import progress_bar

    return progress_bar(total=total, desc=desc, progress=progress)


def _write_text(path: str | os.PathLike[str], text: str) -> None:
    with atomic_open(path, "w") as fh:
        fh.write(text)
    logger.info("wrote %s", path)


def _check_out(path: str | None, option: str) -> None:
    """Refuse an output path that the final write would refuse, before any work is done."""
    if path is None:
        return
    try:
        check_writable(path)
    except (OSError, ValueError) as exc:
        raise CLIError(f"{option}: {exc}") from None


def _refuse(args: argparse.Namespace, names: Sequence[str], mode: str, why: str = "") -> None:
    """Refuse options that ``mode`` would ignore (those not at their defaults)."""
    given = [f"--{k.replace('_', '-')}" for k in names if getattr(args, k) != _TRANSFER_DEFAULTS.get(k)]
    if given:
        raise CLIError(f"{mode} cannot be combined with {', '.join(given)}{why}")


# -- collect -----------------------------------------------------------------------------
def _expert(spec: str, model: Any, temperature: float) -> np.ndarray:
    from centroid_gym.behavior import expert_policy

    S, A = model.mdp.n_states, model.mdp.n_actions
    if spec in MODELS:
        return expert_policy(model.mdp, model.reward, model=spec, temperature=temperature)
    if spec == "uniform":
        return np.full((S, A), 1.0 / A)
    if not os.path.isfile(spec):
        raise CLIError(
            f"--policy must be opt, mce, birl, uniform or a .npy file of shape ({S}, {A}), "
            f"got {spec!r} (no such file)"
        )
    try:
        policy = np.load(spec, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise CLIError(f"--policy file {spec!r} is not a .npy array: {exc}") from None
    if not isinstance(policy, np.ndarray):  # an .npz archive (a dataset or a centroid file)
        policy.close()
        raise CLIError(f"--policy file {spec!r} is an .npz archive, not a .npy array of shape ({S}, {A})")
    return policy


def _collect(args: argparse.Namespace) -> int:
    from centroid_gym.recording import collect

    _check_out(args.out, "--out")
    kwargs = _json_kwargs(args.env_kwargs, "--env-kwargs")
    env = _make(args.env_id, kwargs, args.minigrid, args.layout_seed)
    model = _tabular(env, args.env_id, args.gamma)
    S, A = model.mdp.n_states, model.mdp.n_actions
    policy = _expert(args.policy, model, args.temperature)
    meta = {
        "expert": args.policy,
        "gamma": args.gamma,
        "temperature": args.temperature,
        "env_kwargs": kwargs,
        "minigrid": args.minigrid,
        "layout_seed": args.layout_seed,
    }
    demos = collect(
        env,
        policy,
        n_episodes=args.episodes,
        horizon=args.horizon,
        seed=args.seed,
        progress=show_progress(args.progress),
        metadata=meta,
        workers=args.workers,
        backend=args.backend,
        address=args.address,
    )
    env.close()
    demos.save(args.out)
    logger.info("wrote %s", args.out)
    print(f"{len(demos)} episodes, {demos.n_transitions} transitions (S={S}, A={A}) of {args.env_id}")
    return 0


# -- estimate ----------------------------------------------------------------------------
def _estimate(args: argparse.Namespace) -> int:
    from centroid_gym.centroids import estimate_centroid
    from centroid_gym.data import Demonstrations

    _check_out(args.out, "--out")
    demos = Demonstrations.load(args.file)
    c = estimate_centroid(demos, model=args.model, pi_min=args.pi_min, first_visit=args.first_visit)
    c.save(args.out)
    logger.info("wrote %s", args.out)
    print(
        f"{c.model} centroid from {c.n_episodes} episodes: {int(c.support.sum())} of {c.n_states} "
        f"states visited, reward in [{c.reward.min():.4g}, {c.reward.max():.4g}]"
    )
    return 0


# -- transfer ----------------------------------------------------------------------------
#: Defaults of ``transfer``, also used to tell which options were given.
_TRANSFER_DEFAULTS: dict[str, Any] = {
    "gamma": 0.9,
    "temperature": 1.0,
    "seeds": 1,
    "n_feasible": 1000,
    "agent": "plan",
    "steps": 20_000,
    "seed": 0,
    "pi_min": 1e-6,
    "first_visit": False,
    "minigrid": False,
}
#: Options of the scenario runs (built-in or custom pair) that a file run does not use.
_SCENARIO_ONLY = ("source", "source_kwargs", "temperature", "episodes", "horizon", "methods", "seeds",
                  "n_feasible")
#: Options of a file run that the scenario runs do not use.
_FILE_ONLY = ("agent", "steps", "seed", "save_policy", "pi_min", "first_visit")


def _scenario_from_args(args: argparse.Namespace) -> Any:
    from centroid_gym.experiments.scenarios import EnvConfig, Scenario, get_scenario

    if args.scenario:
        # Options of a custom pair would be ignored by a built-in scenario: refuse them.
        _refuse(args, ("source", "target", "model", "source_kwargs", "target_kwargs", "target_start",
                       "budget", "minigrid", "layout_seed"), "--scenario")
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
        raise CLIError(
            "give --scenario NAME, all of --source ENV_ID, --target ENV_ID and --model, "
            "--centroid FILE --target ENV_ID, or --demos FILE --target ENV_ID --model"
        )
    source_kwargs = _json_kwargs(args.source_kwargs, "--source-kwargs")
    target_kwargs = _json_kwargs(args.target_kwargs, "--target-kwargs")
    # Refused here, in one line, rather than deep in the run (an unknown id, or spaces
    # that differ and would fail as a reward of the wrong shape).
    source = _make(args.source, source_kwargs, args.minigrid, args.layout_seed)
    target = _make(args.target, target_kwargs, args.minigrid, args.layout_seed)
    _same_spaces(_sizes(source, args.source), _sizes(target, args.target), args.source, args.target)
    return Scenario(
        name="custom",
        title=f"{args.source} -> {args.target}",
        source=EnvConfig(args.source, source_kwargs, args.minigrid, args.layout_seed),
        target=EnvConfig(args.target, target_kwargs, args.minigrid, args.layout_seed),
        model=args.model,
        temperature=args.temperature,
        gamma=args.gamma,
        target_gammas=tuple(args.target_gamma or [args.gamma]),
        n_episodes=100 if args.episodes is None else args.episodes,
        horizon=100 if args.horizon is None else args.horizon,
        target_start=args.target_start,
        budget=args.budget,
    )


def _sizes(env: Any, env_id: str) -> tuple[int, int]:
    """``(S, A)`` of a tabular env, from its spaces (no model needed)."""
    from gymnasium import spaces

    obs, act = env.observation_space, env.action_space
    if not isinstance(obs, spaces.Discrete) or not isinstance(act, spaces.Discrete):
        raise CLIError(f"{env_id!r} is not tabular: its spaces are {obs} and {act}, not Discrete")
    return int(obs.n), int(act.n)


def _same_spaces(source: tuple[int, int], target: tuple[int, int], source_name: str, target_name: str
                 ) -> None:
    if source != target:
        raise CLIError(
            f"source and target have different state or action spaces: {source_name} has "
            f"{source[0]} states and {source[1]} actions, {target_name} has {target[0]} states and "
            f"{target[1]} actions (a reward learnt in one cannot be used in the other)"
        )


def _run_seeds(
    scenario: Any,
    seeds: Sequence[int],
    methods: Sequence[str] | None,
    n_feasible: int,
    desc: str,
    progress: bool | None = None,
) -> list:
    from centroid_gym.experiments import METHODS, run_scenario

    names = list(methods) if methods else list(METHODS)
    steps = len(seeds) * (3 + len(scenario.target_gammas) * len(names))
    runs = []
    with _progress(steps, desc, progress) as bar:

        def tick(label: str) -> None:
            bar.set_postfix_str(label, refresh=False)
            bar.update(1)

        for seed in seeds:
            runs.append(
                run_scenario(scenario, seed=seed, methods=names, n_feasible=n_feasible, progress=tick)
            )
    return runs


def _transfer(args: argparse.Namespace) -> int:
    _check_out(args.out, "--out")
    _check_out(args.save_policy, "--save-policy")
    if args.centroid or args.demos:
        return _transfer_file(args)
    from centroid_gym.experiments.report import markdown_table, summarize

    _refuse(args, _FILE_ONLY, "--scenario/--source", " (options of --centroid/--demos)")
    scenario = _scenario_from_args(args)
    runs = _run_seeds(scenario, range(args.seeds), args.methods, args.n_feasible, scenario.name,
                      args.progress)
    table = markdown_table(summarize(runs))
    print(f"{scenario.title}: {len(runs)} seed(s), N={scenario.n_episodes}, H={scenario.horizon}\n")
    print(table)
    if args.out:
        _write_text(args.out, table)
    return 0


def _load_centroid(args: argparse.Namespace) -> tuple[Any, str]:
    """The centroid of ``--centroid FILE``, or estimated from ``--demos FILE``, and a label."""
    from centroid_gym.centroids import Centroid, estimate_centroid
    from centroid_gym.data import Demonstrations

    if args.centroid:
        _refuse(args, ("model", "pi_min", "first_visit"), "--centroid", " (the centroid file holds them)")
        return Centroid.load(args.centroid), args.centroid
    if args.model is None:
        raise CLIError("--demos needs --model opt|mce|birl (the model of behaviour of the expert)")
    demos = Demonstrations.load(args.demos)
    c = estimate_centroid(demos, model=args.model, pi_min=args.pi_min, first_visit=args.first_visit)
    source = demos.metadata.get("env_id") if isinstance(demos.metadata, dict) else None
    return c, f"{args.demos}" + (f" ({source})" if source else "")


def _compare_source(source: dict, env: Any, label: str) -> None:
    """Warn when the target is not the environment the centroid was estimated in: its
    rewards are read by state index, which only means the same states in the same layout."""
    from centroid_gym.centroids import source_of
    from centroid_gym.recording import env_metadata

    target = source_of(env_metadata(env))
    if not source or not target or source == target:
        return
    def show(s: dict) -> str:
        return f"{s['env_id']} {json.dumps(s.get('env_kwargs', {}), sort_keys=True)}"
    logger.warning(
        "warning: the centroid of %s was estimated on %s and is used on %s: its rewards are read by "
        "state index, so this is a transfer only if the indices mean the same states in both",
        label, show(source), show(target),
    )


def _train(args: argparse.Namespace, env: Any, mdp: Any, centroid: Any, cost: Any) -> np.ndarray:
    """The agent's ``(S, A)`` policy on the centroid reward in the target ``mdp``/``env``."""
    import centroid_gym as cg

    if args.agent == "plan":
        return cg.plan(mdp, centroid.reward, cost=cost, budget=args.budget)
    wrapped = cg.CentroidReward(env, centroid)
    if args.agent == "qlearning":
        learner = cg.QLearning(gamma=mdp.gamma)
        return learner.learn(wrapped, args.steps, seed=args.seed, progress=args.progress).policy()
    model = cg.train_sb3(
        args.agent, wrapped, total_timesteps=args.steps, seed=args.seed, gamma=mdp.gamma,
        progress_bar=args.progress,
    )
    return cg.sb3_policy_table(model, wrapped)


def _transfer_file(args: argparse.Namespace) -> int:
    import centroid_gym as cg

    _refuse(args, _SCENARIO_ONLY, "--centroid/--demos", " (options of the scenario runs)")
    if not args.target:
        raise CLIError(f"{'--centroid' if args.centroid else '--demos'} needs --target ENV_ID")
    if args.agent != "plan":
        for name, value in (("--budget", args.budget), ("--target-start", args.target_start)):
            if value is not None:
                raise CLIError(f"{name} needs --agent plan (a learning agent sees only the environment)")
    gammas = args.target_gamma or [args.gamma]
    if args.save_policy and len(gammas) > 1:
        raise CLIError("--save-policy writes one policy: give at most one --target-gamma")
    centroid, label = _load_centroid(args)
    env = _make(args.target, _json_kwargs(args.target_kwargs, "--target-kwargs"), args.minigrid,
                args.layout_seed)
    model = _tabular(env, args.target, gammas[0])
    S, A = model.mdp.n_states, model.mdp.n_actions
    _same_spaces((centroid.n_states, centroid.n_actions), (S, A), f"the centroid of {label}", args.target)
    _compare_source(centroid.source, env, label)
    if args.target_start is not None and args.target_start >= S:
        raise CLIError(f"--target-start must be a state in [0, {S}), got {args.target_start}")
    cost = model.cost if args.budget is not None else None
    rows = []
    for g in gammas:
        mdp = model.mdp.with_gamma(g)
        if args.target_start is not None:
            mdp = mdp.with_initial(np.eye(1, S, args.target_start).ravel())
        policy = _train(args, env, mdp, centroid, cost)
        oracle = cg.plan(mdp, model.reward, cost=cost, budget=args.budget)
        uniform = np.full((S, A), 1.0 / A)
        for name, pi in ((args.agent, policy), ("optimal (env reward)", oracle), ("uniform", uniform)):
            subopt = cg.normalized_suboptimality(mdp, pi, model.reward, oracle_policy=oracle)
            rows.append(
                f"| {g:g} | {name} | {cg.policy_value(mdp, pi, centroid.reward):.4g} | "
                f"{cg.policy_value(mdp, pi, model.reward):.4g} | {subopt:.3f} |"
            )
    env.close()
    table = "\n".join([
        "| gamma' | policy | value (centroid) | value (env reward) | suboptimality |",
        "|---|---|---|---|---|",
        *rows,
    ]) + "\n"
    agent = "planning" if args.agent == "plan" else f"{args.agent}, {args.steps} steps, seed {args.seed}"
    print(f"{centroid!r} from {label} -> {args.target} ({agent})\n")
    print(table)
    print("value: expected discounted return from the start; suboptimality: 0 = optimal, 1 = uniform "
          "(under the env's reward)")
    if args.out:
        _write_text(args.out, table)
    if args.save_policy:
        with atomic_open(args.save_policy, "wb") as fh:
            np.save(fh, policy, allow_pickle=False)
        logger.info("wrote %s (replay it with: collect %s --policy %s)", args.save_policy, args.target,
                    args.save_policy)
    return 0


# -- plot --------------------------------------------------------------------------------
def _plot(args: argparse.Namespace) -> int:
    from centroid_gym.experiments import get_scenario, plot_run, run_scenario

    _check_out(args.out, "--out")
    sc = get_scenario(args.scenario)  # argparse offers only the scenarios with a grid
    wanted = [f"centroid-{sc.model}" if m == "centroid" else m for m in args.methods]
    run = run_scenario(sc, seed=args.seed, methods=sorted(set(wanted)), n_feasible=2)
    plot_run(run, args.out, methods=wanted)
    logger.info("wrote %s", args.out)
    return 0


# -- bench -------------------------------------------------------------------------------
def _benchmarks_dir() -> Path:
    """The source tree's ``benchmarks/`` folder: beside the package (a checkout or an
    editable install), else in the current folder."""
    here = Path(__file__).resolve().parent.parent / "benchmarks"
    cwd = Path.cwd() / "benchmarks"
    for folder in (here, cwd):
        if (folder / "_timing.py").is_file():  # not some other package's benchmarks/
            return folder
    raise CLIError(
        "bench runs the benchmark scripts of the project's source tree, which this installation "
        f"does not include: no benchmarks/ folder beside the package ({here}) or in the current "
        f"folder ({cwd}); clone the repository and run it there"
    )


def _writable_folder(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise CLIError(f"--out {str(folder)!r} is not a writable folder: {exc.strerror or exc}") from None


def _bench(args: argparse.Namespace) -> int:
    given = [f"--{flag}" for flag in ("backend", "address", "workers") if getattr(args, flag) is not None]
    if given and args.name not in SWEEP_BENCHMARKS:  # the script would refuse them after starting
        raise CLIError(
            f"{' and '.join(given)} is for the benchmarks on the sweep runner "
            f"({', '.join(SWEEP_BENCHMARKS)}), got {args.name!r}"
        )
    folder = _benchmarks_dir()
    script = folder / f"{args.name.replace('-', '_')}.py"
    if not script.is_file():
        raise CLIError(f"benchmark script {script} is missing from the source tree")
    # A quick run never writes over the committed full results.
    out = Path(args.out) if args.out else folder / "results" / ("quick" if args.quick else "")
    out = out.resolve()
    _writable_folder(out)
    cmd = [sys.executable, str(script), *(["--quick"] if args.quick else []), "--out", str(out)]
    # Passed on only when given: the scripts on the sweep runner accept them.
    for flag in ("backend", "address", "workers"):
        if (value := getattr(args, flag)) is not None:
            cmd += [f"--{flag}", str(value)]
    env = dict(os.environ)
    if not show_progress(args.progress):
        env["TQDM_DISABLE"] = "1"  # the scripts' own tqdm bars follow the same rule
    logger.info("running %s", " ".join(cmd[1:]))
    status = subprocess.call(cmd, env=env)
    if status != 0:
        raise CLIFailure(f"{script.name} failed with exit status {status} (its messages are above)")
    return 0


# -- demo --------------------------------------------------------------------------------
def _demo(args: argparse.Namespace) -> int:
    from centroid_gym.experiments import get_scenario, markdown_table, plot_run, summarize

    t0 = time.perf_counter()
    sc = get_scenario("opt-reversed")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (run,) = _run_seeds(sc, [0], DEMO_METHODS, 1000, "demo", args.progress)
    table = markdown_table(summarize([run]))
    header = (
        f"# {sc.title}\n\nExpert: OPT on the 10x10 grid (gamma {sc.gamma:g}), {sc.n_episodes} "
        f"demonstrations of {sc.horizon} steps ({run.n_transitions} transitions). Target: reversed "
        f"arrows, gamma' in {list(sc.target_gammas)}. Suboptimality: 0 = oracle (plans with the "
        "true reward), 1 = uniform random policy.\n\n"
    )
    _write_text(out / "table.md", header + table + "\n" + sc.note + "\n")
    plot_run(run, out / "policies.png", methods=("mimic", "centroid"))
    logger.info("wrote %s", out / "policies.png")
    print(header + table)
    print(sc.note)
    logger.info("done in %.1f s", time.perf_counter() - t0)
    return 0


# -- the parser --------------------------------------------------------------------------
class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults in the help of every option that has one (not ``None``/``False``), and
    examples kept as written."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


_CHAIN = """examples (the chain on files):
  centroid-gym collect centroid_gym/GridWorld-v0 --episodes 50 --out demos.npz
  centroid-gym estimate demos.npz --model opt --out centroid.npz
  centroid-gym transfer --centroid centroid.npz --target centroid_gym/GridWorld-reversed-v0
"""


def _common() -> argparse.ArgumentParser:
    """Options every command takes."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                        help="progress bars on standard error (default: on a terminal, off in pipes "
                             "and when CI is set)")
    common.add_argument("-q", "--quiet", action="store_true", help="no messages, only results and errors")
    return common


def _env_options(p: argparse.ArgumentParser, *, what: str) -> None:
    p.add_argument("--minigrid", action="store_true",
                   help=f"wrap the MiniGrid {what} in centroid_envs.MiniGridTabular (Discrete states)")
    p.add_argument("--layout-seed", type=_state, default=None, metavar="N",
                   help="with --minigrid: the seed that fixes a layout drawn at random on each reset "
                        "(MiniGrid-FourRooms-v0)")


def _parser() -> argparse.ArgumentParser:
    from centroid_gym import __version__
    from centroid_gym.experiments import METHODS, SCENARIOS

    parser = argparse.ArgumentParser(
        prog="centroid-gym",
        description="Reward centroids for inverse RL and transfer in tabular Gymnasium environments.",
        epilog=_CHAIN,
        formatter_class=_Formatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    common = [_common()]

    def command(name: str, help: str, description: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=textwrap.fill(description, 88), parents=common,
                              formatter_class=_Formatter, epilog=_CHAIN if name in ("collect", "estimate",
                                                                                    "transfer") else None)

    p = command("collect", "record expert demonstrations in an environment",
                "Record N episodes of an expert (or any policy) in a tabular env into a dataset file.")
    p.add_argument("env_id", metavar="ENV_ID",
                   help="Gymnasium id, e.g. centroid_gym/GridWorld-v0, FrozenLake-v1, or module:Id")
    p.add_argument("--policy", default="opt",
                   help="opt|mce|birl (the expert of the env's own reward), uniform, or a .npy (S, A) array "
                        "(such as transfer --save-policy writes)")
    p.add_argument("--episodes", type=_positive_int, default=100, help="number of episodes N")
    p.add_argument("--horizon", type=_positive_int, default=None,
                   help="truncate episodes after H steps (default: the env's own time limit)")
    p.add_argument("--gamma", type=_gamma, default=0.99, help="discount of the expert's model")
    p.add_argument("--temperature", type=_positive, default=1.0, help="lambda (mce) or beta (birl)")
    p.add_argument("--env-kwargs", default=None,
                   help="JSON object of environment options, e.g. '{\"size\": 5}'")
    _env_options(p, what="env")
    p.add_argument("--seed", type=_state, default=0, help="seed of the resets and of the policy's draws")
    p.add_argument("--out", required=True, help="dataset file to write (.npz)")
    p.add_argument("--backend", choices=["serial", "ray"], default="serial",
                   help="where the shards run (with --workers)")
    p.add_argument("--address", default=None,
                   help="Ray cluster: 'auto' or ray://HOST:PORT (default: start a local Ray)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="collect in shards, this many at a time (the same data for any number)")
    p.set_defaults(func=_collect)

    p = command("estimate", "estimate the centroid reward from a dataset",
                "Estimate the centroid reward (S, A) from a dataset written by `collect` and save it "
                "as a centroid file that `transfer --centroid` reads.")
    p.add_argument("file", metavar="DATASET", help="dataset written by `collect`")
    p.add_argument("--model", required=True, choices=MODELS, help="model of behaviour of the expert")
    p.add_argument("--pi-min", type=_probability, default=1e-6, help="clipping threshold of MCE/BIRL")
    p.add_argument("--first-visit", action="store_true", help="count only first visits per episode")
    p.add_argument("--out", required=True, help="centroid file to write (.npz)")
    p.set_defaults(func=_estimate)

    d = _TRANSFER_DEFAULTS
    p = command("transfer", "plan or train on a centroid in a target env, or run a transfer scenario",
                "Four ways: --centroid FILE --target ENV_ID (a saved centroid), --demos FILE --target "
                "ENV_ID --model M (estimate first), --scenario NAME (a built-in scenario), or --source "
                "ENV_ID --target ENV_ID --model M (collect, estimate and compare every method).")
    how = p.add_mutually_exclusive_group()
    how.add_argument("--centroid", metavar="FILE", help="a centroid file written by `estimate`")
    how.add_argument("--demos", metavar="FILE", help="a dataset written by `collect` (needs --model)")
    how.add_argument("--scenario", choices=list(SCENARIOS), help="a built-in scenario")
    how.add_argument("--source", help="source ENV_ID (custom pair: the expert is re-collected)")
    p.add_argument("--target", help="target ENV_ID")
    p.add_argument("--model", choices=MODELS, help="model of behaviour of the expert (--demos, --source)")
    p.add_argument("--source-kwargs", default=None, help="JSON options of the source env")
    p.add_argument("--target-kwargs", default=None, help="JSON options of the target env")
    _env_options(p, what="envs")
    p.add_argument("--gamma", type=_gamma, default=d["gamma"],
                   help="discount of the source, and of the target unless --target-gamma")
    p.add_argument("--target-gamma", type=_gamma, action="append", default=None,
                   help="discount of the target (repeatable; default: --gamma)")
    p.add_argument("--temperature", type=_positive, default=d["temperature"],
                   help="lambda (mce) or beta (birl) of the expert (--source)")
    p.add_argument("--target-start", type=_state, default=None, help="start state of the target")
    p.add_argument("--budget", type=_non_negative, default=None, help="budget on the target env's cost")
    p.add_argument("--agent", choices=AGENTS, default=d["agent"],
                   help="--centroid/--demos: plan exactly, or train a learner on the centroid reward")
    p.add_argument("--steps", type=_positive_int, default=d["steps"], help="environment steps of --agent")
    p.add_argument("--seed", type=_state, default=d["seed"], help="seed of --agent")
    p.add_argument("--pi-min", type=_probability, default=d["pi_min"], help="clipping threshold (--demos)")
    p.add_argument("--first-visit", action="store_true", help="count only first visits (--demos)")
    p.add_argument("--save-policy", metavar="FILE", default=None,
                   help="--centroid/--demos: write the policy as an (S, A) .npy that collect --policy reads")
    p.add_argument("--episodes", type=_positive_int, default=None,
                   help="number of demonstrations N (--source: default 100; --scenario: its own)")
    p.add_argument("--horizon", type=_positive_int, default=None,
                   help="their length H (--source: default 100; --scenario: its own)")
    p.add_argument("--methods", nargs="+", choices=list(METHODS), default=None,
                   help="methods to compare (--scenario, --source; default: all)")
    p.add_argument("--seeds", type=_positive_int, default=d["seeds"], help="run seeds 0..SEEDS-1 (scenarios)")
    p.add_argument("--n-feasible", type=_positive_int, default=d["n_feasible"],
                   help="feasible rewards drawn for the expected suboptimality (scenarios)")
    p.add_argument("--out", default=None, help="also write the markdown table here")
    p.set_defaults(func=_transfer)

    grids = [n for n, s in SCENARIOS.items() if s.grid is not None]
    p = command("plot", "draw the policy panels of a grid scenario",
                "Expert in M, then the chosen methods in M' for each target discount.")
    p.add_argument("--scenario", default="opt-reversed", choices=grids, help="a built-in grid scenario")
    p.add_argument("--methods", nargs="+", default=["mimic", "centroid"],
                   help="methods to draw ('centroid' = the scenario's own model)")
    p.add_argument("--seed", type=_state, default=0, help="seed of the demonstrations")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.set_defaults(func=_plot)

    p = command("bench", "run a benchmark script of the source tree's benchmarks/",
                "Run benchmarks/NAME.py of a checkout. Full runs write under benchmarks/results/; "
                "--quick runs under benchmarks/results/quick/ unless --out is given, so they never "
                "overwrite the committed full results.")
    p.add_argument("name", choices=BENCHMARKS, help="the benchmark")
    p.add_argument("--quick", action="store_true", help="fewer seeds and sizes")
    p.add_argument("--out", default=None,
                   help="results folder (default: benchmarks/results, with --quick benchmarks/results/quick)")
    p.add_argument("--backend", choices=["serial", "ray"], default=None,
                   help="run the benchmark's jobs here or on Ray (scripts on the sweep runner)")
    p.add_argument("--address", default=None,
                   help="Ray cluster: 'auto' or ray://HOST:PORT (default: start a local Ray)")
    p.add_argument("--workers", type=_positive_int, default=None, help="jobs running at a time")
    p.set_defaults(func=_bench)

    p = command("demo", "the built-in scenario 1 end to end (under a minute)",
                "OPT expert on the 10x10 grid, reversed target: table and figure.")
    p.add_argument("--out", default="demo-output", help="folder for table.md and policies.png")
    p.set_defaults(func=_demo)
    return parser


def _log_to_stderr(quiet: bool) -> logging.Handler:
    """Messages of the ``centroid_gym`` loggers to the current standard error."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    root = logging.getLogger("centroid_gym")
    root.addHandler(handler)
    root.setLevel(logging.WARNING if quiet else logging.INFO)
    return handler


#: Errors of the user's input (exit 2) and failures while running (exit 1).
_REFUSED = (CLIError, ValueError, TypeError, LookupError, FileNotFoundError, IsADirectoryError,
            NotADirectoryError, PermissionError, FileExistsError)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``centroid-gym`` console script; returns the exit status."""
    import gymnasium as gym

    args = _parser().parse_args(argv)
    handler = _log_to_stderr(args.quiet)

    def fail(exc: BaseException, status: int, prefix: str = "") -> int:
        text = str(exc).strip()
        message = text.splitlines()[0] if text else type(exc).__name__
        print(f"centroid-gym {args.command}: error: {prefix}{message}", file=sys.stderr)
        return status

    try:
        return int(args.func(args))
    except (*_REFUSED, gym.error.Error) as exc:
        return fail(exc, 2)
    except MemoryError as exc:
        return fail(exc, 1, "out of memory" + (": " if str(exc) else ""))
    except (CLIFailure, OSError, RuntimeError) as exc:
        return fail(exc, 1)
    except KeyboardInterrupt:
        print(f"centroid-gym {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        logging.getLogger("centroid_gym").removeHandler(handler)


if __name__ == "__main__":
    sys.exit(main())
