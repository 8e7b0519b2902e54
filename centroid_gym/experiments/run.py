"""Running the experiments: one seed of a scenario, or one JSON job of a sweep.

:func:`run_scenario` runs one seed of one scenario end to end: make the expert from the
true reward, record its demonstrations, run every method of the registry
(:mod:`centroid_gym.experiments.methods`) on the target MDP, and score each with the
metrics of :mod:`centroid_gym.evaluation`, the prior criterion exactly up to the expected
optimal value of :func:`prior_reference`. :func:`run_job` wraps both as JSON-in, JSON-out
jobs for :func:`~centroid_gym.experiments.sweep.run_sweep` (or any parallel runner);
:func:`apply_references` turns their results into flat per-seed rows and
:func:`run_from_job` rebuilds a :class:`ScenarioRun` from one (for the figures).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from centroid_gym._checks import check_int, check_positive, describe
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
from centroid_gym.experiments.methods import METHODS, Method, RunContext
from centroid_gym.experiments.scenarios import (
    Scenario,
    expert_demonstrations,
    expert_support,
    get_scenario,
    make_env,
    source_model,
    target_model,
)
from centroid_gym.feasible import feasible_reward_mean, sample_feasible_rewards
from centroid_gym.mdp import TabularModel
from centroid_gym.planner import plan
from centroid_gym.planning import _METHODS, default_method, occupancy, support
from centroid_gym.recording import collect

__all__ = [
    "RESULT_FIELDS",
    "MethodResult",
    "PriorReference",
    "ScenarioRun",
    "apply_references",
    "expert_panel_inputs",
    "job_scenario",
    "prior_reference",
    "run_from_job",
    "run_job",
    "run_scenario",
    "scenario_methods",
]


# -- what a run returns ---------------------------------------------------------------------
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
    """Normalised suboptimality under the true reward in ``M'`` (0 oracle, 1 uniform). With
    an expert from a dataset there is no true reward: under the target environment's own
    reward (``nan`` if it pays none), which the reports show apart."""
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
    hypercube prior (HMC's estimate of it, ``birl-hmc``, so that method scores 0 by
    construction; PolicyWalk's when only ``policy-walk`` ran); ``nan`` when neither ran."""
    occupancy_l1: float
    """``||d_{M', pi} - d_{M, pi_E}||_1`` (MIMIC's criterion)."""
    violation: float
    """``max(0, V^pi(mu0'; c) - budget)``; 0 without a constraint."""
    seconds: float
    """Wall time of the method (estimation and planning), excluding the scoring."""
    policy: np.ndarray = field(repr=False, compare=False)
    """``(S, A)`` the method's policy on ``M'``."""
    converged: bool | None = None
    """Whether the method's convergence criterion passed on this seed (``None``: a method
    with nothing to converge)."""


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


def _prior_mean(scenario: Scenario, source: TabularModel, pi_E: np.ndarray) -> np.ndarray:
    return feasible_reward_mean(source.mdp, pi_E, model=scenario.model, temperature=scenario.temperature,
                                support_mask=expert_support(scenario, source.mdp))


def scenario_methods(scenario: Scenario, methods: Sequence[str | Method] | None = None) -> list[Method]:
    """The methods a run of ``scenario`` runs: ``methods`` (names or
    :class:`~centroid_gym.experiments.methods.Method` objects), else the scenario's own
    ``methods``, else every registered method that applies. An expert from a dataset has no
    known policy: a method that needs the "expert" is left out, and refused when named.

    Raises:
        TypeError, ValueError: naming an unknown or inapplicable method.
    """
    if isinstance(methods, str):
        raise TypeError(f"methods must be a sequence of names from {', '.join(METHODS)}, got {methods!r}")
    dataset = scenario.expert_dataset is not None
    given = methods if methods is not None else scenario.methods
    if given is None:
        return [m for m in METHODS.values() if not (dataset and "expert" in m.needs)]
    chosen = list(given)
    for i, m in enumerate(chosen):
        if isinstance(m, str) and m in METHODS:
            chosen[i] = METHODS[m]
        elif not isinstance(m, Method):
            raise ValueError(f"methods must be names from {', '.join(METHODS)} or Method objects, got {m!r}")
        if dataset and "expert" in chosen[i].needs:
            raise ValueError(
                f"method {chosen[i].name!r} needs the expert's policy, which scenario {scenario.name!r} "
                "does not have: its expert is a dataset"
            )
    return chosen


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
    source, pi_E = source_model(scenario)
    target = target_model(scenario, target_gamma)
    cost = target.cost if scenario.budget is not None else None
    r_mean = _prior_mean(scenario, source, pi_E)
    uniform = policy_value(target.mdp, np.full_like(pi_E, 1.0 / pi_E.shape[1]), r_mean)
    # Control variate: the value J(pi_ref; r) of the plan on the mean, whose expectation is
    # exact; a potential shaping of the reward moves it and the optimal value alike, so the
    # same draws give a much smaller standard error (none at all without a dynamics shift).
    ref_policy = plan(target.mdp, r_mean, cost=cost, budget=scenario.budget)
    ref_value = policy_value(target.mdp, ref_policy, r_mean)
    d_ref = occupancy(target.mdp, ref_policy) / (1.0 - target_gamma)
    on = expert_support(scenario, source.mdp)
    rng = np.random.default_rng([seed, 0])
    bests: list[np.ndarray] = []
    refs: list[np.ndarray] = []
    done = 0
    while done < max_draws:
        m = min(500, max_draws - done) if done >= n_draws else min(500, n_draws - done)
        draws = sample_feasible_rewards(
            source.mdp, pi_E, model=scenario.model, n=m, rng=rng, temperature=scenario.temperature,
            support_mask=on,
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
    methods: Sequence[str | Method] | None = None,
    n_feasible: int = 200,
    references: Mapping[float, PriorReference] | None = None,
    maxent_iter: int = 200,
    policy_walk_samples: int = 25,
    hmc_budget: Mapping[str, int] | None = None,
    check_convergence: bool = False,
    maxent_alpha: Mapping[str, float] | None = None,
    posteriors: Mapping[str, Mapping[str, Any]] | None = None,
    progress: Callable[[str], None] | None = None,
) -> ScenarioRun:
    """One seed of ``scenario`` end to end.

    Makes the expert from the source's true reward (:func:`~centroid_gym.expert_policy`
    with the scenario's model and temperature), records ``N`` demonstrations of horizon
    ``H`` with ``seed`` (or, with an ``expert_dataset``, draws ``N`` of its episodes with
    ``seed`` and takes the dataset's empirical policy as the expert), then for each target
    discount runs each method on ``M'`` and scores it: normalised suboptimality under the
    target's true reward; the prior criterion (each policy's expected value under the
    paper's prior over the expert's feasible set, exact, normalised by the expected optimal
    value of :func:`prior_reference`); the L1 distance to the expert's occupancy; the
    constraint violation; the wall time.

    Args:
        scenario: what to run.
        seed: seed of the demonstrations and of every random draw (same seed, same result).
        methods: names from :data:`~centroid_gym.experiments.methods.METHODS`, or
            :class:`~centroid_gym.experiments.methods.Method` objects of your own (default:
            :func:`scenario_methods`, the scenario's own or all that apply).
        n_feasible: reward draws for the expected optimal value when ``references`` is not
            given (drawn with this ``seed``), ``>= 2``; ``0`` leaves the normalised prior
            criterion out (``nan``; the exact values are still reported).
        references: precomputed :class:`PriorReference` per target discount (shared by seeds).
        maxent_iter: the most L-BFGS iterations of MaxEnt IRL.
        policy_walk_samples: draws per PolicyWalk chain when its chains run here (4
            chains; see :class:`~centroid_gym.experiments.methods.RunContext`).
        hmc_budget: ``warmup``, ``n_draws`` and ``max_draws`` per HMC chain when its chains
            run here (default
            :data:`~centroid_gym.experiments.baseline_jobs.HMC_INLINE_BUDGET`).
        check_convergence: kept for compatibility (every iterative method reports its
            diagnostics).
        maxent_alpha: MaxEnt's prior strength per features (``"state_action"``,
            ``"state"``), e.g. chosen by
            :func:`~centroid_gym.experiments.baseline_jobs.choose_alphas`; default
            ``DEFAULT_ALPHA``.
        posteriors: per method name, a posterior computed beforehand (HMC's or PolicyWalk's
            chains run as jobs).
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
    if hmc_budget is not None and (
        not isinstance(hmc_budget, Mapping) or set(hmc_budget) != {"warmup", "n_draws", "max_draws"}
    ):
        raise ValueError(f"hmc_budget must be a mapping with the keys warmup, n_draws and max_draws, got "
                         f"{describe(hmc_budget)}")
    chosen = scenario_methods(scenario, methods)
    tick = progress or (lambda _label: None)

    tick("expert")
    source, pi_E = source_model(scenario)
    tick("demonstrations")
    if scenario.expert_dataset is None:
        env = make_env(scenario.source)
        demos = collect(env, pi_E, n_episodes=scenario.n_episodes, horizon=scenario.horizon, seed=seed)
        env.close()
    else:  # N episodes of the dataset, drawn with the seed
        data = expert_demonstrations(scenario)
        if scenario.n_episodes > len(data):
            raise ValueError(
                f"scenario {scenario.name!r}: n_episodes must be at most the {len(data)} episodes of its "
                f"expert dataset, got {scenario.n_episodes}"
            )
        demos = data.subsample(scenario.n_episodes, rng=np.random.default_rng([seed, 4]))
    tick("feasible rewards")
    r_mean = _prior_mean(scenario, source, pi_E)
    refs = dict(references or {})
    if not refs and n_feasible:
        refs = {
            g: prior_reference(scenario, g, n_draws=n_feasible, seed=seed) for g in scenario.target_gammas
        }

    results: list[MethodResult] = []
    targets: dict[float, TabularModel] = {}
    ctx = RunContext(
        scenario,
        seed,
        source,
        pi_E,
        demos,
        source.reward,
        maxent_iter=maxent_iter,
        policy_walk_samples=policy_walk_samples,
        hmc_budget=None if hmc_budget is None else dict(hmc_budget),
        check_convergence=check_convergence,
        maxent_alpha=dict(maxent_alpha or {}),
        posteriors=dict(posteriors or {}),
    )
    # The hypercube criterion scores every policy under Bayesian IRL's posterior mean: HMC's
    # when it runs (it converges), else PolicyWalk's.
    bayes = [m for name in ("birl-hmc", "policy-walk") for m in chosen if m.name == name]
    posterior = ctx.fit(bayes[0]).reward if bayes else None
    for g in scenario.target_gammas:
        target = target_model(scenario, g)
        targets[g] = target
        cost = target.cost if scenario.budget is not None else None
        budget = scenario.budget
        ctx.target_reward = target.reward
        oracle = METHODS["oracle"](ctx, target.mdp, cost, budget)
        kw = {"cost": cost, "budget": budget}
        hyper_oracle = None
        if posterior is not None:
            hyper_oracle = plan(target.mdp, posterior, **kw)
        uniform = policy_value(target.mdp, np.full_like(pi_E, 1.0 / pi_E.shape[1]), r_mean)
        ref = refs.get(g)
        for method in chosen:
            name = method.name
            tick(f"gamma'={g} {name}")
            ctx.fit(method)  # once per seed (MaxEnt's reward, the Bayesian chains), timed apart
            t0 = time.perf_counter()
            pi = method(ctx, target.mdp, cost, budget)
            # The fit ran once for every target: its time counts on each of the method's rows.
            seconds = time.perf_counter() - t0 + ctx.fit_seconds.get(name, 0.0)
            value = policy_value(target.mdp, pi, r_mean)
            exp = (
                normalized_regret(value, uniform, ref.optimal_value, ref.optimal_stderr)
                if ref is not None
                else Estimate(float("nan"), float("nan"))
            )
            hyper = float("nan")
            if posterior is not None:
                hyper = normalized_suboptimality(target.mdp, pi, posterior, oracle_policy=hyper_oracle, **kw)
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
                    converged=None if method.converged is None else bool(method.converged(ctx.diagnostics)),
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
RESULT_FIELDS = tuple(f for f in MethodResult.__dataclass_fields__ if f != "policy")
#: Fields a job result may lack (results written before they existed).
_OPTIONAL_FIELDS = ("converged",)


def _json_value(x: Any) -> Any:
    return None if isinstance(x, float) and not np.isfinite(x) else x


def run_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """Run one job of the transfer benchmark; both job and result are JSON-serialisable.

    * ``{"kind": "reference", "scenario": NAME, "target_gamma": g, "n_draws": n, "seed": s,
      "max_draws": m, "rel_stderr": e}`` (the last two optional): :func:`prior_reference`;
      returns its fields.
    * ``{"kind": "run", "scenario": NAME, "seed": s, "maxent_iter": ..., "policy_walk_samples":
      ..., "hmc_budget": {...}, "maxent_alpha": {...}, "posteriors": {...}, "methods": [...],
      "policies": bool}`` (all but the first three optional): :func:`run_scenario` without
      the normalisation (the aggregation applies the references); returns ``scenario``, ``seed``,
      ``n_transitions``, ``n_episodes``, ``diagnostics`` and one dict per (discount,
      method) in ``results``, each with its ``policy`` as nested lists when ``policies``;
      with an expert from a dataset also ``"expert": "dataset"``.
    * ``"alpha"``, ``"chain"`` and ``"hmc"``: the slow baselines' preliminary work (MaxEnt's
      folds, PolicyWalk's and HMC's chain segments), see
      :mod:`~centroid_gym.experiments.baseline_jobs`.

    Either kind may carry ``"spec"``, a whole scenario (:func:`job_scenario`), for scenarios
    that are not built in, and ``"planner"``: ``"auto"`` (the default), ``"vi"`` or
    ``"mpi"``, the planning method the job's calls left at ``method="auto"`` use
    (:func:`centroid_gym.planning.default_method`, set in the process that runs the job).

    The result depends only on the job (every random draw is seeded from it), so any
    runner that maps this function over the jobs gives the same results.
    """
    if not isinstance(job, Mapping):
        raise TypeError(f"job must be a mapping, got {describe(job)}")
    planner = job.get("planner", "auto")
    if planner not in _METHODS:
        raise ValueError(f"job['planner'] must be one of {', '.join(map(repr, _METHODS))}, got {planner!r}")
    with default_method(planner):
        return _run_job(job)


def _run_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`run_job` under its planner."""
    kind = job.get("kind")
    sc = job_scenario(job)
    if kind == "reference":
        ref = prior_reference(
            sc, float(job["target_gamma"]), n_draws=int(job["n_draws"]), seed=int(job["seed"])
        )
        return {"kind": "reference", **{k: getattr(ref, k) for k in ref.__dataclass_fields__}}
    if kind in ("alpha", "chain", "hmc"):
        from centroid_gym.experiments.baseline_jobs import alpha_job, chain_job, hmc_job

        return {"alpha": alpha_job, "chain": chain_job, "hmc": hmc_job}[kind](job)
    if kind != "run":
        raise ValueError(f"job['kind'] must be 'reference', 'alpha', 'chain', 'hmc' or 'run', got {kind!r}")
    run = run_scenario(
        sc,
        seed=int(job["seed"]),
        methods=job.get("methods"),
        n_feasible=0,
        maxent_iter=int(job.get("maxent_iter", 200)),
        policy_walk_samples=int(job.get("policy_walk_samples", 25)),
        hmc_budget=job.get("hmc_budget"),
        check_convergence=True,
        maxent_alpha=job.get("maxent_alpha"),
        posteriors=job.get("posteriors"),
    )
    keep = bool(job.get("policies", False))
    rows: list[dict[str, Any]] = []
    for r in run.results:
        # Strict JSON: a value that was not measured (NaN) is None.
        row = {k: _json_value(getattr(r, k)) for k in RESULT_FIELDS}
        if keep:
            row["policy"] = r.policy.tolist()
        rows.append(row)
    out = {
        "kind": "run",
        "scenario": sc.name,
        "seed": run.seed,
        "n_transitions": run.n_transitions,
        "n_episodes": sc.n_episodes,
        "diagnostics": {k: _json_value(v) for k, v in run.diagnostics.items()},
        "results": rows,
    }
    if sc.expert_dataset is not None:  # no true reward: the reports say so
        out["expert"] = "dataset"
    return out


def job_scenario(job: Mapping[str, Any]) -> Scenario:
    """The scenario of a job: ``job["spec"]``, the content of a scenario file
    (:func:`~centroid_gym.experiments.scenario_file.scenario_to_dict`) when given, so that a
    worker needs nothing but the job; else the built-in scenario ``job["scenario"]``."""
    spec = job.get("spec")
    if spec is None:
        return get_scenario(job.get("scenario"))
    from centroid_gym.experiments.scenario_file import scenario_from_dict

    sc = scenario_from_dict(spec, origin=f"the spec of job {job.get('scenario')!r}")
    if sc.name != job.get("scenario"):
        raise ValueError(f"job['scenario'] must be its spec's name {sc.name!r}, got {job.get('scenario')!r}")
    return sc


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
            if "expert" in res:
                out["expert"] = res["expert"]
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
    on = expert_support(run.scenario, mdp)
    return {
        "occupancy": occupancy(mdp, run.expert),
        "domain": support(mdp, run.expert) if on is None else on,
        "start": np.asarray(mdp.initial),
    }


def run_from_job(result: Mapping[str, Any], scenario: Scenario | None = None) -> ScenarioRun:
    """A :class:`ScenarioRun` rebuilt from a ``run`` job result that kept its policies
    (the models are recomputed from ``scenario``, by default the built-in one of the
    result's name; for :func:`plot_run`)."""
    sc = get_scenario(result["scenario"]) if scenario is None else scenario
    source, pi_E = source_model(sc)
    targets = {g: target_model(sc, g) for g in sc.target_gammas}
    rows = []
    for row in result["results"]:
        if "policy" not in row:
            raise ValueError("run_from_job needs a job result made with policies=True")
        fields = {k: row[k] for k in RESULT_FIELDS if k in row or k not in _OPTIONAL_FIELDS}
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
