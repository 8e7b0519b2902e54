"""The limits of the dataset file: the zlib level of ``compress=True``, and what a file
(or a sampler call) can make the library allocate.

    .venv/bin/python benchmarks/bench_limits.py           # 10^7 transitions
    .venv/bin/python benchmarks/bench_limits.py --quick   # 10^6 transitions

Writes ``benchmarks/results/limits.md`` (or ``limits_quick.md``) and the PNG beside it,
and prints the tables.

* Compression: ``Demonstrations.save(path, compress=level)`` of T transitions
  (episodes of 100 steps) at levels 1, 3, 6 and 9 against the stored (uncompressed)
  file: save and load seconds (wall-clock medians) and bytes per transition, for
  uniformly random states and actions (S = 16, A = 4: the hardest to compress) and for
  an MCE expert on FrozenLake sampled with ``sample_demonstrations`` (what recordings
  look like). The default level is the fastest one whose files are within 10% of
  level 9's on both datasets.
* Memory: peak resident memory of one call in a child process (the high-water mark
  reset just before it): loading a hostile file (a 1 GiB header of whitespace, a
  header declaring 3 * 10^8 transitions, 10^12 states for five transitions) or a real
  file, and sampling 1000 one-step episodes with ``horizon=10**6``.
"""

from __future__ import annotations

import argparse
import io
import json
import struct
import sys
import tempfile
import time
import zipfile
import zlib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import ResultFiles, format_table
from _timing import median_time, run_child

LEVELS = (None, 1, 3, 6, 9)
#: The default level is the fastest whose files are at most this much larger than level 9's.
SIZE_SLACK = 0.10


def _datasets(T: int) -> dict[str, object]:
    import gymnasium as gym

    import centroid_gym as cg

    rng = np.random.default_rng(0)
    uniform = cg.Demonstrations(
        states=rng.integers(0, 16, T), actions=rng.integers(0, 4, T),
        episode_starts=np.arange(0, T + 1, 100), n_states=16, n_actions=4,
    )
    mdp, reward, _ = cg.TabularMDP.from_env(gym.make("FrozenLake-v1"), gamma=0.95)
    pi = cg.expert_policy(mdp, reward, model="mce", temperature=0.1)
    # Episodes end in holes or at the goal: sample more than needed, keep about T transitions.
    expert = cg.sample_demonstrations(mdp, pi, n_episodes=max(1, T // 20), horizon=100, seed=0)
    while expert.n_transitions < T:
        more = cg.sample_demonstrations(mdp, pi, n_episodes=max(1, T // 20), horizon=100,
                                        seed=expert.n_transitions)
        expert = cg.Demonstrations.concat([expert, more])
    lengths = np.cumsum(expert.episode_lengths)
    expert = expert.select(np.arange(int(np.searchsorted(lengths, T)) + 1))
    return {"uniform random, S = 16, A = 4": uniform, "MCE expert on FrozenLake": expert}


Results = dict[str, dict[int | None, tuple[float, float, float]]]


def compression(T: int, repeats: int, folder: Path) -> Results:
    """``{dataset: {level: (save seconds, load seconds, bytes per transition)}}``."""
    import centroid_gym as cg

    out: Results = {}
    path = folder / "levels.npz"
    for label, d in _datasets(T).items():
        out[label] = {}
        for level in LEVELS:
            reps = 1 if (level == 9 and T >= 10**7) else repeats  # level 9 alone takes tens of seconds
            def save(d=d, level=level) -> None:
                d.save(path, compress=level or False)

            save_s, _ = median_time(save, repeats=reps)
            load_s, loaded = median_time(lambda: cg.Demonstrations.load(path), repeats=reps)
            assert loaded == d
            out[label][level] = (save_s, load_s, path.stat().st_size / d.n_transitions)
            print(f"  {label}, level {level}: save {save_s:.2f} s, load {load_s:.2f} s, "
                  f"{out[label][level][2]:.3f} B/transition", flush=True)
    return out


def choose_level(results: Results) -> int:
    """The fastest level (summed save time) whose files are within SIZE_SLACK of level 9's."""
    ok = [lv for lv in LEVELS[1:] if all(r[lv][2] <= (1 + SIZE_SLACK) * r[9][2] for r in results.values())]
    return min(ok, key=lambda lv: sum(r[lv][0] for r in results.values()))


# -- hostile files and the memory they cost ---------------------------------------------------
def _zip_one_member(path: Path, name: str, raw: bytes, *, crc: int, size: int) -> None:
    fname = name.encode()
    local = struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, 8, 0, 33, crc, len(raw), size, len(fname), 0)
    central = struct.pack(
        "<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, 8, 0, 33, crc, len(raw), size, len(fname),
        0, 0, 0, 0, 0o644 << 16, 0,
    )
    offset = len(local) + len(fname) + len(raw)
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, 1, 1, len(central) + len(fname), offset, 0)
    path.write_bytes(local + fname + raw + central + fname + end)


def whitespace_header(path: Path) -> None:
    """A zip whose header.json inflates to 1 GiB of spaces (about 1 MB on disk)."""
    block = b" " * 2**20
    z = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = z.compress(block) + z.flush(zlib.Z_FULL_FLUSH)
    again = z.compress(block) + z.flush(zlib.Z_FULL_FLUSH)  # identical for every later block
    raw = first + again * 1023 + z.flush()
    crc = 0
    for _ in range(1024):
        crc = zlib.crc32(block, crc)
    _zip_one_member(path, "header.json", raw, crc=crc, size=2**30)


def _rewrite(src: Path, dst: Path, header: dict, members: dict[str, bytes] | None = None) -> None:
    with zipfile.ZipFile(src) as zf:
        contents = {n: zf.read(n) for n in zf.namelist()}
    h = json.loads(contents["header.json"])
    h.update(header)
    contents["header.json"] = json.dumps(h).encode()
    contents.update(members or {})
    with zipfile.ZipFile(dst, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data in contents.items():
            zf.writestr(name, data)


def hostile_files(folder: Path, T: int) -> dict[str, Path]:
    import centroid_gym as cg

    small = folder / "small.npz"
    cg.Demonstrations(states=[0, 1, 2, 3, 0], actions=[0, 1, 0, 1, 0], episode_starts=[0, 5], n_states=4,
                      n_actions=2).save(small)
    files = {}
    files["header.json of 1 GiB of whitespace"] = folder / "whitespace.npz"
    whitespace_header(files["header.json of 1 GiB of whitespace"])
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "|u1", "fortran_order": False, "shape": (3 * 10**8,)})
    forged = buf.getvalue() + b"\0" * 5
    files["3 * 10^8 transitions declared, 5 present"] = folder / "forged.npz"
    _rewrite(small, files["3 * 10^8 transitions declared, 5 present"], {"n_transitions": 3 * 10**8},
             {"states.npy": forged, "actions.npy": forged})
    files["10^12 states for 5 transitions"] = folder / "states.npz"
    _rewrite(small, files["10^12 states for 5 transitions"], {"n_states": 10**12})
    rng = np.random.default_rng(0)
    real = cg.Demonstrations(states=rng.integers(0, 16, T), actions=rng.integers(0, 4, T),
                             episode_starts=np.arange(0, T + 1, 100), n_states=16, n_actions=4)
    files[f"a real file of {T:,} transitions (stored)"] = folder / "real.npz"
    real.save(files[f"a real file of {T:,} transitions (stored)"])
    files[f"a real file of {T:,} transitions (compressed)"] = folder / "real_z.npz"
    real.save(files[f"a real file of {T:,} transitions (compressed)"], compress=True)
    return files


def _status(key: str) -> int:
    """A ``/proc/self/status`` figure in bytes (``VmRSS``, ``VmHWM``)."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    raise KeyError(key)


def child(kind: str, arg: str) -> None:
    """Run in a child process: print the outcome and the memory it cost as one JSON line.

    The cost is the peak resident memory during the call (``VmHWM``, reset to the
    current size just before it through ``/proc/self/clear_refs``) minus the resident
    memory before it, so the transient peak of importing the library does not hide it.
    """
    import centroid_gym as cg

    P = np.zeros((2, 2, 2))
    P[:, :, 1] = 1.0
    mdp = cg.TabularMDP(P, [1.0, 0.0], 0.9, terminal=[False, True])
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")  # reset the high-water mark
    before = _status("VmRSS")
    start = time.perf_counter()
    if kind == "load":
        try:
            d = cg.Demonstrations.load(arg)
            outcome, held = "loaded", int(d.states.nbytes + d.actions.nbytes + d.episode_starts.nbytes)
        except cg.DatasetError as exc:
            outcome, held = f"refused: {str(exc).split(': ', 1)[-1][:70]}", 0
    elif kind == "sample":
        d = cg.sample_demonstrations(mdp, np.full((2, 2), 0.5), n_episodes=1000, horizon=10**6, seed=0)
        outcome, held = f"{d.n_transitions} transitions", int(d.states.nbytes * 2)
    else:
        raise SystemExit(f"unknown child {kind!r}")
    seconds = time.perf_counter() - start
    cost = _status("VmHWM") - before
    print(json.dumps({"outcome": outcome, "held": held, "seconds": seconds, "cost": cost}))


def _size(n: int) -> str:
    return f"{n / 2**20:.1f} MiB" if n >= 2**20 else f"{n / 2**10:.0f} KiB"


def measure(kind: str, arg: str = "") -> dict:
    run = run_child([sys.executable, __file__, "--child", kind, arg], timeout=600)
    if run.returncode != 0:
        raise RuntimeError(f"child {kind} {arg} failed: {run.stderr[-2000:]}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="10^6 transitions, under a minute")
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(*args.child)
        return
    from centroid_gym._archive import DEFAULT_COMPRESS_LEVEL

    T = 10**6 if args.quick else 10**7
    repeats = 3
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print("compression levels:", flush=True)
        results = compression(T, repeats, folder)
        chosen = choose_level(results)
        print("memory:", flush=True)
        rows_mem = []
        peaks = {}
        for label, path in hostile_files(folder, T).items():
            info = measure("load", str(path))
            peaks[label] = (info["cost"], info["held"], info["outcome"].split(":")[0])
            rows_mem.append([label, _size(path.stat().st_size), info["outcome"],
                             _size(info["held"]) if info["held"] else "-", _size(info["cost"])])
        info = measure("sample")
        label = "sample_demonstrations, 1000 one-step episodes, horizon=10**6"
        peaks[label] = (info["cost"], info["held"], "sampled")
        rows_mem.append([label, "-", info["outcome"], _size(info["held"]), _size(info["cost"])])

    rows_z = []
    for label, r in results.items():
        for level in LEVELS:
            save_s, load_s, bpt = r[level]
            rows_z.append([label, "stored" if level is None else str(level), f"{save_s:.2f}", f"{load_s:.2f}",
                           f"{bpt:.3f}", f"{save_s / r[None][0]:.0f}x", f"{bpt / r[9][2] - 1:+.1%}"])
    t_z = format_table(["dataset", "level", "save s", "load s", "bytes/transition", "save / stored",
                        "size vs level 9"], rows_z)
    t_mem = format_table(["file or call", "on disk", "outcome", "arrays held", "peak memory of the call"],
                         rows_mem)
    first = next(iter(results.values()))
    expert = list(results.values())[1]
    agree = "agrees with" if chosen == DEFAULT_COMPRESS_LEVEL else "DIFFERS FROM"
    notes_z = (
        f"Rule: the default level is the fastest whose files are at most {SIZE_SLACK:.0%} larger than level "
        f"9's on both datasets. Here that is level {chosen}, which {agree} the library's "
        f"DEFAULT_COMPRESS_LEVEL = {DEFAULT_COMPRESS_LEVEL}. On the expert data, level 1 saves in "
        f"{expert[1][0]:.2f} s against {expert[6][0]:.2f} s for level 6 and {expert[9][0]:.2f} s for "
        f"level 9, but its file is {expert[1][2] / expert[9][2] - 1:+.0%} larger than level 9's (level 3: "
        f"{expert[3][2] / expert[9][2] - 1:+.0%}, level 6: {expert[6][2] / expert[9][2] - 1:+.0%}). "
        f"Uniform random data compresses least: {first[9][2]:.2f} bytes per transition at level 9 against "
        f"{first[None][2]:.2f} stored. Loading costs about the same at every level. Times are wall-clock "
        f"medians of {repeats} runs (level 9 at 10^7: one run) on a shared 2-core machine: noisy, the ratios "
        "are the figure."
    )
    notes_mem = (
        "Peak resident memory during the call, in a child process of its own: the high-water mark "
        "(VmHWM, reset through /proc/self/clear_refs just before the call) minus the resident memory before "
        "it. The hostile files are refused before anything sizeable is allocated: the header by its declared "
        "size (limit 16 MiB), the forged length by the data running out while it is read in 16 MiB chunks "
        "into an array that is reserved but never filled, the state space by max_bytes. A real file costs "
        "about its arrays as int64 (the 'arrays held' column) plus the narrow on-disk copy of one array "
        "while it is widened."
    )
    out = ResultFiles("limits", quick=args.quick)
    text = out.write_markdown(
        [
            (f"compress= levels, {T:,} transitions", t_z),
            ("Choice of the default level", notes_z),
            ("What a file or a call can make the library allocate", t_mem),
            ("How the memory is measured", notes_mem),
        ],
        title="Dataset file limits: compression level and memory",
    )
    print(text)

    fig, (ax1, ax2) = out.subplots(1, 2, figsize=(11, 4.2))
    for (label, r), marker in zip(results.items(), ("o", "s"), strict=True):
        xs = [r[lv][0] for lv in LEVELS]
        ys = [r[lv][2] for lv in LEVELS]
        ax1.plot(xs, ys, marker=marker, label=label)
        for lv, x, y in zip(LEVELS, xs, ys, strict=True):
            ax1.annotate("stored" if lv is None else f"level {lv}", (x, y), textcoords="offset points",
                         xytext=(5, 4), fontsize=8)
        ax1.scatter([r[DEFAULT_COMPRESS_LEVEL][0]], [r[DEFAULT_COMPRESS_LEVEL][2]], s=160, facecolors="none",
                    edgecolors="red", zorder=3)
    ax1.set_xscale("log")
    ax1.set_ylim(0, None)
    ax1.set_xlabel(f"save seconds, {T:,} transitions (log scale)")
    ax1.set_ylabel("bytes per transition on disk")
    ax1.set_title(f"compress=True uses level {DEFAULT_COMPRESS_LEVEL} (circled)")
    ax1.legend(fontsize=8)
    labels = list(peaks)
    ys = np.arange(len(labels))
    cost = np.array([max(p[0], 0) / 2**20 for p in peaks.values()])
    held = np.array([p[1] / 2**20 for p in peaks.values()])
    ax2.barh(ys, cost, color="#3a7", label="peak memory of the call")
    ax2.scatter(held, ys, marker="|", s=400, color="black", zorder=3, label="arrays the result holds")
    for y, c, (_, _, outcome) in zip(ys, cost, peaks.values(), strict=True):
        ax2.annotate(f"{outcome}, {c:.1f} MiB", (c, y), textcoords="offset points", xytext=(4, -3),
                     fontsize=7)
    ax2.set_xlim(0, 1.35 * max(cost.max(), held.max(), 1.0))
    ax2.set_yticks(ys, [lb.replace(" transitions (", "\ntransitions (").replace(", horizon", ",\nhorizon")
                        for lb in labels], fontsize=7)
    ax2.legend(fontsize=7, loc="upper right")
    ax2.invert_yaxis()
    ax2.set_xlabel("peak resident memory of the call, MiB")
    ax2.set_title("memory a file or a call costs")
    fig.tight_layout()
    out.save_figure(fig)


if __name__ == "__main__":
    main()
