"""Disk full and read-only output folders under a real training run (the CLI in a subprocess).

A small tmpfs is filled while the trainer runs; a read-only bind mount is laid over the run's
checkpoints folder mid-run; the runs root itself is read-only. Each time: exit code 2, one line
naming the file and the fault, the previous checkpoint loads, and (disk full) the run resumes to
the end once space is back. Needs root for mounts (skipped otherwise).
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import pytest
from test_reliability_inputs import FCG, assert_refused
from test_reliability_kill import check_checkpoints, check_metrics

from fcg.runs.registry import Registry
from fcg.train.checkpoint import list_checkpoints

TRAIN = ["train", "--preset", "toy", "--set", "logging.checkpoint_every_min=0.02",
         "--set", "ppo.total_env_steps=3000000"]  # fmt: skip


def _mount(args: list[str]) -> None:
    if os.geteuid() != 0:
        pytest.skip("mounts need root")
    res = subprocess.run(["mount", *args], capture_output=True, text=True)
    if res.returncode:
        pytest.skip(f"cannot mount here: {res.stderr.strip()}")


@pytest.fixture
def mounts():
    made: list[Path] = []
    yield made
    for path in reversed(made):
        subprocess.run(["umount", "-l", str(path)], check=False)


def _start(args: list[str], log: Path) -> subprocess.Popen:
    env = {**os.environ, "COLUMNS": "400"}
    with open(log, "w") as out:
        return subprocess.Popen([FCG, *args], stdout=subprocess.DEVNULL, stderr=out, text=True, env=env)


def _finish(proc: subprocess.Popen, log: Path) -> subprocess.CompletedProcess:
    proc.wait(timeout=300)
    return subprocess.CompletedProcess(proc.args, proc.returncode, "", log.read_text())


def _wait_for_checkpoints(root: Path, proc: subprocess.Popen, count: int) -> Path:
    end = time.monotonic() + 180
    while time.monotonic() < end and proc.poll() is None:
        ids = Registry(root).ids()
        if ids and len(list_checkpoints(root / ids[0] / "checkpoints")) >= count:
            return root / ids[0]
        time.sleep(0.05)
    raise AssertionError(f"no checkpoint appeared (exit {proc.poll()})")


@pytest.mark.slow  # 40-70 s: two training processes
def test_disk_full_mid_run_then_resume(tmp_path, mounts):
    disk = tmp_path / "disk"
    disk.mkdir()
    _mount(["-t", "tmpfs", "-o", "size=6m", "tmpfs", str(disk)])
    mounts.append(disk)
    root = disk / "runs"
    proc = _start([*TRAIN, "--root", str(root)], tmp_path / "a.log")
    try:
        run = _wait_for_checkpoints(root, proc, 1)
        with open(disk / "filler", "wb") as filler:  # take every free byte
            try:
                while True:
                    filler.write(b"\0" * (1 << 16))
                    filler.flush()
            except OSError:
                pass
        res = _finish(proc, tmp_path / "a.log")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    line = assert_refused(res, str(run), "No space left on device")
    assert "checkpoint" in line or "metrics.jsonl" in line or "meta.json" in line, line
    steps = check_checkpoints(run / "checkpoints")  # every checkpoint left loads
    assert steps
    check_metrics(run)
    assert not [p for p in (run / "checkpoints").iterdir() if p.name.endswith(".tmp")]
    (disk / "filler").unlink()
    row = subprocess.run([FCG, "runs", "ls", "--root", str(root)], capture_output=True, text=True,
                         env={**os.environ, "COLUMNS": "250"}).stdout  # fmt: skip
    assert "stale" in row or "failed" in row, row  # never claims to be running
    resumed = subprocess.run(
        [FCG, "train", "--resume", run.name, "--root", str(root)], capture_output=True, text=True, timeout=600
    )
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads((run / "meta.json").read_text())["status"] == "finished"


def test_read_only_checkpoints_folder_mid_run(tmp_path, mounts):
    root = tmp_path / "runs"
    proc = _start([*TRAIN, "--root", str(root)], tmp_path / "b.log")
    try:
        run = _wait_for_checkpoints(root, proc, 1)
        _mount(["--bind", "-o", "ro", str(run / "checkpoints"), str(run / "checkpoints")])
        mounts.append(run / "checkpoints")
        before = {p.name: p.read_bytes() for p in list_checkpoints(run / "checkpoints")}
        res = _finish(proc, tmp_path / "b.log")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert_refused(res, str(run / "checkpoints" / "ckpt-"), "Read-only file system")
    assert {p.name: p.read_bytes() for p in list_checkpoints(run / "checkpoints")} == before
    check_checkpoints(run / "checkpoints")
    assert json.loads((run / "meta.json").read_text())["status"] == "failed"  # meta.json is still writable


def test_read_only_runs_root_creates_nothing(tmp_path, mounts):
    root = tmp_path / "runs"
    root.mkdir()
    _mount(["--bind", "-o", "ro", str(root), str(root)])
    mounts.append(root)
    res = subprocess.run([FCG, *TRAIN, "--root", str(root)], capture_output=True, text=True, timeout=120,
                         env={**os.environ, "COLUMNS": "400"})  # fmt: skip
    assert_refused(res, str(root), "Read-only file system")
    assert list(root.iterdir()) == []
