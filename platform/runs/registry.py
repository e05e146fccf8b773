"""The run registry: every run is a folder ``<runs_root>/<id>/`` with a complete, comparable record.

Layout of a run folder::

    config.yaml      resolved configuration (what actually ran)
    meta.json        id, name, tags, group, status, code commit + dirty flag, versions, device,
                     seed, host, start/end time, command line
    metrics.jsonl    one JSON object per logged step (see metrics.py)
    events.*         TensorBoard event files (same scalars)
    error.txt        traceback, when status is 'failed'
    checkpoints/     atomic, resumable training state
    eval/            eval tables (JSON, Markdown) and plots
    rollouts/        MCAP episodes

Ids sort by creation time and are unique even for runs started in the same second by separate
processes: a timestamp with microseconds plus random bytes; a run folder is built under a temp name
and renamed into place, so it is complete or absent.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import platform as stdlib_platform
import re
import secrets
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from fcg.config import Config, load_config_file, to_yaml
from fcg.errors import RunError
from fcg.utils.atomic import write_json, write_text

STATUSES = ("running", "finished", "failed", "interrupted")
SUBDIRS = ("checkpoints", "eval", "rollouts")
_ID_RE = re.compile(r"^[0-9]{8}-[0-9]{6}-[0-9]{6}-[0-9a-f]{4}$")
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")
TRACKED_PACKAGES = ("fcg", "jax", "jaxlib", "mujoco", "mujoco-mjx", "optax", "numpy", "trimesh", "coacd")


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def new_run_id(when: datetime | None = None) -> str:
    when = when or datetime.now(UTC)
    return when.strftime("%Y%m%d-%H%M%S-%f") + "-" + secrets.token_hex(2)


def validate_name(name: str, what: str = "run name") -> str:
    """Names become parts of paths and table cells: no separators, no traversal, no control chars."""
    if not _NAME_RE.fullmatch(name or ""):  # fullmatch: `$` alone accepts a trailing newline
        raise RunError(
            f"invalid {what} {name!r}: use 1-64 letters, digits, '.', '_' or '-', starting with a letter or digit"
        )
    return name


def code_version(repo: Path | None = None) -> dict[str, Any]:
    """The git commit of the source tree fcg runs from, and whether it has uncommitted changes."""
    repo = repo or Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = bool(
            subprocess.run(
                ["git", "status", "--porcelain", "--untracked-files=no"],
                cwd=repo, capture_output=True, text=True, timeout=10, check=True,
            ).stdout.strip()
        )  # fmt: skip
        return {"commit": commit, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def package_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in TRACKED_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def device_description() -> str:
    """Named without importing JAX when it is not loaded yet (keeps ``fcg runs`` fast)."""
    if "jax" not in sys.modules:
        return os.environ.get("JAX_PLATFORMS", "") or "not initialised"
    import jax

    devices = jax.devices()
    kinds = sorted({d.device_kind for d in devices})
    return f"{len(devices)} x {', '.join(kinds)} ({jax.default_backend()})"


@dataclass
class Run:
    """A handle on one run folder. Reading never needs the run to be alive."""

    path: Path

    @property
    def id(self) -> str:
        return self.path.name

    @property
    def meta_path(self) -> Path:
        return self.path / "meta.json"

    def meta(self) -> dict[str, Any]:
        try:
            return json.loads(self.meta_path.read_text())
        except FileNotFoundError:
            raise RunError(f"{self.meta_path}: missing: not a run folder") from None
        except json.JSONDecodeError as exc:
            raise RunError(f"{self.meta_path}: corrupt JSON: {exc.msg} at line {exc.lineno}") from None

    def update_meta(self, **fields: Any) -> dict[str, Any]:
        meta = self.meta()
        meta.update(fields)
        write_json(self.meta_path, meta)
        return meta

    def config(self) -> Config:
        path = self.path / "config.yaml"
        if not path.exists():
            raise RunError(f"{path}: missing: the run has no resolved config")
        return load_config_file(path)

    @property
    def checkpoints(self) -> Path:
        return self.path / "checkpoints"

    @property
    def eval_dir(self) -> Path:
        return self.path / "eval"

    @property
    def rollouts(self) -> Path:
        return self.path / "rollouts"

    def metrics_writer(self, tensorboard: bool = True):
        from fcg.runs.metrics import MetricsWriter

        return MetricsWriter(self.path, tensorboard=tensorboard)

    def metrics(self) -> list[dict[str, Any]]:
        from fcg.runs.metrics import read_metrics

        return read_metrics(self.path)

    # ----------------------------------------------------------------- lifecycle

    def finish(self, status: str, error: str | None = None) -> None:
        if status not in STATUSES:
            raise ValueError(status)
        if error is not None:
            write_text(self.path / "error.txt", error)
        self.update_meta(status=status, end_time=now_iso())

    @contextmanager
    def activate(self) -> Iterator[Run]:
        """Mark the run running for the block; leave the truthful status however the block ends.

        Normal exit -> finished; exception -> failed with ``error.txt``; Ctrl-C or SIGTERM ->
        interrupted. (SIGKILL cannot be caught: such a run stays 'running' until resumed, and
        ``fcg runs ls`` shows it as stale when its process is gone.)
        """
        self.update_meta(status="running", pid=os.getpid(), host=socket.gethostname(), resumed_at=now_iso())
        previous = signal.getsignal(signal.SIGTERM)

        def on_term(signum, frame):  # noqa: ARG001
            raise KeyboardInterrupt("SIGTERM")

        in_main = _in_main_thread()
        if in_main:
            signal.signal(signal.SIGTERM, on_term)
        try:
            yield self
        except KeyboardInterrupt:
            with contextlib.suppress(OSError):  # a full or read-only disk must not hide the first error
                self.finish("interrupted")
            raise
        except BaseException:
            with contextlib.suppress(OSError):
                self.finish("failed", error=traceback.format_exc())
            raise
        else:
            self.finish("finished")
        finally:
            if in_main:
                signal.signal(signal.SIGTERM, previous)


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


class Registry:
    """All runs under one root folder."""

    def __init__(self, root: str | Path = "runs"):
        self.root = Path(root)

    def create(
        self,
        config: Config,
        name: str | None = None,
        tags: list[str] | tuple[str, ...] = (),
        group: str | None = None,
        command: list[str] | None = None,
        extra_meta: dict[str, Any] | None = None,
    ) -> Run:
        name = validate_name(name or config.preset)
        for tag in tags:
            validate_name(tag, "tag")
        if group is not None:
            validate_name(group, "group")
        command_line = shlex.join(command if command is not None else sys.argv)
        command = list(command) if command is not None else [Path(sys.argv[0]).name, *sys.argv[1:]]
        self.root.mkdir(parents=True, exist_ok=True)
        for _ in range(100):
            run_id = new_run_id()
            path = self.root / run_id
            # Built under a temp name and renamed into place: a process killed while creating a run
            # leaves no folder without config.yaml or meta.json. A rename never replaces another
            # process's run folder (it is not empty), so ids stay unique.
            tmp = self.root / f".{run_id}.tmp"
            try:
                tmp.mkdir()
                for sub in SUBDIRS:
                    (tmp / sub).mkdir()
                write_text(tmp / "config.yaml", to_yaml(config))
                meta = {
                    "id": run_id,
                    "name": name,
                    "tags": list(tags),
                    "group": group,
                    "preset": config.preset,
                    "seed": config.seed,
                    "status": "created",
                    "start_time": now_iso(),
                    "end_time": None,
                    "command": command,
                    "command_line": command_line,
                    "cwd": os.getcwd(),
                    "code": code_version(),
                    "packages": package_versions(),
                    "python": sys.version.split()[0],
                    "platform": stdlib_platform.platform(),
                    "host": socket.gethostname(),
                    "device": device_description(),
                    **(extra_meta or {}),
                }
                write_json(tmp / "meta.json", meta)
                os.rename(tmp, path)
                break
            except BaseException as exc:  # a killed process leaves only a hidden .tmp folder, ids() skips it
                shutil.rmtree(tmp, ignore_errors=True)
                if not (isinstance(exc, OSError) and exc.errno in (errno.EEXIST, errno.ENOTEMPTY)):
                    raise
        else:  # pragma: no cover - needs 100 collisions of 16 random bits within a microsecond
            raise RunError(f"{self.root}: could not allocate a unique run id")
        return Run(path)

    def get(self, run_id_or_path: str) -> Run:
        """A run by id, unique id prefix, name (newest of that name), or folder path."""
        candidate = Path(run_id_or_path)
        if candidate.is_dir() and (candidate / "meta.json").exists():
            return Run(candidate)
        if "/" in run_id_or_path or run_id_or_path in ("", ".", ".."):
            raise RunError(f"{run_id_or_path}: no run folder there")
        if not self.root.is_dir():
            raise RunError(f"{self.root}: no runs folder")
        ids = self.ids()
        if run_id_or_path in ids:
            return Run(self.root / run_id_or_path)
        prefixed = [i for i in ids if i.startswith(run_id_or_path)]
        if len(prefixed) == 1:
            return Run(self.root / prefixed[0])
        if len(prefixed) > 1:
            raise RunError(f"run id prefix '{run_id_or_path}' is ambiguous: {', '.join(prefixed[:5])}")
        named = [r for r in self.list() if _safe_meta(r).get("name") == run_id_or_path]
        if named:
            return named[-1]
        raise RunError(f"no run '{run_id_or_path}' under {self.root}")

    def ids(self) -> list[str]:
        if not self.root.is_dir():
            return []
        return sorted(p.name for p in self.root.iterdir() if p.is_dir() and _ID_RE.fullmatch(p.name))

    def list(self) -> list[Run]:
        return [Run(self.root / i) for i in self.ids()]

    def remove(self, run: Run) -> None:
        if run.path.resolve().parent != self.root.resolve():
            raise RunError(f"{run.path}: refusing to delete a folder outside {self.root}")
        shutil.rmtree(run.path)


def _safe_meta(run: Run) -> dict[str, Any]:
    try:
        return run.meta()
    except RunError:
        return {}


def is_stale(meta: dict[str, Any]) -> bool:
    """A 'running' run whose process on this host no longer exists (killed with SIGKILL)."""
    if meta.get("status") != "running" or meta.get("host") != socket.gethostname():
        return False
    pid = meta.get("pid")
    if not isinstance(pid, int):
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False
