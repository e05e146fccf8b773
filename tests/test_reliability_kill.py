"""SIGKILL a CPU training run at random moments (some inside a checkpoint write) and resume it.

After every kill: the run shows as stale in ``fcg runs ls``, every checkpoint file loads, the
metrics file reads (a torn last line is the only thing skipped), and the resume starts from the
newest checkpoint, losing at most one checkpoint interval of training. At the end the run is
``finished`` and its metrics are one increasing sequence of steps.
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import jax
import pytest

from fcg.runs.metrics import read_metrics
from fcg.runs.registry import Registry
from fcg.train.checkpoint import list_checkpoints, load_checkpoint, read_meta

ROOT = Path(__file__).resolve().parents[1]
FCG = [str(ROOT / ".venv" / "bin" / "fcg")]
SLOW_FCG = [sys.executable, str(Path(__file__).parent / "reliability" / "slow_checkpoint_fcg.py")]
INTERVAL_S = 3.0  # logging.checkpoint_every_min=0.05
WRITE_DELAY_S = 0.5
# What can pass between the newest checkpoint and the last logged step besides the interval: one
# slowed checkpoint write and one update plus its log line on a loaded 2-core machine.
SLACK_S = WRITE_DELAY_S + 2.0


def _config_args(total_steps: int) -> list[str]:
    sets = {
        "ppo.total_env_steps": total_steps,
        "logging.checkpoint_every_min": INTERVAL_S / 60,
        "logging.log_every_updates": 2,
        "logging.keep_checkpoints": 3,
    }
    return [arg for key, value in sets.items() for arg in ("--set", f"{key}={value}")]


def fcg_ls_status(root: Path, run_id: str) -> str:
    out = subprocess.run(
        [*FCG, "runs", "ls", "--root", str(root)], capture_output=True, text=True, timeout=60,
        env={**os.environ, "COLUMNS": "250"},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    row = next(line for line in out.stdout.splitlines() if run_id in line)
    return row


def check_checkpoints(folder: Path) -> list[int]:
    """Load every checkpoint (CRC of each member, metadata, declared shapes); their env steps."""
    steps = []
    for path in list_checkpoints(folder):
        meta = read_meta(path)
        template = [jax.ShapeDtypeStruct(tuple(leaf["shape"]), leaf["dtype"]) for leaf in meta["leaves"]]
        _, loaded_meta = load_checkpoint(path, template)
        steps.append(int(loaded_meta["env_steps"]))
    return steps


def check_metrics(run_dir: Path) -> list[dict]:
    """Every metrics line parses; only a torn last line may be skipped (with its warning)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        records = read_metrics(run_dir)
    assert all("partial last line" in str(w.message) for w in caught), [str(w.message) for w in caught]
    return records


def newest_checkpoint_meta(folder: Path) -> dict | None:
    paths = list_checkpoints(folder)
    if not paths:
        return None
    return read_meta(paths[-1])


@dataclass
class Kill:
    moment: str  # "random" or "checkpoint-write"
    after_s: float
    lost_s: float  # training wall time between the newest checkpoint and the last logged step
    lost_steps: int
    torn_line: bool
    first_checkpoint_s: float | None  # start of the process -> its first checkpoint (None: none)


def _wait_for(pred, proc: subprocess.Popen, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            return False
        if pred():
            return True
        time.sleep(0.01)
    return False


def _this_process_checkpointed(folder: Path, since_wall: float) -> bool:
    paths = list_checkpoints(folder)
    return bool(paths) and paths[-1].stat().st_mtime > since_wall


@dataclass(frozen=True)
class Task:
    """What is trained: ``fcg train`` arguments and how long a process may take to its first
    checkpoint (import, env construction, compile or a compilation-cache load)."""

    args: tuple[str, ...]
    startup_s: float
    random_window_s: float = 12.0  # a "random" kill lands 0-this many s after the trainer registered


TOY = Task(("--preset", "toy"), startup_s=120.0)


def real_env_task(dataset_root: str, random_window_s: float = 12.0) -> Task:
    """The smoke preset on the MJX env (UR5e + hand, a baked dataset), 4 envs x 4 steps an update.
    A cold compile of the update takes minutes on the loaded 2-core CPU."""
    sets = {"dataset.root": dataset_root, "ppo.num_envs": 4, "ppo.rollout_steps": 4, "ppo.num_minibatches": 2,
            "ppo.update_epochs": 1, "logging.tensorboard": "false"}  # fmt: skip
    args = ("--preset", "smoke", *(a for k, v in sets.items() for a in ("--set", f"{k}={v}")))
    return Task(args, startup_s=1200.0, random_window_s=random_window_s)


def kill_and_resume(
    tmp_path: Path, moments: list[str], total_steps: int, seed: int, task: Task = TOY
) -> list[Kill]:
    """Kill one process per entry of ``moments`` (after resuming the previous), then finish.

    ``random``: 0 to ``task.random_window_s`` after the process registered (import, compile,
    training alike);
    ``after-checkpoint``: 0-1 interval after its first checkpoint; ``checkpoint-write``: while
    a checkpoint's temp file is being written.
    """
    rng = random.Random(seed)
    kills = len(moments)
    root = tmp_path / "runs"
    env = {**os.environ, "FCG_TEST_CHECKPOINT_DELAY_S": str(WRITE_DELAY_S), "COLUMNS": "200"}
    first = ["train", *task.args, "--root", str(root), "--name", "killed", *_config_args(total_steps)]
    run_id = None
    log: list[Kill] = []
    for i in range(kills + 1):
        moment = moments[i] if i < kills else "none"
        resume_from = (list_checkpoints(root / run_id / "checkpoints") or [None])[-1] if run_id else None
        started_wall = time.time()
        cli = SLOW_FCG if moment == "checkpoint-write" else FCG  # slowed writes only where the kill needs it
        cmd = [*cli, *first] if run_id is None else [*cli, "train", "--resume", run_id, "--root", str(root)]
        started = time.monotonic()
        log_path = tmp_path / f"process-{i:02d}.log"
        with open(log_path, "w") as out:
            proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, text=True, env=env)
        try:
            if run_id is None:
                assert _wait_for(lambda: Registry(root).ids(), proc, 120), "no run folder"
                run_id = Registry(root).ids()[0]
            run_dir = root / run_id
            if i == kills:  # the last process runs to the end
                proc.wait(timeout=task.startup_s + 600)
                assert proc.returncode == 0, log_path.read_text()
                break

            def alive_and_registered(run_dir=run_dir, proc=proc):
                try:
                    return json.loads((run_dir / "meta.json").read_text()).get("pid") == proc.pid
                except (OSError, json.JSONDecodeError):
                    return False

            if moment == "checkpoint-write":
                # wait until this process has logged, then for its temp checkpoint file
                assert _wait_for(alive_and_registered, proc, 120), "trainer never started"
                row = fcg_ls_status(root, run_id)
                assert " running " in row and "stale" not in row, row
                assert _wait_for(
                    lambda d=run_dir: any(d.glob("checkpoints/.ckpt-*.tmp")), proc, task.startup_s
                ), "never saw a checkpoint being written"
                time.sleep(rng.uniform(0.0, 0.8 * WRITE_DELAY_S))
            else:
                assert _wait_for(alive_and_registered, proc, 120), "trainer never started"
                row = fcg_ls_status(root, run_id)
                assert " running " in row and "stale" not in row, row
                if moment == "after-checkpoint":
                    assert _wait_for(
                        lambda d=run_dir, t=started_wall: _this_process_checkpointed(d / "checkpoints", t),
                        proc,
                        task.startup_s,
                    ), "no checkpoint written"
                    time.sleep(rng.uniform(0.0, INTERVAL_S))
                else:
                    time.sleep(rng.uniform(0.0, task.random_window_s))
            assert proc.poll() is None, f"the trainer ended before the kill: {log_path.read_text()}"
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
            after = time.monotonic() - started
            if moment == "checkpoint-write":  # the kill landed inside the write: its temp file is left
                assert list(run_dir.glob("checkpoints/.ckpt-*.tmp"))
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        # --- the state a kill leaves
        said = re.search(r"resumed from (ckpt-\d+\.npz)", log_path.read_text())
        if said and resume_from is not None:
            assert said.group(1) == resume_from.name, "did not resume from the newest checkpoint"
        steps = check_checkpoints(run_dir / "checkpoints")
        assert steps == sorted(steps)
        text = (run_dir / "metrics.jsonl").read_text() if (run_dir / "metrics.jsonl").exists() else ""
        torn = bool(text) and not text.endswith("\n")
        records = check_metrics(run_dir)
        meta = json.loads((run_dir / "meta.json").read_text())  # parses: never half-written
        if meta.get("status") == "running":
            assert "stale" in fcg_ls_status(root, run_id)
        newest = newest_checkpoint_meta(run_dir / "checkpoints")
        lost_s, lost_steps = 0.0, 0
        if newest is not None and records:
            last = records[-1]
            lost_steps = max(0, last["step"] - int(newest["env_steps"]))
            lost_s = max(0.0, float(last["wall_time"]) - float(newest["wall_time"]))
            # A process's first update carries its compile or cache load in the run's wall time (the
            # real env: ~40-240 s here); the trainer checkpoints right after it, so losing that one
            # update is the most a restart can cost besides an interval.
            one_update = int(newest["env_steps"]) // max(int(newest["update"]), 1)
            assert lost_s <= INTERVAL_S + SLACK_S or lost_steps <= one_update, (lost_s, last, newest)
        own = [p.stat().st_mtime - started_wall for p in list_checkpoints(run_dir / "checkpoints")]
        first_checkpoint_s = min((t for t in own if t > 0), default=None)
        log.append(Kill(moment, after, lost_s, lost_steps, torn, first_checkpoint_s))
    # --- the end: finished, the record is whole
    meta = json.loads((root / run_id / "meta.json").read_text())
    assert meta["status"] == "finished"
    assert "finished" in fcg_ls_status(root, run_id)
    assert len(meta["resumes"]) == kills
    records = check_metrics(root / run_id)
    logged = [r["step"] for r in records if "event" not in r]
    assert logged == sorted(logged) and len(set(logged)) == len(logged), "metrics rewound wrongly"
    assert logged[-1] == meta["env_steps"] >= total_steps
    check_checkpoints(root / run_id / "checkpoints")
    assert not list((root / run_id / "checkpoints").glob(".*.tmp"))  # resumes clear what kills left
    return log


def _report(log: list[Kill], tmp_path: Path) -> None:
    lines = [
        f"{k.moment:16s} after {k.after_s:5.1f} s: lost {k.lost_s:4.1f} s / {k.lost_steps:7d} steps"
        + (f", first checkpoint {k.first_checkpoint_s:5.1f} s after start" if k.first_checkpoint_s else "")
        + (" (torn metrics line)" if k.torn_line else "")
        for k in log
    ]
    print("\n".join(lines))
    (tmp_path / "kills.txt").write_text("\n".join(lines) + "\n")


def test_two_kills_then_resume_to_the_end(tmp_path):
    log = kill_and_resume(tmp_path, ["after-checkpoint", "checkpoint-write"], total_steps=200_000, seed=1)
    _report(log, tmp_path)


@pytest.mark.slow
def test_twenty_kills_then_resume_to_the_end(tmp_path):
    moments = ["random", "checkpoint-write", "after-checkpoint"] * 7
    log = kill_and_resume(tmp_path, moments[:20], total_steps=2_000_000, seed=int(time.time()))
    _report(log, tmp_path)


@pytest.mark.slow
@pytest.mark.timeout(3600)  # a cold compile of the update took 12 min on the loaded 2-core CPU
def test_kills_of_a_real_env_run_then_resume_to_the_end(tmp_path, smoke_dataset):
    """The smoke preset on the MJX env: killed after a checkpoint (the compile is cached by then),
    at a random moment (mostly while tracing or loading the cached update) and inside a checkpoint
    write, then resumed to the end. Prints each process's time from start to its first update."""
    task = real_env_task(smoke_dataset.dataset.root)
    log = kill_and_resume(
        tmp_path, ["after-checkpoint", "random", "checkpoint-write"], 3200, seed=2, task=task
    )
    _report(log, tmp_path)


@pytest.mark.slow
@pytest.mark.timeout(5400)  # one cold compile of the update (4-12 min here), then 20 cached restarts
def test_twenty_kills_of_a_real_env_run_then_resume_to_the_end(tmp_path, smoke_dataset):
    """Issue 9's 20 kills on the smoke preset's MJX env: 7 within an interval after a checkpoint,
    7 at a random moment 0-60 s after the trainer registered (building the env, tracing, loading
    the cached update, the first update, training), 6 inside a checkpoint write; resumed each time.

    The first kill waits for a checkpoint, so the cold compile lands in the persistent compilation
    cache (``$FCG_HOME/jax-cache``, under tmp here) once and every later process loads it."""
    task = real_env_task(smoke_dataset.dataset.root, random_window_s=60.0)
    moments = ["after-checkpoint", "random", "checkpoint-write"] * 7
    seed = int(time.time())
    print(f"seed {seed}")
    # 48,000 steps (3,000 updates): enough that no process before the last reaches the end. With 6,400
    # the 20th process once resumed at update 391/400 and finished before its kill (13 Dec, ~190
    # steps/s); with 16,000 it resumed at 831/1,000 and finished (14 Dec, 252 steps/s); with 48,000
    # one resumed at update 2,682/3,000 and finished (22 Dec, ~280 steps/s: resumed processes no
    # longer trace their update, so each trains longer before its kill). 96,000 (6,000 updates)
    # doubles that margin; the last process then trains ~50 k steps more (~3 min).
    log = kill_and_resume(tmp_path, moments[:20], 96_000, seed=seed, task=task)
    _report(log, tmp_path)
