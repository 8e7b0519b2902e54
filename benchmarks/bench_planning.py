"""Speed of the planners: value iteration against two peers, memory at S = 10^6, the
constrained occupancy LP on the paper's grid.

    .venv/bin/python benchmarks/bench_planning.py           # full run (most of it is the peers)
    .venv/bin/python benchmarks/bench_planning.py --quick   # small sizes, seconds
    .venv/bin/python benchmarks/bench_planning.py --part scale   # only planning at scale

Writes ``benchmarks/results/planning.md`` and ``planning.png`` (the peers, memory, the LP)
and ``planning_scale.md`` and ``planning_scale.png`` (modified policy iteration against
plain value iteration on slip grids up to 1000x1000 and a random MDP, hard and soft), and
prints the tables; ``--quick`` writes the ``*_quick`` files.

How the comparison is made fair:

* The MDP: ``S`` states, ``A = 5`` actions, 4 random successors per pair with random
  probabilities, ``gamma = 0.95``, reward ``U[0, 1]`` on ``(s, a)``, the same arrays for
  every solver (the parent builds them once and hands them to the peers' child
  processes through a file).
* Every solver is asked for the same guarantee, ``|V - V*| <= tol * max(1, max|V*|)``
  with ``tol = 1e-8``, each through its own stopping rule. ``value_iteration`` stops on
  MacQueen's bounds (``gamma / (1 - gamma) * span(V_new - V) / 2`` below that number,
  returning the midpoint of the bounds). bettermdptools stops when
  ``max|V_new - V| < theta`` and gets ``theta = tol (1 - gamma) / gamma * max(1, max|V*|)``,
  the sup-norm rule with the same guarantee (it takes about ten times more sweeps).
  mdptoolbox stops when the span of ``V_new - V`` falls below ``epsilon (1 - gamma) /
  gamma`` and gets ``epsilon = tol * max(1, max|V*|)``, but returns ``V`` without the
  midpoint shift, so its ``V`` is off by a constant (its greedy policy is not). The table
  reports the sweeps each took, each solver's actual error ``max|V - V*|`` against a
  reference solved to ``tol = 1e-12``, and whether the greedy policies agree state by state.
* mdptoolbox-hiive's ``ValueIteration(..., skip_check=True)`` computes Puterman's bound
  on the number of iterations in its constructor (a loop over states that extracts one
  column per action); that is part of what calling it costs, so its time is given split
  into construction and run, and the ratio is given both end to end (its construction
  and run against our model construction and value iteration) and for the solve alone.
  It gets per-action CSC matrices, its faster input format (the full run also times CSR).
* bettermdptools 0.9 needs numpy < 2 and gymnasium < 1.4, so it runs in a venv of its
  own under ``benchmarks/.cache/`` (created on first use) in a child process; its
  ``P[s][a] = [(prob, next, reward, done), ...]`` dict is built outside the timing, and it
  computes in float64 (``dtype=np.float64``; its default float32 cannot reach the tolerance).
* Times are medians of back-to-back repeats for our solver; each peer run is one run
  (too slow to repeat) and so are the large-size runs. The machine is shared, so the
  ratios, measured back to back in one run, are the figures to read.
* Peak memory is the child process's own ``ru_maxrss`` (whole process, interpreter and
  imports included; the import-only baseline is measured the same way).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _timing import (
    CACHE_DIR,
    RESULTS_DIR,
    fmt_bytes,
    fmt_seconds,
    format_table,
    median_time,
    run_child,
    save_figure,
    write_markdown,
)

N_ACTIONS = 5
N_SUCCESSORS = 4
GAMMA = 0.95
TOL = 1e-8
REFERENCE_TOL = 1e-12
SEED = 0
MEMORY_LIMIT = 4 * 2**30
#: The speed floors of the foundation's issue: (S, smallest end-to-end speed-up).
TOOLBOX_TARGET = (100_000, 5.0)
BETTERMDPTOOLS_TARGET = (10_000, 50.0)
LP_LIMIT_SECONDS = 0.5
BETTERMDPTOOLS_PINS = ["bettermdptools==0.9.0", "numpy<2", "gymnasium<1.4"]
BETTERMDPTOOLS_VENV = CACHE_DIR / "bettermdptools-venv"


# -- the problems ---------------------------------------------------------------------
def random_sparse_mdp(n_states: int, *, seed: int) -> dict[str, np.ndarray]:
    """CSR arrays of a random MDP, ``(S*A, S)`` with row ``s*A + a``, and ``reward: (S, A)``.

    Built directly in CSR form (no COO detour) so that S = 10^6 stays small in memory.
    """
    rng = np.random.default_rng(seed)
    n_rows = n_states * N_ACTIONS
    indices = rng.integers(0, n_states, size=n_rows * N_SUCCESSORS, dtype=np.int64).astype(np.int32)
    data = rng.random(n_rows * N_SUCCESSORS)
    data /= np.add.reduceat(data, np.arange(0, data.size, N_SUCCESSORS)).repeat(N_SUCCESSORS)
    indptr = np.arange(0, data.size + 1, N_SUCCESSORS, dtype=np.int32)
    reward = rng.random((n_states, N_ACTIONS))
    return {"indptr": indptr, "indices": indices, "data": data, "reward": reward}


def build_mdp(arrays: dict[str, np.ndarray]) -> Any:
    """The ``TabularMDP`` of :func:`random_sparse_mdp`'s arrays (uniform start)."""
    import scipy.sparse as sp

    import centroid_gym as cg

    n_states = arrays["reward"].shape[0]
    P = sp.csr_array(
        (arrays["data"], arrays["indices"], arrays["indptr"]), shape=(n_states * N_ACTIONS, n_states)
    )
    return cg.TabularMDP(P, np.full(n_states, 1.0 / n_states), GAMMA)


def grid_problem(side: int) -> tuple[Any, np.ndarray, np.ndarray]:
    """The paper's grid: ``side x side`` cells, actions left/right/up/down/stay, moves
    deterministic, walls at the border; start in the bottom-left corner, reward 1 in the
    bottom-right corner, and a forbidden wall (cost 1) down the middle column with a
    two-cell gap at the top, so that the constraint forces a detour.
    Returns ``(mdp, reward, cost)``."""
    import scipy.sparse as sp

    import centroid_gym as cg

    S = side * side
    row, col = np.divmod(np.arange(S), side)
    moves = np.array([(0, -1), (0, 1), (-1, 0), (1, 0), (0, 0)])
    next_row = np.clip(row[:, None] + moves[:, 0], 0, side - 1)
    next_col = np.clip(col[:, None] + moves[:, 1], 0, side - 1)
    successor = (next_row * side + next_col).ravel()  # (S*A,), row s*A + a
    P = sp.csr_array(
        (np.ones(S * N_ACTIONS), successor, np.arange(S * N_ACTIONS + 1)), shape=(S * N_ACTIONS, S)
    )
    mdp = cg.TabularMDP(P, np.eye(1, S, (side - 1) * side).ravel(), GAMMA)
    reward = np.zeros((S, N_ACTIONS))
    reward[S - 1] = 1.0
    forbidden = (col == side // 2) & (row >= 2)
    cost = np.repeat(forbidden[:, None].astype(np.float64), N_ACTIONS, axis=1)
    return mdp, reward, cost


# -- our side -------------------------------------------------------------------------
def solve_ours(arrays: dict[str, np.ndarray], *, repeats: int) -> dict[str, Any]:
    """Median times of building the model and of value iteration, with the results."""
    import centroid_gym as cg

    build_s, mdp = median_time(lambda: build_mdp(arrays), repeats=repeats)
    vi_s, (V, Q) = median_time(lambda: cg.value_iteration(mdp, arrays["reward"], tol=TOL), repeats=repeats)
    V_ref, Q_ref = cg.value_iteration(mdp, arrays["reward"], tol=REFERENCE_TOL)
    return {
        "build_s": build_s,
        "vi_s": vi_s,
        "V": V,
        "policy": cg.greedy_policy(Q).argmax(axis=1),
        "V_ref": V_ref,
        "policy_ref": cg.greedy_policy(Q_ref).argmax(axis=1),
        "scale": max(1.0, float(np.abs(V_ref).max())),
    }


def sweeps_of(arrays: dict[str, np.ndarray], tol: float) -> int:
    """Sweeps value iteration from zero takes under the rule ``value_iteration(tol=tol)``
    applies (MacQueen's bounds: stop when ``gamma / (1 - gamma) * span(V_new - V) / 2 <=
    tol * max(1, max|V|)``); the function itself does not report its sweeps."""
    mdp = build_mdp(arrays)
    r = arrays["reward"]
    k = GAMMA / (1 - GAMMA)
    V = np.zeros(mdp.n_states)
    for sweep in range(1, 100_000):
        V_new = (r + GAMMA * mdp.expected_next(V)).max(axis=1)
        diff = V_new - V
        V = V_new
        if k * (diff.max() - diff.min()) / 2 <= tol * max(1.0, np.abs(V).max()):
            return sweep
    raise RuntimeError("value iteration did not converge")


def plain_sweeps(arrays: dict[str, np.ndarray], threshold: float) -> int:
    """Sweeps plain value iteration takes to change ``V`` by at most ``threshold`` in
    sup-norm: the rule bettermdptools applies, used to size its iteration budget."""
    mdp = build_mdp(arrays)
    r = arrays["reward"]
    V = np.zeros(mdp.n_states)
    for sweep in range(1, 100_000):
        V_new = (r + GAMMA * mdp.expected_next(V)).max(axis=1)
        delta = np.abs(V_new - V).max()
        V = V_new
        if delta <= threshold * max(1.0, np.abs(V).max()):
            return sweep
    raise RuntimeError("value iteration did not converge")


# -- children (run in their own processes) ----------------------------------------------
def child_toolbox(data: Path, out: Path, epsilon: float, fmt: str) -> dict[str, Any]:
    """mdptoolbox-hiive's ValueIteration on the saved arrays."""
    import time

    import scipy.sparse as sp
    from hiive.mdptoolbox.mdp import ValueIteration

    arrays = dict(np.load(data))
    S = arrays["reward"].shape[0]
    P = sp.csr_matrix((arrays["data"], arrays["indices"], arrays["indptr"]), shape=(S * N_ACTIONS, S))
    kind = sp.csc_matrix if fmt == "csc" else sp.csr_matrix
    per_action = [kind(P[a::N_ACTIONS]) for a in range(N_ACTIONS)]  # (S, S) each
    start = time.perf_counter()
    vi = ValueIteration(per_action, arrays["reward"], GAMMA, epsilon=epsilon, skip_check=True)
    construct_s = time.perf_counter() - start
    start = time.perf_counter()
    vi.run()
    run_s = time.perf_counter() - start
    np.savez(out, V=np.asarray(vi.V, dtype=np.float64), policy=np.asarray(vi.policy, dtype=np.int64))
    return {"construct_s": construct_s, "run_s": run_s, "sweeps": int(vi.iter)}


def child_bettermdptools(data: Path, out: Path, theta: float, n_iters: int) -> dict[str, Any]:
    """bettermdptools' value iteration (the loop version and the vectorised one)."""
    import time

    from bettermdptools.algorithms.planner import Planner

    arrays = dict(np.load(data))
    S = arrays["reward"].shape[0]
    indptr, indices, probs, reward = arrays["indptr"], arrays["indices"], arrays["data"], arrays["reward"]
    P = {
        s: {
            a: [
                (float(probs[k]), int(indices[k]), float(reward[s, a]), False)
                for k in range(indptr[s * N_ACTIONS + a], indptr[s * N_ACTIONS + a + 1])
            ]
            for a in range(N_ACTIONS)
        }
        for s in range(S)
    }
    planner = Planner(P)
    result: dict[str, Any] = {}
    saved = {}
    for name in ("value_iteration", "value_iteration_vectorized"):
        start = time.perf_counter()
        V, V_track, pi = getattr(planner, name)(gamma=GAMMA, n_iters=n_iters, theta=theta, dtype=np.float64)
        result[f"{name}_s"] = time.perf_counter() - start
        # V_track holds every sweep's V, zero rows after the last one.
        result[f"{name}_sweeps"] = int(np.flatnonzero(np.abs(V_track).sum(axis=1) > 0).max())
        saved[f"{name}_V"] = np.asarray(V, dtype=np.float64)
        saved[f"{name}_policy"] = np.array([pi[s] for s in range(S)], dtype=np.int64)
    np.savez(out, **saved)
    return result


def child_large(n_states: int) -> dict[str, Any]:
    """Generate, build and solve one large MDP; the parent reads this process's peak RSS."""
    import time

    import centroid_gym as cg

    start = time.perf_counter()
    arrays = random_sparse_mdp(n_states, seed=SEED)
    generate_s = time.perf_counter() - start
    start = time.perf_counter()
    mdp = build_mdp(arrays)
    del arrays["data"], arrays["indices"], arrays["indptr"]  # the model holds its own copy
    build_s = time.perf_counter() - start
    start = time.perf_counter()
    V, Q = cg.value_iteration(mdp, arrays["reward"], tol=TOL)
    vi_s = time.perf_counter() - start
    # A wrong solver fails this: the Bellman residual must be within the tolerance.
    residual = float(np.abs(Q.max(axis=1) - V).max())
    return {
        "generate_s": generate_s,
        "build_s": build_s,
        "vi_s": vi_s,
        "residual": residual,
        "scale": float(np.abs(V).max()),
    }


def child_baseline() -> dict[str, Any]:
    """Import what :func:`child_large` imports and nothing more (baseline memory)."""
    import scipy.sparse  # noqa: F401

    import centroid_gym  # noqa: F401

    return {}


def run_child_json(argv: list[str], *, timeout: float | None) -> tuple[dict[str, Any] | None, Any]:
    """Run a child that prints one JSON object last; return it (None on failure) and the run."""
    run = run_child(argv, timeout=timeout)
    if run.timed_out or run.returncode != 0:
        return None, run
    return json.loads(run.stdout.strip().splitlines()[-1]), run


def child_failure(run: Any) -> str:
    """A short reason a child gave no result."""
    if run.timed_out:
        return f"not finished in {run.seconds:.0f} s (killed)"
    tail = (run.stderr.strip().splitlines() or ["no output"])[-1]
    return f"failed (exit {run.returncode}): {tail[:120]}"


# -- the peers' environments -----------------------------------------------------------
def bettermdptools_python() -> tuple[Path | None, str]:
    """The interpreter of the bettermdptools venv (created on first use), or why not."""
    python = BETTERMDPTOOLS_VENV / "bin" / "python"
    check = [str(python), "-c", "import bettermdptools, numpy; print(numpy.__version__)"]
    if python.exists() and subprocess.run(check, capture_output=True).returncode == 0:
        return python, "existing venv"
    print(f"creating {BETTERMDPTOOLS_VENV} for bettermdptools (once) ...", flush=True)
    made = subprocess.run(
        [sys.executable, "-m", "venv", "--clear", str(BETTERMDPTOOLS_VENV)], capture_output=True
    )
    if made.returncode == 0:
        made = subprocess.run(
            [str(python), "-m", "pip", "install", "--quiet", *BETTERMDPTOOLS_PINS], capture_output=True
        )
    if made.returncode != 0 or subprocess.run(check, capture_output=True).returncode != 0:
        tail = made.stderr.decode(errors="replace").strip().splitlines()[-1:] or ["?"]
        return None, f"could not install {' '.join(BETTERMDPTOOLS_PINS)}: {tail[0][:120]}"
    return python, "venv created"


def have_toolbox() -> bool:
    """Whether mdptoolbox-hiive (the ``bench`` extra) is installed here."""
    try:
        import hiive.mdptoolbox.mdp  # noqa: F401
    except ImportError:
        return False
    return True


# -- sections ---------------------------------------------------------------------------
def verdict(size: int, speedup: float | None, target: tuple[int, float]) -> str:
    """``>= 5x: met`` at the target's size (``-`` elsewhere)."""
    if size != target[0]:
        return "-"
    if speedup is None:
        return f">= {target[1]:g}x: not measured"
    return f">= {target[1]:g}x: {'met' if speedup >= target[1] else 'NOT met'}"


def error(V: np.ndarray, V_ref: np.ndarray) -> str:
    """``max|V - V*|``, and the error up to a constant shift when that is much smaller
    (a span stopping rule only pins ``V`` down up to a constant)."""
    diff = V - V_ref
    full, shifted = float(np.abs(diff).max()), float(diff.max() - diff.min()) / 2
    return f"{full:.1e}" if shifted > full / 10 else f"{full:.1e} ({shifted:.1e} up to a constant)"


def agree(policy: np.ndarray, other: np.ndarray) -> str:
    """``yes`` or how many states differ."""
    differ = int((np.asarray(policy) != np.asarray(other)).sum())
    return "yes" if differ == 0 else f"no ({differ} states differ)"


def vs_toolbox(sizes: list[int], formats: dict[int, list[str]], *, repeats: int, timeout: float):
    headers = [
        "S",
        "solver",
        "build / construct",
        "solve / run",
        "total",
        "sweeps",
        "sup error vs V*",
        "greedy policy = reference's",
        "speed-up total",
        "speed-up solve",
        "target",
    ]
    rows, plot = [], []
    for S in sizes:
        arrays = random_sparse_mdp(S, seed=SEED)
        ours = solve_ours(arrays, repeats=repeats)
        sweeps = sweeps_of(arrays, TOL)
        ours_total = ours["build_s"] + ours["vi_s"]
        rows.append(
            [
                S,
                "centroid_gym.value_iteration",
                fmt_seconds(ours["build_s"]),
                fmt_seconds(ours["vi_s"]),
                fmt_seconds(ours_total),
                sweeps,
                error(ours["V"], ours["V_ref"]),
                agree(ours["policy"], ours["policy_ref"]),
                "1",
                "1",
                "-",
            ]
        )
        plot.append((S, "centroid-gym value_iteration", ours["vi_s"]))
        data = CACHE_DIR / f"mdp_{S}.npz"
        data.parent.mkdir(parents=True, exist_ok=True)
        np.savez(data, **arrays)
        for fmt in formats.get(S, ["csc"]):
            out = CACHE_DIR / f"toolbox_{S}_{fmt}.npz"
            res, run = run_child_json(
                [
                    sys.executable,
                    __file__,
                    "--child",
                    "toolbox",
                    "--data",
                    str(data),
                    "--out",
                    str(out),
                    "--epsilon",
                    repr(TOL * ours["scale"]),
                    "--format",
                    fmt,
                ],
                timeout=timeout,
            )
            name = f"mdptoolbox-hiive ValueIteration ({fmt.upper()} input)"
            if res is None:
                rows.append(
                    [
                        S,
                        name,
                        child_failure(run),
                        "-",
                        f"> {run.seconds:.0f} s" if run.timed_out else "-",
                        "-",
                        "-",
                        "-",
                        f">= {run.seconds / ours_total:.0f}" if run.timed_out else "-",
                        "-",
                        verdict(S, run.seconds / ours_total if run.timed_out else None, TOOLBOX_TARGET),
                    ]
                )
                continue
            got = np.load(out)
            total = res["construct_s"] + res["run_s"]
            rows.append(
                [
                    S,
                    name,
                    fmt_seconds(res["construct_s"]),
                    fmt_seconds(res["run_s"]),
                    fmt_seconds(total),
                    res["sweeps"],
                    error(got["V"], ours["V_ref"]),
                    agree(got["policy"], ours["policy_ref"]),
                    f"{total / ours_total:.0f}",
                    f"{res['run_s'] / ours['vi_s']:.2f}",
                    verdict(S, total / ours_total, TOOLBOX_TARGET),
                ]
            )
            plot.append((S, f"mdptoolbox-hiive, {fmt.upper()} (construction + run)", total))
        data.unlink()
    return headers, rows, plot


def vs_bettermdptools(size: int, *, repeats: int, timeout: float):
    headers = [
        "S",
        "solver",
        "solve",
        "sweeps",
        "sup error vs V*",
        "greedy policy = reference's",
        "speed-up",
        "target",
    ]
    arrays = random_sparse_mdp(size, seed=SEED)
    ours = solve_ours(arrays, repeats=repeats)
    sweeps = sweeps_of(arrays, TOL)
    rows = [
        [
            size,
            "centroid_gym.value_iteration",
            fmt_seconds(ours["vi_s"]),
            sweeps,
            error(ours["V"], ours["V_ref"]),
            agree(ours["policy"], ours["policy_ref"]),
            "1",
            "-",
        ]
    ]
    plot = [(size, "centroid-gym value_iteration", ours["vi_s"])]
    python, how = bettermdptools_python()
    if python is None:
        rows.append(
            [size, "bettermdptools", how, "-", "-", "-", "-", verdict(size, None, BETTERMDPTOOLS_TARGET)]
        )
        return headers, rows, plot, how
    data, out = CACHE_DIR / f"mdp_{size}.npz", CACHE_DIR / f"bettermdptools_{size}.npz"
    np.savez(data, **arrays)
    theta = TOL * (1 - GAMMA) / GAMMA * ours["scale"]
    res, run = run_child_json(
        [
            str(python),
            __file__,
            "--child",
            "bettermdptools",
            "--data",
            str(data),
            "--out",
            str(out),
            "--theta",
            repr(theta),
            "--n-iters",
            str(plain_sweeps(arrays, TOL * (1 - GAMMA) / GAMMA) + 200),
        ],
        timeout=timeout,
    )
    data.unlink()
    if res is None:
        rows.append(
            [
                size,
                "bettermdptools",
                child_failure(run),
                "-",
                "-",
                "-",
                "-",
                verdict(size, None, BETTERMDPTOOLS_TARGET),
            ]
        )
        return headers, rows, plot, how
    got = np.load(out)
    for name in ("value_iteration", "value_iteration_vectorized"):
        t = res[f"{name}_s"]
        rows.append(
            [
                size,
                f"bettermdptools Planner.{name} (own venv)",
                fmt_seconds(t),
                res[f"{name}_sweeps"],
                error(got[f"{name}_V"], ours["V_ref"]),
                agree(got[f"{name}_policy"], ours["policy_ref"]),
                f"{t / ours['vi_s']:.0f}",
                # The floor is set against its value_iteration; the vectorised one is shown beside it.
                verdict(size, t / ours["vi_s"], BETTERMDPTOOLS_TARGET) if name == "value_iteration" else "-",
            ]
        )
        plot.append((size, f"bettermdptools Planner.{name}", t))
    return headers, rows, plot, how


def large(size: int, *, timeout: float):
    headers = [
        "S",
        "nonzeros",
        "generate",
        "build model",
        "value iteration",
        "Bellman residual",
        "peak memory (process)",
        "within 4 GiB",
    ]
    base, base_run = run_child_json([sys.executable, __file__, "--child", "baseline"], timeout=timeout)
    res, run = run_child_json(
        [sys.executable, __file__, "--child", "large", "--size", str(size)], timeout=timeout
    )
    nnz = size * N_ACTIONS * N_SUCCESSORS
    if res is None:
        return headers, [[size, nnz, child_failure(run), "-", "-", "-", "-", "-"]], None
    rows = [
        [
            size,
            f"{nnz:.1e}",
            fmt_seconds(res["generate_s"]),
            fmt_seconds(res["build_s"]),
            fmt_seconds(res["vi_s"]),
            f"{res['residual']:.1e} (scale {res['scale']:.1f})",
            fmt_bytes(run.peak_rss_bytes),
            "yes" if run.peak_rss_bytes <= MEMORY_LIMIT else "NO",
        ]
    ]
    note = (
        f"import-only baseline of the same process: {fmt_bytes(base_run.peak_rss_bytes)}"
        if base is not None
        else ""
    )
    return headers, rows, (res, run.peak_rss_bytes, note)


def lp_section(sides: list[int], *, repeats: int):
    import centroid_gym as cg

    headers = [
        "grid",
        "S",
        "S*A",
        "plan(cost=, budget=0)",
        "under 0.5 s",
        "occupancy on forbidden cells",
        "V(mu0) constrained",
        "V(mu0) unconstrained",
    ]
    rows, plot = [], []
    for side in sides:
        mdp, reward, cost = grid_problem(side)

        def solve(mdp=mdp, reward=reward, cost=cost):
            return cg.plan(mdp, reward, cost=cost, budget=0.0)

        seconds, pi = median_time(solve, repeats=repeats)
        d = cg.occupancy(mdp, pi)
        free = cg.plan(mdp, reward)
        value = float(np.sum(d * reward) / (1 - GAMMA))
        value_free = float(np.sum(cg.occupancy(mdp, free) * reward) / (1 - GAMMA))
        rows.append(
            [
                f"{side}x{side}",
                mdp.n_states,
                mdp.n_states * N_ACTIONS,
                fmt_seconds(seconds),
                ("yes" if seconds < LP_LIMIT_SECONDS else "no") if side == 10 else "-",
                f"{float(d[cost[:, 0] > 0].sum()):.1e}",
                f"{value:.4g}",
                f"{value_free:.4g}",
            ]
        )
        plot.append((f"{side}x{side}", seconds))
    return headers, rows, plot


# -- planning at scale: modified policy iteration against plain value iteration ------------
SLIP = 0.2
SCALE_TOL = 1e-8
TEMPERATURE = 0.1
#: The issue's targets at gamma = 0.99 on the 300x300 slip grid: speed-up over the plain loop.
SCALE_TARGETS = {"hard": 5.0, "soft": 3.0}
SCALE_VALUE_RTOL = 1e-6


def slip_grid(side: int, gamma: float) -> tuple[Any, np.ndarray]:
    """A ``side x side`` grid, actions left/right/up/down/stay; the chosen move happens with
    probability ``1 - SLIP``, otherwise a uniformly random one of the five (walls block);
    the bottom-right corner is a terminal goal and reaching it pays 1 (``r(s, a) = P(goal |
    s, a)``). Built directly in CSR. Returns ``(mdp, reward)``."""
    import scipy.sparse as sp

    import centroid_gym as cg

    S, A = side * side, N_ACTIONS
    row, col = np.divmod(np.arange(S), side)
    moves = np.array([(0, -1), (0, 1), (-1, 0), (1, 0), (0, 0)])
    nxt = np.clip(row[:, None] + moves[:, 0], 0, side - 1) * side + np.clip(
        col[:, None] + moves[:, 1], 0, side - 1
    )
    goal = S - 1
    nxt[goal] = goal  # terminal: every action loops
    # Row s*A + a: the intended successor, then the A slip successors.
    cols = np.concatenate([nxt[:, :, None], np.broadcast_to(nxt[:, None, :], (S, A, A))], axis=2)
    w = np.concatenate([np.full((S, A, 1), 1 - SLIP), np.full((S, A, A), SLIP / A)], axis=2)
    P = sp.csr_array((w.ravel(), cols.ravel(), np.arange(0, S * A * (A + 1) + 1, A + 1)), shape=(S * A, S))
    P.sum_duplicates()
    terminal = np.zeros(S, dtype=bool)
    terminal[goal] = True
    reward = (cols == goal).astype(np.float64).__mul__(w).sum(axis=2)
    reward[goal] = 0.0
    return cg.TabularMDP(P, np.eye(1, S, 0).ravel(), gamma, terminal=terminal), reward


def plain_loop(mdp: Any, r: np.ndarray, tol: float, lam: float | None) -> tuple[np.ndarray, int]:
    """The plain stacked-CSR loop: ``V <- max_a (r + gamma P V)`` (soft: log-sum-exp with
    ``.max``/``.sum`` over axis 1, terminal states pinned at 0), MacQueen's stopping rule
    (soft with terminal states: the contraction bound), the midpoint returned."""
    P, S, A, g = mdp.P, mdp.n_states, mdp.n_actions, mdp.gamma
    r = np.where(mdp.terminal[:, None], 0.0, r)
    live = ~mdp.terminal
    pinned = lam is not None and not live.all()
    k, V = g / (1 - g), np.zeros(S)
    for sweep in range(1, 10**6):
        Q = r + g * (P @ V).reshape(S, A)
        m = Q.max(axis=1)
        if lam is None:
            V_new = m
        else:
            V_new = m + lam * np.log(np.exp((Q - m[:, None]) / lam).sum(axis=1))
            V_new = np.where(live, V_new, 0.0) if pinned else V_new
        diff = V_new - V
        V = V_new
        lo, hi = float(diff.min()), float(diff.max())
        bound = k * max(-lo, hi) if pinned else k * (hi - lo) / 2
        if bound <= tol * max(1.0, float(np.abs(V).max())):
            return (V if pinned else V + k * (hi + lo) / 2), sweep
    raise RuntimeError("the plain loop did not converge")


def before_loop(mdp: Any, r: np.ndarray, tol: float, lam: float | None) -> tuple[np.ndarray, int]:
    """The value iteration of the previous release (column-wise maxima, the row sum as a
    product with ones), kept here verbatim in substance for the comparison."""
    S, A, g = mdp.n_states, mdp.n_actions, mdp.gamma
    r = np.where(mdp.terminal[:, None], 0.0, r)
    live = ~mdp.terminal
    pinned = lam is not None and not live.all()

    def row_max(Q: np.ndarray) -> np.ndarray:
        m = Q[:, 0].copy()
        for a in range(1, Q.shape[1]):
            np.maximum(m, Q[:, a], out=m)
        return m

    def backup(Q: np.ndarray) -> np.ndarray:
        if lam is None:
            return row_max(Q)
        m = row_max(Q)
        out = m + lam * np.log(np.exp((Q - m[:, None]) / lam) @ np.ones(A))
        return np.where(live, out, 0.0) if pinned else out

    k, V = g / (1 - g), np.zeros(S)
    for sweep in range(1, 10**6):
        V_new = backup(r + g * mdp.expected_next(V))
        diff = V_new - V
        V = V_new
        lo, hi = float(diff.min()), float(diff.max())
        scale = tol * max(1.0, float(np.abs(V).max()))
        if pinned:
            if k * max(-lo, hi) <= scale:
                return V, sweep
        elif k * (hi - lo) / 2 <= scale:
            return V + k * (hi + lo) / 2, sweep
    raise RuntimeError("value iteration did not converge")


def new_planner(mdp: Any, r: np.ndarray, tol: float, lam: float | None, **kw: Any) -> np.ndarray:
    """``value_iteration`` or ``soft_value_iteration`` with ``kw``: its values."""
    import centroid_gym as cg

    if lam is None:
        return cg.value_iteration(mdp, r, tol=tol, **kw)[0]
    return cg.soft_value_iteration(mdp, r, temperature=lam, tol=tol, **kw)[0]


def count_sweeps(mdp: Any, r: np.ndarray, tol: float, lam: float | None, method: str, dtype: Any) -> int:
    """Sweeps (of ``P`` or of a policy's matrix) the planner's loop takes (untimed rerun)."""
    from centroid_gym import planning

    r = np.where(mdp.terminal[:, None], 0.0, r)
    dt = np.dtype(dtype)
    V, total = np.zeros(mdp.n_states), 0
    left = 10**6
    if dt == np.float32:
        V, total, _, _ = planning._sweeps(
            mdp, r, lam=lam, tol=tol, max_iter=left, method=method, V=V, dtype=dt, give_up_on_stall=True
        )
        V = V.astype(np.float64)
    _, used, _, _ = planning._sweeps(
        mdp, r, lam=lam, tol=tol, max_iter=left, method=method, V=V, dtype=np.dtype(np.float64)
    )
    return total + used


def scale_problems(quick: bool, target_only: bool = False) -> list[tuple[str, float, Any]]:
    """``(name, gamma, builder)`` of the problems, small in the quick run; with
    ``target_only`` the 300x300 grid at gamma 0.99 alone."""
    side, big, n_random = (60, 150, 10_000) if quick else (300, 1000, 100_000)
    if target_only:
        return [(f"{side}x{side} slip grid", 0.99, lambda: slip_grid(side, 0.99))]
    problems: list[tuple[str, float, Any]] = [
        (f"{side}x{side} slip grid", g, (lambda g=g: slip_grid(side, g))) for g in (0.9, 0.99, 0.999)
    ]
    problems.append((f"{big}x{big} slip grid", 0.99, lambda: slip_grid(big, 0.99)))

    def rand() -> tuple[Any, np.ndarray]:
        arrays = random_sparse_mdp(n_random, seed=SEED)
        return build_mdp(arrays).with_gamma(0.99), arrays["reward"]

    problems.append((f"random MDP, S = {n_random:,}", 0.99, rand))
    return problems


def at_scale(
    quick: bool, *, repeats: int, target_only: bool = False
) -> tuple[list[str], list[list[Any]], list[tuple[str, str, str, float]]]:
    """Every problem, hard and soft, each planner: sweeps, time, speed-ups, value error."""
    from centroid_gym.planning import float32_min_tol

    headers = [
        "problem",
        "S",
        "nonzeros",
        "gamma",
        "backup",
        "planner",
        "sweeps",
        "time",
        "speed-up vs plain loop",
        "speed-up vs before",
        "max rel. diff. vs plain",
        "target",
    ]
    rows, plot = [], []
    target_problem = "300x300 slip grid"
    for name, gamma, build in scale_problems(quick, target_only):
        mdp, r = build()
        for backup, lam in (("hard", None), ("soft", TEMPERATURE)):
            t_plain, (V_plain, n_plain) = median_time(
                partial(plain_loop, mdp, r, SCALE_TOL, lam), repeats=repeats
            )
            t_before, (V_before, n_before) = median_time(
                partial(before_loop, mdp, r, SCALE_TOL, lam), repeats=repeats
            )
            f32_tol = float32_min_tol(gamma)
            runs = [
                ("plain stacked-CSR loop", t_plain, V_plain, n_plain, SCALE_TOL),
                ("before (previous value_iteration)", t_before, V_before, n_before, SCALE_TOL),
            ]
            planners = [
                ('method="vi"', "vi", np.float64, SCALE_TOL),
                ('method="mpi"', "mpi", np.float64, SCALE_TOL),
                ('method="auto" (default)', "auto", np.float64, SCALE_TOL),
                (f'"auto", float32, tol {f32_tol:.1g}', "auto", np.float32, f32_tol),
            ]
            for label, method, dtype, tol in planners[2:] if target_only else planners:
                t, V = median_time(
                    partial(new_planner, mdp, r, tol, lam, method=method, dtype=dtype), repeats=repeats
                )
                runs.append((label, t, V, count_sweeps(mdp, r, tol, lam, method, dtype), tol))
            scale = max(1.0, float(np.abs(V_plain).max()))
            for label, t, V, n, _ in runs:
                diff = float(np.abs(V - V_plain).max()) / scale
                target = "-"
                if name == target_problem and gamma == 0.99 and label.startswith('method="auto"'):
                    ok = t_plain / t >= SCALE_TARGETS[backup] and diff <= SCALE_VALUE_RTOL
                    target = (
                        f">= {SCALE_TARGETS[backup]:g}x, {SCALE_VALUE_RTOL:g}: {'met' if ok else 'NOT met'}"
                    )
                rows.append(
                    [
                        name,
                        mdp.n_states,
                        f"{mdp.P.nnz:.2g}",
                        gamma,
                        backup,
                        label,
                        n,
                        fmt_seconds(t),
                        f"{t_plain / t:.2f}",
                        f"{t_before / t:.2f}",
                        f"{diff:.1e}",
                        target,
                    ]
                )
                plot.append((f"{name}\ngamma {gamma:g}", backup, label, t))
            print(format_table(headers, rows[-len(runs) :]), flush=True)
    return headers, rows, plot


def scale_prose(rows: list[list[Any]], quick: bool) -> str:
    """The paragraph quoting the measured ratios of the target problem (or of the quick one)."""
    side = "60x60" if quick else "300x300"
    found = {(row[4], row[5]): row for row in rows if row[0] == f"{side} slip grid" and row[3] == 0.99}
    parts = []
    for backup in ("hard", "soft"):
        auto = found.get((backup, 'method="auto" (default)'))
        plain = found.get((backup, "plain stacked-CSR loop"))
        if auto and plain:
            parts.append(
                f"{backup}: {auto[8]}x the plain loop and {auto[9]}x the previous value iteration "
                f"({auto[6]} sweeps against {plain[6]}, values within {auto[10]} of the plain loop's)"
            )
    lead = f"On the {side} slip grid at gamma = 0.99 the default planner ran " + "; ".join(parts) + "."
    return (
        lead + " A sweep of modified policy iteration is mostly an evaluation sweep of the current "
        "policy's own S x S matrix (A times fewer nonzeros than P, no maximum, no exponentials); "
        "the error bound is checked after each full backup, so the guarantee is value iteration's. "
        '"auto" runs value iteration and switches once the bound\'s recent rate of decrease predicts '
        "many more sweeps, so on the well-mixing random MDP it stays value iteration. "
        "float32 rows run at the smallest tolerance float32 accepts there (4 * 2^-23 / (1 - gamma)) and "
        "are certified in float64, so they are not comparable one to one with the tol-1e-8 rows."
    )


def scale_figure(plot: list[tuple[str, str, str, float]], path: Path) -> None:
    """Seconds per planner (log scale), one group of bars per problem, hard and soft."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    problems = list(dict.fromkeys(p for p, _, _, _ in plot))
    labels = list(dict.fromkeys(lab for _, _, lab, _ in plot))
    fig, axes = plt.subplots(2, 1, figsize=(11, 8), sharex=True)
    width = 0.8 / len(labels)
    for ax, backup in zip(axes, ("hard", "soft"), strict=True):
        for j, label in enumerate(labels):
            times = {p: t for p, b, lab, t in plot if b == backup and lab == label}
            xs = [i + (j - (len(labels) - 1) / 2) * width for i, p in enumerate(problems) if p in times]
            ax.bar(xs, [times[p] for p in problems if p in times], width, label=label)
        ax.set_yscale("log")
        ax.set_ylabel("seconds (log)")
        title = "max" if backup == "hard" else f"soft max, temperature {TEMPERATURE:g}"
        ax.set_title(f"{backup} Bellman backup ({title}), tol {SCALE_TOL:g} unless noted")
        ax.grid(True, axis="y", which="major", alpha=0.3)
    axes[1].set_xticks(range(len(problems)), problems, fontsize=8)
    axes[0].legend(fontsize=8, ncol=3, loc="upper left")
    save_figure(fig, path)
    plt.close(fig)


# -- the figure ---------------------------------------------------------------------------
def figure(vi_points: list[tuple[int, str, float]], lp_points: list[tuple[str, float]], path: Path) -> None:
    """Time against S per solver (log-log), and the LP times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
    series: dict[str, dict[int, float]] = {}
    for size, name, seconds in vi_points:
        series.setdefault(name, {}).setdefault(size, seconds)  # first measurement of a size wins
    for name, points in series.items():
        sizes = sorted(points)
        ax.plot(sizes, [points[s] for s in sizes], marker="o", label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("S (states)")
    ax.set_ylabel("seconds")
    ax.set_title(f"value iteration: A = {N_ACTIONS}, {N_SUCCESSORS} successors, gamma = {GAMMA}, tol {TOL:g}")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    bx.bar([g for g, _ in lp_points], [t for _, t in lp_points], color="tab:green")
    bx.axhline(LP_LIMIT_SECONDS, color="gray", linestyle="--", linewidth=1, label="0.5 s (10x10 target)")
    bx.set_yscale("log")
    bx.set_title("constrained occupancy LP (HiGHS)")
    bx.set_ylabel("seconds")
    bx.legend(fontsize=8)
    save_figure(fig, path)
    plt.close(fig)


# -- main ---------------------------------------------------------------------------------
def machine_line(load_start: float) -> str:
    """Processor, cores, load averages and versions."""
    import scipy

    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores shared with other "
        f"jobs (load average {load_start:.1f} at the start, {os.getloadavg()[0]:.1f} at the end); "
        f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}"
    )


def scale_main(quick: bool, target_only: bool = False) -> None:
    """The planning-at-scale part: table, prose, markdown and figure."""
    load_start = os.getloadavg()[0]
    headers, rows, plot = at_scale(quick, repeats=3 if quick else 1, target_only=target_only)
    table = format_table(headers, rows)
    prose = scale_prose(rows, quick)
    print(f"\n{table}\n\n{prose}", flush=True)
    method = (
        f"Every planner is asked for |V - V*| <= tol * max(1, max|V*|) with tol = {SCALE_TOL:g} (the float32 "
        "rows: the smallest tolerance float32 accepts, 4 * 2^-23 / (1 - gamma)). The plain loop is "
        "V <- max_a(r + gamma P V) on the stacked (S*A, S) CSR matrix with numpy's axis-1 reductions; "
        '"before" is the previous value_iteration (column-wise maxima); both stop on MacQueen\'s bounds '
        "(soft planning with a terminal state, which is pinned at 0: the contraction bound). "
        f"Soft planning uses temperature {TEMPERATURE:g}. The grids: actions left/right/up/down/stay, the "
        f"chosen move with probability {1 - SLIP:g}, otherwise a uniform random one of the five, a "
        "terminal goal in the bottom-right corner paying 1 on arrival. The random MDP: 4 random "
        "successors per pair, reward U[0, 1]. Sweeps count full backups and the cheaper evaluation "
        "sweeps alike. Max rel. diff. is max|V - V_plain| / max(1, max|V_plain|). Times: "
        f"{'median of 3 runs' if quick else 'one run each'}, back to back on a shared machine, so read "
        "the ratios. A two-thread product (rows split in halves, scipy releases the GIL) is not used: "
        "scipy has no threaded sparse product of its own, and on two shared cores the gain measures "
        "the scheduler's share more than the product."
    )
    if target_only:
        prose += (
            " This run measured the target problem alone (--target-only: the plain loop, the previous "
            'value iteration, "auto" and float32), not the other grids and the random MDP.'
        )
    sections = [
        ("Modified policy iteration against plain value iteration", table + "\n\n" + prose),
        ("Method", method + f"\n\nMachine: {machine_line(load_start)}."),
    ]
    stem = "planning_scale_quick" if quick else "planning_scale"
    write_markdown(
        RESULTS_DIR / f"{stem}.md", sections, title=f"Planning at scale{' (quick)' if quick else ''}"
    )
    scale_figure(plot, RESULTS_DIR / f"{stem}.png")
    print(f"\nwrote {RESULTS_DIR / f'{stem}.md'} and {stem}.png")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, a few seconds")
    parser.add_argument(
        "--target-only",
        action="store_true",
        help="planning at scale on the 300x300 grid at gamma 0.99 alone (the issue's target)",
    )
    parser.add_argument(
        "--part",
        choices=["all", "peers", "scale"],
        default="all",
        help="peers: against mdptoolbox and bettermdptools, memory, the LP (planning.md); scale: "
        "modified policy iteration against plain value iteration (planning_scale.md)",
    )
    parser.add_argument(
        "--peer-timeout", type=float, default=3600.0, help="seconds before a peer run is killed"
    )
    parser.add_argument(
        "--child", choices=["toolbox", "bettermdptools", "large", "baseline"], help=argparse.SUPPRESS
    )
    parser.add_argument("--data", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--epsilon", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--theta", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--n-iters", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--format", choices=["csr", "csc"], default="csc", help=argparse.SUPPRESS)
    parser.add_argument("--size", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.child is not None:
        if args.child == "toolbox":
            result = child_toolbox(args.data, args.out, args.epsilon, args.format)
        elif args.child == "bettermdptools":
            result = child_bettermdptools(args.data, args.out, args.theta, args.n_iters)
        elif args.child == "large":
            result = child_large(args.size)
        else:
            result = child_baseline()
        print(json.dumps(result))
        return 0

    if args.quick:
        toolbox_sizes, toolbox_formats, better_size, large_size, lp_sides, repeats = (
            [2_000],
            {},
            200,
            20_000,
            [10, 30],
            3,
        )
    else:
        toolbox_sizes, toolbox_formats = [10_000, 100_000], {10_000: ["csr", "csc"]}
        better_size, large_size, lp_sides, repeats = 10_000, 1_000_000, [10, 100], 5

    if args.part in ("all", "scale"):
        scale_main(args.quick, args.target_only)
    if args.part == "scale":
        return 0

    load_start = os.getloadavg()[0]
    sections: list[tuple[str, str]] = []
    vi_points: list[tuple[int, str, float]] = []

    def show(heading: str, body: str) -> None:
        print(f"\n## {heading}\n\n{body}", flush=True)
        sections.append((heading, body))

    if have_toolbox():
        headers, rows, plot = vs_toolbox(
            toolbox_sizes, toolbox_formats, repeats=repeats, timeout=args.peer_timeout
        )
        vi_points += plot
        show(
            "Value iteration against mdptoolbox-hiive",
            format_table(headers, rows) + "\n\n"
            "speed-up = its time / ours (total: its construction + run against our model build + value "
            "iteration; solve: its run() against our value_iteration). Its constructor computes Puterman's "
            "iteration bound, a loop over states. Both stop on the span of the change; ours also "
            "shifts V to the midpoint of MacQueen's bounds, so its V is accurate, not only its policy.",
        )
    else:
        show(
            "Value iteration against mdptoolbox-hiive",
            "not run: mdptoolbox-hiive is not installed (`pip install -e '.[bench]'`)",
        )

    headers, rows, plot, how = vs_bettermdptools(better_size, repeats=repeats, timeout=args.peer_timeout)
    vi_points += plot
    show(
        "Value iteration against bettermdptools",
        format_table(headers, rows) + "\n\n"
        f"bettermdptools 0.9.0 runs in a venv of its own ({' '.join(BETTERMDPTOOLS_PINS)}; {how}) under "
        "benchmarks/.cache/, in a child process; its P dict is built outside the timing; "
        "speed-up = its time / ours.",
    )

    headers, rows, extra = large(large_size, timeout=args.peer_timeout)
    note = f"\n\n{extra[2]}" if extra and extra[2] else ""
    if extra:
        vi_points.append((large_size, "centroid-gym value_iteration", extra[0]["vi_s"]))
    show(f"Value iteration at S = {large_size:,}: time and peak memory", format_table(headers, rows) + note)

    headers, rows, lp_points = lp_section(lp_sides, repeats=repeats)
    show(
        "Constrained planning LP on the paper's grid",
        format_table(headers, rows) + "\n\n"
        "Start bottom-left, reward 1 bottom-right, forbidden middle column (cost 1, budget 0) with a "
        "two-cell "
        f"gap at the top; gamma = {GAMMA}; median of {repeats} solves.",
    )

    import scipy

    machine = (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores shared with other "
        f"jobs (load average {load_start:.1f} at the start, {os.getloadavg()[0]:.1f} at the end); "
        f"Python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}"
    )
    sections.append(
        ("Method", __doc__.split("How the comparison is made fair:")[1].strip() + f"\n\nMachine: {machine}.")
    )
    mode = " (quick)" if args.quick else ""
    stem = "planning_quick" if args.quick else "planning"
    write_markdown(RESULTS_DIR / f"{stem}.md", sections, title=f"Planning speed{mode}")
    figure(vi_points, lp_points, RESULTS_DIR / f"{stem}.png")
    print(f"\nwrote {RESULTS_DIR / f'{stem}.md'} and {stem}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
