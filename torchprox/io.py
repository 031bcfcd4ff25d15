"""The file boundary: atomic writes, so that a reader never sees a half-written file
(:func:`atomic_path`, :func:`atomic_write_text`, :func:`atomic_write_with`), and one strict JSON
reader for every document torchprox reads (:func:`read_json`, :func:`parse_json`).

Every file torchprox writes goes through these; the command-line program's runs use them too."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from .errors import FileFormatError, InvalidInputError

__all__ = ["MAX_JSON_BYTES", "atomic_path", "atomic_write_text", "atomic_write_with", "parse_json", "read_json"]

#: The largest JSON document :func:`read_json` reads, in bytes (64 MiB: a full reward cache is
#: about 1 MB, a model document a few kB).
MAX_JSON_BYTES = 64 * 1024 * 1024


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success fsync it and rename it over ``path``.

    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise InvalidInputError(f"cannot write {str(target)!r}: {exc.strerror or exc}") from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        try:
            with open(tmp_path, "rb+") as fh:
                os.fsync(fh.fileno())
            # mkstemp creates 0600; give the file the mode a plain open() would (0666 less the umask)
            os.chmod(tmp_path, 0o666 & ~_umask())
            os.replace(tmp_path, target)
        except OSError as exc:  # disk full, the target a folder, ...: the old file stays as it was
            raise InvalidInputError(f"cannot write {str(target)!r}: {exc.strerror or exc}") from None
        with contextlib.suppress(OSError):  # persist the rename itself where the OS allows
            dir_fd = os.open(target.parent, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()


def _umask() -> int:
    """The process umask: read from /proc on Linux (setting it to read it back is racy with
    other threads creating files), else set and restored."""
    with contextlib.suppress(OSError, ValueError, StopIteration), open("/proc/self/status", encoding="ascii") as fh:
        return int(next(line for line in fh if line.startswith("Umask:")).split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def atomic_write_with(path: str | os.PathLike, write: Callable[[Path], object]) -> Path:
    """Let ``write(tmp_path)`` produce the file, then move it into place atomically."""
    with atomic_path(path) as tmp:
        write(tmp)
    return Path(path)


def _no_constant(name: str) -> Any:
    raise ValueError(f"non-standard JSON constant {name} (JSON has no NaN or Infinity)")


def parse_json(text: str | bytes, source: str = "document") -> Any:
    """Parse standard JSON strictly: ``NaN``, ``Infinity`` and ``-Infinity``, which Python's
    :mod:`json` accepts by default, are refused, as are bytes that are not UTF-8.

    Raises:
        FileFormatError: naming ``source``, the problem and, for a syntax error, the line and column.
    """
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise FileFormatError(f"{source}: not UTF-8 text (byte {exc.start})") from None
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{source}: not a complete JSON document (truncated or not JSON): {exc}") from None
    except ValueError as exc:  # _no_constant, or a number too long to convert
        raise FileFormatError(f"{source}: {exc}") from None
    except RecursionError:
        raise FileFormatError(f"{source}: JSON nested too deeply") from None


def read_json(path: str | os.PathLike, what: str = "file") -> Any:
    """Read a JSON document from ``path`` strictly (:func:`parse_json`), at most
    :data:`MAX_JSON_BYTES` bytes; ``what`` names the kind of file in error messages
    ("model file", "scenario file", ...).

    Raises:
        FileFormatError: the file cannot be read, is too large, is not UTF-8 or not standard
            JSON; the message names the file.
    """
    p = Path(os.fspath(path))
    try:
        with open(p, "rb") as fh:
            data = fh.read(MAX_JSON_BYTES + 1)
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot read the {what}: {exc.strerror or exc}") from None
    except ValueError as exc:  # open() refuses a path with a NUL byte
        raise FileFormatError(f"{p}: cannot read the {what}: {exc}") from None
    if len(data) > MAX_JSON_BYTES:
        raise FileFormatError(f"{p}: the {what} is larger than the {MAX_JSON_BYTES // 2**20} MiB limit")
    return parse_json(data, source=str(p))
