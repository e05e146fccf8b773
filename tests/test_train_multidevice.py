"""Training sharded over 2 XLA host devices equals training on 1, and checkpoints move between
device counts.

The scenarios run in a subprocess (tests/multidevice_worker.py) started with
``--xla_force_host_platform_device_count=2`` appended to XLA_FLAGS: the device count is fixed when
JAX starts, and this pytest process has started it with one device. Both device counts run in
that one subprocess (1 device = its first host device, through the unsharded single-device path).

Tolerances (float32; the only difference between the programs is the summation order of the
cross-device reductions: gradients, loss means, normaliser moments): every training-state leaf
(params, Adam moments, normalisers, learning rate) within rtol 1e-5 / atol 1e-6, logged losses
within rtol 1e-4 / atol 1e-6; step counts, curriculum stage and episode counts exactly.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from fcg.cli import main
from fcg.config import to_yaml
from fcg.errors import ConfigError
from fcg.train.checkpoint import read_checkpoint
from fcg.train.devices import local_mesh

WORKER = Path(__file__).with_name("multidevice_worker.py")
STATE_TOL = {"rtol": 1e-5, "atol": 1e-6}
LOSS_TOL = {"rtol": 1e-4, "atol": 1e-6}
# The robot env: its rollout (policy, float32 physics) does not round bitwise the same on a 2-env
# shard as on the 4-env batch (the logged env metrics, rollout means, differ by up to 2e-5;
# contacts amplify it), and
# Adam turns gradient components near zero into lr-sized steps of either sign. Measured on 2
# updates (deterministic): every state leaf within 2.5e-3 of its largest magnitude, losses within
# 1.4e-4 relative.
# Bounds: 1e-2 of the leaf's scale, losses rtol 1e-3; a sharding fault (per-device normalisers,
# a missing gradient all-reduce) moves leaves by a sizeable share of their scale.
REAL_LEAF_SCALE_TOL = 1e-2
REAL_LOSS_TOL = {"rtol": 1e-3, "atol": 1e-6}


def _run_worker(tmp_path, preset, sets, runs, host_devices=2, timeout=600, config_file=None):
    spec = {"preset": preset, "sets": [f"logging.runs_root={tmp_path / 'runs'}", "logging.tensorboard=false",
                                       *sets], "runs": runs, "config_file": config_file}  # fmt: skip
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env["XLA_FLAGS"] = (
        f"{env.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={host_devices}".strip()
    )
    proc = subprocess.run(
        [sys.executable, str(WORKER), str(tmp_path / "spec.json"), str(tmp_path / "out.json")],
        env=env, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads((tmp_path / "out.json").read_text())
    assert out["local_devices"] == host_devices
    return out


def _state(checkpoint):
    arrays, meta = read_checkpoint(checkpoint)
    return {leaf["path"]: arrays[f"leaf_{i:05d}"] for i, leaf in enumerate(meta["leaves"])}, meta


def _scaled_deviations(state_a, state_b):
    """``max |b - a| / max |a|`` of every floating-point state leaf (``max |b|`` for an all-zero leaf)."""
    out = {}
    for key, x in state_a.items():
        if x.dtype.kind == "f" and x.size:
            diff = float(np.abs(state_b[key].astype(np.float64) - x).max())
            scale = float(np.abs(x).max())
            out[key] = diff / scale if scale > 0 else diff
    return out


def _assert_same_run(a, b, state_tol=STATE_TOL, loss_tol=LOSS_TOL, leaf_scale_tol=None):
    """Same counters exactly; losses within ``loss_tol``; state leaves elementwise within
    ``state_tol``, or with ``leaf_scale_tol`` within that share of each leaf's largest magnitude."""
    assert (a["updates"], a["env_steps"], a["stage"]) == (b["updates"], b["env_steps"], b["stage"])
    assert a["metrics"]["train/episodes"] == b["metrics"]["train/episodes"]
    losses = sorted(k for k in a["metrics"] if k.startswith("loss/"))
    assert losses and losses == sorted(k for k in b["metrics"] if k.startswith("loss/"))
    for key in losses:
        np.testing.assert_allclose(b["metrics"][key], a["metrics"][key], err_msg=key, **loss_tol)
    state_a, state_b = _state(a["checkpoint"])[0], _state(b["checkpoint"])[0]
    assert state_a.keys() == state_b.keys()
    if leaf_scale_tol is not None:
        worst = max(_scaled_deviations(state_a, state_b).items(), key=lambda kv: kv[1])
        assert worst[1] <= leaf_scale_tol, worst
        return
    for key in state_a:
        np.testing.assert_allclose(state_b[key], state_a[key], err_msg=key, **state_tol)


@pytest.fixture(scope="module")
def toy_runs(tmp_path_factory):
    """Toy task, 64 envs, 8 updates; the curriculum advances at update 6 on this seed, so the stage
    change is inside the compared stretch. ``two-one``: 4 updates on 2 devices, resumed on 1;
    ``one-two`` the other way round. One subprocess: two cold compiles (~20 s each on this
    2-core CPU under load), the resumed parts load them from the compilation cache."""
    runs = {
        "one": [[1, None]],
        "two": [[2, None]],
        "two-one": [[2, 4], [1, None]],
        "one-two": [[1, 4], [2, None]],
    }
    return _run_worker(tmp_path_factory.mktemp("multidevice"), "toy", ["ppo.total_env_steps=8192"], runs)


def test_two_devices_equal_one(toy_runs):
    one, two = toy_runs["one"], toy_runs["two"]
    assert one["updates"] == 8 and one["stage"] == 1  # the curriculum advance is in the stretch
    assert (one["devices_meta"], two["devices_meta"]) == (1, 2)
    _assert_same_run(one, two)


def test_a_checkpoint_resumes_on_another_device_count(toy_runs):
    """Split the same way, resumed on the other count: equal to each other (and, as the first
    halves are the 1- and 2-device runs of the test above, the device count never mattered)."""
    two_one, one_two = toy_runs["two-one"], toy_runs["one-two"]
    assert two_one["devices_meta"] == 1 and one_two["devices_meta"] == 2  # the last process's count
    assert two_one["updates"] == 8 and _state(two_one["checkpoint"])[1]["update"] == 8
    _assert_same_run(two_one, one_two)


@pytest.mark.parametrize(
    "devices, message",
    [("3", "ppo.num_envs (64) is not divisible by --devices 3"), ("0", "--devices must be >= 1, got 0")],
)
def test_bad_device_counts_are_a_one_line_error(tmp_path, capsys, devices, message):
    with pytest.raises(SystemExit) as exc:
        main(["train", "--preset", "toy", "--devices", devices, "--root", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: {message}", err
    assert not any(tmp_path.iterdir())  # refused before a run folder was made


def test_more_devices_than_present_is_a_clear_error():
    with pytest.raises(ConfigError, match="xla_force_host_platform_device_count"):
        local_mesh(len(jax.local_devices()) + 1)


@pytest.mark.slow
@pytest.mark.timeout(3600)  # two compiles of the real env's PPO update: 5-20 min each under load
def test_real_env_two_devices_equal_one(smoke_dataset, tmp_path):
    """The smoke preset's robot env, 4 envs x 4 steps, 2 updates: 2 devices = 1 device."""
    (tmp_path / "smoke.yaml").write_text(to_yaml(smoke_dataset))  # the quickly baked dataset's config
    sets = ["ppo.num_envs=4", "ppo.rollout_steps=4", "ppo.num_minibatches=2", "ppo.update_epochs=2",
            "ppo.total_env_steps=32"]  # fmt: skip
    out = _run_worker(tmp_path, "smoke", sets, {"one": [[1, None]], "two": [[2, None]]}, timeout=3500,
                      config_file=str(tmp_path / "smoke.yaml"))  # fmt: skip
    assert out["one"]["updates"] == 2
    _assert_same_run(out["one"], out["two"], loss_tol=REAL_LOSS_TOL, leaf_scale_tol=REAL_LEAF_SCALE_TOL)


def test_cli_devices_ask_jax_for_host_devices_on_a_cpu():
    """``fcg train --devices 3`` on a CPU gets 3 host devices without any XLA_FLAGS (a process of
    its own: the device count is fixed when the backend starts)."""
    code = (
        "from fcg.train.devices import request_host_devices; request_host_devices(3); import jax; "
        "print(len(jax.local_devices()))"
    )
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    flags = env.get("XLA_FLAGS", "").split()
    env["XLA_FLAGS"] = " ".join(f for f in flags if "host_platform_device_count" not in f)
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().splitlines()[-1] == "3"
