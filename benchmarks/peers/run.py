"""The centroid beside the field's own library: imitation's MCE IRL and AIRL as peers.

    make peers                                   # builds .venv-peers/ if missing, then runs this
    .venv/bin/python benchmarks/peers/run.py     # 3 seeds, AIRL 10,240 environment steps a run
    .venv/bin/python benchmarks/peers/run.py --quick   # 1 seed, AIRL 3,000 steps, results/quick/

``imitation`` 1.0.1 (HumanCompatibleAI) pins gymnasium 0.29 and stable-baselines3 2.2.1,
which this project's gymnasium 1.4 excludes, so it runs in a venv of its own
(``.venv-peers/`` at the repository root: ``torch==2.13.0`` first, then
``imitation==1.0.1``; built once, reused after). The two sides exchange plain ``.npz``
files (``exchange.py``):

1. here, in the project's venv: each transfer pair's source problem (dense ``P``, start,
   discount, horizon, the demonstrations and their state occupancy) is exported, and the
   library's methods run: the scenario's centroid (through ``run_scenario``, as the
   transfer benchmark runs it) and the library's MaxEnt IRL with state-action and with
   state-only reward features;
2. in the peers venv: ``peer_side.py`` runs imitation's MCE IRL (with the discount passed
   through, see below; and as shipped on one pair) and imitation's AIRL (SB3 PPO, a fixed
   budget) on the same problems and writes back rewards, policies and wall times;
3. here again: every reward is planned in the target ``M'`` and every policy scored there
   with the transfer benchmark's metric (normalised suboptimality under the true reward:
   0 the oracle, 1 the uniform policy).

Writes ``benchmarks/results/peers.md`` (tables and prose quoting the numbers),
``peers.png`` and ``peers.json`` (every row). Optional and never part of ``make test``;
a failed build of the peers venv (no network, say) is one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import statistics
import subprocess
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
from _results import RESULTS_DIR, format_table, save_figure, write_markdown, write_text  # noqa: E402
from _timing import CACHE_DIR  # noqa: E402
from exchange import export_problem, score_policy, score_reward  # noqa: E402

from centroid_gym import baselines  # noqa: E402

# The one place the scenario API is imported from.
from centroid_gym.experiments import EnvConfig, Scenario, get_scenario, make_env, run_scenario  # noqa: E402
from centroid_gym.planning import ConvergenceWarning  # noqa: E402
from centroid_gym.recording import collect  # noqa: E402

#: The peers venv and what goes into it, in this order (torch's CPU build first, so the
#: second install pulls no other torch).
PEERS_VENV = ROOT / ".venv-peers"
PINS = ("torch==2.13.0", "imitation==1.0.1")
STAMP = ".peers-installed"

#: The transfer pairs: two of the benchmark's scenarios and a 5x5 grid with a slip-0.2
#: target (the expert acts in the deterministic grid).
GRID5 = Scenario(
    name="grid5-slip",
    title="5x5 grid: deterministic to slip 0.2 (MCE expert, lambda 0.5)",
    source=EnvConfig(
        "centroid_gym/GridWorld-v0", MappingProxyType({"size": 5, "start": (0, 0), "reward": [(4, 4)]})
    ),
    target=EnvConfig(
        "centroid_gym/GridWorld-v0",
        MappingProxyType({"size": 5, "start": (0, 0), "reward": [(4, 4)], "slip": 0.2}),
    ),
    model="mce",
    temperature=0.5,
    gamma=0.9,
    target_gammas=(0.9,),
    n_episodes=50,
    horizon=20,
    grid=(5, 5),
)
PAIRS: dict[str, Scenario] = {
    "grid5-slip": GRID5,
    "start-shift-mce": get_scenario("start-shift-mce"),
    "frozenlake": get_scenario("frozenlake"),
}
#: AIRL runs on these (its budget is fixed per run, so it is kept to the small pairs).
AIRL_PAIRS = ("grid5-slip", "frozenlake")
#: imitation's MCE IRL as shipped (the discount dropped in its training step) runs here.
AS_SHIPPED = "start-shift-mce"

#: imitation's MCE IRL: Adam at this learning rate (its default 0.01 crawls), stopped by
#: its own rule: L-inf occupancy gap <= linf_eps or gradient L2 norm <= grad_l2_eps
#: (both its defaults), or max_iter steps.
MCE = {"lr": 0.5, "linf_eps": 1e-3, "grad_l2_eps": 1e-4, "max_iter": 200}
QUICK_MCE = MCE | {"max_iter": 20}
#: imitation's AIRL: environment steps of PPO per run, and the rest of its settings.
AIRL = {
    "total_timesteps": 10_240,
    "n_envs": 4,
    "ppo_n_steps": 256,
    "ppo_batch_size": 64,
    "ppo_learning_rate": 3e-4,
    "ppo_ent_coef": 0.01,
    "demo_batch_size": 256,
    "n_disc_updates_per_round": 4,
    "gen_replay_buffer_capacity": 2048,
}
QUICK_AIRL = AIRL | {"total_timesteps": 2_048}
#: The library's MaxEnt: the strengths of the Gaussian prior tried by held-out likelihood.
ALPHAS = (1e-4, 1e-3, 1e-2, 1e-1)
N_FOLDS = 3
QUICK_ALPHAS, QUICK_FOLDS = (1e-3, 1e-2), 2

#: Row labels, in the order of the tables, with what each row is.
METHODS = {
    "centroid": "the scenario's centroid (`estimate_centroid` + `plan`, as the transfer benchmark)",
    "maxent-sa": "the library's MaxEnt IRL, state-action reward (alpha by held-out likelihood)",
    "maxent-s": "the library's MaxEnt IRL, state-only reward (alpha by held-out likelihood)",
    "imitation-mce": (
        "imitation's `MCEIRL`, the discount passed through (a subclass changing one line), state-only reward"
    ),
    "imitation-mce-as-shipped": "imitation's `MCEIRL` as shipped (its training step plans undiscounted)",
    "imitation-airl-reward": "imitation's AIRL: its state-only reward `g(s)` planned in M'",
    "imitation-airl-policy": "imitation's AIRL: its PPO policy's action table replayed in M'",
}


class PeersError(RuntimeError):
    """A failure reported as one line (the build of the peers venv, the peer process)."""


# -- the peers venv ----------------------------------------------------------------------------
def _run_logged(cmd: Sequence[str], log: Path) -> None:
    with open(log, "a") as fh:
        fh.write(f"$ {' '.join(cmd)}\n")
        fh.flush()
        proc = subprocess.run(list(cmd), stdout=fh, stderr=subprocess.STDOUT, check=False)
    if proc.returncode != 0:
        lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
        errors = [ln for ln in lines if "ERROR" in ln] or lines[-1:]
        raise PeersError(
            f"building the peers venv failed at `{' '.join(c for c in cmd[1:] if c != '--quiet')}` "
            f"(exit {proc.returncode}): "
            f"{errors[-1] if errors else 'no output'} (log: {log})"
        )


def ensure_peers_venv(venv: Path = PEERS_VENV) -> dict[str, Any]:
    """The peers venv's description (its stamp), building the venv first when it has none:
    ``python -m venv``, then ``pip install torch==2.13.0``, then ``imitation==1.0.1``,
    logged to ``<venv>/install.log``. The stamp records the build's wall time and the
    versions that import there."""
    stamp = venv / STAMP
    python = venv / "bin" / "python"
    if stamp.is_file() and python.is_file():
        return json.loads(stamp.read_text())
    venv.mkdir(parents=True, exist_ok=True)
    log = venv / "install.log"
    log.write_text("")
    print(f"building the peers venv in {venv} (several minutes; log: {log})", flush=True)
    t0 = time.perf_counter()
    if not python.is_file():
        _run_logged([sys.executable, "-m", "venv", str(venv)], log)
    for pin in PINS:
        _run_logged([str(python), "-m", "pip", "install", "--quiet", pin], log)
    seconds = time.perf_counter() - t0
    info = describe_peers_venv(python)
    info["install_seconds"] = round(seconds, 1)
    write_text(stamp, json.dumps(info, indent=2) + "\n")
    return info


def describe_peers_venv(python: Path) -> dict[str, Any]:
    """Versions of the peer stack and the number of installed distributions."""
    code = (
        "import json, importlib.metadata as m\n"
        "names = ['imitation', 'seals', 'stable-baselines3', 'gymnasium', 'torch', 'numpy']\n"
        "v = {n: m.version(n) for n in names}\n"
        "v['distributions'] = len(list(m.distributions()))\n"
        "import imitation.algorithms.mce_irl, imitation.algorithms.adversarial.airl\n"
        "print(json.dumps(v))\n"
    )
    proc = subprocess.run([str(python), "-c", code], capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise PeersError(f"the peers venv at {python.parent.parent} does not import imitation: {last}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


# -- the main venv's side ---------------------------------------------------------------------
@dataclass
class Pair:
    """One (pair, seed): the target model, the oracle, and the library's rows."""

    name: str
    seed: int
    target: Any
    """``TabularModel`` of ``M'``."""
    oracle: np.ndarray
    problem: Path
    rows: list[dict[str, Any]]


def _has_map_maxent() -> bool:
    """Whether the library's MaxEnt offers the converged MAP estimate (reward features,
    Gaussian prior ``alpha``, held-out selection)."""
    params = inspect.signature(baselines.maxent_irl).parameters
    return "features" in params and "alpha" in params and hasattr(baselines, "select_alpha")


def library_maxent(
    source: Any, demos: Any, *, features: str, seed: int, alphas: Sequence[float], n_folds: int
) -> dict[str, Any]:
    """The library's MaxEnt reward with ``features`` (``"state_action"`` or ``"state"``):
    ``alpha`` by held-out likelihood, then the fit at that alpha; times of both."""
    if not _has_map_maxent():
        if features == "state":
            return {"reward": None, "note": "no state-only MaxEnt in this version of the library"}
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            res = baselines.maxent_irl(source, demos, n_iter=300)
        return {
            "reward": res.reward,
            "seconds": time.perf_counter() - t0,
            "select_seconds": 0.0,
            "converged": bool(res.converged),
            "alpha": None,
            "note": "gradient ascent, 300 steps",
        }
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sel = baselines.select_alpha(
            source, demos, alphas=alphas, n_folds=n_folds, features=features, seed=seed
        )
        t1 = time.perf_counter()
        res = baselines.maxent_irl(source, demos, features=features, alpha=sel.alpha)
    t2 = time.perf_counter()
    return {
        "reward": np.asarray(res.reward),
        "seconds": t2 - t1,
        "select_seconds": t1 - t0,
        "converged": bool(res.converged),
        "alpha": float(res.alpha),
        "grad_norm": float(res.grad_norm),
    }


def prepare(name: str, sc: Scenario, seed: int, folder: Path, *, quick: bool = False) -> Pair:
    """Run the library's methods on one (pair, seed) and export its problem for the peers."""
    g = sc.target_gammas[0]
    cent = f"centroid-{sc.model}"
    run = run_scenario(sc, seed=seed, methods=[cent, "oracle"], n_feasible=0)
    by = {r.method: r for r in run.results if r.target_gamma == g}
    target = run.targets[g]
    # The same demonstrations run_scenario recorded (same environment, policy and seed).
    env = make_env(sc.source)
    demos = collect(env, run.expert, n_episodes=sc.n_episodes, horizon=sc.horizon, seed=seed, progress=False)
    env.close()
    if demos.n_transitions != run.n_transitions:
        raise PeersError(f"{name}: re-recorded demonstrations differ from the scenario run's")
    problem = folder / f"{name}-seed{seed}.npz"
    export_problem(problem, run.source.mdp, demos, horizon=sc.horizon, name=name, seed=seed)
    oracle = by["oracle"].policy
    rows = [
        {
            "pair": name,
            "seed": seed,
            "method": "centroid",
            "detail": cent,
            "score": float(by[cent].suboptimality),
            "seconds": float(by[cent].seconds),
        }
    ]
    for method, features in (("maxent-sa", "state_action"), ("maxent-s", "state")):
        grid, folds = (QUICK_ALPHAS, QUICK_FOLDS) if quick else (ALPHAS, N_FOLDS)
        m = library_maxent(run.source.mdp, demos, features=features, seed=seed, alphas=grid, n_folds=folds)
        if m["reward"] is None:
            continue
        t0 = time.perf_counter()
        score = score_reward(target.mdp, target.reward, m["reward"], oracle=oracle)
        plan_seconds = time.perf_counter() - t0  # planning and scoring, an upper bound on the plan
        extra = {k: v for k, v in m.items() if k not in ("reward", "seconds")}
        rows.append(
            {
                "pair": name,
                "seed": seed,
                "method": method,
                "score": float(score),
                "seconds": m["seconds"],
                **extra,
            }
        )
        del plan_seconds
    return Pair(name, seed, target, oracle, problem, rows)


def peer_jobs(
    pairs: Sequence[Pair], *, mce: dict[str, Any], airl: dict[str, Any], out: Path
) -> list[dict[str, Any]]:
    """The peer side's job list (plain JSON)."""
    jobs = []
    for p in pairs:
        base = {"problem": str(p.problem), "pair": p.name, "seed": p.seed}
        jobs.append(
            base | {"id": f"{p.name}-{p.seed}-mce", "method": "imitation-mce", "patched": True, **mce}
        )
        if p.name == AS_SHIPPED:
            jobs.append(
                base
                | {
                    "id": f"{p.name}-{p.seed}-mce-shipped",
                    "method": "imitation-mce-as-shipped",
                    "patched": False,
                    **mce,
                }
            )
        if p.name in AIRL_PAIRS:
            jobs.append(base | {"id": f"{p.name}-{p.seed}-airl", "method": "imitation-airl", **airl})
    for j in jobs:
        j["out"] = str(out / f"{j['id']}.npz")
    return jobs


def job_groups(jobs: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """The peer jobs in groups that run as separate processes at once: every MCE IRL job in
    one, each AIRL run in its own (its runs dominate the time)."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for j in jobs:
        key = j["id"] if j["method"] == "imitation-airl" else "mce"
        groups.setdefault(key, []).append(j)
    return groups


def run_peer_side(python: Path, jobs: Sequence[dict[str, Any]], folder: Path) -> list[dict[str, Any]]:
    """Run ``peer_side.py`` on ``jobs`` in the peers venv, one process per group of
    :func:`job_groups` (one thread each): the MCE IRL group alone, then every AIRL run at
    once. Returns the records in job order."""
    # One BLAS thread (small problems, a shared machine); no tqdm bars from AIRL's rounds.
    threads = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    env = os.environ | threads | {"TQDM_DISABLE": "1"}
    out: list[dict[str, Any]] = []
    failed = []
    groups = job_groups(jobs)
    # MCE IRL first and alone (its times are compared with the library's), then the AIRL runs.
    for wave in ([k for k in groups if k == "mce"], [k for k in groups if k != "mce"]):
        procs = []
        for key in wave:
            manifest, records = folder / f"jobs-{key}.json", folder / f"records-{key}.json"
            write_text(manifest, json.dumps({"jobs": groups[key]}, indent=1))
            records.unlink(missing_ok=True)
            cmd = [str(python), str(HERE / "peer_side.py"), str(manifest), str(records)]
            procs.append((cmd, records, subprocess.Popen(cmd, env=env)))
        for cmd, records, proc in procs:
            if proc.wait() != 0 or not records.is_file():
                failed.append(f"exit {proc.returncode}: {' '.join(cmd)}")
            else:
                out += json.loads(records.read_text())["records"]
    if failed:
        raise PeersError(f"the peer side failed ({'; '.join(failed)})")
    order = {j["id"]: i for i, j in enumerate(jobs)}
    return sorted(out, key=lambda r: order[r["id"]])


def score_peer(pair: Pair, record: dict[str, Any]) -> list[dict[str, Any]]:
    """Rows of one peer record: its reward planned in ``M'`` (in the target with its
    terminal states kept absorbing: the peer's model has none) and, for AIRL, its policy
    replayed in ``M'``."""
    arrays = np.load(record["out"], allow_pickle=False)
    t = pair.target
    keep = {k: v for k, v in record.items() if k not in ("out", "problem", "id", "method", "pair", "seed")}
    base = {"pair": pair.name, "seed": pair.seed, "seconds": record["seconds"], **keep}
    if record["method"] == "imitation-airl":
        return [
            base
            | {
                "method": "imitation-airl-reward",
                "score": score_reward(t.mdp, t.reward, arrays["reward"], absorbing=True, oracle=pair.oracle),
            },
            base
            | {
                "method": "imitation-airl-policy",
                "score": score_policy(t.mdp, t.reward, arrays["policy"], oracle=pair.oracle),
            },
        ]
    score = score_reward(t.mdp, t.reward, arrays["reward"], absorbing=True, oracle=pair.oracle)
    return [base | {"method": record["method"], "score": float(score)}]


# -- aggregation and the page ----------------------------------------------------------------------
def aggregate(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    """Per (method, pair): mean score, its standard error over seeds, median seconds, seeds."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["method"], r["pair"]), []).append(r)
    out = {}
    for key, rs in groups.items():
        s = np.array([r["score"] for r in rs], dtype=float)
        se = float(s.std(ddof=1) / np.sqrt(s.size)) if s.size > 1 else float("nan")
        out[key] = {
            "score": float(s.mean()),
            "se": se,
            "seconds": statistics.median(r["seconds"] for r in rs),
            "n": int(s.size),
            "rows": rs,
        }
    return out


def _score_cell(a: dict[str, Any] | None) -> str:
    if a is None:
        return "-"
    se = "n/a" if not np.isfinite(a["se"]) else f"{a['se']:.2f}"
    return f"{a['score']:.2f} ± {se}"


def _time_cell(a: dict[str, Any] | None) -> str:
    if a is None:
        return "-"
    s = a["seconds"]
    return f"{s * 1e3:.1f} ms" if s < 1 else f"{s:.1f} s"


def _ratio(num: float, den: float) -> str:
    r = num / den
    return f"{r:,.0f}x" if r >= 10 else f"{r:.1f}x"


def render(
    agg: dict[tuple[str, str], dict[str, Any]],
    *,
    pairs: Sequence[str],
    seeds: Sequence[int],
    venv: dict[str, Any],
    mce: dict[str, Any],
    airl: dict[str, Any],
    figure: str,
) -> list[tuple[str, str]]:
    """The page's sections (heading, body): tables and prose that quote them."""
    methods = [m for m in METHODS if any((m, p) in agg for p in pairs)]
    score_rows = [[m, *(_score_cell(agg.get((m, p))) for p in pairs)] for m in methods]
    time_rows = [[m, *(_time_cell(agg.get((m, p))) for p in pairs)] for m in methods]
    titles = {p: PAIRS[p].title for p in pairs}
    intro = [
        "Transfer score: the normalised suboptimality in the target M' under its true reward "
        "(0 = as good as the oracle, 1 = as good as the uniform policy; above 1 worse than "
        f"random), mean ± standard error over {len(seeds)} seeds (seeds {', '.join(map(str, seeds))}: each "
        "seed records its own demonstrations, and every method of a seed learns from the same "
        "ones). Wall time: the median over the seeds of each method's own fit (for the centroid "
        "also its plan in M'), every row measured in the same run on a shared, loaded 2-core "
        "machine: read ratios, not absolute times. The peer side runs imitation's MCE IRL "
        "jobs in one process on their own, then every AIRL run in a process of its own, all at "
        "once (one thread each): the AIRL times include that contention.",
        "",
        "Pairs: "
        + "; ".join(
            f"`{p}`: {titles[p]} ({PAIRS[p].n_episodes} demonstrations of {PAIRS[p].horizon} steps, "
            f"gamma {PAIRS[p].gamma:g}; the centroid row is `centroid-{PAIRS[p].model}`)"
            for p in pairs
        )
        + ". The library's MaxEnt time is the fit at the chosen alpha; choosing alpha (held-out "
        "likelihood, k-fold over the episodes) is timed under Diagnostics.",
        "",
        *(f"* `{m}`: {METHODS[m]}." for m in methods),
    ]
    sections = [
        ("Setup", "\n".join(intro)),
        ("Transfer score (normalised suboptimality in M')", format_table(["method", *pairs], score_rows)),
        ("Wall time (median over seeds)", format_table(["method", *pairs], time_rows)),
    ]
    # Diagnostics of the iterative methods.
    diag = []
    for p in pairs:
        for m in ("maxent-sa", "maxent-s"):
            a = agg.get((m, p))
            if a is None:
                continue
            rs = a["rows"]
            conv = sum(bool(r.get("converged")) for r in rs)
            alphas = sorted({r["alpha"] for r in rs if r.get("alpha") is not None})
            sel = statistics.median(r.get("select_seconds", 0.0) for r in rs)
            diag.append(
                [
                    m,
                    p,
                    f"{conv}/{len(rs)} converged",
                    "alpha " + (", ".join(f"{x:g}" for x in alphas) if alphas else "-"),
                    f"alpha selection {sel:.1f} s",
                ]
            )
        for m in ("imitation-mce", "imitation-mce-as-shipped"):
            a = agg.get((m, p))
            if a is None:
                continue
            rs = a["rows"]
            conv = sum(bool(r["reached_tol"]) for r in rs)
            iters = statistics.median(r["iterations"] for r in rs)
            gap = max(r["linf_gap"] for r in rs)
            dgap = max(r.get("discounted_gap", float("nan")) for r in rs)
            diag.append(
                [
                    m,
                    p,
                    f"{conv}/{len(rs)} reached L-inf <= {mce['linf_eps']:g}",
                    f"{iters:.0f} steps (median)",
                    f"largest final gap {gap:.2g}; with the discount honoured {dgap:.2g}",
                ]
            )
        a = agg.get(("imitation-airl-reward", p))
        if a is not None:
            rs = a["rows"]
            steps = statistics.median(r["timesteps"] for r in rs)
            diag.append(
                [
                    "imitation-airl",
                    p,
                    f"{steps:,.0f} env steps",
                    f"{len(rs)} seeds",
                    "fixed budget",
                ]
            )
    sections.append(
        (
            "Diagnostics",
            format_table(["method", "pair", "stopping", "setting", "other"], diag)
            + "\n\nimitation's MCE IRL: Adam, learning rate "
            f"{mce['lr']:g}, stopped by its own rule (L-inf gap between the expert's and the "
            f"model's state occupancy at most {mce['linf_eps']:g}, or gradient L2 norm at most "
            f"{mce['grad_l2_eps']:g}) or after {mce['max_iter']:,} steps. The occupancies are "
            "imitation's: unnormalised, summed over the H + 1 time steps of the demonstrations' horizon. "
            "The gap 'with the discount honoured' is that of the discounted soft-optimal policy of "
            "the returned reward, one Adam step after the last gap imitation measured (as shipped, its "
            "training step measures the undiscounted policy's). "
            f"AIRL: a budget of {airl['total_timesteps']:,} environment steps of SB3 PPO per run "
            f"(it trains in whole rounds of n_envs x n_steps steps; {airl['n_envs']} "
            f"environments, n_steps {airl['ppo_n_steps']}, batch {airl['ppo_batch_size']}, learning rate "
            f"{airl['ppo_learning_rate']:g}, entropy coefficient {airl['ppo_ent_coef']:g}), a "
            f"state-only shaped reward net, demo batch {airl['demo_batch_size']}, "
            f"{airl['n_disc_updates_per_round']} discriminator updates a round, one-hot observations.",
        )
    )
    sections.append(("What the numbers say", "\n".join(prose(agg, pairs=pairs, mce_tol=mce["linf_eps"]))))
    versions = ", ".join(f"{k} {v}" for k, v in venv.items() if k not in ("distributions", "install_seconds"))
    built = venv.get("install_seconds")
    sections.append(
        (
            "The peers venv",
            f"{versions}; {venv.get('distributions', '?')} distributions. "
            + (
                f"Built in {built:.0f} s ({built / 60:.1f} min: `pip install torch==2.13.0`, then "
                "`pip install imitation==1.0.1`, on the loaded machine). "
                if built
                else ""
            )
            + f"\n\n![imitation beside the centroid]({figure})",
        )
    )
    return sections


def prose(agg: dict[tuple[str, str], dict[str, Any]], *, pairs: Sequence[str], mce_tol: float) -> list[str]:
    """Sentences generated from the numbers."""
    out = []
    for p in pairs:
        c, mce = agg.get(("centroid", p)), agg.get(("imitation-mce", p))
        if c is None or mce is None:
            continue
        reached = sum(bool(r["reached_tol"]) for r in mce["rows"])
        bits = [
            f"* `{p}`: the centroid scores {_score_cell(c)} in {_time_cell(c)}; imitation's patched MCE IRL "
            f"{_score_cell(mce)} in {_time_cell(mce)} "
            f"({_ratio(mce['seconds'], c['seconds'])} the centroid's time; it reached its tolerance on "
            f"{reached} of {mce['n']} seeds"
            + ("" if reached == mce["n"] else f", stopped at its step cap on {mce['n'] - reached}")
            + ")"
        ]
        for m, label in (
            ("maxent-sa", "the library's state-action MaxEnt"),
            ("maxent-s", "its state-only MaxEnt"),
        ):
            a = agg.get((m, p))
            if a is not None:
                bits.append(f"{label} {_score_cell(a)} in {_time_cell(a)}")
        sh = agg.get(("imitation-mce-as-shipped", p))
        if sh is not None:
            per = lambda a: ", ".join(f"{r['score']:.2f}" for r in sorted(a["rows"], key=lambda r: r["seed"]))  # noqa: E731
            dg = max(r.get("discounted_gap", float("nan")) for r in sh["rows"])
            bits.append(
                f"imitation's MCE IRL as shipped {_score_cell(sh)} in {_time_cell(sh)} (per seed: as shipped "
                f"{per(sh)}, patched {per(mce)}; by the discounted policy of its reward the shipped run's "
                f"occupancy gap is up to {dg:.2g}, against the {mce_tol:g} it reports)"
            )
        ar, ap = agg.get(("imitation-airl-reward", p)), agg.get(("imitation-airl-policy", p))
        if ar is not None and ap is not None:
            bits.append(
                f"AIRL's reward planned in M' {_score_cell(ar)} and its PPO policy replayed in M' "
                f"{_score_cell(ap)}, {_time_cell(ar)} a run"
            )
        out.append("; ".join(bits) + ".")
    return out


def plot(agg: dict[tuple[str, str], dict[str, Any]], *, pairs: Sequence[str], path: Path) -> None:
    """Two panels: transfer score ± SE and wall time (log scale), per pair and method."""
    from matplotlib.figure import Figure

    methods = [m for m in METHODS if any((m, p) in agg for p in pairs)]
    colors = {m: f"C{i}" for i, m in enumerate(methods)}
    fig = Figure(figsize=(11.5, 4.6))
    ax_s, ax_t = fig.subplots(1, 2)
    width = 0.8 / len(methods)
    x = np.arange(len(pairs))
    for i, m in enumerate(methods):
        xs = x - 0.4 + width * (i + 0.5)
        s = [agg[(m, p)]["score"] if (m, p) in agg else np.nan for p in pairs]
        e = [agg[(m, p)]["se"] if (m, p) in agg else np.nan for p in pairs]
        e = [v if np.isfinite(v) else 0.0 for v in e]
        t = [agg[(m, p)]["seconds"] if (m, p) in agg else np.nan for p in pairs]
        ax_s.bar(xs, s, width, yerr=e, color=colors[m], label=m, capsize=2)
        # A score of about 0 is a bar too short to see: mark it.
        for xi, si in zip(xs, s, strict=True):
            if np.isfinite(si) and abs(si) < 0.02:
                ax_s.plot([xi], [si], marker="o", ms=3.5, color=colors[m])
        ax_t.bar(xs, t, width, color=colors[m], label=m)
    for ax in (ax_s, ax_t):
        ax.set_xticks(x)
        ax.set_xticklabels(pairs)
    ax_s.axhline(1.0, color="0.4", lw=0.8, ls="--", label="uniform policy (1)")
    ax_s.set_ylabel("normalised suboptimality in M' (0 = oracle)")
    ax_s.set_title("Transfer score, mean ± SE over seeds (lower is better)", fontsize=10)
    ax_t.set_yscale("log")
    ax_t.set_ylabel("seconds (log scale)")
    ax_t.set_title("Wall time of each method's fit, median over seeds", fontsize=10)
    handles, labels = ax_s.get_legend_handles_labels()
    fig.legend(
        handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False, bbox_to_anchor=(0.5, 0.0)
    )
    # Methods not run on every pair, grouped by the pairs they ran on (AIRL's two rows as one).
    short = {"imitation-airl-reward": "AIRL", "imitation-airl-policy": None}
    where: dict[tuple[str, ...], list[str]] = {}
    for m in methods:
        ran = tuple(p for p in pairs if (m, p) in agg)
        if len(ran) < len(pairs) and short.get(m, m) is not None:
            where.setdefault(ran, []).append(short.get(m, m))
    note = "A dot marks a score of about 0."
    if where:
        note += (
            " Gaps: not run ("
            + "; ".join(f"{', '.join(v)} on {' and '.join(k)} only" for k, v in where.items())
            + ")."
        )
    fig.text(0.5, 0.115, note, ha="center", fontsize=8, color="0.25")
    fig.subplots_adjust(bottom=0.24, wspace=0.22)
    save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="1 seed, AIRL 3,000 steps, results/quick/")
    parser.add_argument("--seeds", type=int, default=None, help="seeds 0..N-1 (default 3; 1 with --quick)")
    parser.add_argument("--airl-steps", type=int, default=None, help="AIRL's environment steps per run")
    parser.add_argument("--out", type=Path, default=None, help="results folder")
    parser.add_argument("--venv", type=Path, default=PEERS_VENV, help="the peers venv (built when missing)")
    parser.add_argument(
        "--page-only", action="store_true", help="rewrite the page and figure from peers.json"
    )
    args = parser.parse_args(argv)
    try:
        if args.page_only:
            out = args.out or (RESULTS_DIR / "quick" if args.quick else RESULTS_DIR)
            suffix = "_quick" if args.quick else ""
            return write_page(json.loads((out / f"peers{suffix}.json").read_text()), out=out, suffix=suffix)
        return _main(args)
    except PeersError as exc:
        print(f"peers: {exc}", file=sys.stderr)
        return 2


def _main(args: argparse.Namespace) -> int:
    n_seeds = args.seeds or (1 if args.quick else 3)
    seeds = list(range(n_seeds))
    airl = dict(QUICK_AIRL if args.quick else AIRL)
    mce = dict(QUICK_MCE if args.quick else MCE)
    if args.airl_steps:
        airl["total_timesteps"] = int(args.airl_steps)
    out = args.out or (RESULTS_DIR / "quick" if args.quick else RESULTS_DIR)
    out.mkdir(parents=True, exist_ok=True)
    suffix = "_quick" if args.quick else ""
    venv = ensure_peers_venv(args.venv)
    folder = CACHE_DIR / ("peers_quick" if args.quick else "peers")
    (folder / "out").mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    prepared: list[Pair] = []
    for name, sc in PAIRS.items():
        for seed in seeds:
            print(f"library: {name} seed {seed}", flush=True)
            prepared.append(prepare(name, sc, seed, folder, quick=args.quick))
    print(f"library side: {time.perf_counter() - t0:.0f} s", flush=True)

    jobs = peer_jobs(prepared, mce=mce, airl=airl, out=folder / "out")
    t1 = time.perf_counter()
    records = run_peer_side(args.venv / "bin" / "python", jobs, folder)
    print(f"peer side: {time.perf_counter() - t1:.0f} s", flush=True)

    by_key = {(p.name, p.seed): p for p in prepared}
    rows = [r for p in prepared for r in p.rows]
    for rec in records:
        rows += score_peer(by_key[(rec["pair"], rec["seed"])], rec)
    clean = [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()} for r in rows]
    raw = {"venv": venv, "seeds": seeds, "airl": airl, "mce": mce, "rows": clean}
    write_text(out / f"peers{suffix}.json", json.dumps(raw, indent=1))
    return write_page(raw, out=out, suffix=suffix)


def write_page(raw: dict[str, Any], *, out: Path, suffix: str) -> int:
    """The page and the figure from the rows of ``peers.json``."""
    rows, venv, airl, mce, seeds = raw["rows"], raw["venv"], raw["airl"], raw["mce"], raw["seeds"]
    agg = aggregate(rows)
    pairs = list(PAIRS)
    sections = render(
        agg, pairs=pairs, seeds=seeds, venv=venv, mce=mce, airl=airl, figure=f"peers{suffix}.png"
    )
    text = write_markdown(
        out / f"peers{suffix}.md", sections, title="imitation's MCE IRL and AIRL beside the centroid"
    )
    plot(agg, pairs=pairs, path=out / f"peers{suffix}.png")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
