"""Start-up time: ``import centroid_gym`` and the command line's ``--version`` and ``--help``.

    .venv/bin/python benchmarks/bench_startup.py           # 9 runs of each command
    .venv/bin/python benchmarks/bench_startup.py --quick   # 5 runs

Each command runs in a fresh interpreter, the commands interleaved round by round so a
change in the machine's load hits them all alike; the table gives the median wall time,
the median CPU time (user + system, less moved by other work on a shared machine) and the
heavy libraries each one loaded. The reference rows are the interpreter alone, numpy and
Gymnasium alone (what any command that builds an environment pays), and every public name
loaded, which is what ``import centroid_gym`` cost when the package imported its modules
eagerly. Targets: ``--version`` under 0.3 s and ``--help`` under 0.5 s.

Writes benchmarks/results/startup.md (or startup_quick.md) and the PNG beside it.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import ResultFiles, format_table
from _timing import run_child

BIN = Path(sys.executable).parent
#: Libraries whose import is what start-up time is made of.
HEAVY = ("numpy", "gymnasium", "scipy", "matplotlib", "torch", "stable_baselines3", "minigrid", "pygame",
         "tqdm", "centroid_envs")
_PROBE = "import sys; print(','.join(m for m in {heavy} if m in sys.modules), file=sys.stderr)"
_CLI = (
    "import contextlib, io, sys\n"
    "from centroid_gym.cli import main\n"
    "with contextlib.redirect_stdout(io.StringIO()):\n"
    "    try:\n"
    "        main({argv!r})\n"
    "    except SystemExit:\n"
    "        pass\n"
)
_EAGER = "import centroid_gym as cg, centroid_envs; [getattr(cg, n) for n in cg.__all__]"
#: label -> (command timed, Python code that does the same and reports the libraries loaded).
COMMANDS = {
    "python -c pass (the interpreter)": ([sys.executable, "-c", "pass"], ""),
    "import numpy": ([sys.executable, "-c", "import numpy"], "import numpy"),
    "import gymnasium": ([sys.executable, "-c", "import gymnasium"], "import gymnasium"),
    "import centroid_gym": ([sys.executable, "-c", "import centroid_gym"], "import centroid_gym"),
    "centroid-gym --version": ([str(BIN / "centroid-gym"), "--version"], _CLI.format(argv=["--version"])),
    "centroid-gym --help": ([str(BIN / "centroid-gym"), "--help"], _CLI.format(argv=["--help"])),
    "centroid-gym transfer --help": ([str(BIN / "centroid-gym"), "transfer", "--help"],
                                     _CLI.format(argv=["transfer", "--help"])),
    "every public name loaded (the old eager import)": ([sys.executable, "-c", _EAGER], _EAGER),
}
TARGETS = {"centroid-gym --version": 0.3, "centroid-gym --help": 0.5}


def measure(runs: int) -> dict[str, dict[str, object]]:
    """Per command: the wall and CPU times of ``runs`` runs (interleaved) and what it loaded."""
    times: dict[str, list[tuple[float, float]]] = {label: [] for label in COMMANDS}
    for argv, _ in COMMANDS.values():  # one untimed run each: the file cache is warm
        run_child(argv, timeout=120)
    for _ in range(runs):
        for label, (argv, _) in COMMANDS.items():
            run = run_child(argv, timeout=120)
            if run.returncode != 0:
                raise RuntimeError(f"{label} failed: {run.stderr.strip()}")
            times[label].append((run.seconds, run.cpu_seconds))
    out = {}
    for label, (_, code) in COMMANDS.items():
        probe = run_child([sys.executable, "-c", code + "\n" + _PROBE.format(heavy=HEAVY)], timeout=120)
        walls = [w for w, _ in times[label]]
        cpus = [c for _, c in times[label]]
        out[label] = {
            "wall": statistics.median(walls),
            "wall_se": statistics.stdev(walls) / len(walls) ** 0.5 if len(walls) > 1 else 0.0,
            "cpu": statistics.median(cpus),
            "loaded": probe.stderr.strip().splitlines()[-1] if probe.stderr.strip() else "",
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="5 runs of each command instead of 9")
    args = parser.parse_args()
    runs = 5 if args.quick else 9
    res = measure(runs)
    eager = res["every public name loaded (the old eager import)"]
    rows = []
    for label, r in res.items():
        target = TARGETS.get(label)
        met = ["-", "-"] if target is None else [
            ("yes" if r[k] < target else "no") + f" (< {target:g} s)" for k in ("cpu", "wall")
        ]
        rows.append([label, f"{r['wall']:.3f} ± {r['wall_se']:.3f}", f"{r['cpu']:.3f}",
                     f"{r['cpu'] / eager['cpu']:.2f}", *met, r["loaded"] or "none"])
    table = format_table(["command", "wall s (median ± s.e.)", "CPU s (median)", "CPU vs eager",
                          "target met (CPU)", "target met (wall)", "heavy libraries loaded"], rows)
    numpy, gymnasium = res["import numpy"], res["import gymnasium"]
    version, helps = res["centroid-gym --version"], res["centroid-gym --help"]
    prose = (
        f"{runs} runs of each command in fresh interpreters, interleaved. `centroid-gym --version` took "
        f"{version['wall']:.3f} s wall ({version['cpu']:.3f} s CPU) and `--help` {helps['wall']:.3f} s "
        f"({helps['cpu']:.3f} s CPU), against {eager['wall']:.3f} s ({eager['cpu']:.3f} s CPU) for loading "
        f"every public name as the eager package did: {eager['cpu'] / version['cpu']:.1f}x less CPU for "
        f"`--version`. For scale, importing numpy alone takes {numpy['cpu']:.3f} s CPU and Gymnasium "
        f"{gymnasium['cpu']:.3f} s: `import centroid_gym` loads "
        f"{res['import centroid_gym']['loaded'] or 'neither'} (it registers its ids when Gymnasium is "
        f"first imported), `--version` loads {version['loaded'] or 'none of the heavy libraries'} and "
        f"`--help` {helps['loaded'] or 'none'} (for the choices of its options). The CPU column is the "
        "steadier one on a shared machine: the wall times include waiting for a core while other work "
        "runs, which is why the targets (wall times on a quiet machine) are also checked against it."
    )
    notes = (
        "Measured on a shared 2-core machine while other work ran (the load average was well above the "
        "number of cores): wall times are inflated and noisy, so the ratios of CPU times, taken in one "
        "interleaved run, are the figures to compare. The heavy libraries are read from `sys.modules` "
        "after the same command ran in-process."
    )
    out = ResultFiles("startup", quick=args.quick)
    text = out.write_markdown([("Start-up time of the package and the command line", table),
                               ("Reading", prose), ("How it was measured", notes)],
                              title="Start-up time")
    print(text)

    labels = list(res)
    ys = list(range(len(labels)))
    fig, (ax_cpu, ax_wall) = out.subplots(1, 2, figsize=(11, 4), sharey=True)
    ax_cpu.barh(ys, [res[k]["cpu"] for k in labels], color="#3a7")
    for k, target in TARGETS.items():  # the targets are wall times on a quiet machine
        y = labels.index(k)
        ax_cpu.plot([target, target], [y - 0.45, y + 0.45], color="red", lw=2)
    for y, k in zip(ys, labels, strict=True):
        ax_cpu.annotate(f"{res[k]['cpu']:.2f} s", (max(res[k]["cpu"], TARGETS.get(k, 0)), y), xytext=(4, -3),
                        textcoords="offset points", fontsize=7)
    ax_cpu.plot([], [], color="red", lw=2, label="target (--version 0.3 s, --help 0.5 s)")
    ax_cpu.set_yticks(ys, labels, fontsize=8)
    ax_cpu.invert_yaxis()
    ax_cpu.set_xlabel("CPU seconds, median (user + system)")
    ax_cpu.set_title("CPU time: the steady measure", fontsize=10)
    ax_cpu.set_xlim(0, 1.2 * max(r["cpu"] for r in res.values()))
    ax_cpu.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16))
    ax_wall.barh(ys, [res[k]["wall"] for k in labels], xerr=[res[k]["wall_se"] for k in labels],
                 color="#9bc")
    ax_wall.set_xlabel("wall seconds, median ± s.e.")
    ax_wall.set_title("Wall time on the shared machine (includes waiting for a core)", fontsize=10)
    fig.suptitle(f"Start-up in a fresh interpreter, {runs} runs each", fontsize=11)
    fig.tight_layout()
    out.save_figure(fig)


if __name__ == "__main__":
    main()
