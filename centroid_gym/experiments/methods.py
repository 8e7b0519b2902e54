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
from typing import TYPE_CHECKING, Any

import numpy as np

from centroid_gym._checks import describe

if TYPE_CHECKING:  # the registry imports no solver: each method imports its own when run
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
    """The most L-BFGS iterations of MaxEnt IRL."""
    policy_walk_samples: int = 25
    """Draws per PolicyWalk chain when the chains run in this process (``posteriors`` not
    given): 4 chains, one draw per ``S A`` proposals after ``5 S A`` of burn-in."""
    hmc_budget: Mapping[str, int] | None = None
    """HMC's budget when its chains run in this process (``posteriors`` not given):
    ``warmup``, ``n_draws`` and ``max_draws`` per chain (4 chains); ``None``:
    :data:`~centroid_gym.experiments.baseline_jobs.HMC_INLINE_BUDGET`."""
    check_convergence: bool = False
    """Kept for compatibility: every iterative method now reports its diagnostics."""
    maxent_alpha: Mapping[str, float] = field(default_factory=dict)
    """MaxEnt's prior strength per reward features (``"state_action"``, ``"state"``),
    chosen by held-out likelihood beforehand; missing: ``DEFAULT_ALPHA``."""
    posteriors: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Per method name: a posterior computed beforehand (the chains run as jobs:
    :func:`~centroid_gym.experiments.baseline_jobs.run_hmc_chains` for ``"birl-hmc"``,
    :func:`~centroid_gym.experiments.baseline_jobs.run_policy_walk_chains` for
    ``"policy-walk"``)."""
    fitted: dict[str, Any] = field(default_factory=dict)
    """Per method name: what its ``fit`` made (set by :meth:`fit`)."""
    fit_seconds: dict[str, float] = field(default_factory=dict)
    """Per method name: the wall time of its ``fit``."""
    diagnostics: dict[str, float] = field(default_factory=dict)
    """Convergence measures reported by the methods (keys: their :class:`Diagnostic`)."""

    def fit(self, method: Method) -> Any:
        """Run ``method.fit`` once for this seed (timed, plus the ``seconds`` a
        :class:`FittedReward` says were spent on it beforehand) and keep its result."""
        if method.fit is not None and method.name not in self.fitted:
            t0 = time.perf_counter()
            self.fitted[method.name] = fitted = method.fit(self)
            before = float(getattr(fitted, "seconds", 0.0))
            self.fit_seconds[method.name] = time.perf_counter() - t0 + before
        return self.fitted.get(method.name)


#: ``plan(context, target_mdp, cost, budget) -> (S, A) policy`` on ``M'``.
PlanFn = Callable[[RunContext, "TabularMDP", Any, Any], np.ndarray]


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
    converged: Callable[[Mapping[str, float]], bool] | None = None
    """Whether one seed's diagnostics pass the method's convergence criterion (``None``:
    a method with nothing to converge). Rows that fail are reported "not converged" and
    left out of the ranking."""
    criterion: str = ""
    """The convergence criterion, in words (for the reports)."""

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
    """A reward learned once per seed."""

    reward: np.ndarray
    """``(S, A)`` the reward."""
    half: np.ndarray | None = None
    """``(S, A)`` the same learned with half the budget, when a method checks that way."""
    seconds: float = 0.0
    """Wall time spent on it before the run (chains run as jobs), counted in the fit's time."""


# -- the methods ---------------------------------------------------------------------------
def _plan(target: TabularMDP, reward: np.ndarray, cost: Any, budget: Any) -> np.ndarray:
    from centroid_gym.planner import plan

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


def _maxent_fit_for(name: str, features: str) -> Callable[[RunContext], FittedReward]:
    prefix = name.replace("-", "_")

    def fit(ctx: RunContext) -> FittedReward:
        """MaxEnt IRL's MAP reward, once per seed, with the scenario's chosen alpha."""
        from centroid_gym.baselines.maxent import DEFAULT_ALPHA, maxent_irl
        from centroid_gym.experiments.baseline_jobs import MAXENT_GTOL
        from centroid_gym.planning import ConvergenceWarning

        alpha = float(ctx.maxent_alpha.get(features, DEFAULT_ALPHA))
        with warnings.catch_warnings():
            # Stopping short of the tolerance is reported by the diagnostics, not by a warning.
            warnings.simplefilter("ignore", ConvergenceWarning)
            res = maxent_irl(ctx.source.mdp, ctx.demos, features=features, alpha=alpha, gtol=MAXENT_GTOL,
                             max_iter=ctx.maxent_iter, progress=False)
        ctx.diagnostics[f"{prefix}_grad_norm"] = res.grad_norm
        ctx.diagnostics[f"{prefix}_alpha"] = alpha
        ctx.diagnostics[f"{prefix}_iterations"] = float(res.n_iter)
        ctx.diagnostics[f"{prefix}_gap"] = res.occupancy_gap
        return FittedReward(res.reward, None)

    return fit


def _maxent_converged(prefix: str) -> Callable[[Mapping[str, float]], bool]:
    def ok(d: Mapping[str, float]) -> bool:
        from centroid_gym.experiments.baseline_jobs import MAXENT_GTOL

        g = d.get(f"{prefix}_grad_norm")
        return g is not None and np.isfinite(g) and g <= MAXENT_GTOL

    return ok


def _maxent_plan_for(name: str) -> PlanFn:
    def run(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
        return _plan(target, ctx.fitted[name].reward, cost, budget)

    return run


def _policy_walk_fit(ctx: RunContext) -> FittedReward:
    """PolicyWalk's posterior-mean reward under the hypercube prior, once per seed (it does
    not depend on the target): from the chains run beforehand as jobs (``posteriors``),
    else 4 chains here, one draw per ``S A`` proposals after ``5 S A`` of burn-in."""
    pre = ctx.posteriors.get("policy-walk")
    if pre is None:
        from centroid_gym.baselines.policy_walk import policy_walk_chains
        from centroid_gym.experiments.baseline_jobs import (
            POLICY_WALK_CHAINS,
            POLICY_WALK_ESS_MIN,
            POLICY_WALK_RHAT_MAX,
            policy_walk_temperature,
        )

        mdp = ctx.source.mdp
        n = max(4, ctx.policy_walk_samples)
        res = policy_walk_chains(
            mdp, ctx.demos, n_chains=POLICY_WALK_CHAINS, seed=ctx.seed, n_draws=n, max_draws=n,
            burn_in=5 * mdp.n_states * mdp.n_actions, temperature=policy_walk_temperature(ctx.scenario),
            rhat_max=POLICY_WALK_RHAT_MAX, ess_min=POLICY_WALK_ESS_MIN,
        )
        pre = {"reward": res.reward, "max_rhat": res.max_rhat, "min_ess": res.min_ess,
               "acceptance_rate": res.acceptance_rate, "n_draws": res.n_draws}
    _record_chains(ctx, pre, "PolicyWalk", "policy_walk")
    return FittedReward(np.asarray(pre["reward"], dtype=np.float64), None)


def _record_chains(ctx: RunContext, pre: Mapping[str, Any], label: str, prefix: str) -> None:
    """A posterior summary's diagnostics into ``ctx`` as ``{prefix}_max_rhat`` (infinite
    when JSON gave None), ``_min_ess``, ``_acceptance``, ``_draws`` (and ``_divergent``
    when the summary has it); a failed chain is an error."""
    if "error" in pre:
        raise RuntimeError(f"{label}'s chains failed: {pre['error']}")
    rhat = pre["max_rhat"]
    ctx.diagnostics[f"{prefix}_max_rhat"] = float("inf") if rhat is None else float(rhat)
    ctx.diagnostics[f"{prefix}_min_ess"] = float(pre["min_ess"])
    ctx.diagnostics[f"{prefix}_acceptance"] = float(pre["acceptance_rate"])
    ctx.diagnostics[f"{prefix}_draws"] = float(pre["n_draws"])
    if "n_divergent" in pre:
        ctx.diagnostics[f"{prefix}_divergent"] = float(pre["n_divergent"])


def _policy_walk_converged(d: Mapping[str, float]) -> bool:
    from centroid_gym.experiments.baseline_jobs import POLICY_WALK_ESS_MIN, POLICY_WALK_RHAT_MAX

    rhat, ess = d.get("policy_walk_max_rhat"), d.get("policy_walk_min_ess")
    if rhat is None or ess is None:
        return False
    return rhat <= POLICY_WALK_RHAT_MAX and ess >= POLICY_WALK_ESS_MIN


def _birl_hmc_fit(ctx: RunContext) -> FittedReward:
    """Bayesian IRL's posterior-mean reward under the hypercube prior by HMC, once per seed
    (it does not depend on the target): from the chains run beforehand as jobs
    (``posteriors["birl-hmc"]``, :func:`~centroid_gym.experiments.baseline_jobs.run_hmc_chains`),
    else :func:`~centroid_gym.baselines.birl_hmc` here at ``ctx.hmc_budget``."""
    pre = ctx.posteriors.get("birl-hmc")
    if pre is None:
        from centroid_gym.baselines.birl_hmc import birl_hmc
        from centroid_gym.experiments.baseline_jobs import (
            HMC_CHAINS,
            HMC_ESS_MIN,
            HMC_INLINE_BUDGET,
            HMC_RHAT_MAX,
            birl_temperature,
        )

        b = dict(HMC_INLINE_BUDGET if ctx.hmc_budget is None else ctx.hmc_budget)
        res = birl_hmc(
            ctx.source.mdp, ctx.demos, n_chains=HMC_CHAINS, seed=ctx.seed, n_draws=int(b["n_draws"]),
            max_draws=int(b["max_draws"]), warmup=int(b["warmup"]),
            temperature=birl_temperature(ctx.scenario), rhat_max=HMC_RHAT_MAX, ess_min=HMC_ESS_MIN,
        )
        pre = {"reward": res.reward, "max_rhat": res.max_rhat, "min_ess": res.min_ess,
               "acceptance_rate": res.acceptance_rate, "n_draws": res.n_draws, "n_divergent": res.n_divergent}
    _record_chains(ctx, pre, "HMC", "birl_hmc")
    return FittedReward(np.asarray(pre["reward"], dtype=np.float64), None, float(pre.get("seconds", 0.0)))


def _birl_hmc_converged(d: Mapping[str, float]) -> bool:
    from centroid_gym.experiments.baseline_jobs import HMC_ESS_MIN, HMC_RHAT_MAX

    rhat, ess = d.get("birl_hmc_max_rhat"), d.get("birl_hmc_min_ess")
    if rhat is None or ess is None:
        return False
    return bool(rhat <= HMC_RHAT_MAX and ess >= HMC_ESS_MIN)


def _birl_hmc(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    return _plan(target, ctx.fitted["birl-hmc"].reward, cost, budget)


def _policy_walk(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    return _plan(target, ctx.fitted["policy-walk"].reward, cost, budget)


def _oracle(ctx: RunContext, target: TabularMDP, cost: Any, budget: Any) -> np.ndarray:
    return _plan(target, ctx.target_reward, cost, budget)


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
    *(
        Method(
            name,
            f"MaxEnt IRL (Ziebart), discounted, {what} rewards: the MAP under a Gaussian prior whose "
            "strength is chosen by held-out likelihood, by L-BFGS, planned in M'",
            _DEMOS_M,
            _maxent_plan_for(name),
            fit=_maxent_fit_for(name, features),
            diagnostics=(
                Diagnostic(f"{prefix}_grad_norm", "sup-norm of the objective's gradient at the end"),
                Diagnostic(f"{prefix}_alpha", "the prior strength alpha (chosen by held-out likelihood)"),
                Diagnostic(f"{prefix}_iterations", "L-BFGS iterations"),
                Diagnostic(f"{prefix}_gap", "final occupancy gap ||d_E - d_pi||_1 in M (not 0 at a MAP)"),
            ),
            converged=_maxent_converged(prefix),
            criterion="gradient sup-norm <= 1e-8 (L-BFGS on the penalised likelihood)",
        )
        for name, features, what, prefix in (
            ("maxent", "state_action", "state-action", "maxent"),
            ("maxent-state", "state", "state-only", "maxent_state"),
        )
    ),
    Method(
        "policy-walk",
        "PolicyWalk: Bayesian IRL's posterior mean under the uniform hypercube prior (4 chains), "
        "planned in M'",
        _DEMOS_M,
        _policy_walk,
        fit=_policy_walk_fit,
        diagnostics=(
            Diagnostic("policy_walk_max_rhat", "largest split rank-normalised R-hat over the coordinates "
                       "of non-terminal states (ArviZ)"),
            Diagnostic("policy_walk_min_ess", "smallest bulk effective sample size over them (ArviZ)",
                       worst="min"),
            Diagnostic("policy_walk_acceptance", "mean acceptance rate of the chains after burn-in"),
            Diagnostic("policy_walk_draws", "draws per chain"),
        ),
        converged=_policy_walk_converged,
        criterion="R-hat <= 1.01 and bulk ESS >= 400 on every coordinate of a non-terminal state",
    ),
    Method(
        "birl-hmc",
        "Bayesian IRL (HMC): the posterior mean under the uniform hypercube prior (PolicyWalk's "
        "posterior), sampled by Hamiltonian Monte Carlo (4 chains), planned in M'",
        _DEMOS_M,
        _birl_hmc,
        fit=_birl_hmc_fit,
        diagnostics=(
            Diagnostic("birl_hmc_max_rhat", "largest split rank-normalised R-hat over the coordinates "
                       "of non-terminal states (ArviZ)"),
            Diagnostic("birl_hmc_min_ess", "smallest bulk effective sample size over them (ArviZ)",
                       worst="min"),
            Diagnostic("birl_hmc_acceptance", "mean acceptance probability of the chains after warm-up"),
            Diagnostic("birl_hmc_draws", "draws per chain after warm-up"),
            Diagnostic("birl_hmc_divergent", "divergent trajectories after warm-up, all chains"),
        ),
        converged=_birl_hmc_converged,
        criterion="R-hat <= 1.01 and bulk ESS >= 400 on every coordinate of a non-terminal state",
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
