"""The slow baselines' preliminary work as independent jobs: MaxEnt's prior strength by
cross-validation (one job per scenario, feature set and fold) and PolicyWalk's chains
(one job per scenario, seed, chain and round), so a sweep runner spreads them over
processes or machines. Both are pure functions of their JSON job.

* :func:`alpha_jobs` / :func:`choose_alphas`: ``select_alpha``'s folds, split into jobs,
  and the alpha per (scenario, features) from their scores (the same choice as
  :func:`~centroid_gym.baselines.select_alpha` on the scenario's seed-0 demonstrations).
* :func:`run_policy_walk_chains`: every (scenario, seed)'s chains, round by round,
  extended until the diagnostics pass or the cap; returns the posterior summaries that
  the ``run`` jobs take (``posteriors``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from centroid_gym.experiments.scenarios import get_scenario, make_env, source_model

__all__ = [
    "MAXENT_ALPHAS",
    "MAXENT_FEATURES",
    "MAXENT_FOLDS",
    "MAXENT_GTOL",
    "POLICY_WALK_CHAINS",
    "POLICY_WALK_ESS_MIN",
    "POLICY_WALK_RHAT_MAX",
    "alpha_job",
    "alpha_jobs",
    "chain_job",
    "choose_alphas",
    "policy_walk_temperature",
    "run_policy_walk_chains",
]

#: The grid of MaxEnt's prior strength, the folds of its cross-validation, its tolerance.
MAXENT_ALPHAS = (1e-5, 1e-4, 1e-3, 1e-2)
MAXENT_FOLDS = 3
MAXENT_GTOL = 1e-8
#: Method name -> reward features of the MaxEnt methods.
MAXENT_FEATURES = {"maxent": "state_action", "maxent-state": "state"}
#: PolicyWalk: chains per (scenario, seed), and the criterion every coordinate must meet.
POLICY_WALK_CHAINS = 4
POLICY_WALK_RHAT_MAX, POLICY_WALK_ESS_MIN = 1.01, 400.0


def policy_walk_temperature(scenario: Any) -> float:
    """PolicyWalk's Boltzmann temperature: the scenario's; a deterministic (OPT) expert is
    modelled by a sharp likelihood (0.1)."""
    return scenario.temperature if scenario.model != "opt" else 0.1


def _data(name: str, seed: int) -> tuple[Any, Any, Any]:
    from centroid_gym.recording import collect

    sc = get_scenario(name)
    source, pi_E = source_model(sc)
    env = make_env(sc.source)
    demos = collect(env, pi_E, n_episodes=sc.n_episodes, horizon=sc.horizon, seed=seed)
    env.close()
    return sc, source, demos


# -- MaxEnt's prior strength ---------------------------------------------------------------
def alpha_jobs(names: Sequence[str], *, seed: int = 0) -> list[dict[str, Any]]:
    """One ``alpha`` job per (scenario, feature set, fold) on the demonstrations of ``seed``."""
    jobs = []
    for name in names:
        n_folds = min(MAXENT_FOLDS, get_scenario(name).n_episodes)
        for features in dict.fromkeys(MAXENT_FEATURES.values()):
            for fold in range(n_folds):
                jobs.append({"kind": "alpha", "scenario": name, "seed": seed, "features": features,
                             "fold": fold, "n_folds": n_folds, "alphas": list(MAXENT_ALPHAS)})
    return jobs


def alpha_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """One fold of :func:`~centroid_gym.baselines.select_alpha`: held-out scores per alpha."""
    from centroid_gym.baselines.maxent import fold_episodes, fold_scores

    sc, source, demos = _data(job["scenario"], int(job["seed"]))
    held = fold_episodes(len(demos), int(job["n_folds"]), 0)[int(job["fold"])]
    train = demos.select(np.setdiff1d(np.arange(len(demos)), held))
    scores, ok = fold_scores(source.mdp, train, demos.select(held), tuple(job["alphas"]),
                             features=job["features"], temperature=1.0, gtol=MAXENT_GTOL, max_iter=5000)
    return {"kind": "alpha", "scenario": sc.name, "features": job["features"], "fold": int(job["fold"]),
            "scores": scores.tolist(), "converged": bool(ok)}


def choose_alphas(results: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per scenario, per feature set: the chosen alpha, the grid, the mean held-out scores
    and their standard errors (from the ``alpha`` job results)."""
    from centroid_gym.baselines.maxent import summarize_folds

    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in results:
        if r.get("kind") == "alpha":
            groups.setdefault((r["scenario"], r["features"]), []).append(r)
    out: dict[str, dict[str, Any]] = {}
    for (name, features), items in groups.items():
        items = sorted(items, key=lambda r: r["fold"])
        sel = summarize_folds(MAXENT_ALPHAS, np.array([r["scores"] for r in items]),
                              converged=all(r["converged"] for r in items))
        out.setdefault(name, {})[features] = {
            "alpha": sel.alpha, "alphas": list(sel.alphas), "scores": sel.scores.tolist(),
            "standard_errors": sel.standard_errors.tolist(), "converged": sel.converged,
        }
    return out


# -- PolicyWalk's chains -------------------------------------------------------------------
def chain_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """One segment of one PolicyWalk chain (:func:`~centroid_gym.baselines.policy_walk.chain_segment`)
    on the demonstrations of ``(scenario, seed)``."""
    from centroid_gym.baselines._empirical import counts
    from centroid_gym.baselines.policy_walk import chain_segment

    sc, source, demos = _data(job["scenario"], int(job["seed"]))
    out = chain_segment(source.mdp, counts(demos), dict(job["segment"]), seed=int(job["seed"]),
                        temperature=policy_walk_temperature(sc))
    return {"kind": "chain", "scenario": sc.name, "seed": int(job["seed"]),
            "chain": int(job["segment"]["chain"]), "round": int(job["segment"]["round"]),
            "draws": np.asarray(out["draws"]).reshape(len(out["draws"]), -1).tolist(),
            "last": np.asarray(out["last"]).tolist(), "step_size": np.asarray(out["step_size"]).tolist(),
            "acceptance_rate": out["acceptance_rate"], "n_replans": out["n_replans"]}


def run_policy_walk_chains(
    pairs: Sequence[tuple[str, int]],
    map_jobs: Callable[[list[dict[str, Any]]], list[dict[str, Any] | None]],
    *,
    budget: Callable[[str], Mapping[str, int]],
) -> dict[tuple[str, int], dict[str, Any]]:
    """PolicyWalk's chains for every (scenario, seed), round by round through ``map_jobs``
    (jobs in, results in job order out; ``None`` for a failed job): round 0 burns in
    (steps adapted) and records ``n_draws`` draws per chain; each later round doubles every
    chain that has not met R-hat <= :data:`POLICY_WALK_RHAT_MAX` and bulk ESS >=
    :data:`POLICY_WALK_ESS_MIN` on every coordinate of a non-terminal state, up to
    ``max_draws``. ``budget(name)`` gives ``n_draws``, ``max_draws``, ``burn_in_sweeps``
    and ``draws_per_sweep`` (a sweep is ``S A`` proposals).

    Returns, per pair, the summary a ``run`` job takes as ``posteriors["policy-walk"]``:
    ``reward`` (the pooled mean), ``max_rhat`` (``None`` for infinity), ``min_ess``,
    ``converged``, ``n_draws``, ``n_rounds``, ``acceptance_rate``, or ``error`` when a chain
    failed.
    """
    from centroid_gym.baselines.policy_walk import chain_diagnostics

    state: dict[tuple[str, int], dict[str, Any]] = {}
    for name, seed in pairs:
        sc = get_scenario(name)
        source, _ = source_model(sc)
        S, A = source.mdp.n_states, source.mdp.n_actions
        b = dict(budget(name))
        thin = max(1, (S * A) // int(b["draws_per_sweep"]))
        state[(name, seed)] = {
            "shape": (S, A), "live": ~source.mdp.terminal, "budget": b, "thinning": thin,
            "parts": [[] for _ in range(POLICY_WALK_CHAINS)], "outs": None, "total": 0, "round": 0,
        }
    active = list(state)
    out: dict[tuple[str, int], dict[str, Any]] = {}
    while active:
        jobs = []
        for key in active:
            st = state[key]
            b, k = st["budget"], st["round"]
            sweep = st["shape"][0] * st["shape"][1]
            n = int(b["n_draws"]) if k == 0 else min(st["total"], int(b["max_draws"]) - st["total"])
            for c in range(POLICY_WALK_CHAINS):
                prev = None if k == 0 else st["outs"][c]
                spec = {"chain": c, "round": k, "n_samples": n, "thinning": st["thinning"],
                        "burn_in": int(b["burn_in_sweeps"]) * sweep if k == 0 else 0,
                        "init": None if prev is None else prev["last"],
                        "step_size": 0.3 if prev is None else prev["step_size"], "adapt": k == 0}
                jobs.append({"kind": "chain", "scenario": key[0], "seed": key[1], "segment": spec})
        results = map_jobs(jobs)
        nxt = []
        for i, key in enumerate(active):
            st = state[key]
            outs = results[i * POLICY_WALK_CHAINS:(i + 1) * POLICY_WALK_CHAINS]
            if any(o is None for o in outs):
                out[key] = {"error": "a PolicyWalk chain job failed"}
                continue
            S, A = st["shape"]
            for c, o in enumerate(outs):
                st["parts"][c].append(np.asarray(o["draws"], dtype=np.float64).reshape(-1, S, A))
            st["outs"], st["round"] = outs, st["round"] + 1
            st["total"] += len(outs[0]["draws"])
            draws = np.stack([np.concatenate(p) for p in st["parts"]])
            rhat, ess = chain_diagnostics(draws)
            live = np.repeat(st["live"][:, None], A, axis=1)
            max_rhat, min_ess = float(rhat[live].max()), float(ess[live].min())
            converged = max_rhat <= POLICY_WALK_RHAT_MAX and min_ess >= POLICY_WALK_ESS_MIN
            if not converged and st["total"] < int(st["budget"]["max_draws"]):
                nxt.append(key)
                continue
            finite = lambda x: x if np.isfinite(x) else None  # noqa: E731  (JSON has no inf)
            out[key] = {
                "reward": draws.mean(axis=(0, 1)).tolist(), "max_rhat": finite(max_rhat), "min_ess": min_ess,
                "median_rhat": finite(float(np.median(rhat[live]))), "converged": bool(converged),
                "n_draws": st["total"], "n_rounds": st["round"], "thinning": st["thinning"],
                "acceptance_rate": float(np.mean([o["acceptance_rate"] for o in outs])),
            }
        active = nxt
    return out
