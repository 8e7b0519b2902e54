"""Files written whole: a temporary file beside the target, renamed over it on success.

An interrupted write (an exception, a crash, a full disk) leaves the previous file, or
none, never half a file. The rules every writer of the package follows (see
``docs/reliability.md``):

* ``path`` must name a file in an existing folder (``""`` and a missing folder are
  refused). A symbolic link is written through: its target is replaced, atomically, in
  the target's folder, and the link stays. Anything else that is not a regular file (a
  folder, a FIFO, a device such as ``/dev/null``, a socket) is refused, so a save can
  never replace a system file by a regular one.
* A replaced file keeps its permission bits (and its owner and group when the process
  may set them); a new file gets ``0o666`` minus the umask, like ``open(path, "w")``.
* The temporary file is ``.<name>.<16 hex digits>.centroid-gym-tmp`` beside the target.
  One left by a killed save is removed by the next save of the same target once it is
  :data:`STALE_TEMP_SECONDS` old, unless a live writer still holds its lock.

This module imports nothing from the rest of the package.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import stat
import time
from collections.abc import Iterator
from typing import IO, Any

try:  # advisory locks mark the temporary files of live writers (POSIX only)
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["STALE_TEMP_SECONDS", "TEMP_SUFFIX", "atomic_open", "check_writable", "temp_pattern"]

#: The ending of every temporary file the package writes.
TEMP_SUFFIX = ".centroid-gym-tmp"
#: A temporary file untouched for this long (seconds) and not locked is a killed save's.
STALE_TEMP_SECONDS = 3600.0
#: Longer target names are cut to this many characters in the temporary file's name.
_NAME_CHARS = 120
_KINDS = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def temp_pattern(name: str) -> re.Pattern[str]:
    """The names of the temporary files of target file ``name`` (a base name)."""
    return re.compile(re.escape(f".{name[:_NAME_CHARS]}.") + "[0-9a-f]{16}" + re.escape(TEMP_SUFFIX))


def _resolve(path: str) -> str:
    """The file to replace: ``path`` itself, or the final target of a symbolic link."""
    if not os.path.islink(path):
        return path
    try:
        return os.path.realpath(path, strict=True)
    except FileNotFoundError:
        return os.path.realpath(path)  # a dangling link: create its target, as open() would
    except OSError as exc:  # a loop of links
        raise ValueError(f"cannot write {path!r}: the symbolic link does not resolve ({exc})") from None


def _remove_stale(folder: str, name: str, *, now: float) -> None:
    """Remove the temporary files of target ``name`` in ``folder`` left by killed saves:
    ours only, regular, untouched for :data:`STALE_TEMP_SECONDS`, and not locked."""
    pattern = temp_pattern(name)
    try:
        entries = [e for e in os.scandir(folder) if pattern.fullmatch(e.name)]
    except OSError:
        return
    for entry in entries:
        with contextlib.suppress(OSError):
            fd = os.open(entry.path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
            try:
                st = os.fstat(fd)
                if (
                    not stat.S_ISREG(st.st_mode)
                    or st.st_uid != os.getuid()
                    or now - st.st_mtime < STALE_TEMP_SECONDS
                ):
                    continue
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # raises if a writer holds it
                if os.lstat(entry.path).st_ino == st.st_ino:  # still the file we checked
                    os.unlink(entry.path)
            finally:
                os.close(fd)


def _keep_owner(fd: int, st: os.stat_result) -> None:
    """Give the new file the owner and group of the file it replaces, where allowed."""
    if (st.st_uid, st.st_gid) == (os.getuid(), os.getgid()):
        return
    try:
        os.fchown(fd, st.st_uid, st.st_gid)
    except OSError:
        with contextlib.suppress(OSError):
            os.fchown(fd, -1, st.st_gid)


def _check_target(path: Any) -> tuple[str, str, str, str, os.stat_result | None]:
    """``(path, target, folder, name, stat or None)`` of the file :func:`atomic_open` replaces, after
    its checks (the errors of :func:`atomic_open`)."""
    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"path must be a str or os.PathLike, got {type(path).__name__} {path!r}")
    path = os.fspath(path)
    if not isinstance(path, str):
        raise TypeError(f"path must be a text path, got {path!r}")
    if not path:
        raise ValueError("path must name a file, got the empty string ''")
    target = _resolve(path)
    folder, name = os.path.split(os.path.abspath(target))
    if not name or path.endswith(os.sep):
        raise ValueError(f"path must name a file, got {path!r}, which names a folder")
    try:
        st: os.stat_result | None = os.stat(target)
    except FileNotFoundError:
        st = None
    except NotADirectoryError:
        raise NotADirectoryError(f"cannot write {path!r}: a part of its folder is not a folder") from None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise ValueError(
            f"cannot write {path!r}: it is {_kind(st.st_mode)}; only a regular file (or a new name) "
            "is replaced"
        )
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"cannot write {path!r}: the folder {folder!r} does not exist")
    return path, target, folder, name, st


def check_writable(path: str | os.PathLike[str]) -> None:
    """Refuse, before any work is done, a ``path`` that :func:`atomic_open` would refuse
    (the same errors), or whose folder this process may not write in
    (``PermissionError``). Nothing is created."""
    path, _, folder, _, _ = _check_target(path)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise PermissionError(f"cannot write {path!r}: the folder {folder!r} is not writable")


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "wb", *, fsync: bool = False) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` for writing; when the block ends without an
    exception, rename it over ``path``, else remove it.

    Args:
        path: the file to write: absent, a regular file or a symbolic link to one (then
            its target is written). Its folder must exist.
        mode: ``"wb"`` or ``"w"`` (text, UTF-8).
        fsync: flush the data and the folder entry to disk (for datasets).

    Raises:
        ValueError: if ``path`` is empty, names a folder, a FIFO, a device or a socket,
            or is a symbolic link that does not resolve.
        FileNotFoundError, NotADirectoryError: if the folder of ``path`` does not exist.
        PermissionError: if the folder is not writable.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    path, target, folder, name, st = _check_target(path)
    now = time.time()
    _remove_stale(folder, name, now=now)
    # A new file gets 0o666 minus the umask from the kernel, as with open(); a replaced
    # one is written private and given the old file's bits at the end.
    create_mode = 0o666 if st is None else 0o600
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    while True:
        tmp = os.path.join(folder, f".{name[:_NAME_CHARS]}.{secrets.token_hex(8)}{TEMP_SUFFIX}")
        try:
            fd = os.open(tmp, flags, create_mode)
            break
        except FileExistsError:  # pragma: no cover - 2^-64
            continue
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX)  # held until the rename: the file is not stale
        encoding = "utf-8" if mode == "w" else None
        with os.fdopen(fd, mode, encoding=encoding, closefd=False) as fh:
            yield fh
            fh.flush()
            if st is not None:
                os.fchmod(fd, stat.S_IMODE(st.st_mode) & 0o777)
                _keep_owner(fd, st)
            if fsync:
                os.fsync(fd)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    finally:
        os.close(fd)
    if fsync:
        with contextlib.suppress(OSError):
            dir_fd = os.open(folder, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
