"""Checkpoints: round trip, torn files detected and named, fallback to the previous one."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fcg.config import PPOConfig
from fcg.runs.export import strip_optimiser
from fcg.train import ppo
from fcg.train.checkpoint import (
    CheckpointError,
    list_checkpoints,
    load_checkpoint,
    load_latest,
    read_meta,
    save_checkpoint,
)

CFG = PPOConfig(num_envs=8, rollout_steps=4, num_minibatches=2, hidden_sizes=[8])


def _state(seed=0):
    return ppo.init_train_state(jax.random.PRNGKey(seed), 5, 6, 3, CFG)


def _meta(steps):
    return {
        "env_steps": steps,
        "update": steps // 32,
        "wall_time": 1.5,
        "curriculum": {"stage": 1, "windows": []},
    }


def test_round_trip_and_keep_last(tmp_path):
    state = _state(1)
    state = state._replace(
        obs_stats=ppo.stats_update(state.obs_stats, jnp.ones((4, 5))), lr=jnp.float32(7e-4)
    )
    for steps in (32, 64, 96, 128):
        save_checkpoint(tmp_path, state, _meta(steps), keep=2)
    assert [p.name for p in list_checkpoints(tmp_path)] == ["ckpt-000000000096.npz", "ckpt-000000000128.npz"]
    loaded, meta = load_checkpoint(tmp_path / "ckpt-000000000128.npz", _state(0))
    assert meta["env_steps"] == 128 and meta["curriculum"]["stage"] == 1
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(loaded), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary files left behind


def test_torn_file_is_named_and_previous_one_used(tmp_path):
    save_checkpoint(tmp_path, _state(1), _meta(32), keep=3)
    newest = save_checkpoint(tmp_path, _state(2), _meta(64), keep=3)
    data = newest.read_bytes()
    newest.write_bytes(data[: len(data) // 2])  # a copy cut short
    with pytest.raises(CheckpointError, match=newest.name):
        load_checkpoint(newest, _state(0))
    warnings = []
    _, meta, path = load_latest(tmp_path, _state(0), warn=warnings.append)
    assert meta["env_steps"] == 32 and path.name == "ckpt-000000000032.npz"
    assert len(warnings) == 1 and newest.name in warnings[0]


def test_flipped_byte_is_detected(tmp_path):
    path = save_checkpoint(tmp_path, _state(1), _meta(32), keep=1)
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0xFF  # inside the arrays: caught by the zip CRC
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path, _state(0))


def test_wrong_network_is_a_clear_error(tmp_path):
    path = save_checkpoint(tmp_path, _state(1), _meta(32), keep=1)
    other = ppo.init_train_state(
        jax.random.PRNGKey(0), 5, 6, 3, CFG.model_copy(update={"hidden_sizes": [16]})
    )
    with pytest.raises(CheckpointError, match="different network"):
        load_checkpoint(path, other)


def test_no_checkpoints(tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoints"):
        load_latest(tmp_path, _state(0))


@pytest.mark.parametrize(
    ("meta_bytes", "fault"),
    [
        (None, "no __meta__ entry"),
        (b"\xff\xfe", "corrupt metadata"),
        (b"{not json", "corrupt metadata"),
        (b"[1, 2]", "not an object"),
        (json.dumps({"format_version": 99, "env_steps": 32}).encode(), "format version 99"),
    ],
)
def test_bad_metadata_is_named_by_every_reader(tmp_path, meta_bytes, fault):
    """load_checkpoint, read_meta and the export's strip_optimiser share one decoder: each names
    the file and the fault (read_meta reads the meta alone, so it does not check the version)."""
    good = save_checkpoint(tmp_path, _state(1), _meta(32), keep=1)
    with np.load(good) as data:
        arrays = {k: data[k] for k in data.files if k != "__meta__"}
    if meta_bytes is not None:
        arrays["__meta__"] = np.frombuffer(meta_bytes, dtype=np.uint8)
    bad = tmp_path / "ckpt-000000000064.npz"
    np.savez(bad, **arrays)
    readers = [lambda: load_checkpoint(bad, _state(0)), lambda: strip_optimiser(bad, tmp_path / "out.npz")]
    if "format version" not in fault:
        readers.append(lambda: read_meta(bad))
    for read in readers:
        with pytest.raises(CheckpointError, match=fault) as caught:
            read()
        assert bad.name in str(caught.value)
    assert not (tmp_path / "out.npz").exists()
