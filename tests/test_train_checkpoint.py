"""Checkpoints: round trip, torn files detected and named, fallback to the previous one."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fcg.config import PPOConfig
from fcg.train import ppo
from fcg.train.checkpoint import (
    CheckpointError,
    list_checkpoints,
    load_checkpoint,
    load_latest,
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
