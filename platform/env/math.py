"""Quaternion and frame math in JAX, quaternions ``(w, x, y, z)`` (MuJoCo's order). The basics
(``quat_mul``, ``quat_conj``, ``quat_normalize``, ``quat_rotate``) are ``fcg.utils.quat``'s, shared
with the recorder's numpy code.

Every function works on the last axis and broadcasts over leading axes, so the same code serves
one env, a batch of envs and a batch of points.
"""

from __future__ import annotations

import jax.numpy as jnp

from fcg.utils.quat import quat_conj, quat_mul, quat_normalize, quat_rotate  # noqa: F401 (re-exported)


def quat_canonical(q: jnp.ndarray) -> jnp.ndarray:
    """The same rotation with ``w >= 0``: q and -q are one rotation, the policy should see one."""
    return jnp.where(q[..., :1] < 0, -q, q)


def quat_rotate_inv(q: jnp.ndarray, v: jnp.ndarray) -> jnp.ndarray:
    """Rotate by the inverse of ``q`` (world vector -> frame coordinates)."""
    return quat_rotate(quat_conj(q), v)


def quat_distance(q: jnp.ndarray, q2: jnp.ndarray) -> jnp.ndarray:
    """The paper's phi(q, q') = 2 acos(|(q q'^-1)_w|): the angle of the rotation between them, in [0, pi].

    The absolute value makes q and -q the same rotation. Computed as 2 atan2(|xyz|, |w|), which
    equals 2 acos(|w|) for unit quaternions but keeps float32 precision near 0, where acos loses
    ~1e-3 rad (that would be 1 % noise on r_hr per step).
    """
    rel = quat_mul(q, quat_conj(q2))
    return 2.0 * jnp.arctan2(jnp.linalg.norm(rel[..., 1:], axis=-1), jnp.abs(rel[..., 0]))


def tilt(q: jnp.ndarray) -> jnp.ndarray:
    """The angle between the body's z axis (rotated by ``q``) and the world's z axis, in [0, pi]:
    0 for an object standing in its nominal upright pose, pi/2 for one lying on its side. The z
    component of the rotated axis is 1 - 2 (x^2 + y^2); atan2 of its horizontal length keeps
    float32 precision near 0 as :func:`quat_distance` does."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    horizontal = 2.0 * jnp.hypot(x * z + w * y, y * z - w * x)
    return jnp.arctan2(horizontal, 1.0 - 2.0 * (x * x + y * y))


def axis_angle_to_quat(rotvec: jnp.ndarray) -> jnp.ndarray:
    """Rotation vector (axis * angle, radians) -> unit quaternion; exact near zero."""
    sq = jnp.sum(rotvec**2, axis=-1, keepdims=True)
    small = sq < 1e-12
    angle = jnp.sqrt(jnp.where(small, 1.0, sq))  # no sqrt(0): keeps gradients finite at zero
    # sin(angle/2)/angle and cos(angle/2), with their Taylor limits near zero
    scale = jnp.where(small, 0.5 - sq / 48.0, jnp.sin(0.5 * angle) / angle)
    cos_half = jnp.where(small, 1.0 - sq / 8.0, jnp.cos(0.5 * angle))
    return jnp.concatenate([cos_half, rotvec * scale], axis=-1)


def quat_to_rotvec(q: jnp.ndarray) -> jnp.ndarray:
    """Unit quaternion -> rotation vector with angle in [0, pi] (shortest rotation)."""
    q = quat_canonical(q)
    s = jnp.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * jnp.arctan2(s, q[..., :1])
    safe = jnp.where(s > 1e-8, s, 1.0)
    scale = jnp.where(s > 1e-8, angle / safe, 2.0)
    return q[..., 1:] * scale


def euler_to_quat(euler: jnp.ndarray) -> jnp.ndarray:
    """Euler displacement ``(rx, ry, rz)`` -> quaternion, extrinsic x-y-z (roll about world x first,
    then pitch about world y, then yaw about world z): q = q_z * q_y * q_x.

    The action's rotation part is such a small displacement applied in the world frame.
    """
    half = 0.5 * euler
    c, s = jnp.cos(half), jnp.sin(half)
    zeros = jnp.zeros_like(c[..., 0])
    qx = jnp.stack([c[..., 0], s[..., 0], zeros, zeros], axis=-1)
    qy = jnp.stack([c[..., 1], zeros, s[..., 1], zeros], axis=-1)
    qz = jnp.stack([c[..., 2], zeros, zeros, s[..., 2]], axis=-1)
    return quat_mul(qz, quat_mul(qy, qx))


def yaw_quat(yaw: jnp.ndarray) -> jnp.ndarray:
    """Rotation about world z by ``yaw`` radians."""
    half = 0.5 * yaw
    zeros = jnp.zeros_like(yaw)
    return jnp.stack([jnp.cos(half), zeros, zeros, jnp.sin(half)], axis=-1)


def point_to_frame(frame_pos: jnp.ndarray, frame_quat: jnp.ndarray, point: jnp.ndarray) -> jnp.ndarray:
    """World point -> coordinates in the frame at ``(frame_pos, frame_quat)``."""
    return quat_rotate_inv(frame_quat, point - frame_pos)


def point_from_frame(frame_pos: jnp.ndarray, frame_quat: jnp.ndarray, point: jnp.ndarray) -> jnp.ndarray:
    """Coordinates in the frame -> world point."""
    return frame_pos + quat_rotate(frame_quat, point)


def pose_in_frame(
    frame_pos: jnp.ndarray, frame_quat: jnp.ndarray, pos: jnp.ndarray, quat: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """World pose -> pose in the frame (e.g. the hand in the object frame: h^O)."""
    return point_to_frame(frame_pos, frame_quat, pos), quat_mul(quat_conj(frame_quat), quat)


def pose_from_frame(
    frame_pos: jnp.ndarray, frame_quat: jnp.ndarray, pos: jnp.ndarray, quat: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Pose in the frame -> world pose (inverse of :func:`pose_in_frame`)."""
    return point_from_frame(frame_pos, frame_quat, pos), quat_mul(frame_quat, quat)


def quat_to_mat(q: jnp.ndarray) -> jnp.ndarray:
    """Unit quaternion -> rotation matrix ``[..., 3, 3]`` (columns are the frame's axes)."""
    eye = jnp.eye(3, dtype=q.dtype)
    cols = [quat_rotate(q, jnp.broadcast_to(eye[i], q.shape[:-1] + (3,))) for i in range(3)]
    return jnp.stack(cols, axis=-1)
