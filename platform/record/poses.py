"""Rigid-transform helpers on numpy arrays; quaternions are ``(w, x, y, z)`` and broadcast over leading axes."""

from __future__ import annotations

import numpy as np


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` by unit quaternions ``q`` (Rodrigues form, no matrices)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def compose(
    pos_a: np.ndarray, quat_a: np.ndarray, pos_b: np.ndarray, quat_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pose of frame b expressed in a's parent: ``T_a * T_b``."""
    return pos_a + quat_rotate(quat_a, pos_b), quat_mul(quat_a, quat_b)


def relative(
    pos_a: np.ndarray, quat_a: np.ndarray, pos_b: np.ndarray, quat_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pose of frame b in frame a: ``inv(T_a) * T_b``."""
    qa_inv = quat_conj(quat_a)
    return quat_rotate(qa_inv, pos_b - pos_a), quat_mul(qa_inv, quat_b)


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` (or flat ``[..., 9]`` as MuJoCo stores them) to unit quaternions, w >= 0."""
    import mujoco

    flat = np.asarray(mat, dtype=np.float64).reshape(-1, 9)
    out = np.empty((flat.shape[0], 4))
    for i, row in enumerate(flat):
        mujoco.mju_mat2Quat(out[i], row)
    out[out[:, 0] < 0] *= -1.0
    lead = np.asarray(mat).shape[:-1] if np.asarray(mat).shape[-1] == 9 else np.asarray(mat).shape[:-2]
    return out.reshape(*lead, 4)
