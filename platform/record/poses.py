"""Rigid-transform helpers on numpy arrays for the recorder and the viewer (no JAX); quaternions are
``(w, x, y, z)`` and broadcast over leading axes. The quaternion basics are ``fcg.utils.quat``'s."""

from __future__ import annotations

import numpy as np

from fcg.utils.quat import quat_conj, quat_mul, quat_normalize, quat_rotate  # noqa: F401 (re-exported)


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
