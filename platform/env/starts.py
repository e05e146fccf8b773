"""Start configurations computed once per env, on the host with CPU MuJoCo (docs/env.md, "Initial
states").

Two things a reset needs that are too costly to compute per env per step on the device, where
the auto-reset draws a fresh start at every step:

- :func:`nominal_starts`: for every instance, the curriculum's nominal start (SPEC.md: object
  upright in its nominal pose, the hand a fixed distance before the target grasp, the arm in a
  high-manipulability configuration). The object stands in front of the robot, and the arm is
  solved by IK from its neutral configuration so that the hand has the target grasp's orientation
  and sits ``offset`` behind the target grasp along the palm normal: the episode starts with
  D_hr = 0 and D_hp = ``offset``, whatever the instance's grasp height or approach direction. The
  object's yaw is the one nearest to "x axis away from the base" at which that arm keeps at least
  half the neutral arm's |det J| (a side grasp of a pistol grip with the fingers along the flange
  axis puts the UR5e's wrist in its singularity at the radial yaw: r_MP -0.56 to -0.97 per step).
- :func:`arm_bank`: arm configurations for the "random 6D hand pose above the table" of the full
  stage, sampled around the neutral arm and kept only where the hand and all fingertips are
  above the table; a reset draws one of them uniformly (thousands of distinct poses; every
  episode draws again, so this is not a cached first state).
"""

from __future__ import annotations

import dataclasses

import jax
import mujoco
import numpy as np

from fcg.errors import FcgError
from fcg.utils.quat import quat_conj, quat_mul, quat_rotate

IK_ITERATIONS = 200
IK_STEP = 0.2  # rad: largest joint change per DLS iteration
IK_DAMPING = 0.01
IK_TOL_POS = 1e-3  # m: a nominal start whose IK misses by more is reported in ``residual_pos``
IK_TOL_ROT = 0.02  # rad
# Nominal yaw search: offsets from the radial yaw, nearest first, until the start's arm keeps
# MANIPULABILITY_FRACTION of the neutral arm's |det J| (0.5 x 0.041 > the UR5e's J_max 0.018).
_YAW_STEPS = np.arange(15, 180, 15)
YAW_OFFSETS = np.deg2rad([0.0, *np.column_stack([_YAW_STEPS, -_YAW_STEPS]).ravel(), 180.0])  # 0, 15, -15, ...
MANIPULABILITY_FRACTION = 0.5


@dataclasses.dataclass(frozen=True)
class ArmChain:
    """The scene's arm and hand indices, found by :func:`arm_chain` (the env's, the host IK's and
    the dataset checks' one source)."""

    hand_site: int
    hand_body: int
    arm_qpos: np.ndarray  # [6] qpos addresses
    arm_dof: np.ndarray  # [6] dof addresses
    arm_range: np.ndarray  # [6, 2]
    hand_qpos: np.ndarray  # [5] actuated finger qpos addresses
    open_fingers: np.ndarray  # [5] finger joint values of the open hand
    tip_sites: np.ndarray  # [5] fingertip sites (thumb, index, middle, ring, little)
    arm_act: np.ndarray  # [6] arm actuators, in arm joint order
    hand_act: np.ndarray  # [5] the other actuators: the hand's


FINGERS = ("thumb", "index", "middle", "ring", "little")


def arm_chain(m: mujoco.MjModel) -> ArmChain:
    """The arm is every hinge/slide joint on the chain from the world to the hand site's body, each
    driven by a joint actuator; the 5 other actuators are the hand's. FcgError names what a scene
    lacks (sites ``hand`` and ``tip_<finger>``, 6 arm joints, their actuators, 5 hand actuators)."""

    def ident(kind, name):
        i = mujoco.mj_name2id(m, kind, name)
        if i < 0:
            raise FcgError(f"scene: no {kind.name.removeprefix('mjOBJ_').lower()} named '{name}'")
        return i

    hand_site = ident(mujoco.mjtObj.mjOBJ_SITE, "hand")
    hand_body = int(m.site_bodyid[hand_site])
    bodies, body = [], hand_body
    while body > 0:
        bodies.append(body)
        body = int(m.body_parentid[body])
    moving = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    arm = [
        j
        for b in reversed(bodies)
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
        if int(m.jnt_type[j]) in moving
    ]
    if len(arm) != 6:
        raise FcgError(f"scene: the hand's kinematic chain has {len(arm)} arm joints, expected 6")
    joint_act = {
        int(m.actuator_trnid[a, 0]): a
        for a in range(m.nu)
        if int(m.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
    }
    missing = [int(j) for j in arm if int(j) not in joint_act]
    if missing:
        raise FcgError(f"scene: arm joints {missing} have no joint actuator")
    arm_act = np.array([joint_act[int(j)] for j in arm])
    hand_act = np.array([a for a in range(m.nu) if a not in set(arm_act.tolist())])
    if len(hand_act) != 5:
        raise FcgError(f"scene: expected 5 hand actuators, found {len(hand_act)}")
    arm = np.array(arm)
    return ArmChain(
        hand_site=hand_site, hand_body=hand_body, arm_qpos=m.jnt_qposadr[arm], arm_dof=m.jnt_dofadr[arm],
        arm_range=m.jnt_range[arm].astype(np.float32), hand_qpos=m.jnt_qposadr[m.actuator_trnid[hand_act, 0]],
        open_fingers=m.actuator_ctrlrange[hand_act, 0].astype(np.float32),
        tip_sites=np.array([ident(mujoco.mjtObj.mjOBJ_SITE, f"tip_{f}") for f in FINGERS]),
        arm_act=arm_act, hand_act=hand_act,
    )  # fmt: skip


def is_ur5e_arm(m: mujoco.MjModel, chain: ArmChain, base_pos, samples: int = 16, tol: float = 1e-5) -> bool:
    """Whether ``fcg.robot.kinematics`` (the UR5e's DH chain in closed form) is this scene's arm:
    the same joint limits, and the hand site's pose from MuJoCo and from the DH chain agree to
    ``tol`` at ``samples`` random joint configurations. The env then solves IK and |det J| in
    closed form instead of an MJX kinematics pass per IK iteration."""
    from fcg.robot import kinematics
    from fcg.robot.model import ARM_RANGE

    if chain.arm_range.shape != ARM_RANGE.shape or not np.allclose(chain.arm_range, ARM_RANGE, atol=1e-6):
        return False
    qs = np.random.default_rng(0).uniform(ARM_RANGE[:, 0], ARM_RANGE[:, 1], (samples, 6))
    # one compiled call for every sample: eager, the chain's ~100 small ops each compile (1.8 s
    # of a 14 s env build on the CPU, session 23)
    poses = jax.jit(jax.vmap(kinematics.hand_pose, in_axes=(0, None)))(qs, np.asarray(base_pos, np.float64))
    d = mujoco.MjData(m)
    for q, pos, rot in zip(qs, *map(np.asarray, poses), strict=True):
        d.qpos[:] = m.qpos0
        d.qpos[chain.arm_qpos] = q
        mujoco.mj_kinematics(m, d)
        if (
            np.abs(pos - d.site_xpos[chain.hand_site]).max() > tol
            or np.abs(rot - d.site_xmat[chain.hand_site].reshape(3, 3)).max() > tol
        ):
            return False
    return True


def _hand_pose(m: mujoco.MjModel, d: mujoco.MjData, chain: ArmChain) -> tuple[np.ndarray, np.ndarray]:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, d.site_xmat[chain.hand_site])
    return d.site_xpos[chain.hand_site].copy(), quat


def solve_arm_ik(
    m: mujoco.MjModel, chain: ArmChain, q0: np.ndarray, target_pos: np.ndarray, target_quat: np.ndarray
) -> tuple[np.ndarray, float, float]:
    """Arm joints putting the hand site at the target pose (damped least squares from ``q0``,
    within the joint ranges). Returns ``(q, position error m, rotation error rad)``."""
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    d.qpos[chain.hand_qpos] = chain.open_fingers
    q = np.array(q0, dtype=float)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    err = np.zeros(6)
    for _ in range(IK_ITERATIONS):
        d.qpos[chain.arm_qpos] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        pos, quat = _hand_pose(m, d, chain)
        err[:3] = target_pos - pos
        local = np.zeros(3)
        mujoco.mju_subQuat(local, target_quat, quat)  # quat * exp(local) = target, hand frame
        err[3:] = quat_rotate(quat, local)  # world frame, as the site Jacobian
        if np.linalg.norm(err[:3]) < 1e-5 and np.linalg.norm(err[3:]) < 1e-4:
            break
        mujoco.mj_jacSite(m, d, jacp, jacr, chain.hand_site)
        jac = np.vstack([jacp[:, chain.arm_dof], jacr[:, chain.arm_dof]])
        dq = jac.T @ np.linalg.solve(jac @ jac.T + IK_DAMPING**2 * np.eye(6), err)
        dq *= min(1.0, IK_STEP / max(np.max(np.abs(dq)), 1e-12))
        q = np.clip(q + dq, chain.arm_range[:, 0], chain.arm_range[:, 1])
    d.qpos[chain.arm_qpos] = q
    mujoco.mj_kinematics(m, d)
    pos, quat = _hand_pose(m, d, chain)
    rot_err = np.zeros(3)
    mujoco.mju_subQuat(rot_err, target_quat, quat)
    return q, float(np.linalg.norm(target_pos - pos)), float(np.linalg.norm(rot_err))


def index_tip_in_hand(m: mujoco.MjModel, chain: ArmChain, index_tip_site: int) -> np.ndarray:
    """The index fingertip in the hand frame at the open hand (a constraint grasp gives the tip,
    the hand position follows from it)."""
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    d.qpos[chain.hand_qpos] = chain.open_fingers
    mujoco.mj_kinematics(m, d)
    pos, quat = _hand_pose(m, d, chain)
    return quat_rotate(quat_conj(quat), d.site_xpos[index_tip_site] - pos)


@dataclasses.dataclass(frozen=True)
class NominalStarts:
    """Per-instance nominal start: ``arm_q [I, 6]``, object ``obj_pos [I, 3]``, ``obj_quat [I, 4]``,
    the horizontal unit ``approach [I, 2]`` along which stage "far" moves the object further
    away, and the IK residuals (m, rad) of every instance."""

    arm_q: np.ndarray
    obj_pos: np.ndarray
    obj_quat: np.ndarray
    approach: np.ndarray
    residual_pos: np.ndarray
    residual_rot: np.ndarray
    yaw_offset: np.ndarray  # [I] the object's yaw minus the radial yaw (x away from the base), rad
    manipulability: np.ndarray  # [I] |det J| of the arm at the start


def manipulability(m: mujoco.MjModel, chain: ArmChain, q: np.ndarray) -> float:
    """|det J| of the hand site's 6x6 Jacobian over the arm joints at ``q`` (r_MP's measure; the
    same in any reference point and frame)."""
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    d.qpos[chain.arm_qpos] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, chain.hand_site)
    return float(abs(np.linalg.det(np.vstack([jacp[:, chain.arm_dof], jacr[:, chain.arm_dof]]))))


def nominal_starts(
    m: mujoco.MjModel,
    chain: ArmChain,
    neutral_arm: np.ndarray,
    base_pos: np.ndarray,
    table_height: float,
    clearance: float,
    vertices: list[np.ndarray],
    hand_targets: list[tuple[np.ndarray, np.ndarray]],
    offset: float,
    backs: list[np.ndarray] | None = None,
) -> NominalStarts:
    """Nominal starts for every instance.

    ``vertices[i]`` are instance i's collision vertices (object frame), ``hand_targets[i]`` its
    target hand pose ``(pos, quat)`` in the object frame. The object stands upright on the table
    (lowest vertex ``clearance`` above it), placed so that the target hand position lies
    horizontally under/over the neutral hand; the arm then solves the hand to the target
    orientation, ``offset`` metres behind the target along ``backs[i]`` (object frame unit
    vectors; default minus the target's palm normal, hand z). The yaw is the first of
    ``YAW_OFFSETS`` (from x pointing away from the base through the neutral hand) whose IK meets
    its tolerances with |det J| >= ``MANIPULABILITY_FRACTION`` of the neutral arm's; if none does,
    the one of the largest |det J| among those whose IK converged (among all, if none did; the
    residuals say so).
    """
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    d.qpos[chain.arm_qpos] = neutral_arm
    mujoco.mj_kinematics(m, d)
    neutral_pos, _ = _hand_pose(m, d, chain)
    radial = neutral_pos[:2] - np.asarray(base_pos)[:2]
    radial /= max(np.linalg.norm(radial), 1e-9)
    radial_yaw = np.arctan2(radial[1], radial[0])
    wanted = MANIPULABILITY_FRACTION * manipulability(m, chain, neutral_arm)
    keys = ("arm_q", "obj_pos", "obj_quat", "approach", "residual_pos", "residual_rot", "yaw_offset")
    out = {k: [] for k in (*keys, "manipulability")}
    if backs is None:
        backs = [quat_rotate(np.asarray(q, float), np.array([0.0, 0.0, -1.0])) for _, q in hand_targets]
    for verts, (g_pos, g_quat), back in zip(vertices, hand_targets, backs, strict=True):
        z = table_height - float(np.min(verts[:, 2])) + clearance
        best, best_score = None, (-1, -1.0)
        for yaw_offset in YAW_OFFSETS:
            yaw = radial_yaw + yaw_offset
            obj_quat = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
            g_world = quat_rotate(obj_quat, np.asarray(g_pos, float))
            obj_pos = np.array([neutral_pos[0] - g_world[0], neutral_pos[1] - g_world[1], z])
            target_quat = quat_mul(obj_quat, np.asarray(g_quat, float))
            forward = -quat_rotate(obj_quat, np.asarray(back, float))  # the way in, world
            target_pos = obj_pos + g_world - offset * forward
            q, e_pos, e_rot = solve_arm_ik(m, chain, neutral_arm, target_pos, target_quat)
            horizontal = forward[:2]
            approach = horizontal / np.linalg.norm(horizontal) if np.linalg.norm(horizontal) > 0.3 else radial
            det = manipulability(m, chain, q)
            score = (int(e_pos < IK_TOL_POS and e_rot < IK_TOL_ROT), det)
            if best is None or score > best_score:
                best, best_score = (q, obj_pos, obj_quat, approach, e_pos, e_rot, yaw_offset), score
            if score[0] and det >= wanted:
                break
        for key, value in zip(keys, best, strict=True):
            out[key].append(value)
        out["manipulability"].append(best_score[1])
    return NominalStarts(
        arm_q=np.asarray(out["arm_q"], np.float32),
        obj_pos=np.asarray(out["obj_pos"], np.float32),
        obj_quat=np.asarray(out["obj_quat"], np.float32),
        approach=np.asarray(out["approach"], np.float32),
        residual_pos=np.asarray(out["residual_pos"]),
        residual_rot=np.asarray(out["residual_rot"]),
        yaw_offset=np.asarray(out["yaw_offset"], np.float32),
        manipulability=np.asarray(out["manipulability"]),
    )


def arm_bank(
    m: mujoco.MjModel,
    chain: ArmChain,
    neutral_arm: np.ndarray,
    table_height: float,
    hand_height: tuple[float, float],
    spread: float,
    size: int,
    seed: int = 0,
    min_tip_height: float = 0.05,
) -> np.ndarray:
    """``[size, 6]`` arm configurations, uniform within ``neutral +- spread * range`` (clipped to
    the joint ranges), each with the hand site between ``hand_height`` above the table and every
    fingertip at least ``min_tip_height`` above it (open hand)."""
    rng = np.random.default_rng(seed)
    lo, hi = chain.arm_range[:, 0], chain.arm_range[:, 1]
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    d.qpos[chain.hand_qpos] = chain.open_fingers
    kept: list[np.ndarray] = []
    tries = 0
    while len(kept) < size:
        tries += 1
        if tries > 50 * size:
            raise FcgError(
                f"scene: arm bank: only {len(kept)} of {size} random arm poses have the hand above the table"
            )
        q = np.clip(neutral_arm + rng.uniform(-1, 1, 6) * spread * (hi - lo), lo, hi)
        d.qpos[chain.arm_qpos] = q
        mujoco.mj_kinematics(m, d)
        z = d.site_xpos[chain.hand_site, 2] - table_height
        tips = d.site_xpos[chain.tip_sites, 2] - table_height
        if hand_height[0] <= z <= hand_height[1] and np.all(tips > min_tip_height):
            kept.append(q)
    return np.asarray(kept, np.float32)
