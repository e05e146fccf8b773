"""Geometry and kinematics of the SIH-like right hand, in the hand frame (numpy, no MuJoCo).

This module is the single source of the hand's numbers: the MuJoCo model (``fcg.robot.model``)
builds its bodies, joints, geoms and sites from these constants, and the dataset tools use
:func:`finger_points` / :func:`phalanx_capsules` to place fingers for automatic explicit grasps.
Everything here is stable API; see ``docs/robot.md`` for the sources of the numbers.

Hand frame (site ``hand``, docs/architecture.md): origin at the centre of the palm surface;
x from the wrist towards the middle-finger base; z the palm normal pointing out of the palm
(the side the fingers close towards); y = z x x; the thumb lies on the -y side (right hand).

Kinematics. Every digit is a planar two-link chain mounted on a base frame:
``base_pos`` (the MCP joint, or for the thumb its CMC point) and a base rotation whose local x
is the extended digit direction. Both links flex about the local -y axis, so a positive angle
curls the digit towards its local +z. For the four fingers the base rotation is the identity
(they curl towards the palm normal +z). The thumb's base rotation is its opposition joint (about
the hand's -x axis, through ``THUMB.base_pos``) applied to ``THUMB_REST_ROTATION``: at
opposition 0 the thumb lies in the palm plane, spread 70 degrees away from the index and flexes
across the palm; at opposition pi/2 it stands in front of the palm and flexes towards the
fingers.

Joints (11 hinges, radians, 0 = open) and the 5 actuated DoF (``ACTUATED``, in the order of
docs/architecture.md): thumb opposition, thumb flexion, index, middle, ring+little. The other 6
joints follow their leader with a fixed ratio (``COUPLINGS``): ``q_follower = ratio * q_leader``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# --------------------------------------------------------------------------- dimensions


@dataclass(frozen=True)
class Digit:
    """One two-link digit: base point and link lengths in the hand frame (metres)."""

    name: str
    base_pos: tuple[float, float, float]  # MCP joint (CMC point for the thumb), hand frame
    proximal_length: float  # base joint -> middle joint (the digit's "middle" point)
    distal_length: float  # middle joint -> fingertip surface along the link axis
    radius: float  # capsule radius of both phalanges
    proximal_joint: str
    distal_joint: str


# Palm: a box whose +z face is the palm surface (z = 0). The wrist is its -x face.
PALM_HALF_SIZE = (0.05, 0.0425, 0.015)  # 10 cm wrist -> MCP line, 8.5 cm wide, 3 cm thick
PALM_CENTER = (0.0, 0.0, -PALM_HALF_SIZE[2])
WRIST_POS = (-PALM_HALF_SIZE[0], 0.0, -PALM_HALF_SIZE[2])  # centre of the wrist face

PALM_SLAB_CAPSULES = 5  # robot.palm_collision=capsules: the palm's collision slab (palm_slab below)


def palm_slab(
    count: int = PALM_SLAB_CAPSULES,
) -> tuple[float, list[tuple[tuple[float, ...], tuple[float, ...]]]]:
    """The palm box as ``count`` parallel capsules along x (radius = half the thickness), filling
    its outline: crests on the palm surface, outer sides and ends on the box's faces, the edges
    rounded. MJX collides a capsule with a convex hull far more cheaply than a box (its general
    convex-convex path; docs/performance.md). Grooves between neighbours: r - sqrt(r^2 - (s/2)^2)
    deep for spacing s (1.7 mm for 5). Returns ``(radius, [(from, to), ...])`` in the hand frame."""
    hx, hy, hz = PALM_HALF_SIZE
    z = PALM_CENTER[2]
    return hz, [
        ((-(hx - hz), y, z), (hx - hz, y, z)) for y in np.linspace(-(hy - hz), hy - hz, count).tolist()
    ]


# Finger axes lie 9 mm below the palm surface, so an extended finger's palmar side is flush
# with the palm. Spacing 19 mm across the 8.5 cm palm (index on the thumb side, -y).
_FINGER_Z = -0.009
THUMB = Digit("thumb", (-0.040, -0.030, -0.010), 0.050, 0.052, 0.0105, "thumb_flexion", "thumb_distal")
INDEX = Digit("index", (0.048, -0.0285, _FINGER_Z), 0.042, 0.040, 0.0085, "index_proximal", "index_distal")
MIDDLE = Digit(
    "middle", (0.050, -0.0095, _FINGER_Z), 0.045, 0.045, 0.0090, "middle_proximal", "middle_distal"
)
RING = Digit("ring", (0.046, 0.0095, _FINGER_Z), 0.042, 0.041, 0.0085, "ring_proximal", "ring_distal")
LITTLE = Digit("little", (0.040, 0.0285, _FINGER_Z), 0.033, 0.032, 0.0075, "little_proximal", "little_distal")
DIGITS: tuple[Digit, ...] = (THUMB, INDEX, MIDDLE, RING, LITTLE)
DIGIT_NAMES = tuple(d.name for d in DIGITS)  # order of every [5, ...] array in this module

THUMB_SPREAD = math.radians(70.0)  # thumb direction at opposition 0: 70 deg from x towards -y
THUMB_OPPOSITION_AXIS = (-1.0, 0.0, 0.0)  # positive opposition swings the thumb to the palm side (+z)
FLEXION_AXIS = (0.0, -1.0, 0.0)  # in each digit's local frame: positive flexion curls towards local +z

# Hand length = wrist -> extended middle fingertip, used as the paper's hp_prox (0.19 m,
# the 50th-percentile adult male hand length).
HAND_LENGTH = MIDDLE.base_pos[0] + MIDDLE.proximal_length + MIDDLE.distal_length - WRIST_POS[0]

# --------------------------------------------------------------------------- joints

JOINT_NAMES = (
    "thumb_opposition", "thumb_flexion", "thumb_distal",
    "index_proximal", "index_distal",
    "middle_proximal", "middle_distal",
    "ring_proximal", "ring_distal",
    "little_proximal", "little_distal",
)  # fmt: skip

ACTUATED = ("thumb_opposition", "thumb_flexion", "index", "middle", "ring_little")
ACTUATED_LEADER_JOINT = (
    "thumb_opposition",
    "thumb_flexion",
    "index_proximal",
    "middle_proximal",
    "ring_proximal",
)
ACTUATED_RANGE = np.array(
    [
        [0.0, math.pi / 2],  # thumb opposition: in the palm plane -> in front of the palm
        [0.0, 1.1],  # thumb flexion (base joint; the distal joint follows)
        [0.0, 1.5],  # index MCP
        [0.0, 1.5],  # middle MCP
        [0.0, 1.5],  # ring MCP (the little finger follows)
    ]
)

# (follower, leader, ratio): q_follower = ratio * q_leader. Distal/proximal 1.045 follows the
# Schunk finger linkages' published mimic multipliers (about 1.045 for the distal joints) and the
# human PIP/DIP synergy; the little finger's MCP moves with the ring MCP one to one.
COUPLINGS = (
    ("thumb_distal", "thumb_flexion", 1.0),
    ("index_distal", "index_proximal", 1.045),
    ("middle_distal", "middle_proximal", 1.045),
    ("ring_distal", "ring_proximal", 1.045),
    ("little_proximal", "ring_proximal", 1.0),
    ("little_distal", "ring_proximal", 1.045),
)


def coupling_matrix() -> np.ndarray:
    """[11, 5] matrix C with ``joints11 = C @ joints5`` (JOINT_NAMES rows, ACTUATED columns)."""
    c = np.zeros((len(JOINT_NAMES), len(ACTUATED)))
    for col, leader in enumerate(ACTUATED_LEADER_JOINT):
        c[JOINT_NAMES.index(leader), col] = 1.0
    for follower, leader, ratio in COUPLINGS:
        c[JOINT_NAMES.index(follower), ACTUATED_LEADER_JOINT.index(leader)] = ratio
    return c


COUPLING = coupling_matrix()
JOINT_RANGE = np.stack([COUPLING @ ACTUATED_RANGE[:, 0], COUPLING @ ACTUATED_RANGE[:, 1]], axis=1)  # [11, 2]


def expand_joints(joints5: np.ndarray) -> np.ndarray:
    """Actuated [..., 5] -> all 11 hinge angles [..., 11] in JOINT_NAMES order."""
    return np.asarray(joints5, dtype=float) @ COUPLING.T


# --------------------------------------------------------------------------- kinematics


def axis_angle_matrix(axis, angle) -> np.ndarray:
    """Rotation matrices [..., 3, 3] about a fixed unit ``axis`` by ``angle`` [...] (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    angle = np.asarray(angle, dtype=float)[..., None, None]
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


# Thumb rest frame (columns = its local x, y, z in the hand frame) at opposition 0: local x along
# the spread thumb, local z across the palm towards the fingers (+y), local y = -z_hand.
_c, _s = math.cos(THUMB_SPREAD), math.sin(THUMB_SPREAD)
THUMB_REST_ROTATION = np.array([[_c, 0.0, _s], [-_s, 0.0, _c], [0.0, -1.0, 0.0]])


def digit_base_rotations(joints5: np.ndarray) -> np.ndarray:
    """[..., 5, 3, 3]: each digit's base frame (before flexion) in the hand frame."""
    joints5 = np.asarray(joints5, dtype=float)
    batch = joints5.shape[:-1]
    rot = np.broadcast_to(np.eye(3), (*batch, 5, 3, 3)).copy()
    rot[..., 0, :, :] = axis_angle_matrix(THUMB_OPPOSITION_AXIS, joints5[..., 0]) @ THUMB_REST_ROTATION
    return rot


def _flexion_angles(joints5: np.ndarray) -> np.ndarray:
    """[..., 5, 2]: (proximal, distal) flexion of each digit in DIGITS order."""
    q11 = expand_joints(joints5)
    cols = [[JOINT_NAMES.index(d.proximal_joint), JOINT_NAMES.index(d.distal_joint)] for d in DIGITS]
    return q11[..., np.array(cols)]


def digit_link_frames(joints5: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Frames of every digit's links in the hand frame.

    Returns ``(base [..., 5, 3], proximal_rot [..., 5, 3, 3], middle [..., 5, 3], distal_rot
    [..., 5, 3, 3])``: the proximal link starts at ``base`` with rotation ``proximal_rot``, the
    distal link at ``middle`` with ``distal_rot``; each link extends along its rotation's x.
    """
    joints5 = np.asarray(joints5, dtype=float)
    flex = _flexion_angles(joints5)
    base_rot = digit_base_rotations(joints5)
    prox_rot = base_rot @ axis_angle_matrix(FLEXION_AXIS, flex[..., 0])
    dist_rot = prox_rot @ axis_angle_matrix(FLEXION_AXIS, flex[..., 1])
    base = np.broadcast_to(np.array([d.base_pos for d in DIGITS]), (*joints5.shape[:-1], 5, 3))
    prox_len = np.array([d.proximal_length for d in DIGITS])[:, None]
    middle = base + prox_rot[..., :, 0] * prox_len
    return base, prox_rot, middle, dist_rot


def finger_points(joints5: np.ndarray) -> dict[str, np.ndarray]:
    """The paper's 10 SDF query points in the hand frame, for actuated joints ``[..., 5]``.

    Returns ``{"tip": [..., 5, 3], "mid": [..., 5, 3]}`` in DIGIT_NAMES order (thumb, index,
    middle, ring, little). ``tip`` is the fingertip surface on the distal link's axis (the end of
    the distal capsule); ``mid`` is the middle joint (PIP for the fingers, IP for the thumb) on
    the digit axis. They equal the MuJoCo sites ``tip_<digit>`` / ``mid_<digit>``.
    """
    _, _, middle, dist_rot = digit_link_frames(joints5)
    dist_len = np.array([d.distal_length for d in DIGITS])[:, None]
    return {"tip": middle + dist_rot[..., :, 0] * dist_len, "mid": middle}


def index_tip(hand_pos, hand_quat, joints5) -> np.ndarray:
    """Where a hand pose (``hand_pos``, ``hand_quat`` (w, x, y, z) of site ``hand``) with actuated
    joints ``joints5`` puts the index fingertip, in the frame the pose is given in: an explicit
    grasp's index target (eval's functional condition)."""
    from fcg.utils.quat import quat_rotate

    tip = finger_points(np.asarray(joints5, np.float64))["tip"][DIGIT_NAMES.index("index")]
    return np.asarray(hand_pos, np.float64) + quat_rotate(np.asarray(hand_quat, np.float64), tip)


HOLD_FRACTIONS = (0.25, 0.5, 0.75)  # 3 equidistant interior points of each segment


def hold_points(tips: np.ndarray, mids: np.ndarray) -> np.ndarray:
    """The 6 hold points [..., 6, 3]: 3 on thumb tip -> middle tip, then 3 on thumb tip -> middle
    mid, at fractions 1/4, 1/2, 3/4. ``tips``/``mids`` are [..., 5, 3] in DIGIT_NAMES order (any
    frame). Same formula as the JAX ``fcg.robot.model.hold_points``."""
    frac = np.asarray(HOLD_FRACTIONS)[:, None]
    thumb, m_tip, m_mid = tips[..., 0:1, :], tips[..., 2:3, :], mids[..., 2:3, :]
    return np.concatenate([thumb + frac * (m_tip - thumb), thumb + frac * (m_mid - thumb)], axis=-2)


def phalanx_capsules(joints5: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 10 phalanx collision capsules in the hand frame (proximal then distal link per digit).

    Returns ``(start [..., 10, 3], end [..., 10, 3], radius [10])``, ordered thumb proximal,
    thumb distal, index proximal, ... A point p is inside capsule i when its distance to the
    segment start-end is below radius[i]. The distal capsule ends one radius before the tip point,
    so its surface reaches exactly the ``tip`` of :func:`finger_points`.
    """
    base, prox_rot, middle, dist_rot = digit_link_frames(joints5)
    radius = np.array([d.radius for d in DIGITS])
    prox_len = np.array([d.proximal_length for d in DIGITS])[:, None]
    dist_len = np.array([d.distal_length for d in DIGITS])[:, None]
    prox_end = base + prox_rot[..., :, 0] * prox_len
    dist_end = middle + dist_rot[..., :, 0] * (dist_len - radius[:, None])
    start = np.stack([base, middle], axis=-2).reshape(*base.shape[:-2], 10, 3)
    end = np.stack([prox_end, dist_end], axis=-2).reshape(*base.shape[:-2], 10, 3)
    return start, end, np.repeat(radius, 2)
