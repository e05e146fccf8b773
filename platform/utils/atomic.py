"""Atomic file writes: a reader sees the old file or the new one, never half of either.

Write to a temporary file in the same folder, fsync it, then ``os.replace`` it over the target and
fsync the folder. If anything fails (disk full, read-only folder) the temporary file is removed,
the previous file is left untouched and :class:`fcg.errors.OutputError` names the target.

``tempfile`` creates files 0600 and folders 0700; the results get the modes a plain ``open`` or
``mkdir`` would give under the process umask, so runs and datasets stay readable by the group.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from fcg.errors import OutputError


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):  # some filesystems refuse fsync on folders
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _read_umask() -> int:
    mask = os.umask(0o022)  # the only way to read it; read once (os.umask is process-wide, not thread-safe)
    os.umask(mask)
    return mask


_UMASK = _read_umask()
# Storage faults, as opposed to errors of the code inside the ``with`` block.
STORAGE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG})


def _is_storage_fault(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and not isinstance(exc, OutputError) and exc.errno in STORAGE_ERRNOS


def _output_error(path: Path, exc: OSError) -> OutputError:
    return OutputError(
        exc.errno, f"{path}: cannot write ({exc.strerror or exc}); the previous version is unchanged"
    )


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """``with atomic_open(p, "wb") as f: f.write(...)`` replaces ``p`` only if the block succeeds."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open supports 'w' and 'wb', not {mode!r}")
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        if _is_storage_fault(exc):
            raise _output_error(path, exc) from exc
        raise
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if _is_storage_fault(exc):
            raise _output_error(path, exc) from exc
        raise
    _fsync_dir(path.parent)


def remove_temp_files(folder: str | Path) -> list[Path]:
    """Delete the temp files a killed writer left in ``folder`` (``.<name>.*.tmp``); only call it
    where no other process writes (e.g. a resumed run, which refuses to start while its run is alive)."""
    folder = Path(folder)
    removed = [p for p in folder.glob(".*.tmp") if p.is_file()] if folder.is_dir() else []
    for p in removed:
        p.unlink(missing_ok=True)
    return removed


def write_text(path: str | Path, text: str) -> None:
    with atomic_open(path, "w") as f:
        f.write(text)


def write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_open(path, "wb") as f:
        f.write(data)


def write_json(path: str | Path, obj: Any) -> None:
    write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=str) + "\n")


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Build a folder under a temporary name and move it into place when the block succeeds.

    An existing folder at ``path`` is replaced only after the new one is complete.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
        tmp.chmod(0o777 & ~_UMASK)
    except OSError as exc:
        if _is_storage_fault(exc):
            raise _output_error(path, exc) from exc
        raise
    try:
        yield tmp
        if path.exists():
            old = path.with_name(f".{path.name}.old-{os.getpid()}")
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if _is_storage_fault(exc):
            raise _output_error(path, exc) from exc
        raise
    _fsync_dir(path.parent)
