"""The files the library writes and reads, as the file system sees them: permissions,
symbolic links, special files, missing folders, the temporary files of killed saves,
and files built to make the loader allocate."""

from __future__ import annotations

import fcntl
import os
import stat
import struct
import time
import tracemalloc
import zlib
from pathlib import Path

import numpy as np
import pytest

import centroid_gym as cg
from centroid_gym._io import STALE_TEMP_SECONDS, TEMP_SUFFIX, atomic_open, temp_pattern


def demos(n: int = 3) -> cg.Demonstrations:
    return cg.Demonstrations(
        states=np.arange(n) % 4, actions=np.arange(n) % 2, episode_starts=[0, n], n_states=4, n_actions=2
    )


def mode_of(path: Path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


# -- permissions ----------------------------------------------------------------------------
def test_new_files_respect_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o027)
    try:
        demos().save(tmp_path / "a.npz")
        with atomic_open(tmp_path / "b.txt", "w") as fh:
            fh.write("x")
        os.umask(0o077)
        demos().save(tmp_path / "c.npz")
    finally:
        os.umask(old)
    assert mode_of(tmp_path / "a.npz") == 0o640
    assert mode_of(tmp_path / "b.txt") == 0o640
    assert mode_of(tmp_path / "c.npz") == 0o600


@pytest.mark.parametrize("mode", [0o600, 0o640, 0o444, 0o755])
def test_a_replaced_file_keeps_its_mode(tmp_path: Path, mode: int) -> None:
    path = tmp_path / "d.npz"
    demos().save(path)
    os.chmod(path, mode)
    old = os.umask(0o000)  # the umask must not leak into a replaced file either
    try:
        demos(5).save(path)
    finally:
        os.umask(old)
    assert mode_of(path) == mode
    assert cg.Demonstrations.load(path) == demos(5)


# -- paths ----------------------------------------------------------------------------------
def test_save_through_a_symlink_writes_its_target_atomically(tmp_path: Path) -> None:
    (tmp_path / "data").mkdir()
    (tmp_path / "links").mkdir()
    target = tmp_path / "data" / "real.npz"
    demos().save(target)
    os.chmod(target, 0o600)
    link = tmp_path / "links" / "latest.npz"
    link.symlink_to(target)
    chain = tmp_path / "links" / "chain.npz"
    chain.symlink_to(link)
    demos(7).save(chain)
    assert link.is_symlink() and chain.is_symlink()  # the links stay links
    assert cg.Demonstrations.load(target) == demos(7)
    assert mode_of(target) == 0o600
    # The temporary file lived beside the target, and none is left anywhere.
    assert sorted(p.name for p in (tmp_path / "data").iterdir()) == ["real.npz"]
    assert sorted(p.name for p in (tmp_path / "links").iterdir()) == ["chain.npz", "latest.npz"]
    # A dangling link creates its target, as open() would.
    dangling = tmp_path / "links" / "new.npz"
    dangling.symlink_to(tmp_path / "data" / "new.npz")
    demos(2).save(dangling)
    assert dangling.is_symlink() and cg.Demonstrations.load(tmp_path / "data" / "new.npz") == demos(2)


def test_save_refuses_special_files_and_leaves_them_alone(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.npz"
    folder.mkdir()
    # /dev/null through a link: the old writer would have replaced the link (harmless here),
    # but a direct save as root would have replaced the device itself.
    null = tmp_path / "null.npz"
    null.symlink_to("/dev/null")
    for path, kind in ((fifo, "a FIFO"), (folder, "a folder"), (null, "a character device")):
        with pytest.raises(ValueError, match=f"it is {kind}"):
            demos().save(path)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and folder.is_dir() and null.is_symlink()
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    loop = tmp_path / "loop.npz"
    loop.symlink_to(loop)
    with pytest.raises(ValueError, match="does not resolve"):
        demos().save(loop)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo", "folder.npz", "loop.npz", "null.npz"]


def test_empty_path_and_missing_folder_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    with pytest.raises(ValueError, match="empty string"):
        demos().save("")
    with pytest.raises(ValueError, match="names a folder"):
        demos().save("out/")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        demos().save(tmp_path / "missing" / "d.npz")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        demos().save("missing/d.npz")
    plain = tmp_path / "plain"
    plain.write_text("x")
    with pytest.raises(NotADirectoryError):
        demos().save(plain / "d.npz")
    # Nothing was created: no folder, no temporary file, here or in the parent.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain", "work"]
    assert list(work.iterdir()) == []


# -- temporary files ------------------------------------------------------------------------
def _temp(folder: Path, name: str, *, age: float, tag: str = "0123456789abcdef") -> Path:
    path = folder / f".{name}.{tag}{TEMP_SUFFIX}"
    path.write_bytes(b"half a file")
    then = time.time() - age
    os.utime(path, (then, then))
    return path


def test_the_temporary_file_has_the_library_pattern(tmp_path: Path) -> None:
    with atomic_open(tmp_path / "x.npz") as fh:
        fh.write(b"abc")
        names = [p.name for p in tmp_path.iterdir()]
        assert len(names) == 1 and temp_pattern("x.npz").fullmatch(names[0]), names
        assert not temp_pattern("y.npz").fullmatch(names[0])
    assert [p.name for p in tmp_path.iterdir()] == ["x.npz"]


def test_stale_temporaries_of_the_same_target_are_cleaned_on_the_next_save(tmp_path: Path) -> None:
    old = STALE_TEMP_SECONDS + 60
    killed = _temp(tmp_path, "d.npz", age=old)  # a save killed an hour ago
    recent = _temp(tmp_path, "d.npz", age=60, tag="fedcba9876543210")  # perhaps a live writer
    other_target = _temp(tmp_path, "e.npz", age=old)
    foreign = [tmp_path / ".d.npz.0123456789abcdef.tmp", tmp_path / ".d.npz.xyz.centroid-gym-tmp",
               tmp_path / "d.npz.0123456789abcdef.centroid-gym-tmp"]
    for path in foreign:
        path.write_bytes(b"not ours")
        os.utime(path, (time.time() - old,) * 2)
    demos().save(tmp_path / "d.npz")
    assert not killed.exists()
    assert recent.exists() and other_target.exists() and all(p.exists() for p in foreign)
    assert cg.Demonstrations.load(tmp_path / "d.npz") == demos()


def test_an_old_temporary_that_a_writer_still_locks_is_kept(tmp_path: Path) -> None:
    stalled = _temp(tmp_path, "d.npz", age=STALE_TEMP_SECONDS * 10)  # a writer stopped for hours
    fd = os.open(stalled, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        demos().save(tmp_path / "d.npz")
        assert stalled.exists()
    finally:
        os.close(fd)
    demos().save(tmp_path / "d.npz")  # the lock is gone: now it is a dead save's
    assert not stalled.exists()


# -- files made to make the loader allocate -------------------------------------------------
def _zip_one_member(path: Path, name: str, raw: bytes, *, crc: int, size: int) -> None:
    """A zip archive of one deflated member, ``raw`` being its deflate stream."""
    fname = name.encode()
    local = struct.pack("<IHHHHHIIIHH", 0x04034B50, 20, 0, 8, 0, 33, crc, len(raw), size, len(fname), 0)
    central = struct.pack(
        "<IHHHHHHIIIHHHHHII", 0x02014B50, 20, 20, 0, 8, 0, 33, crc, len(raw), size, len(fname),
        0, 0, 0, 0, 0o644 << 16, 0,
    )
    offset = len(local) + len(fname) + len(raw)
    end = struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, 1, 1, len(central) + len(fname), offset, 0)
    path.write_bytes(local + fname + raw + central + fname + end)


def test_a_header_of_one_gib_of_whitespace_is_refused_with_little_memory(tmp_path: Path) -> None:
    # Deflate each MiB after a full flush: every block compresses to the same bytes, so
    # the 1 GiB stream is built by repetition in a fraction of a second.
    block = b" " * 2**20
    z = zlib.compressobj(9, zlib.DEFLATED, -15)
    first = z.compress(block) + z.flush(zlib.Z_FULL_FLUSH)
    again = z.compress(block) + z.flush(zlib.Z_FULL_FLUSH)
    raw = first + again * 1023 + z.flush()
    crc = 0
    for _ in range(1024):
        crc = zlib.crc32(block, crc)
    path = tmp_path / "whitespace.npz"
    _zip_one_member(path, "header.json", raw, crc=crc, size=2**30)
    assert path.stat().st_size < 2**21  # about 1 MB on disk
    tracemalloc.start()
    try:
        with pytest.raises(cg.DatasetError, match=r"header\.json declares 1073741824 bytes"):
            cg.Demonstrations.load(path, max_bytes=None)  # the header limit holds even without max_bytes
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 2**20, peak
    # The same stream declared small: the reader stops at the declared size.
    _zip_one_member(path, "header.json", raw, crc=crc, size=1000)
    tracemalloc.start()
    try:
        with pytest.raises(cg.DatasetError):
            cg.Demonstrations.load(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 2**22, peak


def test_a_forged_length_costs_no_memory_before_the_data_runs_out(tmp_path: Path) -> None:
    # 10^8 transitions declared, a few bytes present: refused as truncated, and the loader
    # never holds more than one read chunk of data.
    import io
    import json
    import zipfile

    path = tmp_path / "d.npz"
    demos().save(path)
    with zipfile.ZipFile(path) as zf:
        contents = {n: zf.read(n) for n in zf.namelist()}
    header = json.loads(contents["header.json"])
    header["n_transitions"] = 10**8
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "|u1", "fortran_order": False, "shape": (10**8,)})
    contents["header.json"] = json.dumps(header).encode()
    contents["states.npy"] = contents["actions.npy"] = buf.getvalue() + b"\0" * 5
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in contents.items():
            zf.writestr(name, data)
    with pytest.raises(cg.DatasetError, match="max_bytes"):  # 8 * 10^8 bytes as int64
        cg.Demonstrations.load(path, max_bytes=7 * 10**8)
    tracemalloc.start()
    try:
        with pytest.raises(cg.DatasetError, match="truncated"):
            cg.Demonstrations.load(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 2**27, peak  # the 100 MB buffer is reserved, never filled twice


def test_max_bytes_counts_the_arrays_as_loaded(tmp_path: Path) -> None:
    # 1000 transitions of one byte each on disk are 2 * 8000 bytes of int64 in memory.
    path = tmp_path / "d.npz"
    d = demos(1000)
    d.save(path)
    with pytest.raises(cg.DatasetError, match="max_bytes"):
        cg.Demonstrations.load(path, max_bytes=8000)
    assert cg.Demonstrations.load(path, max_bytes=2 * 8000 + 16 + 64) == d
    loaded = cg.Demonstrations.load(path)
    assert not loaded.states.flags.writeable and loaded.states.flags.owndata  # not copied again


def test_sizes_beyond_int64_in_a_header_are_a_dataset_error(tmp_path: Path) -> None:
    import json
    import zipfile

    path = tmp_path / "d.npz"
    demos().save(path)
    with zipfile.ZipFile(path) as zf:
        contents = {n: zf.read(n) for n in zf.namelist()}
    header = json.loads(contents["header.json"])
    header["n_transitions"] = 2**70  # np.prod over such a shape would overflow
    contents["header.json"] = json.dumps(header).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in contents.items():
            zf.writestr(name, data)
    with pytest.raises(cg.DatasetError, match="max_bytes"):
        cg.Demonstrations.load(path)
    with pytest.raises(cg.DatasetError, match="must be an unsigned integer array of shape"):
        cg.Demonstrations.load(path, max_bytes=None)
