"""Transfer scenarios: what the benchmarks, the command line and the demo run.

A :class:`Scenario` names a source environment with its true reward (the expert's), a
model of behaviour and its temperature, ``N`` trajectories of horizon ``H``, and a target
environment: its dynamics shift, start, discount(s), cost and budget. :data:`SCENARIOS`
holds the built-in ones (the paper's figures ``fig: experiments OPT`` and ``fig:
experiments BIRL``, appendix ``apx: compare with MCE``, appendix H.3 ``apx: exps more
difference`` (start outside the support, forbidden wall), and FrozenLake, CliffWalking, Taxi
and MiniGrid pairs).

:func:`run_scenario` runs one seed of one scenario end to end: make the expert from the
true reward, record its demonstrations, estimate the centroids, run every method on the
target MDP, and score each with the metrics of :mod:`centroid_gym.evaluation`.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import gymnasium as gym
import numpy as np

from centroid_gym._checks import check_choice, check_int, check_positive, describe
from centroid_gym.baselines.bc import bc_transfer
from centroid_gym.baselines.best_case import best_case
from centroid_gym.baselines.maxent import maxent_irl
from centroid_gym.baselines.mimic import mimic
from centroid_gym.baselines.policy_walk import policy_walk
from centroid_gym.behavior import MODELS, expert_policy
from centroid_gym.centroids import estimate_centroid, exact_centroid
from centroid_gym.evaluation import (
    constraint_violation,
    expected_suboptimality,
    normalized_suboptimality,
    occupancy_l1,
)
from centroid_gym.feasible import sample_feasible_rewards
from centroid_gym.mdp import TabularMDP, TabularModel
from centroid_gym.planning import ConvergenceWarning, occupancy, plan, support
from centroid_gym.plotting import (
    CLIFFWALKING_DIRECTIONS,
    FROZENLAKE_DIRECTIONS,
    GRID_DIRECTIONS,
    PolicyPanel,
    plot_policy_panels,
)
from centroid_gym.recording import collect

__all__ = [
    "METHODS",
    "SCENARIOS",
    "EnvConfig",
    "MethodResult",
    "Scenario",
    "ScenarioRun",
    "expert_panel_inputs",
    "get_scenario",
    "make_env",
    "markdown_table",
    "plot_run",
    "run_scenario",
    "summarize",
]

@dataclass(frozen=True)
class EnvConfig:
    """How to make one environment: ``gym.make(id, **kwargs)``, optionally made tabular."""

    id: str
    """A registered Gymnasium id (``centroid_gym/GridWorld-v0``, ``FrozenLake-v1``, ...)."""
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Keyword options of the environment."""
    minigrid: bool = False
    """Wrap in ``centroid_envs.MiniGridTabular`` (a ``Discrete`` MiniGrid with a model)."""
    layout_seed: int | None = None
    """With ``minigrid``: the seed that fixes a layout drawn at random on each reset
    (``MiniGrid-FourRooms-v0``); ``None`` for fixed layouts."""


def make_env(config: EnvConfig) -> gym.Env:
    """The environment ``config`` describes (registering the suite first)."""
    import centroid_envs  # noqa: F401  (registers the centroid_gym/ ids)

    env = gym.make(config.id, **dict(config.kwargs))
    if config.minigrid:
        from centroid_envs import MiniGridTabular

        env = MiniGridTabular(env, seed=config.layout_seed)
    return env


def _is_number(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, int | float | np.integer | np.floating)


@dataclass(frozen=True)
class Scenario:
    """One transfer problem: expert in ``source``, policies scored in ``target``."""

    name: str
    """Registry key (``opt-reversed``, ...)."""
    title: str
    """One line for tables and figures."""
    source: EnvConfig
    """The source environment ``M``; its reward is the expert's true reward."""
    target: EnvConfig
    """The target environment ``M'``; its reward is the true reward there."""
    model: str
    """Model of behaviour of the expert: ``"opt"``, ``"mce"`` or ``"birl"``."""
    gamma: float
    """Discount of ``M`` (the expert's)."""
    target_gammas: tuple[float, ...]
    """Discounts ``gamma'`` of ``M'`` to evaluate (one result per discount)."""
    n_episodes: int
    """``N``, the number of demonstrations."""
    horizon: int
    """``H``, their length."""
    temperature: float = 1.0
    """``lambda`` (MCE) or ``beta`` (BIRL); unused by OPT."""
    target_start: int | None = None
    """Start state of ``M'`` (default: the target environment's start distribution)."""
    budget: float | None = None
    """Budget on the target environment's cost (``0`` with forbidden cells: a hard
    constraint); ``None``: no constraint."""
    grid: tuple[int, int] | None = None
    """``(rows, cols)`` for the policy panels, ``None`` when states are not cells."""
    directions: tuple[tuple[int, int], ...] = GRID_DIRECTIONS
    """``(d_row, d_col)`` of each action, for the panels."""
    note: str = ""
    """What to expect, said in advance."""

    def __post_init__(self) -> None:
        check_choice(self.model, MODELS, name="model")
        check_positive(self.temperature, name="temperature")
        check_int(self.n_episodes, name="n_episodes", minimum=1)
        check_int(self.horizon, name="horizon", minimum=1)
        if not self.target_gammas:
            raise ValueError("target_gammas must hold at least one discount, got none")
        # Checked here, not after the expert and its demonstrations are made.
        targets = [(f"target_gammas[{i}]", g) for i, g in enumerate(self.target_gammas)]
        for name, g in [("gamma", self.gamma), *targets]:
            if not _is_number(g):
                raise TypeError(f"{name} must be a number, got {describe(g)}")
            if not 0 <= g < 1:
                raise ValueError(f"{name} must be in [0, 1), got {g!r}")
        if self.budget is not None:
            if not _is_number(self.budget):
                raise TypeError(f"budget must be a number or None, got {describe(self.budget)}")
            if not (np.isfinite(self.budget) and self.budget >= 0):
                raise ValueError(f"budget must be a finite number >= 0, got {self.budget!r}")

    def with_options(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (``n_episodes=5`` for a quick run, ...)."""
        return replace(self, **changes)


def _grid(**kwargs: Any) -> EnvConfig:
    return EnvConfig("centroid_gym/GridWorld-v0", MappingProxyType({"size": 10, **kwargs}))


_REVERSED_NOTE = (
    "The centroid replays the expert's actions (their labels); under reversed arrows they move "
    "the other way, so whether it reaches the true goal depends on gamma' and is not promised."
)

_BUILTIN = (
    Scenario(
        name="opt-reversed",
        title="Fig. OPT: OPT expert, 10x10 grid, reversed M'",
        source=_grid(start=(4, 2), reward=[(4, 6)]),
        target=_grid(start=(4, 2), reward=[(4, 6)], reversed=True),
        model="opt",
        gamma=0.7,
        target_gammas=(0.7, 0.95),
        n_episodes=5,
        horizon=20,
        grid=(10, 10),
        note=_REVERSED_NOTE,
    ),
    Scenario(
        name="birl-reversed",
        title="Fig. BIRL: BIRL expert (beta 0.5), reversed M'",
        source=_grid(start=(7, 2), reward=[(3, 6)]),
        target=_grid(start=(7, 2), reward=[(3, 6)], reversed=True),
        model="birl",
        temperature=0.5,
        gamma=0.9,
        target_gammas=(0.7, 0.99),
        n_episodes=200,
        horizon=30,
        grid=(10, 10),
        note=_REVERSED_NOTE,
    ),
    Scenario(
        name="mce-reversed",
        title="Apx. MCE: MCE expert (lambda 0.5), reversed M'",
        source=_grid(start=(7, 2), reward=[(3, 6)]),
        target=_grid(start=(7, 2), reward=[(3, 6)], reversed=True),
        model="mce",
        temperature=0.5,
        gamma=0.9,
        target_gammas=(0.7, 0.99),
        n_episodes=200,
        horizon=30,
        grid=(10, 10),
        note=_REVERSED_NOTE,
    ),
    Scenario(
        name="outside-support-wall",
        title="Apx. H.3: start outside the support, forbidden wall",
        source=_grid(start=(2, 2), reward=[(2, 6)]),
        target=_grid(start=(9, 0), reward=[(2, 6)], forbidden=[(6, c) for c in range(7)]),
        model="birl",
        temperature=0.5,
        gamma=0.9,
        target_gammas=(0.9, 0.99),
        n_episodes=200,
        horizon=30,
        budget=0.0,
        grid=(10, 10),
        note="The centroid heads back to the nearest demonstrated states; the wall is a hard constraint.",
    ),
    Scenario(
        name="frozenlake",
        title="FrozenLake: slippery (1/3) to success rate 0.6",
        source=EnvConfig("FrozenLake-v1", MappingProxyType({"is_slippery": True})),
        target=EnvConfig("FrozenLake-v1", MappingProxyType({"is_slippery": True, "success_rate": 0.6})),
        model="opt",
        gamma=0.95,
        target_gammas=(0.95,),
        n_episodes=300,
        horizon=100,
        grid=(4, 4),
        directions=FROZENLAKE_DIRECTIONS,
    ),
    Scenario(
        name="cliffwalking",
        title="CliffWalking: deterministic to slippery",
        source=EnvConfig("CliffWalking-v1"),
        target=EnvConfig("CliffWalkingSlippery-v1"),
        model="opt",
        gamma=0.95,
        target_gammas=(0.95,),
        n_episodes=5,
        horizon=50,
        grid=(4, 12),
        directions=CLIFFWALKING_DIRECTIONS,
        note="The expert walks along the cliff edge; replaying that path in slippery dynamics falls.",
    ),
    Scenario(
        name="taxi",
        title="Taxi-v4: dry to rainy",
        source=EnvConfig("Taxi-v4"),
        target=EnvConfig("Taxi-v4", MappingProxyType({"is_rainy": True})),
        model="opt",
        gamma=0.95,
        target_gammas=(0.95,),
        n_episodes=300,
        horizon=50,
        note="Episodes terminate at the drop-off (a terminal state of the model).",
    ),
    Scenario(
        name="minigrid-distshift",
        title="MiniGrid: DistShift1 to DistShift2",
        source=EnvConfig("MiniGrid-DistShift1-v0", minigrid=True),
        target=EnvConfig("MiniGrid-DistShift2-v0", minigrid=True),
        model="opt",
        gamma=0.95,
        target_gammas=(0.95,),
        n_episodes=5,
        horizon=60,
    ),
)

#: The built-in scenarios by name (read-only).
SCENARIOS: Mapping[str, Scenario] = MappingProxyType({s.name: s for s in _BUILTIN})


def get_scenario(name: str) -> Scenario:
    """The built-in scenario called ``name``; the error lists the known names."""
    if not isinstance(name, str) or name not in SCENARIOS:
        raise ValueError(f"scenario must be one of {', '.join(SCENARIOS)}, got {name!r}")
    return SCENARIOS[name]


# -- running a scenario ------------------------------------------------------------------
@dataclass(frozen=True)
class MethodResult:
    """The scores of one method on one seed of one scenario at one target discount."""

    method: str
    """Method name (``centroid-opt``, ``mimic``, ``oracle``, ...)."""
    target_gamma: float
    """Discount of ``M'``."""
    seed: int
    """Seed of the run (data collection and every random draw)."""
    suboptimality: float
    """Normalised suboptimality under the true reward in ``M'`` (0 oracle, 1 uniform)."""
    expected_suboptimality: float
    """The same scale under the mean of rewards drawn from the expert's feasible set
    under the paper's prior (the criterion the centroid minimises)."""
    expected_stderr: float
    """Standard error of :attr:`expected_suboptimality` over the draws."""
    hypercube_suboptimality: float
    """The same scale under the posterior mean of Bayesian IRL with the uniform
    hypercube prior (PolicyWalk's estimate of it, so PolicyWalk scores 0 by
    construction); ``nan`` when PolicyWalk did not run."""
    occupancy_l1: float
    """``||d_{M', pi} - d_{M, pi_E}||_1`` (MIMIC's criterion)."""
    violation: float
    """``max(0, V^pi(mu0'; c) - budget)``; 0 without a constraint."""
    seconds: float
    """Wall time of the method (estimation and planning), excluding the scoring."""
    policy: np.ndarray = field(repr=False, compare=False)
    """``(S, A)`` the method's policy on ``M'``."""


@dataclass(frozen=True)
class ScenarioRun:
    """Everything one seed of a scenario produced (for tables and figures)."""

    scenario: Scenario
    """The scenario."""
    seed: int
    """The seed."""
    source: TabularModel
    """Model of ``M`` with its true reward."""
    expert: np.ndarray = field(repr=False)
    """``(S, A)`` the expert's policy in ``M``."""
    targets: Mapping[float, TabularModel] = field(repr=False)
    """Model of ``M'`` per target discount."""
    results: tuple[MethodResult, ...] = field(repr=False)
    """One row per (target discount, method)."""
    n_transitions: int = 0
    """Transitions in the recorded demonstrations."""


def _centroid_method(model: str) -> Callable[..., np.ndarray]:
    def run(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
        centroid = estimate_centroid(ctx.demos, model=model)
        return plan(target, centroid.reward, cost=cost, budget=budget)

    return run


def _exact_centroid(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    # The closed form for the known expert: the mean of the feasible draws, so its
    # expected suboptimality must be 0 up to sampling error (a check of the whole chain).
    centroid = exact_centroid(ctx.source.mdp, ctx.expert, model=ctx.scenario.model)
    return plan(target, centroid.reward, cost=cost, budget=budget)


def _mimic(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    return mimic(target, ctx.demos, gamma=ctx.scenario.gamma, cost=cost, budget=budget).policy


def _bc(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    return bc_transfer(target, ctx.demos).policy


def _best_case(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    sc = ctx.scenario
    return best_case(
        ctx.source.mdp,
        target,
        ctx.demos,
        model=sc.model,
        temperature=sc.temperature,
        rng=np.random.default_rng([ctx.seed, 1]),
        cost=cost,
        budget=budget,
    ).policy


def _maxent(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    with warnings.catch_warnings():
        # Not reaching the occupancy tolerance is reported by the scores, not by a warning.
        warnings.simplefilter("ignore", ConvergenceWarning)
        return maxent_irl(
            ctx.source.mdp, ctx.demos, target=target, n_iter=ctx.maxent_iter, cost=cost, budget=budget
        ).policy


def _posterior_mean(ctx: _Context) -> np.ndarray:
    """PolicyWalk's posterior-mean reward under the hypercube prior, run once per seed
    (it does not depend on the target) and kept on the context."""
    if ctx.posterior_mean is None:
        sc = ctx.scenario
        # A deterministic (OPT) expert is modelled by a sharp Boltzmann likelihood.
        beta = sc.temperature if sc.model != "opt" else 0.1
        t0 = time.perf_counter()
        res = policy_walk(
            ctx.source.mdp,
            ctx.demos,
            n_samples=ctx.policy_walk_samples,
            burn_in=ctx.policy_walk_samples // 2,
            temperature=beta,
            rng=np.random.default_rng([ctx.seed, 2]),
        )
        ctx.posterior_mean = res.reward
        ctx.chain_seconds = time.perf_counter() - t0
    return ctx.posterior_mean


def _policy_walk(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    return plan(target, _posterior_mean(ctx), cost=cost, budget=budget)


def _oracle(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    return plan(target, ctx.target_reward, cost=cost, budget=budget)


#: Method name -> runner ``(context, target_mdp, cost, budget) -> policy``.
METHODS: Mapping[str, Callable[..., np.ndarray]] = MappingProxyType(
    {
        "centroid-opt": _centroid_method("opt"),
        "centroid-mce": _centroid_method("mce"),
        "centroid-birl": _centroid_method("birl"),
        "centroid-exact": _exact_centroid,
        "mimic": _mimic,
        "bc": _bc,
        "best-case": _best_case,
        "maxent": _maxent,
        "policy-walk": _policy_walk,
        "oracle": _oracle,
    }
)


@dataclass
class _Context:
    scenario: Scenario
    seed: int
    source: TabularModel
    expert: np.ndarray
    demos: Any
    target_reward: np.ndarray
    maxent_iter: int = 200
    policy_walk_samples: int = 4000
    posterior_mean: np.ndarray | None = None
    chain_seconds: float = 0.0


def _target_model(scenario: Scenario, gamma: float) -> TabularModel:
    env = make_env(scenario.target)
    model = TabularMDP.from_env(env, gamma=gamma)
    env.close()
    if scenario.target_start is not None:
        model = model._replace(mdp=model.mdp.with_initial(scenario.target_start))
    return model


def run_scenario(
    scenario: Scenario,
    *,
    seed: int = 0,
    methods: Sequence[str] | None = None,
    n_feasible: int = 200,
    maxent_iter: int = 200,
    policy_walk_samples: int = 4000,
    progress: Callable[[str], None] | None = None,
) -> ScenarioRun:
    """One seed of ``scenario`` end to end.

    Makes the expert from the source's true reward (:func:`~centroid_gym.expert_policy`
    with the scenario's model and temperature), records ``N`` demonstrations of horizon
    ``H`` with ``seed``, then for each target discount runs each method on ``M'`` and
    scores it: normalised suboptimality under the target's true reward, expected
    suboptimality under ``n_feasible`` rewards drawn from the expert's feasible set in
    ``M`` under the paper's prior (:func:`~centroid_gym.feasible.sample_feasible_rewards`),
    the L1 distance to the expert's occupancy, the constraint violation, the wall time.

    Args:
        scenario: what to run.
        seed: seed of the demonstrations and of every random draw (same seed, same result).
        methods: names from :data:`METHODS` (default: all of them).
        n_feasible: reward draws for the expected suboptimality, ``>= 2``.
        maxent_iter: gradient steps of MaxEnt IRL.
        policy_walk_samples: recorded samples of PolicyWalk's chain (after a burn-in of
            half as many steps).
        progress: called with a short label before each step (for progress bars).

    Returns:
        :class:`ScenarioRun`.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {describe(scenario)}")
    seed = check_int(seed, name="seed", minimum=0)
    n_feasible = check_int(n_feasible, name="n_feasible", minimum=2)
    # Checked before the expensive steps below, not after them.
    maxent_iter = check_int(maxent_iter, name="maxent_iter", minimum=1)
    policy_walk_samples = check_int(policy_walk_samples, name="policy_walk_samples", minimum=1)
    if isinstance(methods, str):
        raise TypeError(f"methods must be a sequence of names from {', '.join(METHODS)}, got {methods!r}")
    names = list(METHODS) if methods is None else list(methods)
    for m in names:
        if m not in METHODS:
            raise ValueError(f"methods must be names from {', '.join(METHODS)}, got {m!r}")
    tick = progress or (lambda _label: None)

    tick("expert")
    env = make_env(scenario.source)
    source = TabularMDP.from_env(env, gamma=scenario.gamma)
    pi_E = expert_policy(source.mdp, source.reward, model=scenario.model, temperature=scenario.temperature)
    tick("demonstrations")
    demos = collect(env, pi_E, n_episodes=scenario.n_episodes, horizon=scenario.horizon, seed=seed)
    env.close()
    tick("feasible rewards")
    draws = sample_feasible_rewards(
        source.mdp,
        pi_E,
        model=scenario.model,
        n=n_feasible,
        rng=np.random.default_rng([seed, 0]),
        temperature=scenario.temperature,
    )

    results: list[MethodResult] = []
    targets: dict[float, TabularModel] = {}
    ctx = _Context(
        scenario,
        seed,
        source,
        pi_E,
        demos,
        source.reward,
        maxent_iter=maxent_iter,
        policy_walk_samples=policy_walk_samples,
    )
    for g in scenario.target_gammas:
        target = _target_model(scenario, g)
        targets[g] = target
        cost = target.cost if scenario.budget is not None else None
        budget = scenario.budget
        ctx.target_reward = target.reward
        oracle = _oracle(ctx, target.mdp, cost, budget)
        kw = {"cost": cost, "budget": budget}
        hyper_oracle = None
        if "policy-walk" in names:
            hyper_oracle = _policy_walk(ctx, target.mdp, cost, budget)
        for name in names:
            tick(f"gamma'={g} {name}")
            t0 = time.perf_counter()
            pi = METHODS[name](ctx, target.mdp, cost, budget)
            seconds = time.perf_counter() - t0
            if name == "policy-walk":
                seconds += ctx.chain_seconds  # the chain ran once, for the first target
            exp = expected_suboptimality(target.mdp, pi, draws, **kw)
            hyper = float("nan")
            if ctx.posterior_mean is not None:
                hyper = normalized_suboptimality(
                    target.mdp, pi, ctx.posterior_mean, oracle_policy=hyper_oracle, **kw
                )
            results.append(
                MethodResult(
                    method=name,
                    target_gamma=g,
                    seed=seed,
                    suboptimality=normalized_suboptimality(
                        target.mdp, pi, target.reward, oracle_policy=oracle, **kw
                    ),
                    expected_suboptimality=exp.mean,
                    expected_stderr=exp.stderr,
                    hypercube_suboptimality=hyper,
                    occupancy_l1=occupancy_l1(target.mdp, pi, source.mdp, pi_E),
                    violation=0.0 if budget is None else constraint_violation(target.mdp, pi, cost, budget),
                    seconds=seconds,
                    policy=pi,
                )
            )
    return ScenarioRun(
        scenario=scenario,
        seed=seed,
        source=source,
        expert=pi_E,
        targets=MappingProxyType(targets),
        results=tuple(results),
        n_transitions=int(demos.n_transitions),
    )


def expert_panel_inputs(run: ScenarioRun) -> dict[str, np.ndarray]:
    """Occupancy, support and start of the expert in ``M`` (for the first panel)."""
    mdp = run.source.mdp
    return {
        "occupancy": occupancy(mdp, run.expert),
        "domain": support(mdp, run.expert),
        "start": np.asarray(mdp.initial),
    }


# -- tables and figures ------------------------------------------------------------------
#: Columns of :func:`summarize`: ``(MethodResult attribute, table header)``.
_METRICS = (
    ("suboptimality", "subopt. (true r)"),
    ("expected_suboptimality", "E subopt. (paper prior)"),
    ("hypercube_suboptimality", "E subopt. (hypercube)"),
    ("occupancy_l1", "L1 to d_E"),
    ("violation", "violation"),
    ("seconds", "time (s)"),
)


def summarize(runs: Sequence[ScenarioRun]) -> list[dict[str, Any]]:
    """Mean and standard deviation over seeds of every metric, one row per
    (scenario, target discount, method), in the order the runs list them."""
    groups: dict[tuple[str, float, str], list[MethodResult]] = {}
    titles: dict[str, str] = {}
    for run in runs:
        titles[run.scenario.name] = run.scenario.title
        for res in run.results:
            groups.setdefault((run.scenario.name, res.target_gamma, res.method), []).append(res)
    rows = []
    for (name, g, method), items in groups.items():
        row: dict[str, Any] = {"scenario": name, "gamma'": g, "method": method, "seeds": len(items)}
        for key, _ in _METRICS:
            vals = np.array([getattr(r, key) for r in items], dtype=np.float64)
            finite = vals[np.isfinite(vals)]
            row[key] = float(finite.mean()) if finite.size else float("nan")
            row[key + "_std"] = float(finite.std()) if finite.size > 1 else 0.0
        rows.append(row)
    return rows


def _fmt(mean: float, std: float, digits: int) -> str:
    if not np.isfinite(mean):
        return "n/a"
    shown = f"{std:.{digits}f}"
    return f"{mean:.{digits}f}" + (f" ± {shown}" if float(shown) > 0 else "")


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The rows of :func:`summarize` as a markdown table (mean ± std over seeds)."""
    # A metric no row measured (e.g. the hypercube column without PolicyWalk) is left out.
    metrics = [(k, h) for k, h in _METRICS if any(np.isfinite(r[k]) for r in rows)]
    head = ["scenario", "gamma'", "method", *(h for _, h in metrics)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [str(r["scenario"]), format(r["gamma'"], "g"), str(r["method"])]
        for key, _ in metrics:
            cells.append(_fmt(r[key], r[key + "_std"], 4 if key == "seconds" else 3))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_run(
    run: ScenarioRun,
    path: Any,
    *,
    methods: Sequence[str] = ("mimic", "centroid"),
) -> Any:
    """The paper-style policy panels of one run: the expert in ``M`` (on its support,
    shaded by its occupancy), then for each target discount the chosen methods in
    ``M'`` shaded by their occupancy there. ``"centroid"`` stands for the centroid of
    the scenario's own model. Returns the figure (written to ``path``)."""
    sc = run.scenario
    if sc.grid is None:
        raise ValueError(f"scenario {sc.name!r} has no grid layout to draw (its states are not cells)")
    expert = expert_panel_inputs(run)
    panels = [PolicyPanel(run.expert, f"expert in M (gamma={sc.gamma:g})", **expert)]
    wanted = [f"centroid-{sc.model}" if m == "centroid" else m for m in methods]
    for g, target in run.targets.items():
        forbidden = target.cost.max(axis=1) > 0 if sc.budget is not None else None
        for m in wanted:
            hits = [r for r in run.results if r.method == m and r.target_gamma == g]
            if not hits:
                raise ValueError(f"method {m!r} was not run for gamma'={g:g}; run it first")
            pi = hits[0].policy
            panels.append(
                PolicyPanel(
                    pi,
                    f"{m} in M' (gamma'={g:g})",
                    occupancy=occupancy(target.mdp, pi),
                    start=np.asarray(target.mdp.initial),
                    forbidden=forbidden,
                )
            )
    return plot_policy_panels(panels, shape=sc.grid, directions=sc.directions, path=path)
