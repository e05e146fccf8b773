"""UR5e + SIH-like hand as a MuJoCo model built in code (``mujoco.MjSpec``), shared by CPU MuJoCo and MJX.

The arm follows UR's published DH table: body ``i`` rotates about its local z at its origin
(joint ``i``) and carries body ``i+1`` at ``Tz(d_i) Tx(a_i) Rx(alpha_i)``, so body frames equal
the DH frames and ``fcg.robot.kinematics`` reproduces MuJoCo's poses exactly. The hand
(``fcg.robot.hand``) sits on the flange; its palm body frame is the hand frame (site ``hand``).

Collision filtering (contype/conaffinity bits): only hand-object, object-table, hand-table and,
if asked for, arm-object pairs exist. Hand geoms never collide with each other or with the arm,
so the hand's parts may overlap at the joints.

Gravity compensation (``gravcomp = 1`` on every robot body) stands in for the UR controller's and
the SIH's own gravity feed-forward: the position gains then only fight contact and inertia, and a
hand pose commanded by IK is held without a gravity sag.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import mujoco
import numpy as np

from fcg.robot import hand

# --------------------------------------------------------------------------- UR5e (UR's published data)

# DH table of the UR5e (Universal Robots, "DH parameters for calculations of kinematics and
# dynamics"): T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
ARM_BODIES = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
# UR5e datasheet: +-360 deg on every joint; the elbow is limited to +-180 deg as in UR's software
# (the forearm would hit the upper arm beyond). Speed 180 deg/s on every joint; torque 150 N m
# (size-3 joints: base, shoulder, elbow) and 28 N m (size-1 wrist joints).
ARM_RANGE = np.array(
    [[-2 * math.pi, 2 * math.pi]] * 2 + [[-math.pi, math.pi]] + [[-2 * math.pi, 2 * math.pi]] * 3
)
ARM_VELOCITY_LIMIT = np.full(6, math.pi)
ARM_TORQUE_LIMIT = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
# Link masses and centres of mass in DH frame i (UR's published dynamics table).
ARM_MASS = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)
ARM_COM_DH = (
    (0.0, -0.02561, 0.00193),
    (0.2125, 0.0, 0.11336),
    (0.15, 0.0, 0.0265),
    (0.0, -0.0018, 0.01634),
    (0.0, 0.0018, 0.01634),
    (0.0, 0.0, -0.001159),
)
# Reflected rotor inertia of the harmonic drives (kg m^2). Not published by UR; 0.1 for every
# joint as in common UR5e simulation models. It also keeps the light wrist stable at dt = 1/120.
ARM_ARMATURE = 0.1
# Wrist (size-1) position gains relative to robot.arm_kp / arm_kv: their torque limit is 28 N m.
WRIST_GAIN_SCALE = 0.25

# Base yaw: the DH arm at q = 0 stretches along the base -x; turned by pi the workspace is +x.
BASE_YAW = math.pi

# Flange -> hand frame. Hand x = flange z (out of the flange), hand y = flange y, hand z =
# -flange x. A 1 cm adapter plate sits between flange and palm: the flange centre is at the
# hand-frame point (-0.06, 0, -0.015), 1 cm behind the centre of the palm's wrist face.
FLANGE_TO_HAND_ROT = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # columns: hand axes
FLANGE_IN_HAND = np.array([-0.06, 0.0, -0.015])
FLANGE_TO_HAND_POS = -FLANGE_TO_HAND_ROT @ FLANGE_IN_HAND

# Neutral arm configuration: the hand 0.5 m in front of the base (+x) and 0.3 m above it, palm
# down, fingers along +x; elbow up, |det J| = 0.041 (> J_MAX). Found by IK; a test checks it.
NEUTRAL_ARM_Q = np.array([-0.4024, -1.6645, 2.1155, -0.4510, 1.1684, 1.5708])
NEUTRAL_HAND_OFFSET = np.array([0.5, 0.0, 0.3])  # hand position relative to the base at NEUTRAL_ARM_Q

# --------------------------------------------------------------------------- hand dynamics

PALM_MASS = 0.40  # the SIH keeps its 5 motors in the palm; whole hand about 0.6 kg
PROXIMAL_MASS = 0.025
DISTAL_MASS = 0.015
HAND_ARMATURE = 0.002  # reflected motor inertia; keeps the light phalanges stable at dt = 1/120
HAND_JOINT_DAMPING = 0.02
HAND_TORQUE_LIMIT = 1.5  # N m per actuated DoF (about 15 N at a fingertip)
HAND_FRICTION = 1.0  # rubber finger pads

# --------------------------------------------------------------------------- collision bits

TABLE_BIT, OBJECT_BIT, HAND_BIT, ARM_BIT = 1, 2, 4, 8

TIP_SITES = tuple(f"tip_{d}" for d in hand.DIGIT_NAMES)
MID_SITES = tuple(f"mid_{d}" for d in hand.DIGIT_NAMES)
POINT_SITES = TIP_SITES + MID_SITES  # the paper's 10 SDF query points, in this order


def _quat(rot: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(rot, dtype=float).reshape(9))
    return q


def _rx(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _cylinder_inertia(mass: float, radius: float, length: float, axis: int) -> np.ndarray:
    """Diagonal inertia of a solid cylinder along ``axis``: an approximation for the UR links,
    whose inertia tensors UR does not publish."""
    inertia = np.full(3, mass * (3 * radius**2 + length**2) / 12)
    inertia[axis] = mass * radius**2 / 2
    return inertia


# Arm link capsules in each body's frame: (fromto, radius). Offsets along the joint axes follow
# the real UR5e (shoulder offset 13.8 cm, elbow back 13.1 cm), which the DH table collapses.
_ARM_CAPSULES = (
    (((0, 0, 0.0), (0, 0, 0.1625)), 0.060),
    (((0, 0, 0.0), (0, 0, 0.138)), 0.060),
    (((0, 0, 0.138), (-0.425, 0, 0.138)), 0.054),
    (((0, 0, 0.007), (-0.3922, 0, 0.007)), 0.045),
    (((0, 0, 0.0), (0, 0, 0.1333)), 0.045),
    (((0, 0, 0.0), (0, 0, 0.0997)), 0.045),
    (((0, 0, 0.0), (0, 0, 0.0996)), 0.040),
)
_CAPSULE_BODY = (0, 1, 1, 2, 3, 4, 5)
_LINK_SHAPE = (
    (0.06, 0.16, 2),
    (0.054, 0.425, 0),
    (0.045, 0.39, 0),
    (0.045, 0.13, 2),
    (0.045, 0.10, 2),
    (0.04, 0.05, 2),
)


def add_robot(spec: mujoco.MjSpec, robot_cfg) -> None:
    """Add the UR5e + hand (bodies, joints, geoms, sites, couplings, actuators) to ``spec``.

    Arm geoms have conaffinity 0: they touch the object only if the scene gives the object's
    geoms ARM_BIT in their conaffinity."""
    spec.compiler.degree = False  # every angle here is in radians (MjSpec defaults to degrees)
    parent = spec.worldbody.add_body(
        name="base", pos=list(robot_cfg.base_pos), quat=_quat(np.array([[-1.0, 0, 0], [0, -1, 0], [0, 0, 1]]))
    )
    parent.add_geom(
        name="base_visual", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.075, 0.045, 0], pos=[0, 0, 0.045], mass=0.0,
        contype=0, conaffinity=0, rgba=[0.3, 0.3, 0.32, 1],
    )  # fmt: skip
    pos, rot = np.zeros(3), np.eye(3)
    bodies = []
    for i, name in enumerate(ARM_BODIES):
        body = parent.add_body(name=name, pos=pos, quat=_quat(rot), gravcomp=1.0)
        wrist = i >= 3
        body.add_joint(
            name=ARM_JOINTS[i], type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], range=ARM_RANGE[i],
            armature=ARM_ARMATURE, limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            actfrcrange=[-ARM_TORQUE_LIMIT[i], ARM_TORQUE_LIMIT[i]],
        )  # fmt: skip
        fixed_rot = _rx(DH_ALPHA[i])
        fixed_pos = np.array([DH_A[i], 0.0, DH_D[i]])
        body.explicitinertial = True
        body.mass = ARM_MASS[i]
        body.ipos = fixed_pos + fixed_rot @ np.array(ARM_COM_DH[i])
        radius, length, axis = _LINK_SHAPE[i]
        body.inertia = _cylinder_inertia(ARM_MASS[i], radius, length, axis)
        scale = WRIST_GAIN_SCALE if wrist else 1.0
        act = spec.add_actuator(name=ARM_JOINTS[i], target=ARM_JOINTS[i], trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=robot_cfg.arm_kp * scale, kv=robot_cfg.arm_kv * scale)
        act.ctrlrange = ARM_RANGE[i]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        bodies.append(body)
        parent, pos, rot = body, fixed_pos, fixed_rot
    for (fromto, radius), b in zip(_ARM_CAPSULES, _CAPSULE_BODY, strict=True):
        bodies[b].add_geom(
            type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[*fromto[0], *fromto[1]], size=[radius, 0, 0],
            contype=ARM_BIT, conaffinity=0, rgba=[0.55, 0.6, 0.68, 1], group=1,
        )  # fmt: skip
    wrist3 = bodies[-1]
    wrist3.add_site(name="flange", pos=[0, 0, DH_D[5]])
    flange_pos = np.array([0, 0, DH_D[5]])
    _add_hand(spec, wrist3, flange_pos + FLANGE_TO_HAND_POS, FLANGE_TO_HAND_ROT, robot_cfg)


def _add_hand(spec: mujoco.MjSpec, parent, pos: np.ndarray, rot: np.ndarray, robot_cfg) -> None:
    palm = parent.add_body(name="palm", pos=pos, quat=_quat(rot), gravcomp=1.0)
    palm.add_site(name="hand", size=[0.01, 0, 0])
    plate_center = (np.array(hand.WRIST_POS) + FLANGE_IN_HAND) / 2
    palm.add_geom(
        name="adapter", type=mujoco.mjtGeom.mjGEOM_BOX, pos=plate_center, size=[0.005, 0.035, 0.015],
        contype=0, conaffinity=0, mass=0.0, rgba=[0.2, 0.2, 0.2, 1],
    )  # fmt: skip
    slab = robot_cfg.palm_collision == "capsules"  # the box keeps the mass and the look either way
    palm.add_geom(
        name="palm", type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(hand.PALM_CENTER), size=list(hand.PALM_HALF_SIZE),
        mass=PALM_MASS, **(dict(_hand_contact(), contype=0, conaffinity=0) if slab else _hand_contact()),
    )  # fmt: skip
    if slab:
        radius, segments = hand.palm_slab()
        for i, (start, end) in enumerate(segments):
            palm.add_geom(
                name=f"palm_slab_{i}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[*start, *end], size=[radius, 0, 0],
                mass=0.0, group=3, **_hand_contact(),
            )  # fmt: skip
    for digit in hand.DIGITS:
        if digit is hand.THUMB:
            base = palm.add_body(
                name="thumb_proximal",
                pos=list(digit.base_pos),
                quat=_quat(hand.THUMB_REST_ROTATION),
                gravcomp=1.0,
            )
            opposition_axis = hand.THUMB_REST_ROTATION.T @ np.array(hand.THUMB_OPPOSITION_AXIS)
            _add_hinge(base, "thumb_opposition", opposition_axis)
        else:
            base = palm.add_body(name=f"{digit.name}_proximal", pos=list(digit.base_pos), gravcomp=1.0)
        _add_hinge(base, digit.proximal_joint, hand.FLEXION_AXIS)
        base.add_geom(
            name=f"{digit.name}_proximal", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[digit.radius, 0, 0],
            fromto=[0, 0, 0, digit.proximal_length, 0, 0], mass=PROXIMAL_MASS, **_hand_contact(),
        )  # fmt: skip
        distal = base.add_body(name=f"{digit.name}_distal", pos=[digit.proximal_length, 0, 0], gravcomp=1.0)
        _add_hinge(distal, digit.distal_joint, hand.FLEXION_AXIS)
        distal.add_geom(
            name=f"{digit.name}_distal", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[digit.radius, 0, 0],
            fromto=[0, 0, 0, digit.distal_length - digit.radius, 0, 0], mass=DISTAL_MASS, **_hand_contact(),
        )  # fmt: skip
        distal.add_site(name=f"mid_{digit.name}", size=[0.004, 0, 0])
        distal.add_site(name=f"tip_{digit.name}", pos=[digit.distal_length, 0, 0], size=[0.004, 0, 0])
    for follower, leader, ratio in hand.COUPLINGS:
        spec.add_equality(
            name=f"couple_{follower}", type=mujoco.mjtEq.mjEQ_JOINT, name1=follower, name2=leader,
            data=[0.0, ratio, 0, 0, 0] + [0.0] * 7,
        )  # fmt: skip
    for name, leader, (lo, hi) in zip(
        hand.ACTUATED, hand.ACTUATED_LEADER_JOINT, hand.ACTUATED_RANGE, strict=True
    ):
        act = spec.add_actuator(name=name, target=leader, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=robot_cfg.hand_kp, kv=robot_cfg.hand_kv)
        act.ctrlrange = [lo, hi]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-HAND_TORQUE_LIMIT, HAND_TORQUE_LIMIT]
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE


def _hand_contact() -> dict:
    return dict(contype=HAND_BIT, conaffinity=TABLE_BIT, condim=3, friction=[HAND_FRICTION, 0.005, 0.0001],
                rgba=[0.85, 0.85, 0.88, 1])  # fmt: skip


def _add_hinge(body, name: str, axis) -> None:
    lo, hi = hand.JOINT_RANGE[hand.JOINT_NAMES.index(name)]
    body.add_joint(
        name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(map(float, axis)), range=[lo, hi],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE, armature=HAND_ARMATURE, damping=HAND_JOINT_DAMPING,
    )  # fmt: skip


def set_physics_options(
    spec: mujoco.MjSpec, timestep: float = 1 / 120, iterations: int = 5, ls_iterations: int = 8
):
    """NOTES.md's MJX settings: Newton, implicitfast, pyramidal cone, Euler damping off."""
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON
    spec.option.iterations = iterations
    spec.option.ls_iterations = ls_iterations
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP


def robot_spec(robot_cfg) -> mujoco.MjSpec:
    """The robot alone (no table, no object), with the physics options set."""
    spec = mujoco.MjSpec()
    spec.modelname = "ur5e_sih"
    set_physics_options(spec)
    add_robot(spec, robot_cfg)
    return spec


def hold_points(tips: jnp.ndarray, mids: jnp.ndarray) -> jnp.ndarray:
    """The paper's 6 hold points [..., 6, 3] from the tip and mid sites [..., 5, 3] (POINT_SITES
    order: thumb, index, middle, ring, little), in whatever frame the sites are given.

    Rows 0-2 lie on thumb tip -> middle fingertip, rows 3-5 on thumb tip -> middle-finger middle,
    at fractions 1/4, 1/2, 3/4 of each segment. Pure JAX (jit/vmap/grad); equals
    ``fcg.robot.hand.hold_points``.
    """
    frac = jnp.asarray(hand.HOLD_FRACTIONS)[:, None]
    thumb, m_tip, m_mid = tips[..., 0:1, :], tips[..., 2:3, :], mids[..., 2:3, :]
    return jnp.concatenate([thumb + frac * (m_tip - thumb), thumb + frac * (m_mid - thumb)], axis=-2)


def site_ids(model: mujoco.MjModel, names=POINT_SITES) -> np.ndarray:
    """Site ids for names (default: the 10 point sites), to index ``data.site_xpos``."""
    return np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, n) for n in names])
