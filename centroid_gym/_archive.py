"""Archive files: the one on-disk format of every object the library saves.

An archive is a zip file (readable by ``numpy.load``) of ``header.json`` and one
``.npy`` member per array. The header names the format, its schema version, the library
version and the member list; members are written with a fixed timestamp, so the same
object always gives the same bytes. Nothing is pickled, and loading never executes code.

Reading is bounded: the header may be at most :data:`MAX_HEADER_BYTES`, every member's
declared size is checked against the shape and dtype the caller expects *before* it is
read, and the arrays together, counted as loaded (8 bytes an entry), may not exceed
``max_bytes`` (default :data:`DEFAULT_MAX_BYTES`, raise it for bigger files), so a small
hostile file cannot make the loader allocate gigabytes. Members are read in chunks
straight into their arrays. Duplicate member names are refused, and only regular files
are opened (without blocking: a FIFO or a device is refused, never read). Demonstrations, counts
and centroids all go through :func:`write_archive` and :class:`ArchiveReader`.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
import zipfile
from collections.abc import Collection, Mapping
from importlib.metadata import PackageNotFoundError, version
from types import TracebackType
from typing import Any

import numpy as np

from centroid_gym._io import atomic_open

__all__ = [
    "DEFAULT_COMPRESS_LEVEL",
    "DEFAULT_MAX_BYTES",
    "MAX_HEADER_BYTES",
    "MAX_HEADER_VALUES",
    "ArchiveReader",
    "DatasetError",
    "compress_level",
    "library_version",
    "smallest_unsigned",
    "write_archive",
]

#: The largest ``header.json`` a file may hold (metadata included), in bytes.
MAX_HEADER_BYTES = 16 * 2**20
#: The most JSON values (lists, dicts and scalars; dict keys not counted) a header may
#: hold, metadata included: 16 MiB of ``{}`` would otherwise build millions of objects.
MAX_HEADER_VALUES = 100_000
#: The most values of a whole header: the metadata's and the library's own fields.
_HEADER_VALUES = MAX_HEADER_VALUES + 1000
#: A JSON string literal (with its escapes): skipped when the header's values are counted.
_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')
#: An empty list or dict (it holds no value).
_JSON_EMPTY = re.compile(rb"[\[{]\s*[\]}]")


def _count_json_values(raw: bytes) -> int:
    """The number of values in the JSON text ``raw`` (lists, dicts and scalars; dict keys
    not counted), without parsing it: every value but the outermost either follows a
    comma or is the first one of a non-empty list or dict. Exact for valid JSON."""
    bare = _JSON_STRING.sub(b'""', raw)  # brackets and commas inside strings do not count
    opens = bare.count(b"[") + bare.count(b"{")
    n_empty = _JSON_EMPTY.subn(b"0", bare)[1]  # a count, without a list of the matches
    return 1 + bare.count(b",") + opens - n_empty
#: The default bound on the bytes of all arrays a file may make the loader allocate.
DEFAULT_MAX_BYTES = 8 * 2**30
#: The bytes a ``.npy`` version 1.0 header may take beyond its array data.
_NPY_HEADER_MAX = 10 + 2**16
#: Members are read in chunks of this many bytes (bounds the loader's transient memory).
_READ_CHUNK = 2**24
#: Narrow members (widened to int64 as they are read) are read in chunks of this many bytes.
_WIDEN_CHUNK = 2**18


class DatasetError(ValueError):
    """A file that cannot be read: truncated, corrupted, foreign, too large for the
    caller's ``max_bytes``, or written with a newer schema version than this library
    reads."""


def library_version() -> str:
    """The installed version of centroid-gym (``"0.0.0"`` in an uninstalled tree)."""
    try:
        return version("centroid-gym")
    except PackageNotFoundError:
        return "0.0.0"


#: The zlib level of ``compress=True``, chosen by measurement (``benchmarks/bench_limits.py``):
#: the fastest level whose files are within 10% of level 9's on random and on recorded data.
DEFAULT_COMPRESS_LEVEL = 6


def compress_level(compress: Any, *, name: str = "compress") -> int | None:
    """The zlib level that a ``compress=`` option asks for: ``False`` -> ``None`` (stored),
    ``True`` -> :data:`DEFAULT_COMPRESS_LEVEL`, an int ``1``-``9`` -> that level."""
    if isinstance(compress, bool | np.bool_):
        return DEFAULT_COMPRESS_LEVEL if compress else None
    if isinstance(compress, int | np.integer) and 1 <= compress <= 9:
        return int(compress)
    raise TypeError(f"{name} must be a bool or a zlib level 1-9, got {compress!r}")


def _zip_info(name: str, method: int, level: int | None) -> zipfile.ZipInfo:
    # A fixed timestamp and mode, so the same object always gives the same bytes.
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = method
    # The per-member level: ``_compresslevel`` up to Python 3.12, ``compress_level`` after.
    setattr(info, "compress_level" if hasattr(info, "compress_level") else "_compresslevel", level)
    info.external_attr = 0o644 << 16
    return info


def write_archive(
    path: str | os.PathLike[str],
    header: Mapping[str, Any],
    arrays: Mapping[str, np.ndarray],
    *,
    compress_level: int | None = None,
) -> None:
    """Write ``header`` (JSON) and ``arrays`` (``name -> array``, stored as ``name.npy``)
    to one archive at ``path``, atomically.

    Args:
        path: where to write.
        header: JSON-able fields; must hold ``format`` and ``schema_version``. A
            ``members`` list (the sorted member names) is added, so a damaged zip
            directory that hides a member is caught on load.
        arrays: the arrays, in the order they are written. No object dtypes.
        compress_level: ``None`` stores the arrays; ``0``-``9`` deflates them at that
            zlib level.
    """
    if "format" not in header or "schema_version" not in header:
        raise ValueError("header must hold 'format' and 'schema_version'")
    header = dict(header)
    header["members"] = sorted(f"{name}.npy" for name in arrays)
    method = zipfile.ZIP_STORED if compress_level is None else zipfile.ZIP_DEFLATED
    with atomic_open(path, "wb", fsync=True) as fh:
        with zipfile.ZipFile(fh, "w", compression=method, allowZip64=True) as zf:
            zf.writestr(_zip_info("header.json", method, compress_level), json.dumps(header).encode("utf-8"))
            for name, arr in arrays.items():
                with zf.open(_zip_info(f"{name}.npy", method, compress_level), "w", force_zip64=True) as out:
                    np.lib.format.write_array(out, np.asarray(arr), version=(1, 0), allow_pickle=False)


class ArchiveReader:
    """An open archive with its header read and checked for format and version.

    Use as a context manager; :meth:`read_array` reads one member, bounded by its
    expected shape and dtype. Every failure is a :class:`DatasetError` naming ``path``.

    Args:
        path: the file.
        format_name: the ``format`` the header must hold.
        schema_version: the newest schema version the caller reads.
        what: how to call such a file in messages (``"a demonstrations file"``).
        required: the array members (names without ``.npy``) the file must hold.
        optional: the array members it may hold besides.
        max_bytes: the most bytes all arrays together may take once read (8 bytes an
            entry: they are returned as int64 or float64), and the most that a table
            the header implies may take (see :meth:`check_table`); ``None``: no limit.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        format_name: str,
        schema_version: int,
        what: str,
        required: Collection[str],
        optional: Collection[str] = (),
        max_bytes: int | None = DEFAULT_MAX_BYTES,
    ) -> None:
        if max_bytes is not None and (
            isinstance(max_bytes, bool) or not isinstance(max_bytes, int | np.integer) or max_bytes < 0
        ):
            raise ValueError(f"max_bytes must be a non-negative integer or None, got {max_bytes!r}")
        if not isinstance(path, str | os.PathLike):
            raise TypeError(f"path must be a str or os.PathLike, got {type(path).__name__} {path!r}")
        self.path = os.fspath(path)
        self.max_bytes = None if max_bytes is None else int(max_bytes)
        self._budget: float = math.inf if max_bytes is None else int(max_bytes)
        # Opened without blocking (a FIFO would wait for a writer) and checked on the
        # descriptor itself, so the file cannot be swapped between the check and the read.
        try:
            fd = os.open(self.path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
        except FileNotFoundError:
            noun = what.split(" ", 1)[-1]  # "a demonstrations file" -> "demonstrations file"
            raise FileNotFoundError(f"no {noun} at {self.path!r}") from None
        except OSError as exc:
            raise DatasetError(f"{self.path!r} cannot be read: {exc}") from exc
        try:
            mode = os.fstat(fd).st_mode
            if not stat.S_ISREG(mode):
                # A folder, a FIFO or a device (``/dev/zero``) would fail, block or never end.
                raise DatasetError(f"{self.path!r} is not {what}: it is not a regular file")
            os.set_blocking(fd, True)
            self._fh = os.fdopen(fd, "rb")
        except BaseException:
            os.close(fd)
            raise
        try:
            self._zf = zipfile.ZipFile(self._fh, "r")
        except Exception as exc:  # zipfile raises many kinds (BadZipFile, OSError, ...)
            self._fh.close()
            raise DatasetError(
                f"{self.path!r} is not {what} (not a readable zip archive, perhaps truncated or of "
                f"another format): {type(exc).__name__}: {exc}"
            ) from exc
        try:
            self._infos: dict[str, zipfile.ZipInfo] = {}
            for info in self._zf.infolist():
                if info.filename in self._infos:  # zipfile would silently read the last one
                    raise DatasetError(
                        f"{self.path!r} is corrupted: the archive holds member {info.filename!r} twice"
                    )
                self._infos[info.filename] = info
            self.names = frozenset(self._infos)
            self.header = self._read_header(format_name, schema_version, what)
            need = {f"{n}.npy" for n in required}
            allowed = need | {f"{n}.npy" for n in optional} | {"header.json"}
            if not need <= self.names or not self.names <= allowed:
                extra = f" (optionally {sorted(f'{n}.npy' for n in optional)})" if optional else ""
                raise DatasetError(
                    f"{self.path!r}: members must be header.json and {sorted(need)}{extra}, got "
                    f"{sorted(self.names)}"
                )
            members = sorted(self.names - {"header.json"})
            if members != self.header.get("members"):
                raise DatasetError(
                    f"{self.path!r}: the archive holds {members} but its header lists "
                    f"{self.header.get('members')!r}"
                )
        except BaseException:
            self.close()
            raise

    def _read_header(self, format_name: str, schema_version: int, what: str) -> dict[str, Any]:
        info = self._infos.get("header.json")
        if info is None:
            raise DatasetError(f"{self.path!r} is not {what}: it has no header.json member")
        if info.file_size > MAX_HEADER_BYTES:
            raise DatasetError(
                f"{self.path!r}: header.json declares {info.file_size} bytes, more than the limit of "
                f"{MAX_HEADER_BYTES} bytes"
            )
        try:
            with self._zf.open(info) as fh:
                # No more than declared: zipfile inflates up to the size asked for.
                raw = fh.read(info.file_size)
            # Count the values before parsing (every value but the first follows a comma
            # or opens a container), so a header of millions of tiny objects is never built.
            n_values = _count_json_values(raw)
            if n_values <= _HEADER_VALUES:
                header = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{self.path!r}: header.json is not valid JSON: {exc}") from exc
        except Exception as exc:  # a bad CRC, a broken deflate stream, ...
            raise DatasetError(f"{self.path!r} is corrupted: {type(exc).__name__}: {exc}") from exc
        if n_values > _HEADER_VALUES:
            raise DatasetError(
                f"{self.path!r}: header.json holds {n_values} JSON values, more than the limit of "
                f"{_HEADER_VALUES} ({MAX_HEADER_VALUES} for the metadata, the rest for the header's own "
                "fields)"
            )
        if not isinstance(header, dict) or header.get("format") != format_name:
            found = header.get("format") if isinstance(header, dict) else header
            raise DatasetError(
                f"{self.path!r} is not {what}: header format is {found!r}, expected {format_name!r}"
            )
        version_ = header.get("schema_version")
        if isinstance(version_, bool) or not isinstance(version_, int) or version_ < 1:
            raise DatasetError(f"{self.path!r}: schema_version must be a positive integer, got {version_!r}")
        if version_ > schema_version:
            raise DatasetError(
                f"{self.path!r} was written with schema version {version_} (library version "
                f"{header.get('library_version')!r}); this library reads versions up to {schema_version}: "
                "upgrade centroid-gym"
            )
        return header

    def header_int(self, key: str, *, minimum: int = 0, maximum: int | None = None) -> int:
        """The header's integer field ``key``, checked to lie in ``[minimum, maximum]``."""
        value = self.header.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            form = "a non-negative integer" if minimum == 0 else f"an integer >= {minimum}"
            raise DatasetError(f"{self.path!r}: header {key} must be {form}, got {value!r}")
        if maximum is not None and value > maximum:
            raise DatasetError(f"{self.path!r}: header {key} is {value}, more than the possible {maximum}")
        return value

    def check_table(self, n_entries: int, *, itemsize: int = 8, what: str) -> None:
        """Refuse a header whose sizes imply a table of ``n_entries`` values (for example
        the ``(n_states, n_actions)`` counts every estimator makes) larger than
        ``max_bytes``: a forged header must not make later code allocate terabytes."""
        if self.max_bytes is not None and n_entries * itemsize > self.max_bytes:
            raise DatasetError(
                f"{self.path!r}: its header implies {what} of {n_entries * itemsize} bytes, more than "
                f"max_bytes={self.max_bytes}; pass a larger max_bytes (or None) to read it"
            )

    def read_array(self, name: str, shape: tuple[int, ...], *, kind: str) -> np.ndarray:
        """Member ``name.npy``: an array of exactly ``shape`` whose dtype is of ``kind``
        (``"u"``: little-endian unsigned integers, returned as int64; ``"f"``: float64).
        The array is new, C-ordered and writable.

        The member's declared size is checked against ``shape``, and the array's size in
        memory (8 bytes an entry) against the remaining ``max_bytes``, before any data is
        read; the data is then read in chunks straight into the array.
        """
        if kind not in ("u", "f"):
            raise ValueError(f"kind must be 'u' or 'f', got {kind!r}")
        member = f"{name}.npy"
        info = self._infos.get(member)
        if info is None:
            raise DatasetError(f"{self.path!r}: member {member} is missing")
        count = math.prod(shape)  # Python integers: a forged header cannot overflow it
        widest = 8 * count  # no accepted dtype is wider than 8 bytes
        if info.file_size > widest + _NPY_HEADER_MAX:
            raise DatasetError(
                f"{self.path!r}: member {member} declares {info.file_size} bytes, more than an array of "
                f"shape {shape} can take"
            )
        if widest > self._budget:
            raise DatasetError(
                f"{self.path!r}: its arrays need more than max_bytes={self.max_bytes} bytes in memory; "
                "pass a larger max_bytes (or None) to read it"
            )
        try:
            with self._zf.open(info) as fh:
                major, minor = np.lib.format.read_magic(fh)
                if (major, minor) != (1, 0):
                    raise DatasetError(
                        f"{self.path!r}: member {member} has npy version {(major, minor)}, expected (1, 0)"
                    )
                got_shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
                if kind == "u":
                    ok = dtype.kind == "u" and dtype.byteorder in "<|="
                else:
                    ok = dtype == np.dtype("<f8")
                if not ok or dtype.hasobject or fortran or tuple(got_shape) != tuple(shape):
                    what = "an unsigned integer" if kind == "u" else "a float64"
                    raise DatasetError(
                        f"{self.path!r}: member {member} must be {what} array of shape {tuple(shape)} "
                        f"(length {count}), got dtype {dtype} and shape {got_shape}"
                    )
                try:
                    data_start = fh.tell()
                except (OSError, AttributeError):  # pragma: no cover - an unseekable archive
                    data_start = None
                if data_start is not None and info.file_size - data_start < count * dtype.itemsize:
                    # The member's declared size cannot hold the array: truncated, and found
                    # before the array is reserved.
                    raise DatasetError(
                        f"{self.path!r}: member {member} is truncated ({info.file_size - data_start} of "
                        f"{count * dtype.itemsize} bytes)"
                    )
                self._budget -= widest
                # 8-byte dtypes are read straight into the result (uint64 into int64, the
                # same bytes: values >= 2^63 turn negative and fail the callers' range
                # checks); narrower ones are widened chunk by chunk into it, so the peak is
                # the int64 array plus one chunk, never a narrow copy of the whole member.
                out = np.empty(shape, dtype=np.int64 if kind == "u" else np.float64)
                flat = out.reshape(-1)
                nbytes, pos, item = count * dtype.itemsize, 0, dtype.itemsize
                view = memoryview(out).cast("B") if dtype.itemsize == 8 else None
                step = _READ_CHUNK if view is not None else _WIDEN_CHUNK - _WIDEN_CHUNK % item
                while pos < nbytes:
                    chunk = fh.read(min(step, nbytes - pos))  # short only at the end of the member
                    if not chunk or len(chunk) % item:
                        raise DatasetError(
                            f"{self.path!r}: member {member} is truncated ({pos} of {nbytes} bytes)"
                        )
                    if view is not None:
                        view[pos : pos + len(chunk)] = chunk
                    else:
                        flat[pos // item : (pos + len(chunk)) // item] = np.frombuffer(chunk, dtype=dtype)
                    pos += len(chunk)
                if fh.read(1):  # also completes the checksum test of the member
                    raise DatasetError(f"{self.path!r}: member {member} has bytes after its array")
        except DatasetError:
            raise
        except MemoryError:
            raise  # out of memory is the machine's limit, not a corrupted file
        except Exception as exc:  # a bad CRC, a broken deflate stream, a bad npy header, ...
            raise DatasetError(f"{self.path!r} is corrupted: {type(exc).__name__}: {exc}") from exc
        return out

    def close(self) -> None:
        """Close the file."""
        self._zf.close()
        self._fh.close()

    def __enter__(self) -> ArchiveReader:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def smallest_unsigned(max_value: int) -> np.dtype:
    """The narrowest little-endian unsigned dtype that holds ``max_value``."""
    for dt in ("<u1", "<u2", "<u4"):
        if max_value <= np.iinfo(dt).max:
            return np.dtype(dt)
    return np.dtype("<u8")
