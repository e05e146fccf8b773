"""One metrics API: every scalar goes to ``metrics.jsonl`` and to TensorBoard event files.

``metrics.jsonl`` holds one JSON object per logged step::

    {"step": 123456, "wall_time": 81.2, "time": "2026-12-13T08:40:00.000+00:00", "train/success": 0.41, ...}

``step`` counts environment steps, ``wall_time`` seconds of training (summed over resumed
processes, so curves of split runs line up). Lines are appended and flushed one at a time; a
process killed mid-write leaves at most one partial last line, which the reader skips.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path
from typing import Any

from fcg.errors import OutputError
from fcg.runs.registry import now_iso

METRICS_FILE = "metrics.jsonl"


def _clean(value: Any) -> Any:
    """JSON has no NaN/inf: store them as strings so the file stays valid JSON per line."""
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


class MetricsWriter:
    def __init__(self, run_dir: str | Path, tensorboard: bool = True):
        self.path = Path(run_dir) / METRICS_FILE
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()
        self._tb = None
        if tensorboard:
            from tensorboardX import SummaryWriter

            self._tb = SummaryWriter(logdir=str(run_dir), flush_secs=30)

    def log(self, step: int, metrics: dict[str, Any], wall_time: float | None = None) -> None:
        record = {
            "step": int(step),
            "wall_time": None if wall_time is None else float(wall_time),
            "time": now_iso(),
        }
        record.update({str(k): _clean(v) for k, v in metrics.items()})
        try:
            self._file.write(json.dumps(record) + "\n")
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:  # disk full: name the file (a torn last line is skipped by the reader)
            raise OutputError(
                exc.errno, f"{self.path}: cannot append ({exc.strerror}); earlier lines are intact"
            ) from exc
        if self._tb is not None:
            for key, value in record.items():
                if key in ("step", "time", "wall_time"):
                    continue
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    self._tb.add_scalar(key, value, global_step=int(step), walltime=None)

    def close(self) -> None:
        """Close both files; a storage fault becomes an OutputError naming the file, after both are closed."""
        error = None
        if not self._file.closed:
            try:
                self._file.close()  # retries what a failed write left in the buffer
            except OSError as exc:
                error = OutputError(exc.errno, f"{self.path}: cannot append ({exc.strerror})")
        if self._tb is not None:
            tb, self._tb = self._tb, None
            try:
                tb.close()
            except OSError as exc:  # tensorboardX would retry at exit and print a traceback
                for writer in tb.all_writers.values():
                    writer.event_writer._closed = True
                error = error or OutputError(
                    exc.errno, f"{self.path.parent}: cannot write TensorBoard events ({exc.strerror})"
                )
        if error is not None:
            raise error

    def __enter__(self) -> MetricsWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self.close()
        except OutputError:
            if exc_type is None:
                raise  # otherwise the error that ended the block is the one to report


def read_metrics(run_dir: str | Path) -> list[dict[str, Any]]:
    """All records, in order. A torn last line (killed writer) is skipped with a warning."""
    path = Path(run_dir) / METRICS_FILE
    if not path.exists():
        return []
    records = []
    lines = path.read_text(encoding="utf-8").splitlines()
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            if number == len(lines):
                warnings.warn(f"{path}: skipped a partial last line {number}", stacklevel=2)
                continue
            raise ValueError(f"{path}: line {number} is not valid JSON") from None
        for key, value in record.items():
            if value in ("nan", "inf", "-inf"):
                record[key] = float(value)
        records.append(record)
    return records


def truncate_metrics(run_dir: str | Path, max_step: int) -> None:
    """Drop records past ``max_step`` (a resumed run rewinds to its checkpoint's step)."""
    from fcg.utils.atomic import write_text

    path = Path(run_dir) / METRICS_FILE
    if not path.exists():
        return
    kept = [json.dumps(r) for r in read_metrics(run_dir) if r.get("step", 0) <= max_step]
    write_text(path, "".join(line + "\n" for line in kept))


def series(records: list[dict[str, Any]], key: str) -> tuple[list[int], list[float], list[float]]:
    """(steps, wall_times, values) of one metric, skipping records that lack it."""
    steps, walls, values = [], [], []
    for r in records:
        if key in r and isinstance(r[key], (int, float)) and not isinstance(r[key], bool):
            steps.append(r["step"])
            walls.append(r.get("wall_time") or math.nan)
            values.append(float(r[key]))
    return steps, walls, values
