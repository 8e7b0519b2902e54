"""The registry of methods: every way of turning a scenario's data into a policy on ``M'``.

Each entry of :data:`METHODS` is a :class:`Method`: its name (the row label of every
table), what it uses besides the target MDP, how it is run (an optional ``fit`` once per
seed, then ``plan`` once per target discount) and the convergence diagnostics it reports.
This is the one place a new baseline is added::

    def _my_plan(ctx: RunContext, target: TabularMDP, cost, budget) -> np.ndarray:
        reward = my_irl(ctx.source.mdp, ctx.demos)          # (S, A)
        return plan(target, reward, cost=cost, budget=budget)

    Method("my-irl", "My IRL method, planned in M'", needs=("demonstrations", "source model"),
           plan=_my_plan)                                    # appended to _REGISTRY below

:func:`~centroid_gym.experiments.run.run_scenario` (and so the benchmark, the command line
and the demo) then runs and scores it like every other method.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from centroid_gym._checks import describe
from centroid_gym.experiments.scenarios import Scenario
from centroid_gym.mdp import TabularMDP, TabularModel

__all__ = ["METHODS", "NEEDS", "Diagnostic", "FittedReward", "Method", "RunContext", "get_method"]

#: What a method may use besides the target MDP: the recorded demonstrations, the
#: source MDP ``M`` (dynamics and discount), the expert's exact policy, or the true reward
#: of ``M'`` (the oracle only).
NEEDS = ("demonstrations", "source model", "expert", "true reward")


@dataclass
class RunContext:
    """What a method is given for one seed of one scenario (shared by its targets)."""

    scenario: Scenario
    """The scenario being run."""
    seed: int
    """Seed of the run; a method's random draws are seeded from it."""
    source: TabularModel
    """Model of ``M`` with its true reward (a method uses only what its ``needs`` say)."""
    expert: np.ndarray
    """``(S, A)`` the expert's policy in ``M`` (``needs`` "expert" only)."""
    demos: Any
    """The recorded :class:`~centroid_gym.Demonstrations`."""
    target_reward: np.ndarray
    """``(S, A)`` the true reward of the current ``M'`` ("true reward": the oracle only)."""
    maxent_iter: int = 200
    """Gradient steps of MaxEnt IRL."""
    policy_walk_samples: int = 4000
    """Recorded samples of PolicyWalk's chain (after a burn-in of half as many)."""
    check_convergence: bool = False
    """Also run the optional convergence checks (PolicyWalk's half-length chain)."""
    fitted: dict[str, Any] = field(default_factory=dict)
    """Per method name: what its ``fit`` made (set by :meth:`fit`)."""
    fit_seconds: dict[str, float] = field(default_factory=dict)
    """Per method name: the wall time of its ``fit``."""
    diagnostics: dict[str, float] = field(default_factory=dict)
    """Convergence measures reported by the methods (keys: their :class:`Diagnostic`)."""

    def fit(self, method: Method) -> Any:
        """Run ``method.fit`` once for this seed (timed) and keep its result."""
        if method.fit is not None and method.name not in self.fitted:
            t0 = time.perf_counter()
            self.fitted[method.name] = method.fit(self)
            self.fit_seconds[method.name] = time.perf_counter() - t0
        return self.fitted.get(method.name)


#: ``plan(context, target_mdp, cost, budget) -> (S, A) policy`` on ``M'``.
PlanFn = Callable[[RunContext, TabularMDP, Any, Any], np.ndarray]


@dataclass(frozen=True)
class Diagnostic:
    """One convergence measure a method reports in :attr:`ScenarioRun.diagnostics`."""

    key: str
    """Its key in the diagnostics."""
    description: str
    """What it measures, in one sentence."""
    worst: str = "max"
    """How seeds combine into the worst case: ``"max"`` (a change, a gap) or ``"min"`` (an
    effective sample size)."""


@dataclass(frozen=True)
class Method:
    """One method of the registry: how it is run on a scenario and what it reports."""

    name: str
    """Registry key and row label (``centroid-opt``, ``mimic``, ...)."""
    summary: str
    """What the method is, in one line."""
    needs: tuple[str, ...]
    """What it uses besides the target MDP, from :data:`NEEDS`."""
    plan: PlanFn
    """``(context, target_mdp, cost, budget) -> (S, A)`` its policy on ``M'`` (cost and budget
    ``None`` without a constraint)."""
    fit: Callable[[RunContext], Any] | None = None
    """Work done once per seed whatever the target (a reward learned in ``M``), kept in
    ``context.fitted[name]``; its wall time is added to every row of the method."""
    diagnostics: tuple[Diagnostic, ...] = ()
    """The convergence measures it reports (iterative methods)."""

    def __post_init__(self) -> None:
        unknown = [n for n in self.needs if n not in NEEDS]
        if unknown:
            raise ValueError(f"needs must be names from {', '.join(NEEDS)}, got {unknown[0]!r}")

    def __call__(self, ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
        """Fit (once per seed) and plan: the method's ``(S, A)`` policy on ``target``."""
        ctx.fit(self)
        return self.plan(ctx, target, cost, budget)


@dataclass(frozen=True)
class FittedReward:
    """A reward learned once per seed, and the same learned with half the budget."""

    reward: np.ndarray
    """``(S, A)`` the reward after the whole budget."""
    half: np.ndarray | None
    """``(S, A)`` after half of it (the convergence check), ``None`` when not run."""


# -- the methods ---------------------------------------------------------------------------
def _plan(target: TabularMDP, reward: np.ndarray, cost: Any, budget: Any) -> np.ndarray:
    from centroid_gym.planning import plan

    return plan(target, reward, cost=cost, budget=budget)


def _centroid_method(model: str) -> PlanFn:
    def run(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
        from centroid_gym.centroids import estimate_centroid

        centroid = estimate_centroid(ctx.demos, model=model)
        return _plan(target, centroid.reward, cost, budget)

    return run


def _exact_centroid(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    # The closed form for the known expert: for OPT, and for MCE/BIRL on a full support, a
    # positive multiple of the prior's mean reward, so it is the best policy for the prior
    # criterion (a check of the whole chain).
    from centroid_gym.centroids import exact_centroid

    centroid = exact_centroid(ctx.source.mdp, ctx.expert, model=ctx.scenario.model)
    return _plan(target, centroid.reward, cost, budget)


def _mimic(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    from centroid_gym.baselines.mimic import mimic

    return mimic(target, ctx.demos, gamma=ctx.scenario.gamma, cost=cost, budget=budget).policy


def _bc(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    from centroid_gym.baselines.bc import bc_transfer

    return bc_transfer(target, ctx.demos).policy


def _best_case(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    from centroid_gym.baselines.best_case import best_case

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


def _maxent_fit(ctx: RunContext) -> FittedReward:
    """MaxEnt IRL's reward, once per seed. The budget is split in two halves, the second
    warm-started at the first's reward (the same as one run: the soft solver converges to
    1e-10 at each step), so the change of the reward over the last half of the steps is
    measured for free: the convergence check of the table."""
    from centroid_gym.baselines.maxent import maxent_irl
    from centroid_gym.planning import ConvergenceWarning

    half = max(1, ctx.maxent_iter // 2)
    with warnings.catch_warnings():
        # Not reaching the occupancy tolerance is reported by the diagnostics, not by a warning.
        warnings.simplefilter("ignore", ConvergenceWarning)
        first = maxent_irl(ctx.source.mdp, ctx.demos, n_iter=half)
        second = maxent_irl(ctx.source.mdp, ctx.demos, n_iter=ctx.maxent_iter - half, init=first.reward)
    scale = max(1e-12, float(np.abs(second.reward).max()))
    ctx.diagnostics["maxent_change"] = float(np.abs(second.reward - first.reward).max()) / scale
    ctx.diagnostics["maxent_gap"] = second.occupancy_gap
    ctx.diagnostics["maxent_steps"] = float(first.n_iter + second.n_iter)
    return FittedReward(second.reward, first.reward)


def _decision_change(
    ctx: RunContext, key: str, target: TabularMDP, policy: np.ndarray, half: Any, cost: Any, budget: Any
) -> None:
    """Record the total-variation distance between the occupancies in ``M'`` of the plan on
    the final reward and the plan on the half-budget one (worst over targets): 0 when the
    last half of the budget did not change what the method does in ``M'``."""
    from centroid_gym.planning import occupancy

    other = _plan(target, half, cost, budget)
    tv = 0.5 * float(np.abs(occupancy(target, policy) - occupancy(target, other)).sum())
    ctx.diagnostics[key] = max(ctx.diagnostics.get(key, 0.0), tv)


def _maxent(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    fitted = ctx.fitted["maxent"]
    pi = _plan(target, fitted.reward, cost, budget)
    _decision_change(ctx, "maxent_policy_change", target, pi, fitted.half, cost, budget)
    return pi


def _policy_walk_fit(ctx: RunContext) -> FittedReward:
    """PolicyWalk's posterior-mean reward under the hypercube prior, once per seed (it does
    not depend on the target). A second chain of half the length (same budget of burn-in,
    its own seed) gives the convergence check: the largest change of the posterior mean
    between the two, on the prior's scale (the box [-1, 1] has width 2)."""
    from centroid_gym.baselines.policy_walk import policy_walk

    sc = ctx.scenario
    # A deterministic (OPT) expert is modelled by a sharp Boltzmann likelihood.
    beta = sc.temperature if sc.model != "opt" else 0.1
    n = ctx.policy_walk_samples
    res = policy_walk(
        ctx.source.mdp,
        ctx.demos,
        n_samples=n,
        burn_in=n // 2,
        temperature=beta,
        rng=np.random.default_rng([ctx.seed, 2]),
    )
    half = None
    if ctx.check_convergence:
        half = policy_walk(
            ctx.source.mdp,
            ctx.demos,
            n_samples=max(1, n // 2),
            burn_in=n // 2,
            temperature=beta,
            rng=np.random.default_rng([ctx.seed, 3]),
        ).reward
        ctx.diagnostics["policy_walk_change"] = float(np.abs(half - res.reward).max())
    ctx.diagnostics["policy_walk_ess_median"] = float(np.median(res.ess))
    ctx.diagnostics["policy_walk_acceptance"] = res.acceptance_rate
    return FittedReward(res.reward, half)


def _policy_walk(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    fitted = ctx.fitted["policy-walk"]
    pi = _plan(target, fitted.reward, cost, budget)
    if fitted.half is not None:
        _decision_change(ctx, "policy_walk_policy_change", target, pi, fitted.half, cost, budget)
    return pi


def _oracle(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    return _plan(target, ctx.target_reward, cost, budget)


_DECISION = (
    "total-variation distance between the occupancies in M' of the plans on the half-budget and "
    "the full-budget reward (worst over targets)"
)
_DEMOS = ("demonstrations",)
_DEMOS_M = ("demonstrations", "source model")

_REGISTRY = (
    *(
        Method(f"centroid-{m}", f"the {m.upper()} centroid estimated from the demonstrations, planned in M'",
               _DEMOS, _centroid_method(m))
        for m in ("opt", "mce", "birl")
    ),
    Method("centroid-exact", "the closed-form centroid of the known expert (the scenario's model)",
           ("source model", "expert"), _exact_centroid),
    Method("mimic", "MIMIC: the policy whose occupancy in M' is closest in L1 to the demonstrations'",
           _DEMOS, _mimic),
    Method("bc", "BC transfer: the demonstrated actions on the support, uniform elsewhere", _DEMOS, _bc),
    Method("best-case", "one random reward of the feasible set, planned in M'", _DEMOS_M, _best_case),
    Method(
        "maxent",
        "MaxEnt IRL (Ziebart), discounted, state-action rewards, planned in M'",
        _DEMOS_M,
        _maxent,
        fit=_maxent_fit,
        diagnostics=(
            Diagnostic("maxent_change", "largest change of the reward over the last half of the steps, "
                       "relative to its largest entry"),
            Diagnostic("maxent_gap", "final occupancy gap ||d_E - d_pi||_1 in M (0 at the optimum)"),
            Diagnostic("maxent_steps", "gradient steps taken"),
            Diagnostic("maxent_policy_change", _DECISION),
        ),
    ),
    Method(
        "policy-walk",
        "PolicyWalk: Bayesian IRL's posterior mean under the uniform hypercube prior, planned in M'",
        _DEMOS_M,
        _policy_walk,
        fit=_policy_walk_fit,
        diagnostics=(
            Diagnostic("policy_walk_change", "largest change of the posterior mean between a chain of "
                       "half the samples and the full one (the prior box has width 2)"),
            Diagnostic("policy_walk_ess_median", "median effective sample size of the chain", worst="min"),
            Diagnostic("policy_walk_acceptance", "acceptance rate of the chain"),
            Diagnostic("policy_walk_policy_change", _DECISION),
        ),
    ),
    Method("oracle", "plans with the true reward of M' (the reference: 0 suboptimality)",
           ("true reward",), _oracle),
)

#: Method name -> :class:`Method`, in the order of the tables (read-only). A method is
#: callable as ``METHODS[name](context, target_mdp, cost, budget) -> policy``.
METHODS: Mapping[str, Method] = MappingProxyType({m.name: m for m in _REGISTRY})


def get_method(name: str) -> Method:
    """The registered method called ``name``; the error lists the known names."""
    if not isinstance(name, str) or name not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {describe(name)}")
    return METHODS[name]
