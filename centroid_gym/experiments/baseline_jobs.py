"""The slow baselines' preliminary work as independent jobs: MaxEnt's prior strength by
cross-validation (one job per scenario, feature set and fold), and the chains of
Bayesian IRL, by HMC (one job per posterior, chain and round) or by PolicyWalk (one job
per scenario, seed, chain and round), so a sweep runner spreads them over processes or
machines. All are pure functions of their JSON job.

* :func:`alpha_jobs` / :func:`choose_alphas`: ``select_alpha``'s folds, split into jobs,
  and the alpha per (scenario, features) from their scores (the same choice as
  :func:`~centroid_gym.baselines.select_alpha` on the scenario's seed-0 demonstrations).
* :func:`run_hmc_chains`: the HMC chains of :func:`~centroid_gym.baselines.birl_hmc`
  for every (scenario, seed), one set per distinct posterior (:func:`posterior_key`),
  round by round, extended until the diagnostics pass or the cap; returns the posterior
  summaries that the ``run`` jobs take (``posteriors["birl-hmc"]``).
* :func:`run_policy_walk_chains`: the same for PolicyWalk's chains (``posteriors["policy-walk"]``).
"""

from __future__ import annotations

import base64
import hashlib
import json
import time
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from centroid_gym.experiments.scenarios import get_scenario, make_env, source_model

if TYPE_CHECKING:
    from centroid_gym.mdp import TabularMDP

__all__ = [
    "HMC_CHAINS",
    "HMC_ESS_MIN",
    "HMC_INLINE_BUDGET",
    "HMC_RHAT_MAX",
    "MAXENT_ALPHAS",
    "MAXENT_FEATURES",
    "MAXENT_FOLDS",
    "MAXENT_GTOL",
    "POLICY_WALK_CHAINS",
    "POLICY_WALK_ESS_MIN",
    "POLICY_WALK_RHAT_MAX",
    "alpha_job",
    "alpha_jobs",
    "birl_temperature",
    "chain_job",
    "choose_alphas",
    "hmc_job",
    "pack_array",
    "policy_walk_temperature",
    "posterior_key",
    "run_hmc_chains",
    "run_policy_walk_chains",
    "unpack_array",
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
#: HMC (:func:`~centroid_gym.baselines.birl_hmc`): chains per posterior, and the criterion
#: every coordinate of a non-terminal state must meet.
HMC_CHAINS = 4
HMC_RHAT_MAX, HMC_ESS_MIN = 1.01, 400.0
#: HMC's budget when its chains run inside a ``run`` job (no posterior computed beforehand:
#: a scenario from a file, ``run_scenario`` called directly): warm-up transitions, draws per
#: chain in the first round, and the cap (each later round adds ``n_draws``).
HMC_INLINE_BUDGET = {"warmup": 100, "n_draws": 100, "max_draws": 100}


def birl_temperature(scenario: Any) -> float:
    """The Boltzmann temperature of Bayesian IRL's likelihood (HMC and PolicyWalk, one
    posterior): the scenario's; a deterministic (OPT) expert is modelled by a sharp
    likelihood (0.1)."""
    return scenario.temperature if scenario.model != "opt" else 0.1


#: The name :func:`birl_temperature` had when only PolicyWalk sampled the posterior.
policy_walk_temperature = birl_temperature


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
                        temperature=birl_temperature(sc))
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


# -- HMC's chains --------------------------------------------------------------------------
def posterior_key(
    source: TabularMDP, counts_: np.ndarray, temperature: float, *, seed: int,
    budget: Mapping[str, int] | None = None,
) -> str:
    """What makes two (scenario, seed) pairs share one set of HMC chains: the SHA-256 of
    everything the posterior and the chains depend on: the source MDP's transitions (as a
    canonical CSR matrix), terminal states and discount, the counts ``N: (S, A)``, the
    temperature, and the chains' seed and budget (so a pair's draws never depend on which
    other pairs a run holds). The start distribution is left out: the posterior does not
    depend on it. Scenarios that differ only in their target (the ``cliff-slip-*`` sweep and
    ``cliffwalking``) get one key per seed."""
    import scipy.sparse as sp

    P = sp.csr_array(source.sparse_transitions(), dtype=np.float64, copy=True)
    P.sum_duplicates()
    P.sort_indices()
    h = hashlib.sha256()
    head = [source.n_states, source.n_actions, float(source.gamma), float(temperature), int(seed),
            dict(sorted((budget or {}).items()))]
    h.update(json.dumps(head).encode())
    for a in (P.indptr.astype(np.int64), P.indices.astype(np.int64), P.data,
              np.asarray(source.terminal, dtype=np.bool_), np.asarray(counts_, dtype=np.float64)):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def pack_array(a: np.ndarray) -> dict[str, Any]:
    """A float64 array as JSON, exactly and compactly: ``{"shape": [...], "float64": base64
    of its little-endian bytes}`` (a third of the size of nested lists, and read without
    parsing a float per entry)."""
    a = np.ascontiguousarray(a, dtype="<f8")
    return {"shape": list(a.shape), "float64": base64.b64encode(a.tobytes()).decode("ascii")}


def unpack_array(d: Mapping[str, Any]) -> np.ndarray:
    """The array of :func:`pack_array`."""
    return np.frombuffer(base64.b64decode(d["float64"]), dtype="<f8").reshape(d["shape"]).astype(np.float64)


def hmc_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """One segment of one HMC chain (:func:`~centroid_gym.baselines.birl_hmc.hmc_segment`) on
    the demonstrations of ``(scenario, seed)``, with :func:`birl_temperature`. The job is
    ``{"kind": "hmc", "scenario", "seed", "round", "segment": {"chain", "n_draws", "warmup",
    "state"}}``; the result carries ``draws`` ``(n, S, A)`` (:func:`pack_array`: a long
    chain's draws are many), the chain's ``state`` for the next round, its statistics, and
    ``seconds`` (the segment's wall time)."""
    from centroid_gym.baselines._empirical import counts
    from centroid_gym.baselines.birl_hmc import hmc_segment

    sc, source, demos = _data(job["scenario"], int(job["seed"]))
    t0 = time.perf_counter()
    out = hmc_segment(source.mdp, counts(demos), dict(job["segment"]), seed=int(job["seed"]),
                      temperature=birl_temperature(sc))
    seconds = time.perf_counter() - t0
    draws = np.asarray(out["draws"])
    return {"kind": "hmc", "scenario": sc.name, "seed": int(job["seed"]),
            "chain": int(job["segment"]["chain"]), "round": int(job["round"]),
            "draws": pack_array(draws), "state": out["state"],
            "acceptance_rate": float(out["acceptance_rate"]), "step_size": float(out["step_size"]),
            "n_divergent": int(out["n_divergent"]), "leapfrogs": int(out["leapfrogs"]), "seconds": seconds}


def run_hmc_chains(
    pairs: Sequence[tuple[str, int]],
    map_jobs: Callable[[list[dict[str, Any]]], list[dict[str, Any] | None]],
    *,
    budget: Callable[[str], Mapping[str, int]],
) -> dict[tuple[str, int], dict[str, Any]]:
    """HMC's chains (:func:`~centroid_gym.baselines.birl_hmc`) for every (scenario, seed),
    :data:`HMC_CHAINS` per posterior, round by round through ``map_jobs`` (jobs in, results
    in job order out; ``None`` for a failed job). Pairs with the same :func:`posterior_key`
    (same source MDP, counts, temperature, seed and budget) run one set of chains, whose
    summary each of them gets.

    Round 0 warms every chain up (``warmup`` transitions: step size and mass matrix adapted)
    and records ``n_draws`` draws; each later round adds ``n_draws`` draws to every chain of
    a posterior that has not met R-hat <= :data:`HMC_RHAT_MAX` and bulk ESS >=
    :data:`HMC_ESS_MIN` on every coordinate of a non-terminal state, while the total stays
    within ``max_draws`` per chain: the rounds of ``birl_hmc(n_draws=, max_draws=,
    warmup=)``, whose draws these are. ``budget(name)`` gives ``warmup``, ``n_draws`` and
    ``max_draws``.

    Returns, per pair, the summary a ``run`` job takes as ``posteriors["birl-hmc"]``:
    ``reward`` (the pooled mean, ``(S, A)`` as lists), ``max_rhat`` (``None`` for infinity),
    ``min_ess``, ``median_rhat``, ``converged``, ``n_draws`` (per chain), ``n_rounds``,
    ``acceptance_rate`` and ``step_size`` (means over the chains), ``n_divergent`` (after
    warm-up, all chains), ``leapfrogs`` (all chains), ``seconds`` (the segments' wall
    times summed: the sampling's cost on one core), ``key``; or ``error`` when a chain failed.
    """
    from centroid_gym.baselines._empirical import counts
    from centroid_gym.baselines.policy_walk import chain_diagnostics

    groups: dict[str, dict[str, Any]] = {}
    key_of: dict[tuple[str, int], str] = {}
    for name, seed in pairs:
        b = {k: int(v) for k, v in budget(name).items()}
        if set(b) != {"warmup", "n_draws", "max_draws"} or b["max_draws"] < b["n_draws"] or b["n_draws"] < 4:
            raise ValueError(f"budget({name!r}) must give warmup, n_draws >= 4 and max_draws >= n_draws, "
                             f"got {b}")
        sc, source, demos = _data(name, seed)
        key = posterior_key(source.mdp, counts(demos), birl_temperature(sc), seed=seed, budget=b)
        key_of[(name, seed)] = key
        if key not in groups:
            S, A = source.mdp.n_states, source.mdp.n_actions
            groups[key] = {"scenario": name, "seed": seed, "shape": (S, A), "live": ~source.mdp.terminal,
                           "budget": b, "parts": [[] for _ in range(HMC_CHAINS)], "outs": None,
                           "total": 0, "round": 0, "seconds": 0.0}
    done: dict[str, dict[str, Any]] = {}
    active = list(groups)
    while active:
        jobs = []
        for key in active:
            g = groups[key]
            for c in range(HMC_CHAINS):
                spec = {"chain": c, "n_draws": g["budget"]["n_draws"], "warmup": g["budget"]["warmup"],
                        "state": None if g["outs"] is None else g["outs"][c]["state"]}
                jobs.append({"kind": "hmc", "scenario": g["scenario"], "seed": g["seed"], "round": g["round"],
                             "segment": spec})
        results = map_jobs(jobs)
        nxt = []
        for i, key in enumerate(active):
            g = groups[key]
            outs = results[i * HMC_CHAINS:(i + 1) * HMC_CHAINS]
            if any(o is None for o in outs):
                done[key] = {"error": "an HMC chain job failed", "key": key}
                continue
            S, A = g["shape"]
            for c, o in enumerate(outs):
                g["parts"][c].append(unpack_array(o["draws"]).reshape(-1, S, A))
            # Kept for the next round: the chains' states and statistics, not their draws.
            outs = [{k: v for k, v in o.items() if k != "draws"} for o in outs]
            g["outs"], g["round"] = outs, g["round"] + 1
            g["total"] += g["budget"]["n_draws"]
            g["seconds"] += float(sum(o.get("seconds", 0.0) for o in outs))
            draws = np.stack([np.concatenate(p) for p in g["parts"]])
            rhat, ess = chain_diagnostics(draws)
            live = np.repeat(g["live"][:, None], A, axis=1)
            if live.any():
                max_rhat, min_ess = float(rhat[live].max()), float(ess[live].min())
                median_rhat = float(np.median(rhat[live]))
            else:
                max_rhat, min_ess, median_rhat = 1.0, float(HMC_CHAINS * g["total"]), 1.0
            converged = max_rhat <= HMC_RHAT_MAX and min_ess >= HMC_ESS_MIN
            if not converged and g["total"] + g["budget"]["n_draws"] <= g["budget"]["max_draws"]:
                nxt.append(key)
                continue
            finite = lambda x: x if np.isfinite(x) else None  # noqa: E731  (JSON has no inf)
            done[key] = {
                "reward": draws.mean(axis=(0, 1)).tolist(), "max_rhat": finite(max_rhat),
                "min_ess": float(min_ess), "median_rhat": finite(median_rhat), "converged": bool(converged),
                "n_draws": g["total"], "n_rounds": g["round"],
                "acceptance_rate": float(np.mean([o["acceptance_rate"] for o in outs])),
                "step_size": float(np.mean([o["step_size"] for o in outs])),
                "n_divergent": int(sum(o["n_divergent"] for o in outs)),
                "leapfrogs": int(sum(o["leapfrogs"] for o in outs)),
                "seconds": g["seconds"], "key": key,
            }
        active = nxt
    return {pair: dict(done[key]) for pair, key in key_of.items()}
