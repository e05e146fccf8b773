"""UR5e kinematics in pure JAX: forward kinematics from the DH table, the hand frame's geometric
Jacobian, manipulability and damped-least-squares IK. Every function is jittable and works on
one configuration; batch with ``jax.vmap``.

Conventions: joint vector ``q`` [6] in ARM_JOINTS order; poses in the world frame; the base sits
at ``base_pos`` turned by ``BASE_YAW`` (fcg.robot.model), and the hand frame is the flange frame
moved by ``FLANGE_TO_HAND_POS`` / ``FLANGE_TO_HAND_ROT``. These match the MuJoCo model's sites.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from fcg.robot import model as M

_D = np.array(M.DH_D)
_A = np.array(M.DH_A)
_ALPHA = np.array(M.DH_ALPHA)
_BASE_ROT = np.array([[math.cos(M.BASE_YAW), -math.sin(M.BASE_YAW), 0.0],
                      [math.sin(M.BASE_YAW), math.cos(M.BASE_YAW), 0.0], [0.0, 0.0, 1.0]])  # fmt: skip

# 15 % of the largest |det J| over 200,000 uniformly random joint configurations within the
# joint limits (seed 0), recomputed by `calibrate_jmax()` (docs/robot.md); |det J| is the same for
# every tool point and base pose, so this holds for any mounting.
J_MAX = 0.0179


def _dh_transform(q, d, a, alpha):
    """4x4 of Rz(q) Tz(d) Tx(a) Rx(alpha)."""
    cq, sq, ca, sa = jnp.cos(q), jnp.sin(q), jnp.cos(alpha), jnp.sin(alpha)
    return jnp.array(
        [
            [cq, -sq * ca, sq * sa, a * cq],
            [sq, cq * ca, -cq * sa, a * sq],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _homogeneous(rot, pos):
    return jnp.eye(4).at[:3, :3].set(rot).at[:3, 3].set(pos)


def joint_frames(q: jnp.ndarray, base_pos=(0.0, 0.0, 0.0)) -> jnp.ndarray:
    """[7, 4, 4]: world poses of DH frames 0..6 (frame i-1 carries joint i's axis as its z;
    frame 6 is the flange)."""
    frames = [_homogeneous(jnp.asarray(_BASE_ROT), jnp.asarray(base_pos, dtype=jnp.float32))]
    for i in range(6):
        frames.append(frames[-1] @ _dh_transform(q[i], _D[i], _A[i], _ALPHA[i]))
    return jnp.stack(frames)


def hand_pose(q: jnp.ndarray, base_pos=(0.0, 0.0, 0.0)) -> tuple[jnp.ndarray, jnp.ndarray]:
    """World position [3] and rotation [3, 3] of the hand frame (site ``hand``)."""
    flange = joint_frames(q, base_pos)[-1]
    rot = flange[:3, :3] @ jnp.asarray(M.FLANGE_TO_HAND_ROT)
    pos = flange[:3, 3] + flange[:3, :3] @ jnp.asarray(M.FLANGE_TO_HAND_POS)
    return pos, rot


def jacobian(q: jnp.ndarray, base_pos=(0.0, 0.0, 0.0)) -> jnp.ndarray:
    """6x6 geometric Jacobian of the hand frame: rows (linear velocity of the hand origin, angular
    velocity), world frame; column i = (z_{i-1} x (p_hand - p_{i-1}), z_{i-1})."""
    frames = joint_frames(q, base_pos)
    p_hand, _ = hand_pose(q, base_pos)
    z = frames[:6, :3, 2]
    p = frames[:6, :3, 3]
    return jnp.concatenate([jnp.cross(z, p_hand - p), z], axis=1).T


def manipulability(q: jnp.ndarray) -> jnp.ndarray:
    """|det J|: zero at singularities; independent of the tool point and of q1, q6."""
    return jnp.abs(jnp.linalg.det(jacobian(q)))


def rotation_log(rot: jnp.ndarray) -> jnp.ndarray:
    """Axis-angle vector [3] of a rotation matrix (angle in [0, pi]); smooth at identity."""
    cos = jnp.clip((jnp.trace(rot) - 1.0) / 2.0, -1.0, 1.0)
    angle = jnp.arccos(cos)
    vee = jnp.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    sin = jnp.sin(angle)
    small = sin < 1e-6
    scale = jnp.where(small, 0.5 + angle**2 / 12.0, angle / (2.0 * jnp.where(small, 1.0, sin)))
    # near pi the antisymmetric part vanishes: take the axis from the symmetric part instead
    sym_axis = jnp.sqrt(jnp.clip((jnp.diag(rot) + 1.0) / 2.0, 0.0, 1.0))
    sym_axis = sym_axis * jnp.where(vee >= 0, 1.0, -1.0)
    near_pi = cos < -0.999
    return jnp.where(near_pi, angle * sym_axis / jnp.maximum(jnp.linalg.norm(sym_axis), 1e-9), scale * vee)


def rotation_angle(rot_a: jnp.ndarray, rot_b: jnp.ndarray) -> jnp.ndarray:
    """Geodesic distance (rad) between two rotation matrices."""
    cos = jnp.clip((jnp.trace(rot_a.T @ rot_b) - 1.0) / 2.0, -1.0, 1.0)
    return jnp.arccos(cos)


def euler_xyz_matrix(euler: jnp.ndarray) -> jnp.ndarray:
    """Rz(ez) Ry(ey) Rx(ex): the action's rotation displacement (extrinsic x, y, z in the world)."""
    cx, sx = jnp.cos(euler[0]), jnp.sin(euler[0])
    cy, sy = jnp.cos(euler[1]), jnp.sin(euler[1])
    cz, sz = jnp.cos(euler[2]), jnp.sin(euler[2])
    rx = jnp.array([[1.0, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = jnp.array([[cy, 0, sy], [0, 1.0, 0], [-sy, 0, cy]])
    rz = jnp.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1.0]])
    return rz @ ry @ rx


def displaced_target(pos, rot, delta_pos, delta_euler):
    """Target hand pose after an action's displacement: position + delta_pos, rotation
    euler_xyz_matrix(delta_euler) @ rot (world-frame increments)."""
    return pos + delta_pos, euler_xyz_matrix(delta_euler) @ rot


def pose_error(q, target_pos, target_rot, base_pos=(0.0, 0.0, 0.0)) -> jnp.ndarray:
    """[6]: (target - current position, axis-angle of target_rot @ current_rot^T), world frame."""
    pos, rot = hand_pose(q, base_pos)
    return jnp.concatenate([target_pos - pos, rotation_log(target_rot @ rot.T)])


def solve_ik(
    q0: jnp.ndarray,
    target_pos: jnp.ndarray,
    target_rot: jnp.ndarray,
    iterations: int = 3,
    damping: float = 0.02,
    base_pos=(0.0, 0.0, 0.0),
    max_step: float = 0.5,
) -> jnp.ndarray:
    """Arm joints reaching the target hand pose by damped least squares, warm-started at q0.

    Each of the fixed ``iterations`` steps solves ``dq = J^T (J J^T + damping^2 I)^-1 e`` for the
    pose error e, limits the largest joint change to ``max_step`` rad (keeps far targets from
    flinging the arm through a singularity) and clips to the joint limits. Jittable (python loop
    over a static count), vmap over q0/targets.
    """
    lo, hi = jnp.asarray(M.ARM_RANGE[:, 0]), jnp.asarray(M.ARM_RANGE[:, 1])

    def step(q, _):
        err = pose_error(q, target_pos, target_rot, base_pos)
        jac = jacobian(q, base_pos)
        dq = jac.T @ jnp.linalg.solve(jac @ jac.T + damping**2 * jnp.eye(6), err)
        dq = dq * jnp.minimum(1.0, max_step / jnp.maximum(jnp.max(jnp.abs(dq)), 1e-12))
        return jnp.clip(q + dq, lo, hi), None

    q, _ = jax.lax.scan(step, jnp.asarray(q0), None, length=iterations)
    return q


def calibrate_jmax(samples: int = 200_000, seed: int = 0, fraction: float = 0.15, chunk: int = 20_000) -> float:
    """``fraction`` of the largest |det J| over uniformly random joint configurations (J_MAX)."""
    rng = np.random.default_rng(seed)
    lo, hi = M.ARM_RANGE[:, 0], M.ARM_RANGE[:, 1]
    batched = jax.jit(jax.vmap(manipulability))
    best = 0.0
    for start in range(0, samples, chunk):
        q = lo + (hi - lo) * rng.random((min(chunk, samples - start), 6))
        best = max(best, float(jnp.max(batched(jnp.asarray(q, dtype=jnp.float32)))))
    return fraction * best
