"""Transfer scenarios: what the benchmarks, the command line and the demo run.

A :class:`Scenario` names a source environment with its true reward (the expert's), a
model of behaviour and its temperature, ``N`` trajectories of horizon ``H``, and a target
environment: its dynamics shift, start, discount(s), cost and budget. :data:`SCENARIOS`
holds the built-in ones (the paper's figures ``fig: experiments OPT`` and ``fig:
experiments BIRL``, appendix ``apx: compare with MCE``, appendix H.3 ``apx: exps more
difference`` (start outside the support, forbidden wall), pure start shifts and pure
discount shifts, the authors' released setup (forbidden column, same dynamics), a
CliffWalking slip sweep (:data:`SLIP_SWEEP`), and FrozenLake, CliffWalking, Taxi and
MiniGrid pairs).

:func:`run_scenario` runs one seed of one scenario end to end: make the expert from the
true reward, record its demonstrations, estimate the centroids, run every method on the
target MDP, and score each with the metrics of :mod:`centroid_gym.evaluation`, the prior
criterion exactly up to the expected optimal value of :func:`prior_reference`.
:func:`run_job` wraps both as JSON-in, JSON-out jobs for the benchmark (and any parallel
runner); :func:`apply_references` and :func:`summarize` aggregate their results.
"""

from __future__ import annotations

import textwrap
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
    Estimate,
    constraint_violation,
    control_variate_mean,
    normalized_regret,
    normalized_suboptimality,
    occupancy_l1,
    optimal_values,
    policy_value,
)
from centroid_gym.feasible import feasible_reward_mean, sample_feasible_rewards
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
    "SLIP_SCENARIOS",
    "SLIP_SWEEP",
    "EnvConfig",
    "MethodResult",
    "PriorReference",
    "Scenario",
    "ScenarioRun",
    "apply_references",
    "expert_panel_inputs",
    "get_scenario",
    "make_env",
    "markdown_table",
    "plot_run",
    "prior_reference",
    "run_from_job",
    "run_job",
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
    target_mix: float | None = None
    """When set to ``w``: the dynamics of ``M'`` are ``(1 - w) P_M + w P_target`` (reward and
    cost mixed the same way), a shift of tunable size. CliffWalking's slippery floor
    moves sideways with probability 2/3, so ``w = 3q/2`` gives a sideways move with
    probability ``q``. ``None``: the target environment as it is."""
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
        if self.target_mix is not None and not (_is_number(self.target_mix) and 0 <= self.target_mix <= 1):
            raise ValueError(f"target_mix must be a number in [0, 1] or None, got {self.target_mix!r}")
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


def _two_goal_reward(size: int, near: tuple[int, int], far: tuple[int, int], near_value: float) -> tuple:
    """``(S, A)`` reward as nested tuples: ``near_value`` on every action of ``near``, 1 on ``far``."""
    r = np.zeros((size * size, 5))
    r[near[0] * size + near[1]] = near_value
    r[far[0] * size + far[1]] = 1.0
    return tuple(tuple(row) for row in r.tolist())


_START_NOTE = (
    "Pure start shift: same dynamics, discount and reward; the target starts in a corner the "
    "demonstrations (from (2, 2) to the goal) do not reach."
)
_DISCOUNT_REWARD = _two_goal_reward(10, (5, 2), (5, 9), 0.3)
_DISCOUNT_NOTE = (
    "Pure discount shift: a near cell pays 0.3, a far one 1; at gamma 0.5 the expert settles "
    "on the near cell, at gamma' 0.95 the far one is worth more."
)
_AUTHORS_NOTE = (
    "The authors' released setup: same dynamics and discount in M', start (4, 3), goal (3, 6), "
    "column 5 rows 0-5 forbidden as a hard constraint (cost 1, budget 0)."
)
_AUTHORS = {"start": (4, 3), "reward": [(3, 6)]}
_AUTHORS_WALL = [(r, 5) for r in range(6)]

_SHIFTS = (
    *(
        Scenario(
            name=f"start-shift-{model}",
            title=f"Start shift only: {model.upper()} expert from (2, 2), target starts at (9, 0)",
            source=_grid(start=(2, 2), reward=[(2, 6)]),
            target=_grid(start=(9, 0), reward=[(2, 6)]),
            model=model,
            temperature=0.5,
            gamma=0.9,
            target_gammas=(0.9,),
            n_episodes=5 if model == "opt" else 100,
            horizon=30,
            grid=(10, 10),
            note=_START_NOTE,
        )
        for model in ("opt", "mce", "birl")
    ),
    *(
        Scenario(
            name=f"discount-shift-{model}",
            title=f"Discount shift only: {model.upper()} expert at gamma 0.5, two goals",
            source=_grid(start=(5, 0), reward=_DISCOUNT_REWARD),
            target=_grid(start=(5, 0), reward=_DISCOUNT_REWARD),
            model=model,
            temperature=0.05,
            gamma=0.5,
            target_gammas=(0.7, 0.95),
            n_episodes=5 if model == "opt" else 200,
            horizon=30,
            grid=(10, 10),
            note=_DISCOUNT_NOTE,
        )
        for model in ("opt", "birl")
    ),
    *(
        Scenario(
            name=f"authors-{model}",
            title=f"The authors' setup: {model.upper()} expert, forbidden column, same dynamics",
            source=_grid(**_AUTHORS),
            target=_grid(**_AUTHORS, forbidden=_AUTHORS_WALL),
            model=model,
            temperature=0.5,
            gamma=0.8,
            target_gammas=(0.8,),
            n_episodes=5 if model == "opt" else 200,
            horizon=30,
            budget=0.0,
            grid=(10, 10),
            note=_AUTHORS_NOTE,
        )
        for model in ("opt", "birl")
    ),
)

#: Probabilities ``q`` of a sideways move in the CliffWalking slip sweep.
SLIP_SWEEP = (0.0, 0.05, 0.1, 0.2, 1.0 / 3.0, 0.5, 2.0 / 3.0)


def _slip_name(q: float) -> str:
    return f"cliff-slip-{q:.2f}"


_SWEEP = tuple(
    Scenario(
        name=_slip_name(q),
        title=f"CliffWalking slip sweep: sideways move with probability {q:.2f}",
        source=EnvConfig("CliffWalking-v1"),
        target=EnvConfig("CliffWalkingSlippery-v1"),
        model="opt",
        gamma=0.95,
        target_gammas=(0.95,),
        n_episodes=5,
        horizon=50,
        target_mix=1.5 * q,
        grid=(4, 12),
        directions=CLIFFWALKING_DIRECTIONS,
        note="Only the probability of a sideways move changes; at 2/3 it is CliffWalkingSlippery.",
    )
    for q in SLIP_SWEEP
)

#: Names of the slip-sweep scenarios, in the order of :data:`SLIP_SWEEP`.
SLIP_SCENARIOS = tuple(sc.name for sc in _SWEEP)

#: The built-in scenarios by name (read-only).
SCENARIOS: Mapping[str, Scenario] = MappingProxyType({s.name: s for s in (*_BUILTIN, *_SHIFTS, *_SWEEP)})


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
    prior_value: float
    """``E_r[J_M'(pi; r)] = J_M'(pi; E[r])`` under the paper's prior over the expert's
    feasible set in ``M``: exact (:func:`~centroid_gym.feasible.feasible_reward_mean`)."""
    prior_uniform: float
    """The same for the uniform policy (exact)."""
    expected_suboptimality: float
    """The expected regret under the prior, normalised:
    ``(E max J - J(pi; E[r])) / (E max J - J(unif; E[r]))``; only ``E max J`` (the
    expected optimal value) is estimated (:class:`PriorReference`); ``nan`` when no
    reference was computed."""
    expected_stderr: float
    """Its standard error, from the estimate of ``E max J`` alone (delta method)."""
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
class PriorReference:
    """The expected optimal value ``E_r[max_pi J_M'(pi; r)]`` under the paper's prior, in
    one target of one scenario: the only part of the prior criterion that is sampled."""

    scenario: str
    """Scenario name."""
    target_gamma: float
    """Discount of ``M'``."""
    optimal_value: float
    """The mean over the draws of each draw's optimal value in ``M'`` (under the budget)."""
    optimal_stderr: float
    """Its standard error over the draws."""
    n_draws: int
    """Number of draws."""
    seed: int
    """Seed of the draws."""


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
    diagnostics: Mapping[str, float] = field(default_factory=dict)
    """Convergence checks of the iterative baselines (see :func:`run_scenario`)."""


def _centroid_method(model: str) -> Callable[..., np.ndarray]:
    def run(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
        centroid = estimate_centroid(ctx.demos, model=model)
        return plan(target, centroid.reward, cost=cost, budget=budget)

    return run


def _exact_centroid(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    # The closed form for the known expert: for OPT, and for MCE/BIRL on a full support, a
    # positive multiple of the prior's mean reward, so it is the best policy for the prior
    # criterion (a check of the whole chain).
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


def _maxent_reward(ctx: _Context) -> np.ndarray:
    """MaxEnt IRL's reward, run once per seed. The budget is split in two halves, the
    second warm-started at the first's reward (the same as one run: the soft solver
    converges to 1e-10 at each step), so the change of the reward over the last half of
    the steps is measured for free: the convergence check of the table."""
    if ctx.maxent_reward is None:
        t0 = time.perf_counter()
        half = max(1, ctx.maxent_iter // 2)
        with warnings.catch_warnings():
            # Not reaching the occupancy tolerance is reported by the diagnostics, not by a warning.
            warnings.simplefilter("ignore", ConvergenceWarning)
            first = maxent_irl(ctx.source.mdp, ctx.demos, n_iter=half)
            second = maxent_irl(ctx.source.mdp, ctx.demos, n_iter=ctx.maxent_iter - half, init=first.reward)
        ctx.maxent_reward = second.reward
        ctx.maxent_half = first.reward
        ctx.maxent_seconds = time.perf_counter() - t0
        scale = max(1e-12, float(np.abs(second.reward).max()))
        ctx.diagnostics["maxent_change"] = float(np.abs(second.reward - first.reward).max()) / scale
        ctx.diagnostics["maxent_gap"] = second.occupancy_gap
        ctx.diagnostics["maxent_steps"] = float(first.n_iter + second.n_iter)
    return ctx.maxent_reward


def _decision_change(
    ctx: _Context, key: str, target: TabularMDP, policy: np.ndarray, half: Any, cost: Any, budget: Any
) -> None:
    """Record the total-variation distance between the occupancies in ``M'`` of the plan on
    the final reward and the plan on the half-budget one (worst over targets): 0 when the
    last half of the budget did not change what the method does in ``M'``."""
    other = plan(target, half, cost=cost, budget=budget)
    tv = 0.5 * float(np.abs(occupancy(target, policy) - occupancy(target, other)).sum())
    ctx.diagnostics[key] = max(ctx.diagnostics.get(key, 0.0), tv)


def _maxent(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    pi = plan(target, _maxent_reward(ctx), cost=cost, budget=budget)
    _decision_change(ctx, "maxent_policy_change", target, pi, ctx.maxent_half, cost, budget)
    return pi


def _posterior_mean(ctx: _Context) -> np.ndarray:
    """PolicyWalk's posterior-mean reward under the hypercube prior, run once per seed
    (it does not depend on the target) and kept on the context. A second chain of half
    the length (same seed) gives the convergence check: the largest change of the
    posterior mean between the two, on the prior's scale (the box [-1, 1] has width 2)."""
    if ctx.posterior_mean is None:
        sc = ctx.scenario
        # A deterministic (OPT) expert is modelled by a sharp Boltzmann likelihood.
        beta = sc.temperature if sc.model != "opt" else 0.1
        t0 = time.perf_counter()
        n = ctx.policy_walk_samples
        res = policy_walk(
            ctx.source.mdp,
            ctx.demos,
            n_samples=n,
            burn_in=n // 2,
            temperature=beta,
            rng=np.random.default_rng([ctx.seed, 2]),
        )
        ctx.posterior_mean = res.reward
        ctx.chain_seconds = time.perf_counter() - t0
        if ctx.check_convergence:
            half = policy_walk(
                ctx.source.mdp,
                ctx.demos,
                n_samples=max(1, n // 2),
                burn_in=n // 2,
                temperature=beta,
                rng=np.random.default_rng([ctx.seed, 3]),
            )
            ctx.diagnostics["policy_walk_change"] = float(np.abs(half.reward - res.reward).max())
            ctx.policy_walk_half = half.reward
        ctx.diagnostics["policy_walk_ess_median"] = float(np.median(res.ess))
        ctx.diagnostics["policy_walk_acceptance"] = res.acceptance_rate
    return ctx.posterior_mean


def _policy_walk(ctx: _Context, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    pi = plan(target, _posterior_mean(ctx), cost=cost, budget=budget)
    if ctx.policy_walk_half is not None:
        _decision_change(ctx, "policy_walk_policy_change", target, pi, ctx.policy_walk_half, cost, budget)
    return pi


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
    check_convergence: bool = False
    posterior_mean: np.ndarray | None = None
    chain_seconds: float = 0.0
    maxent_reward: np.ndarray | None = None
    maxent_half: np.ndarray | None = None
    policy_walk_half: np.ndarray | None = None
    maxent_seconds: float = 0.0
    diagnostics: dict[str, float] = field(default_factory=dict)


def _source_model(scenario: Scenario) -> tuple[TabularModel, np.ndarray]:
    """The model of ``M`` and the expert's policy there (deterministic in the scenario)."""
    env = make_env(scenario.source)
    source = TabularMDP.from_env(env, gamma=scenario.gamma)
    env.close()
    pi_E = expert_policy(source.mdp, source.reward, model=scenario.model, temperature=scenario.temperature)
    return source, pi_E


def _target_model(scenario: Scenario, gamma: float) -> TabularModel:
    env = make_env(scenario.target)
    model = TabularMDP.from_env(env, gamma=gamma)
    env.close()
    if scenario.target_mix is not None:
        env = make_env(scenario.source)
        base = TabularMDP.from_env(env, gamma=gamma)
        env.close()
        if not np.array_equal(base.mdp.terminal, model.mdp.terminal):
            raise ValueError(
                f"scenario {scenario.name!r}: target_mix needs the same terminal states in M and M'"
            )
        w = float(scenario.target_mix)
        P = (1.0 - w) * base.mdp.sparse_transitions() + w * model.mdp.sparse_transitions()
        mdp = TabularMDP(P, model.mdp.initial, gamma, terminal=model.mdp.terminal)
        model = TabularModel(
            mdp, (1.0 - w) * base.reward + w * model.reward, (1.0 - w) * base.cost + w * model.cost
        )
    if scenario.target_start is not None:
        model = model._replace(mdp=model.mdp.with_initial(scenario.target_start))
    return model


def _prior_mean(scenario: Scenario, source: TabularModel, pi_E: np.ndarray) -> np.ndarray:
    return feasible_reward_mean(source.mdp, pi_E, model=scenario.model, temperature=scenario.temperature)


def prior_reference(
    scenario: Scenario,
    target_gamma: float,
    *,
    n_draws: int,
    seed: int = 0,
    max_draws: int | None = None,
    rel_stderr: float = 0.002,
) -> PriorReference:
    """The expected optimal value in ``M'`` under the paper's prior over the expert's
    feasible set, from rewards drawn by :func:`~centroid_gym.sample_feasible_rewards`
    (generator ``default_rng([seed, 0])``, blocks of 500), each planned in ``M'`` under
    the scenario's constraint (:func:`~centroid_gym.evaluation.optimal_values`).

    At least ``n_draws`` draws; with ``max_draws``, blocks are added until the standard
    error of the estimate is at most ``rel_stderr`` of the scale ``E max J - J(unif)``
    (which bounds the normalised criterion's error for any policy no better than the
    per-draw optimum) or ``max_draws`` is reached. A function of the scenario (its exact
    expert, not the demonstrations), ``target_gamma`` and the options alone, so any
    worker computes the same one; every method of every seed is normalised by it (paired)."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {describe(scenario)}")
    n_draws = check_int(n_draws, name="n_draws", minimum=2)
    max_draws = n_draws if max_draws is None else check_int(max_draws, name="max_draws", minimum=n_draws)
    rel_stderr = check_positive(rel_stderr, name="rel_stderr")
    seed = check_int(seed, name="seed", minimum=0)
    if target_gamma not in scenario.target_gammas:
        raise ValueError(f"target_gamma must be one of {scenario.target_gammas}, got {target_gamma!r}")
    source, pi_E = _source_model(scenario)
    target = _target_model(scenario, target_gamma)
    cost = target.cost if scenario.budget is not None else None
    r_mean = _prior_mean(scenario, source, pi_E)
    uniform = policy_value(target.mdp, np.full_like(pi_E, 1.0 / pi_E.shape[1]), r_mean)
    # Control variate: the value J(pi_ref; r) of the plan on the mean, whose expectation is
    # exact; a potential shaping of the reward moves it and the optimal value alike, so the
    # same draws give a much smaller standard error (none at all without a dynamics shift).
    ref_policy = plan(target.mdp, r_mean, cost=cost, budget=scenario.budget)
    ref_value = policy_value(target.mdp, ref_policy, r_mean)
    d_ref = occupancy(target.mdp, ref_policy) / (1.0 - target_gamma)
    rng = np.random.default_rng([seed, 0])
    bests: list[np.ndarray] = []
    refs: list[np.ndarray] = []
    done = 0
    while done < max_draws:
        m = min(500, max_draws - done) if done >= n_draws else min(500, n_draws - done)
        draws = sample_feasible_rewards(
            source.mdp, pi_E, model=scenario.model, n=m, rng=rng, temperature=scenario.temperature
        )
        draws[:, target.mdp.terminal] = 0.0  # no reward on the target's terminal states
        bests.append(optimal_values(target.mdp, draws, cost=cost, budget=scenario.budget))
        refs.append(np.tensordot(draws, d_ref, axes=([1, 2], [0, 1])))
        done += m
        if done >= n_draws:
            est = control_variate_mean(np.concatenate(bests), np.concatenate(refs), ref_value)
            if est.stderr <= rel_stderr * abs(est.mean - uniform):
                break
    return PriorReference(
        scenario=scenario.name,
        target_gamma=float(target_gamma),
        optimal_value=est.mean,
        optimal_stderr=est.stderr,
        n_draws=done,
        seed=seed,
    )


def run_scenario(
    scenario: Scenario,
    *,
    seed: int = 0,
    methods: Sequence[str] | None = None,
    n_feasible: int = 200,
    references: Mapping[float, PriorReference] | None = None,
    maxent_iter: int = 200,
    policy_walk_samples: int = 4000,
    check_convergence: bool = False,
    progress: Callable[[str], None] | None = None,
) -> ScenarioRun:
    """One seed of ``scenario`` end to end.

    Makes the expert from the source's true reward (:func:`~centroid_gym.expert_policy`
    with the scenario's model and temperature), records ``N`` demonstrations of horizon
    ``H`` with ``seed``, then for each target discount runs each method on ``M'`` and
    scores it: normalised suboptimality under the target's true reward; the prior
    criterion (each policy's expected value under the paper's prior over the expert's
    feasible set, exact, normalised by the expected optimal value of
    :func:`prior_reference`); the L1 distance to the expert's occupancy; the constraint
    violation; the wall time.

    Args:
        scenario: what to run.
        seed: seed of the demonstrations and of every random draw (same seed, same result).
        methods: names from :data:`METHODS` (default: all of them).
        n_feasible: reward draws for the expected optimal value when ``references`` is not
            given (drawn with this ``seed``), ``>= 2``; ``0`` leaves the normalised prior
            criterion out (``nan``; the exact values are still reported).
        references: precomputed :class:`PriorReference` per target discount (shared by seeds).
        maxent_iter: gradient steps of MaxEnt IRL.
        policy_walk_samples: recorded samples of PolicyWalk's chain (after a burn-in of
            half as many steps).
        check_convergence: also run PolicyWalk's half-length chain for the convergence
            check of :attr:`ScenarioRun.diagnostics` (MaxEnt's check is always made).
        progress: called with a short label before each step (for progress bars).

    Returns:
        :class:`ScenarioRun`.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {describe(scenario)}")
    seed = check_int(seed, name="seed", minimum=0)
    n_feasible = check_int(n_feasible, name="n_feasible", minimum=0)
    if n_feasible == 1:
        raise ValueError("n_feasible must be 0 (no normalisation) or >= 2, got 1")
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
    source, pi_E = _source_model(scenario)
    tick("demonstrations")
    env = make_env(scenario.source)
    demos = collect(env, pi_E, n_episodes=scenario.n_episodes, horizon=scenario.horizon, seed=seed)
    env.close()
    tick("feasible rewards")
    r_mean = _prior_mean(scenario, source, pi_E)
    refs = dict(references or {})
    if not refs and n_feasible:
        refs = {
            g: prior_reference(scenario, g, n_draws=n_feasible, seed=seed) for g in scenario.target_gammas
        }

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
        check_convergence=check_convergence,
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
        uniform = policy_value(target.mdp, np.full_like(pi_E, 1.0 / pi_E.shape[1]), r_mean)
        ref = refs.get(g)
        for name in names:
            tick(f"gamma'={g} {name}")
            t0 = time.perf_counter()
            pi = METHODS[name](ctx, target.mdp, cost, budget)
            seconds = time.perf_counter() - t0
            if name == "policy-walk":
                seconds += ctx.chain_seconds  # the chain ran once, for the first target
            elif name == "maxent":
                seconds += ctx.maxent_seconds
            value = policy_value(target.mdp, pi, r_mean)
            exp = (
                normalized_regret(value, uniform, ref.optimal_value, ref.optimal_stderr)
                if ref is not None
                else Estimate(float("nan"), float("nan"))
            )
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
                    prior_value=value,
                    prior_uniform=uniform,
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
        diagnostics=MappingProxyType(dict(ctx.diagnostics)),
    )


# -- jobs: one plain dict in, one plain dict out (for serial or parallel runners) --------
#: Fields of :class:`MethodResult` that a job result carries (all but the policy).
_RESULT_FIELDS = tuple(f for f in MethodResult.__dataclass_fields__ if f != "policy")


def _json_value(x: Any) -> Any:
    return None if isinstance(x, float) and not np.isfinite(x) else x


def run_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """Run one job of the transfer benchmark; both job and result are JSON-serialisable.

    * ``{"kind": "reference", "scenario": NAME, "target_gamma": g, "n_draws": n, "seed": s,
      "max_draws": m, "rel_stderr": e}`` (the last two optional): :func:`prior_reference`;
      returns its fields.
    * ``{"kind": "run", "scenario": NAME, "seed": s, "maxent_iter": ..., "policy_walk_samples":
      ..., "policies": bool}``: :func:`run_scenario` without the normalisation (the
      aggregation applies the references); returns ``scenario``, ``seed``,
      ``n_transitions``, ``n_episodes``, ``diagnostics`` and one dict per (discount,
      method) in ``results``, each with its ``policy`` as nested lists when ``policies``.

    The result depends only on the job (every random draw is seeded from it), so any
    runner that maps this function over the jobs gives the same results.
    """
    if not isinstance(job, Mapping):
        raise TypeError(f"job must be a mapping, got {describe(job)}")
    kind = job.get("kind")
    sc = get_scenario(job.get("scenario"))
    if kind == "reference":
        ref = prior_reference(
            sc, float(job["target_gamma"]), n_draws=int(job["n_draws"]), seed=int(job["seed"])
        )
        return {"kind": "reference", **{k: getattr(ref, k) for k in ref.__dataclass_fields__}}
    if kind != "run":
        raise ValueError(f"job['kind'] must be 'reference' or 'run', got {kind!r}")
    run = run_scenario(
        sc,
        seed=int(job["seed"]),
        methods=job.get("methods"),
        n_feasible=0,
        maxent_iter=int(job.get("maxent_iter", 200)),
        policy_walk_samples=int(job.get("policy_walk_samples", 4000)),
        check_convergence=True,
    )
    keep = bool(job.get("policies", False))
    rows = []
    for r in run.results:
        # Strict JSON: a value that was not measured (NaN) is None.
        row = {k: _json_value(getattr(r, k)) for k in _RESULT_FIELDS}
        if keep:
            row["policy"] = r.policy.tolist()
        rows.append(row)
    return {
        "kind": "run",
        "scenario": sc.name,
        "seed": run.seed,
        "n_transitions": run.n_transitions,
        "n_episodes": sc.n_episodes,
        "diagnostics": {k: _json_value(v) for k, v in run.diagnostics.items()},
        "results": rows,
    }


def apply_references(results: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Flat per-seed rows from job results: every ``run`` row normalised by the matching
    ``reference`` (:func:`~centroid_gym.evaluation.normalized_regret`), in job order."""
    refs = {(r["scenario"], r["target_gamma"]): r for r in results if r["kind"] == "reference"}
    rows = []
    for res in results:
        if res["kind"] != "run":
            continue
        for row in res["results"]:
            ref = refs.get((res["scenario"], row["target_gamma"]))
            out = {k: v for k, v in row.items() if k != "policy"} | {"scenario": res["scenario"]}
            out["n_episodes"] = res["n_episodes"]
            if ref is not None:
                est = normalized_regret(
                    row["prior_value"], row["prior_uniform"], ref["optimal_value"], ref["optimal_stderr"]
                )
                out["expected_suboptimality"], out["expected_stderr"] = est.mean, est.stderr
            rows.append(out)
    return rows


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
    ("expected_suboptimality", "E regret (paper prior)"),
    ("hypercube_suboptimality", "E subopt. (hypercube)"),
    ("occupancy_l1", "L1 to d_E"),
    ("violation", "violation"),
    ("seconds", "time (s)"),
)


def _rows_of(runs: Sequence[ScenarioRun | Mapping[str, Any]]) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for run in runs:
        if isinstance(run, ScenarioRun):
            for r in run.results:
                row = {k: getattr(r, k) for k in _RESULT_FIELDS}
                rows.append(row | {"scenario": run.scenario.name, "n_episodes": run.scenario.n_episodes})
        else:
            rows.append(dict(run))
    return rows


def summarize(runs: Sequence[ScenarioRun | Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Mean and standard error over seeds (``std / sqrt(seeds)``, ``_se``) of every
    metric, one row per (scenario, target discount, method), in the order the runs list
    them. ``runs``: :class:`ScenarioRun` objects or the flat rows of
    :func:`apply_references`. The prior criterion also gets ``expected_suboptimality_draws``,
    the mean over seeds of its standard error from the normalisation's draws."""
    groups: dict[tuple[str, float, str], list[dict[str, Any]]] = {}
    for row in _rows_of(runs):
        groups.setdefault((row["scenario"], row["target_gamma"], row["method"]), []).append(row)
    out = []
    for (name, g, method), items in groups.items():
        row: dict[str, Any] = {
            "scenario": name,
            "gamma'": g,
            "method": method,
            "seeds": len(items),
            "n_episodes": items[0].get("n_episodes"),
        }
        for key, _ in _METRICS:
            vals = np.array([r[key] for r in items], dtype=np.float64)  # None (not measured) -> NaN
            finite = vals[np.isfinite(vals)]
            row[key] = float(finite.mean()) if finite.size else float("nan")
            row[key + "_se"] = float(finite.std(ddof=1) / np.sqrt(finite.size)) if finite.size > 1 else 0.0
        errs = np.array([r.get("expected_stderr") for r in items], dtype=np.float64)
        row["expected_suboptimality_draws"] = float(errs.mean()) if np.isfinite(errs).all() else float("nan")
        out.append(row)
    return out


def _fmt(mean: float, se: float, digits: int) -> str:
    if not np.isfinite(mean):
        return "n/a"
    shown = f"{se:.{digits}f}"
    # A mean that rounds to zero prints as 0, not -0.
    value = f"{mean:.{digits}f}".replace("-0." + "0" * digits, "0." + "0" * digits)
    return value + (f" ± {shown}" if float(shown) > 0 else "")


def markdown_table(
    rows: Sequence[Mapping[str, Any]], *, times: bool = True, metrics: Sequence[str] | None = None
) -> str:
    """The rows of :func:`summarize` as a markdown table: mean ± standard error over
    seeds; the prior criterion also shows (in brackets) its standard error from the
    normalisation's draws, shared by every method of the row group; the last columns are
    the number of seeds and of demonstrations ``N``.

    Args:
        rows: the rows of :func:`summarize`.
        times: include the wall-time column (the one figure that differs between two runs
            of the same jobs).
        metrics: the metric keys to show (default: every measured one).
    """
    # A metric no row measured (e.g. the hypercube column without PolicyWalk) is left out.
    chosen = [(k, h) for k, h in _METRICS if metrics is None or k in metrics]
    chosen = [(k, h) for k, h in chosen if times or k != "seconds"]
    metrics = [(k, h) for k, h in chosen if any(np.isfinite(r[k]) for r in rows)]
    head = ["scenario", "gamma'", "method", *(h for _, h in metrics), "seeds", "N"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [str(r["scenario"]), format(r["gamma'"], "g"), str(r["method"])]
        for key, _ in metrics:
            cell = _fmt(r[key], r[key + "_se"], 4 if key == "seconds" else 3)
            draws = r.get("expected_suboptimality_draws", float("nan"))
            if key == "expected_suboptimality" and np.isfinite(r[key]) and np.isfinite(draws):
                cell += f" [{draws:.3f}]"
            cells.append(cell)
        n = r.get("n_episodes")
        cells += [str(r["seeds"]), "?" if n is None else str(n)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _goal_cells(reward: np.ndarray) -> np.ndarray | None:
    """``(S,)`` bool: the cells of the largest positive reward when the reward is a function
    of the state alone (the grids); ``None`` otherwise (a reward paid on entering a cell,
    as in FrozenLake, sits on its neighbours, which are not the goal)."""
    r = np.asarray(reward)
    if not np.all(r == r[:, :1]) or r.max() <= 0:
        return None
    return r[:, 0] == r.max()


def plot_run(
    run: ScenarioRun,
    path: Any,
    *,
    methods: Sequence[str] = ("mimic", "centroid"),
) -> Any:
    """The paper-style policy panels of one run: the expert in ``M`` (on its support,
    shaded by its occupancy), then for each target discount the chosen methods in
    ``M'`` shaded by their occupancy there. ``"centroid"`` stands for the centroid of
    the scenario's own model. A method that breaks the budget says so in its title.
    Returns the figure (written to ``path``)."""
    sc = run.scenario
    if sc.grid is None:
        raise ValueError(f"scenario {sc.name!r} has no grid layout to draw (its states are not cells)")
    expert = expert_panel_inputs(run)
    goal = _goal_cells(run.source.reward)
    panels = [PolicyPanel(run.expert, f"expert in M (gamma={sc.gamma:g})", goal=goal, **expert)]
    wanted = [f"centroid-{sc.model}" if m == "centroid" else m for m in methods]
    for g, target in run.targets.items():
        forbidden = target.cost.max(axis=1) > 0 if sc.budget is not None else None
        for m in wanted:
            hits = [r for r in run.results if r.method == m and r.target_gamma == g]
            if not hits:
                raise ValueError(f"method {m!r} was not run for gamma'={g:g}; run it first")
            pi = hits[0].policy
            title = f"{m} in M' (gamma'={g:g})"
            if hits[0].violation > 1e-9:
                title += f"\nBREAKS the constraint (cost {hits[0].violation:.2f} > 0)"
            panels.append(
                PolicyPanel(
                    pi,
                    title,
                    occupancy=occupancy(target.mdp, pi),
                    start=np.asarray(target.mdp.initial),
                    forbidden=forbidden,
                    goal=_goal_cells(target.reward),
                )
            )
    # The arrows are actions, drawn as the move they make in M: a target that changes the
    # dynamics (reversed arrows, slips) moves the agent elsewhere, which the shading shows.
    caption = (
        "Arrows: the action chosen in each cell, drawn as the move it makes in M; where M' changes "
        "the dynamics the agent may move elsewhere (the shading shows where it goes)."
    )
    caption = textwrap.fill(caption, width=max(60, 40 * len(panels)))  # within the figure's width
    return plot_policy_panels(panels, shape=sc.grid, directions=sc.directions, path=path, caption=caption)


def run_from_job(result: Mapping[str, Any]) -> ScenarioRun:
    """A :class:`ScenarioRun` rebuilt from a ``run`` job result that kept its policies
    (the models are recomputed from the scenario; for :func:`plot_run`)."""
    sc = get_scenario(result["scenario"])
    source, pi_E = _source_model(sc)
    targets = {g: _target_model(sc, g) for g in sc.target_gammas}
    rows = []
    for row in result["results"]:
        if "policy" not in row:
            raise ValueError("run_from_job needs a job result made with policies=True")
        fields = {k: row[k] for k in _RESULT_FIELDS}
        rows.append(MethodResult(**fields, policy=np.asarray(row["policy"], dtype=np.float64)))
    return ScenarioRun(
        scenario=sc,
        seed=int(result["seed"]),
        source=source,
        expert=pi_E,
        targets=MappingProxyType(targets),
        results=tuple(rows),
        n_transitions=int(result["n_transitions"]),
        diagnostics=MappingProxyType(dict(result["diagnostics"])),
    )
