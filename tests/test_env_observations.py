"""Observation layout (57 / 52), contents in the documented order, and where noise goes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fcg.config import NoiseConfig
from fcg.env import math as m
from fcg.env import observations as O


def _inputs(representation="explicit"):
    target = jnp.arange(12.0) if representation == "explicit" else jnp.arange(7.0)
    return O.ObsInputs(
        hand_pos=jnp.array([0.5, 0.1, 0.3]),
        hand_quat=m.axis_angle_to_quat(jnp.array([0.0, np.pi / 2, 0.0])),
        hand_joints=jnp.array([0.1, 0.2, 0.3, 0.4, 0.5]),
        obj_pos=jnp.array([0.5, 0.0, 0.1]),
        obj_quat=m.yaw_quat(jnp.array(np.pi / 2)),
        bbox_min=jnp.array([-0.1, -0.05, -0.08]),
        bbox_max=jnp.array([0.1, 0.05, 0.08]),
        point_sdf=jnp.linspace(0.0, 0.09, 10),
        category=jnp.array([0.0, 1.0, 0.0]),
        target=target,
    )


def _blocks(obs, representation):
    out, i = {}, 0
    for name, size in O.layout(representation):
        out[name] = np.asarray(obs[i : i + size])
        i += size
    return out


@pytest.mark.parametrize("representation,size", [("explicit", 57), ("constraint", 52)])
def test_sizes(representation, size):
    assert O.obs_size(representation) == size
    assert O.assemble(_inputs(representation)).shape == (size,)


def test_contents_hand_computed():
    b = _blocks(O.assemble(_inputs()), "explicit")
    # object yawed +90 deg: world offset (0, 0.1, 0.2) of the hand is (0.1, 0, 0.2) in the object frame
    assert np.allclose(b["hand_pos_obj"], [0.1, 0.0, 0.2], atol=1e-6)
    assert np.allclose(b["obj_pos"], [0.5, 0.0, 0.1])
    # bbox corner (-0.1, -0.05, -0.08) rotated by +90 deg yaw -> (0.05, -0.1, -0.08), plus position
    assert np.allclose(b["bbox_corner_min"], [0.55, -0.1, 0.02], atol=1e-6)
    assert np.allclose(b["bbox_corner_max"], [0.45, 0.1, 0.18], atol=1e-6)
    assert np.allclose(b["category"], [0, 1, 0])
    assert np.allclose(b["target_joints"], [7, 8, 9, 10, 11])
    assert b["hand_quat"][0] >= 0 and b["obj_quat"][0] >= 0
    expected = m.quat_mul(m.quat_conj(m.yaw_quat(jnp.array(np.pi / 2))), _inputs().hand_quat)
    assert float(m.quat_distance(jnp.asarray(b["hand_quat_obj"]), expected)) < 1e-4


def test_quaternion_sign_is_canonical():
    x = _inputs()._replace(hand_quat=-_inputs().hand_quat)
    assert np.allclose(np.asarray(O.assemble(x)), np.asarray(O.assemble(_inputs())), atol=1e-6)


def test_noise_only_where_the_paper_puts_it():
    x = _inputs()
    noise = NoiseConfig()
    keys = jax.random.split(jax.random.PRNGKey(0), 200)
    draws = np.asarray(jax.jit(jax.vmap(lambda k: O.observe(k, x, noise)[0]))(keys))
    clean = np.asarray(O.assemble(x))
    dev = draws - clean
    names = [n for n, s in O.layout("explicit") for _ in range(s)]
    per_block = {n: np.abs(dev[:, [i for i, k in enumerate(names) if k == n]]).max() for n in set(names)}
    for untouched in ("category", "target_hand_pos_obj", "target_hand_quat_obj", "target_joints"):
        assert per_block[untouched] == 0.0
    for noisy in ("hand_pos", "obj_pos", "point_sdf", "hand_joints", "hand_quat", "hand_pos_obj"):
        assert per_block[noisy] > 0.0
    # 3 mm, clipped at 3 sigma
    assert per_block["hand_pos"] <= 0.009 + 1e-6 and per_block["point_sdf"] <= 0.009 + 1e-6
    pos_cols = [i for i, k in enumerate(names) if k == "obj_pos"]
    assert dev[:, pos_cols].std() == pytest.approx(0.003, rel=0.2)
    # noise is redrawn: two keys, two different observations
    assert not np.allclose(draws[0], draws[1])


def test_noise_off_gives_clean():
    noisy, clean = O.observe(jax.random.PRNGKey(0), _inputs(), NoiseConfig(enabled=False))
    assert np.array_equal(np.asarray(noisy), np.asarray(clean))
