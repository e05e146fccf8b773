"""Quaternion/frame math, SDF interpolation and noise against float64 references (scipy)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fcg.env import math as m
from fcg.env.noise import noisy_position, noisy_quat
from fcg.env.sdf import sdf_query, stack_sdfs

RNG = np.random.default_rng(0)


def _wxyz(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


def _rand_quats(n):
    return np.stack([_wxyz(r) for r in Rotation.random(n, random_state=1)])


def test_quat_mul_and_rotate_match_scipy():
    qa, qb = _rand_quats(8), _rand_quats(8)[::-1]
    v = RNG.normal(size=(8, 3))
    got = np.asarray(m.quat_mul(jnp.asarray(qa), jnp.asarray(qb)))
    for i in range(8):
        ra = Rotation.from_quat(np.roll(qa[i], -1))
        rb = Rotation.from_quat(np.roll(qb[i], -1))
        ref = _wxyz(ra * rb)
        assert np.allclose(got[i], ref, atol=1e-6) or np.allclose(got[i], -ref, atol=1e-6)
        assert np.allclose(
            np.asarray(m.quat_rotate(jnp.asarray(qa[i]), jnp.asarray(v[i]))), ra.apply(v[i]), atol=1e-5
        )
        assert np.allclose(
            np.asarray(m.quat_rotate_inv(jnp.asarray(qa[i]), jnp.asarray(v[i]))),
            ra.inv().apply(v[i]),
            atol=1e-5,
        )
    q = jnp.asarray(qa[0])
    assert np.allclose(np.asarray(m.quat_mul(q, m.quat_conj(q))), [1, 0, 0, 0], atol=1e-6)


@pytest.mark.parametrize("angle", [0.0, np.pi / 2, np.pi])
def test_quat_distance_at_0_halfpi_pi(angle):
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    base = jnp.asarray(_rand_quats(1)[0])
    other = m.quat_mul(m.axis_angle_to_quat(jnp.asarray(axis * angle)), base)
    assert float(m.quat_distance(other, base)) == pytest.approx(angle, abs=2e-3)
    # q and -q are the same rotation
    assert float(m.quat_distance(-other, base)) == pytest.approx(angle, abs=2e-3)


def test_quat_distance_matches_scipy_magnitude():
    qa, qb = _rand_quats(16), _rand_quats(17)[1:]
    got = np.asarray(m.quat_distance(jnp.asarray(qa), jnp.asarray(qb)))
    ref = [
        (Rotation.from_quat(np.roll(a, -1)) * Rotation.from_quat(np.roll(b, -1)).inv()).magnitude()
        for a, b in zip(qa, qb, strict=True)
    ]
    assert np.allclose(got, ref, atol=1e-3)


def test_tilt_matches_the_rotated_z_axis_and_ignores_yaw():
    """tilt = angle(R e_z, e_z), float64 reference via scipy; a pure yaw is 0, lying on a side pi/2,
    upside down pi, and a 1e-4 rad lean keeps its float32 precision."""
    qs = _rand_quats(16)
    want = np.arccos(np.clip(Rotation.from_quat(np.roll(qs, -1, axis=1)).apply([0.0, 0.0, 1.0])[:, 2], -1, 1))
    np.testing.assert_allclose(np.asarray(m.tilt(jnp.asarray(qs, jnp.float32))), want, atol=2e-6)
    yaw = m.yaw_quat(jnp.asarray(1.3))
    side = m.axis_angle_to_quat(jnp.array([np.pi / 2, 0.0, 0.0]))
    flip = m.axis_angle_to_quat(jnp.array([0.0, np.pi, 0.0]))
    lean = m.axis_angle_to_quat(jnp.array([0.0, 1e-4, 0.0]))
    assert float(m.tilt(yaw)) == pytest.approx(0.0, abs=1e-6)
    assert float(m.tilt(m.quat_mul(yaw, side))) == pytest.approx(np.pi / 2, abs=1e-6)
    assert float(m.tilt(flip)) == pytest.approx(np.pi, abs=1e-6)
    assert float(m.tilt(m.quat_mul(yaw, lean))) == pytest.approx(1e-4, rel=1e-3)


def test_pose_in_frame_roundtrip_and_reference():
    fq, q = _rand_quats(2)
    fp, p = RNG.normal(size=3), RNG.normal(size=3)
    lp, lq = m.pose_in_frame(jnp.asarray(fp), jnp.asarray(fq), jnp.asarray(p), jnp.asarray(q))
    rf = Rotation.from_quat(np.roll(fq, -1))
    assert np.allclose(np.asarray(lp), rf.inv().apply(p - fp), atol=1e-5)
    ref_q = _wxyz(rf.inv() * Rotation.from_quat(np.roll(q, -1)))
    assert min(np.abs(np.asarray(lq) - ref_q).max(), np.abs(np.asarray(lq) + ref_q).max()) < 1e-5
    bp, bq = m.pose_from_frame(jnp.asarray(fp), jnp.asarray(fq), lp, lq)
    assert np.allclose(np.asarray(bp), p, atol=1e-5) and float(m.quat_distance(bq, jnp.asarray(q))) < 1e-3


def test_euler_to_quat_is_extrinsic_xyz():
    e = np.array([0.3, -0.2, 0.5])
    ref = _wxyz(Rotation.from_euler("xyz", e))  # scipy lowercase = extrinsic
    got = np.asarray(m.euler_to_quat(jnp.asarray(e)))
    assert np.allclose(got, ref, atol=1e-6)


def test_axis_angle_roundtrip_and_small_angles():
    v = np.array([0.1, -0.4, 0.25])
    q = m.axis_angle_to_quat(jnp.asarray(v))
    assert np.allclose(np.asarray(q), _wxyz(Rotation.from_rotvec(v)), atol=1e-6)
    assert np.allclose(np.asarray(m.quat_to_rotvec(q)), v, atol=1e-5)
    tiny = m.axis_angle_to_quat(jnp.zeros(3))
    assert np.allclose(np.asarray(tiny), [1, 0, 0, 0])
    assert np.all(np.isfinite(np.asarray(jax.grad(lambda x: m.axis_angle_to_quat(x)[1])(jnp.zeros(3)))))


def test_quat_to_mat_matches_scipy():
    q = _rand_quats(1)[0]
    assert np.allclose(
        np.asarray(m.quat_to_mat(jnp.asarray(q))), Rotation.from_quat(np.roll(q, -1)).as_matrix(), atol=1e-6
    )


# ----------------------------------------------------------------------------- SDF


def _sphere_grid(radius, n, voxel, centre_offset=0.0):
    origin = -(n - 1) / 2 * voxel + centre_offset
    ax = origin + voxel * np.arange(n)
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    return np.sqrt(x**2 + y**2 + z**2) - radius, np.full(3, origin)


def test_sdf_trilinear_exact_for_linear_field_and_per_instance():
    # a linear field is reproduced exactly by trilinear interpolation
    n, voxel = 6, 0.02
    origin = np.array([-0.05, -0.04, -0.03])
    idx = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1)
    pos = origin + voxel * idx
    a = np.array([0.3, -1.0, 2.0])
    linear = (pos @ a + 0.01).astype(np.float32)
    sphere, s_origin = _sphere_grid(0.05, 9, 0.02)
    bank = stack_sdfs([sphere.astype(np.float32), linear], [s_origin, origin], [0.02, voxel])
    pts = origin + RNG.uniform(0, (n - 1) * voxel, size=(20, 3))
    got = np.asarray(sdf_query(bank, jnp.int32(1), jnp.asarray(pts, jnp.float32)))
    assert np.allclose(got, pts @ a + 0.01, atol=1e-5)
    # instance 0 is the sphere: distance at the centre is -radius, on the surface 0
    d0 = np.asarray(sdf_query(bank, jnp.int32(0), jnp.asarray([[0.0, 0, 0], [0.05, 0, 0]], jnp.float32)))
    assert d0 == pytest.approx([-0.05, 0.0], abs=2e-3)


def test_sdf_outside_grid_positive_and_monotone():
    sphere, origin = _sphere_grid(0.05, 9, 0.02)  # grid box half width 0.08
    bank = stack_sdfs([sphere.astype(np.float32)], [origin], [0.02])
    xs = np.linspace(0.09, 2.0, 40)
    pts = np.stack([xs, 0.3 * xs, -0.1 * xs], -1).astype(np.float32)
    d = np.asarray(sdf_query(bank, jnp.int32(0), jnp.asarray(pts)))
    assert np.all(d > 0) and np.all(np.diff(d) > 0)
    # far away it approaches the true distance to the sphere within the box-clamp error
    true = np.linalg.norm(pts, axis=-1) - 0.05
    assert np.all(np.abs(d - true) < 0.06)


def test_sdf_batched_over_envs_with_vmap():
    sphere_a, oa = _sphere_grid(0.03, 7, 0.02)
    sphere_b, ob = _sphere_grid(0.06, 11, 0.015)
    bank = stack_sdfs([sphere_a.astype(np.float32), sphere_b.astype(np.float32)], [oa, ob], [0.02, 0.015])
    ids = jnp.array([0, 1, 1, 0])
    pts = jnp.zeros((4, 1, 3))
    d = jax.vmap(lambda i, p: sdf_query(bank, i, p))(ids, pts)[:, 0]
    assert np.allclose(np.asarray(d), [-0.03, -0.06, -0.06, -0.03], atol=2e-3)


# ----------------------------------------------------------------------------- noise


def test_noise_clipped_and_scaled():
    x = jnp.zeros((20000, 3))
    n = np.asarray(noisy_position(jax.random.PRNGKey(0), x, 0.003, 3.0))
    assert np.abs(n).max() <= 0.009 + 1e-7
    assert n.std() == pytest.approx(0.003, rel=0.05)
    q = jnp.tile(jnp.array([1.0, 0, 0, 0]), (20000, 1))
    nq = noisy_quat(jax.random.PRNGKey(1), q, np.radians(5.0), 3.0)
    ang = np.asarray(m.quat_distance(nq, q))
    assert np.allclose(np.linalg.norm(np.asarray(nq), axis=-1), 1.0, atol=1e-5)
    assert ang.max() <= np.radians(15.0) * np.sqrt(3) + 1e-4
    # per-axis sigma 5 deg -> angle is chi(3)-distributed: mean 5 deg * sqrt(8/pi)
    assert ang.mean() == pytest.approx(np.radians(5.0) * np.sqrt(8 / np.pi), rel=0.05)
