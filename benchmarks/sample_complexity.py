"""Sample complexity: estimation error and transfer loss against the number N of
demonstrations, beside the bounds of the sample-complexity theorems.

    .venv/bin/python benchmarks/sample_complexity.py           # N up to 3e4, 20 datasets each
    .venv/bin/python benchmarks/sample_complexity.py --quick   # N up to 3e3, 6 datasets each

Setting: a 3x3 gridworld with slip 0.2 (every state reachable, so the conditions of
``thr: centroid MCE`` and ``thr: centroid BIRL`` hold), start in the centre, reward in a
corner, gamma = 0.9, trajectories of H = S = 9 steps (the theorems ask H >= S). The
estimators count first visits only (equation ``eq: def N sa``, what the theorems
analyse), with pi_min' = the expert's smallest probability.

Measured, over independent datasets per N:
* OPT (deterministic expert): the frequency with which the estimate equals the exact
  centroid, beside ``1 - |S_E| exp(-N p_min^H)``, the probability that ``thr: sample
  OPT`` guarantees (its bound solved for delta).
* MCE, BIRL: the 90% quantile of ``||r_hat - r||_inf`` beside the epsilon that
  ``thr: sample MCE`` / ``thr: sample BIRL`` guarantee with probability 0.9 at that N.
* Transfer: planning on r_hat in the reversed grid (gamma' = 0.9), the loss
  ``max V(r) - V^{pi_hat}(r)`` under the exact centroid r, beside the bound
  ``2 epsilon(N) / (1 - gamma')`` that ``prop: bound diff r`` gives.

Each (model, N, dataset) is one job of the sweep runner (``centroid_gym.experiments.sweep``), with its
own seed, so ``--backend ray [--address ADDR] [--workers K]`` runs them on Ray and gives
the same table as the default serial run; ``--out-jobs DIR`` keeps one record per job
there and a rerun skips the jobs already done.

Writes benchmarks/results/sample_complexity.md and sample_complexity.png (``--quick``:
sample_complexity_quick.*).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import centroid_gym as cg
from centroid_gym._io import atomic_open
from centroid_gym.centroids import estimate_centroid, exact_centroid, sample_bound, visit_probability
from centroid_gym.evaluation import policy_value
from centroid_gym.experiments.sweep import add_sweep_arguments, run_sweep, sweep_options
from centroid_gym.plotting import save_figure

RESULTS = Path(__file__).resolve().parent / "results"
DELTA = 0.1
MODELS = ("opt", "mce", "birl")


def grid(reversed_: bool) -> cg.TabularModel:
    import centroid_envs  # noqa: F401  (registers the ids)
    import gymnasium as gym

    env = gym.make(
        "centroid_gym/GridWorld-v0", size=3, start=(1, 1), slip=0.2, reward=[(0, 2)], reversed=reversed_
    )
    return cg.TabularMDP.from_env(env, gamma=0.9)


def sample_demos(mdp: cg.TabularMDP, policy: np.ndarray, n: int, horizon: int, rng) -> cg.Demonstrations:
    """``n`` trajectories of ``horizon`` steps, all simulated at once from the model."""
    S, A = mdp.n_states, mdp.n_actions
    P = mdp.dense_transitions().reshape(S * A, S)
    cum_pi, cum_P = np.cumsum(policy, axis=1), np.cumsum(P, axis=1)
    s = rng.choice(S, size=n, p=np.asarray(mdp.initial))
    states, actions = np.empty((n, horizon), np.int64), np.empty((n, horizon), np.int64)
    for t in range(horizon):  # a loop over the H steps, vectorised over the n trajectories
        a = np.minimum((cum_pi[s] < rng.random((n, 1))).sum(axis=1), A - 1)
        states[:, t], actions[:, t] = s, a
        s = np.minimum((cum_P[s * A + a] < rng.random((n, 1))).sum(axis=1), S - 1)
    return cg.Demonstrations(
        states=states.ravel(),
        actions=actions.ravel(),
        episode_starts=np.arange(n + 1, dtype=np.int64) * horizon,
        n_states=S,
        n_actions=A,
    )


#: The setting, built once per process (on the driver and on each Ray worker).
_SETTING: dict = {}


def setting() -> dict:
    """Source and target models, H, the experts, p_min^H and per model its exact
    centroid, pi_min' and the best value in the target under it."""
    if not _SETTING:
        source, target = grid(False), grid(True)
        mdp, H, target_mdp = source.mdp, source.mdp.n_states, target.mdp
        experts = {
            "opt": cg.expert_policy(mdp, source.reward, model="opt"),
            "mce": cg.expert_policy(mdp, source.reward, model="mce", temperature=1.0),
            "birl": cg.expert_policy(mdp, source.reward, model="birl", temperature=1.0),
        }
        per_model = {}
        for model, pi in experts.items():
            pi_min = float(pi[cg.support(mdp, pi)].min()) if model != "opt" else 1e-6
            exact = exact_centroid(mdp, pi, model=model, pi_min=pi_min)
            best = cg.plan(target_mdp, exact.reward)
            per_model[model] = {
                "pi": pi, "pi_min": pi_min, "exact": exact,
                "v_best": policy_value(target_mdp, best, exact.reward),
                "p_min": float(visit_probability(mdp, pi, horizon=H)[cg.support(mdp, pi)].min()),
            }
        _SETTING.update(mdp=mdp, H=H, target_mdp=target_mdp, per_model=per_model)
    return _SETTING


def dataset_job(job: dict) -> dict:
    """One job: dataset ``rep`` of ``N`` trajectories for ``model``; its estimation
    error (OPT: 1.0 on exact recovery) and transfer loss."""
    model, N, rep = job["model"], int(job["N"]), int(job["rep"])
    st = setting()
    m = st["per_model"][model]
    rng = np.random.default_rng([*b"sample-complexity", MODELS.index(model), N, rep])
    demos = sample_demos(st["mdp"], m["pi"], N, st["H"], rng)
    est = estimate_centroid(demos, model=model, pi_min=m["pi_min"], first_visit=True)
    exact = m["exact"]
    if model == "opt":
        err = float(np.array_equal(est.reward, exact.reward))
    else:
        err = float(np.abs(est.reward - exact.reward).max())
    pi_hat = cg.plan(st["target_mdp"], est.reward)
    return {"err": err, "loss": float(m["v_best"] - policy_value(st["target_mdp"], pi_hat, exact.reward))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", default=str(RESULTS))
    parser.add_argument("--out-jobs", default=None, help="folder of per-job records (resumable)")
    add_sweep_arguments(parser)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    Ns = np.array([10, 30, 100, 300, 1000, 3000] + ([] if args.quick else [10000, 30000]))
    reps = 6 if args.quick else 20
    t0 = time.perf_counter()
    st = setting()
    mdp, H, target_mdp = st["mdp"], st["H"], st["target_mdp"]
    p_min = {m: st["per_model"][m]["p_min"] for m in MODELS}

    jobs = [{"model": m, "N": int(N), "rep": r} for m in MODELS for N in Ns for r in range(reps)]
    # Each dataset takes milliseconds: 10 a Ray task, or Ray's overhead per task would dominate.
    results = run_sweep(dataset_job, jobs, out_dir=args.out_jobs, progress=sys.stderr.isatty(), batch=10,
                        **sweep_options(args))
    failed = [r for r in results if not r.ok]
    if failed:
        for r in failed:
            print(f"job {r.job} failed: {r.error}", file=sys.stderr)
        return 1
    by_job = {(r.job["model"], r.job["N"]): [] for r in results}
    for r in results:
        by_job[(r.job["model"], r.job["N"])].append(r.result)

    rows, curves = [], {}
    for model in MODELS:
        pi, pi_min = st["per_model"][model]["pi"], st["per_model"][model]["pi_min"]
        exact = st["per_model"][model]["exact"]
        if model == "opt":
            n_sup = int(exact.support.sum())
            bound = np.clip(1.0 - n_sup * np.exp(-Ns * p_min[model]), 0.0, 1.0)
            eps_bound = None
        else:
            # The bound scales as 1 / sqrt(N): solve it once at epsilon = 0.5.
            n_half = sample_bound(mdp, pi, model=model, horizon=H, delta=DELTA, epsilon=0.5, pi_min=pi_min)
            eps_bound = 0.5 * np.sqrt(n_half / Ns)
        measured, loss = [], []
        for N in Ns:
            errs = [x["err"] for x in by_job[(model, int(N))]]
            losses = [x["loss"] for x in by_job[(model, int(N))]]
            measured.append(np.mean(errs) if model == "opt" else np.quantile(errs, 1 - DELTA))
            loss.append(np.quantile(losses, 1 - DELTA))
        curves[model] = (np.array(measured), np.array(loss), bound if model == "opt" else eps_bound)
        for i, N in enumerate(Ns):
            rows.append(
                (
                    model.upper(),
                    int(N),
                    f"{measured[i]:.3g}",
                    f"{(bound[i] if model == 'opt' else eps_bound[i]):.3g}",
                    f"{loss[i]:.3g}",
                    "" if eps_bound is None else f"{2 * eps_bound[i] / (1 - target_mdp.gamma):.3g}",
                )
            )

    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    m, _, b = curves["opt"]
    axes[0].plot(Ns, m, "o-", label="measured P(r_hat = r)")
    axes[0].plot(Ns, b, "--", label="thm sample OPT: 1 - |S_E| exp(-N p_min)")
    axes[0].set(xscale="log", xlabel="N trajectories", ylabel="probability", title="OPT: exact recovery")
    for model, color in (("mce", "C1"), ("birl", "C2")):
        m, loss, b = curves[model]
        axes[1].plot(Ns, m, "o-", color=color, label=f"{model.upper()} measured (90% quantile)")
        axes[1].plot(Ns, b, "--", color=color, label=f"{model.upper()} bound (delta 0.1)")
        axes[2].plot(Ns, np.maximum(loss, 1e-6), "o-", color=color, label=f"{model.upper()} measured")
        axes[2].plot(Ns, 2 * b / (1 - target_mdp.gamma), "--", color=color, label=f"{model.upper()} bound")
    axes[2].plot(Ns, np.maximum(curves["opt"][1], 1e-6), "o-", color="C0", label="OPT measured")
    axes[1].set(xscale="log", yscale="log", xlabel="N trajectories", ylabel="||r_hat - r||_inf",
                title="MCE, BIRL: estimation error")
    axes[2].set(xscale="log", yscale="log", xlabel="N trajectories", ylabel="value loss in M'",
                title="transfer loss, reversed grid (0 drawn at 1e-6)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    sfx = "_quick" if args.quick else ""  # a quick run never overwrites the full results
    save_figure(fig, out / f"sample_complexity{sfx}.png")

    head = ["model", "N", "measured", "bound", "transfer loss", "loss bound"]
    lines = [
        "# Sample complexity",
        "",
        "3x3 grid, slip 0.2, gamma 0.9, H = S = 9, first-visit counts, "
        f"{reps} datasets per N, delta = {DELTA}; p_min^H: "
        + ", ".join(f"{k.upper()} {v:.3f}" for k, v in p_min.items())
        + ". Each dataset has its own seed, so the table is the same whatever backend ran the jobs.",
        "",
        "OPT: *measured* is the frequency of exact recovery, *bound* the probability that "
        "`thr: sample OPT` guarantees. MCE, BIRL: *measured* is the 90% quantile of the sup-norm "
        "error, *bound* the epsilon the theorems guarantee with probability 0.9. *Transfer loss*: "
        "90% quantile of max V(r) - V(pi_hat; r) in the reversed grid (gamma' 0.9) under the exact "
        "centroid r; *loss bound*: 2 epsilon / (1 - gamma') from `prop: bound diff r`.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(map(str, r)) + " |" for r in rows),
        "",
    ]
    with atomic_open(out / f"sample_complexity{sfx}.md", "w") as fh:
        fh.write("\n".join(lines))
    print("\n".join(lines))
    print(f"{len(jobs)} jobs, {time.perf_counter() - t0:.1f} s in all ({args.backend})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
