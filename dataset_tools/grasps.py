"""Grasp annotations in the object frame: one schema for both target representations.

``grasps.json`` (docs/architecture.md)::

    {"explicit":   {"hand_pos": [3], "hand_quat": [4], "joints": [5]},
     "constraint": {"index_tip": [3], "hand_quat": [4]}}

Quaternions are (w, x, y, z) and give the hand frame's orientation in the object frame; joints are
the hand's 5 actuated DoF (``fcg.robot.hand.ACTUATED``). A file may hold one representation or
both. :func:`parse_grasps` checks everything a trainer relies on and raises
:class:`~fcg.errors.DatasetError` naming the file and the field; quaternions are normalised (sign
chosen so that w >= 0).

:func:`auto_grasps` derives both annotations of a generated instance from its functional parts:
the hand orientation from the category's functional approach, the index fingertip target on the
trigger (or in the mug's handle opening), and for the explicit grasp the hand position and joint
targets from the hand's kinematics (``fcg.robot.hand``): the index fingertip on the target, the
palm against the grip, the other digits closed until they touch the object. Both keep the hand
``TABLE_MARGIN`` above the table with the object upright on it (:func:`hand_table_clearance`),
the curriculum's nominal start; ``fcg dataset validate`` checks any grasps.json for the same
(:func:`grasps_table_clearance`, ``TABLE_TOLERANCE``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import igl
import numpy as np
from scipy.spatial.transform import Rotation

from fcg.errors import DatasetError
from fcg.robot import hand
from fcg.utils.atomic import write_json

if TYPE_CHECKING:
    from fcg.dataset_tools.generators import GeneratedObject

# A target this far outside the object's bounding box cannot be a grasp of that object: the palm may
# sit up to one hand length away (it is the wrist end that is far), the index fingertip must touch.
HAND_POS_MARGIN = hand.HAND_LENGTH
INDEX_TIP_MARGIN = 0.03
QUAT_MIN_NORM = 1e-6
JOINT_TOLERANCE = 1e-6

_FIELDS = {
    "explicit": {"hand_pos": 3, "hand_quat": 4, "joints": 5},
    "constraint": {"index_tip": 3, "hand_quat": 4},
}

Vec = tuple[float, ...]


@dataclass(frozen=True)
class ExplicitGrasp:
    hand_pos: Vec  # palm centre (site ``hand``), object frame, metres
    hand_quat: Vec  # (w, x, y, z), hand frame in the object frame
    joints: Vec  # 5 actuated joint targets, radians


@dataclass(frozen=True)
class ConstraintGrasp:
    index_tip: Vec  # index fingertip point (site ``tip_index``), object frame
    hand_quat: Vec


@dataclass(frozen=True)
class Grasps:
    explicit: ExplicitGrasp | None = None
    constraint: ConstraintGrasp | None = None

    def to_dict(self) -> dict[str, dict[str, list[float]]]:
        out: dict[str, dict[str, list[float]]] = {}
        for kind in _FIELDS:
            grasp = getattr(self, kind)
            if grasp is not None:
                out[kind] = {name: [float(v) for v in getattr(grasp, name)] for name in _FIELDS[kind]}
        return out


# --------------------------------------------------------------------------- validation and files


def _vector(value: Any, length: int, where: str) -> np.ndarray:
    if not isinstance(value, list | tuple | np.ndarray):
        raise DatasetError(f"{where}: expected a list of {length} numbers, got {type(value).__name__}")
    if len(value) != length:
        raise DatasetError(f"{where}: expected {length} numbers, got {len(value)}")
    if any(isinstance(v, bool) or not isinstance(v, int | float | np.number) for v in value):
        raise DatasetError(f"{where}: every entry must be a number, got {list(value)!r}")
    out = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(out)):
        raise DatasetError(f"{where}: non-finite value in {out.tolist()}")
    return out


def _quaternion(value: Any, where: str) -> Vec:
    q = _vector(value, 4, where)
    norm = float(np.linalg.norm(q))
    if norm < QUAT_MIN_NORM:
        raise DatasetError(f"{where}: quaternion {q.tolist()} has (near) zero norm")
    q = q / norm
    if q[0] < 0:
        q = -q
    return tuple(float(v) for v in q)


def _outside_by(point: np.ndarray, bounds: tuple[np.ndarray, np.ndarray]) -> float:
    lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds)
    return float(np.linalg.norm(np.maximum(lo - point, 0.0) + np.maximum(point - hi, 0.0)))


def _check_near(point: np.ndarray, bounds, margin: float, where: str) -> None:
    if bounds is not None and (d := _outside_by(point, bounds)) > margin:
        raise DatasetError(
            f"{where}: {np.round(point, 4).tolist()} lies {d:.3f} m outside the object's bounding box "
            f"(at most {margin:.3f} m allowed)"
        )


def parse_grasps(
    data: Any, source: str = "<grasps>", bounds: tuple[Sequence, Sequence] | None = None
) -> Grasps:
    """Validate a grasps mapping. ``bounds`` (object-frame bbox min, max) enables the distance check."""
    if not isinstance(data, Mapping):
        raise DatasetError(
            f"{source}: expected an object with 'explicit' and/or 'constraint', got {type(data).__name__}"
        )
    unknown = sorted(set(data) - set(_FIELDS))
    if unknown:
        raise DatasetError(f"{source}: unknown key(s) {unknown}; expected 'explicit' and/or 'constraint'")
    if not data:
        raise DatasetError(f"{source}: no grasp: expected 'explicit' and/or 'constraint'")
    parsed: dict[str, Any] = {}
    for kind, fields in _FIELDS.items():
        if kind not in data:
            continue
        entry = data[kind]
        if not isinstance(entry, Mapping):
            raise DatasetError(f"{source}: {kind}: expected an object with {', '.join(fields)}")
        missing = [f for f in fields if f not in entry]
        if missing:
            raise DatasetError(f"{source}: {kind}: missing field(s) {', '.join(missing)}")
        extra = sorted(set(entry) - set(fields))
        if extra:
            raise DatasetError(f"{source}: {kind}: unknown field(s) {extra}; expected {', '.join(fields)}")
        values: dict[str, Vec] = {}
        for name, length in fields.items():
            where = f"{source}: {kind}.{name}"
            if name == "hand_quat":
                values[name] = _quaternion(entry[name], where)
                continue
            vec = _vector(entry[name], length, where)
            if name == "joints":
                lo, hi = hand.ACTUATED_RANGE[:, 0], hand.ACTUATED_RANGE[:, 1]
                for j, (v, a, b) in enumerate(zip(vec, lo, hi, strict=True)):
                    if not a - JOINT_TOLERANCE <= v <= b + JOINT_TOLERANCE:
                        raise DatasetError(
                            f"{where}: joint {j} ({hand.ACTUATED[j]}) = {v:.4f} rad outside its range [{a:.4f}, {b:.4f}]"
                        )
            if name == "hand_pos":
                _check_near(vec, bounds, HAND_POS_MARGIN, where)
            if name == "index_tip":
                _check_near(vec, bounds, INDEX_TIP_MARGIN, where)
            values[name] = tuple(float(v) for v in vec)
        parsed[kind] = (ExplicitGrasp if kind == "explicit" else ConstraintGrasp)(**values)
    return Grasps(**parsed)


def load_grasps(path: str | Path, bounds: tuple[Sequence, Sequence] | None = None) -> Grasps:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read grasps: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: not valid JSON: not UTF-8 text (byte {exc.start})") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: not valid JSON: {exc.msg} at line {exc.lineno}") from exc
    return parse_grasps(data, str(path), bounds)


def save_grasps(path: str | Path, grasps: Grasps, bounds: tuple[Sequence, Sequence] | None = None) -> None:
    """Validate, then write atomically (a crash leaves the previous file)."""
    checked = parse_grasps(grasps.to_dict(), str(path), bounds)
    write_json(path, checked.to_dict())


# --------------------------------------------------------------------------- the table

# The palm box's 8 corners, hand frame: the lowest point of a box over a plane is a corner.
_PALM_CORNERS = np.array(
    [[sx * hx, sy * hy, cz + sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)
     for hx, hy, hz, cz in [(*hand.PALM_HALF_SIZE, hand.PALM_CENTER[2])]]
)  # fmt: skip
TABLE_MARGIN = 0.005  # automatic grasps keep every hand point this far above the table
TABLE_TOLERANCE = 0.002  # validate: a target hand deeper than this in the table is a problem
# The curriculum's first stage starts the open hand this far before the target along its palm
# normal and moves it in (env.init.near_offset; paper: 5 cm): that path must clear the table too.
APPROACH_DISTANCE = 0.05


def hand_table_clearance(
    frames: np.ndarray, pos: np.ndarray, joints: np.ndarray, table_z: float
) -> np.ndarray:
    """Height of the hand's lowest point (palm box corners, phalanx capsules) above the plane
    ``z = table_z`` of the object frame, for hand poses ``frames [..., 3, 3]``, ``pos [..., 3]``
    (palm centre, object frame) and joints ``[..., 5]`` (broadcast); negative = in the table.

    The table plane of an upright object is its lowest point's height (object frame z up): the
    curriculum's nominal start stands the object there."""
    start, end, radius = hand.phalanx_capsules(joints)  # [..., 10, 3]
    points = np.concatenate([np.broadcast_to(_PALM_CORNERS, (*start.shape[:-2], 8, 3)), start, end], axis=-2)
    inflate = np.concatenate([np.zeros(8), radius, radius])
    z = np.einsum("...j,...kj->...k", np.asarray(frames)[..., 2, :], points) + np.asarray(pos)[..., None, 2]
    return (z - inflate).min(axis=-1) - table_z


def open_hand_joints() -> np.ndarray:
    """The open hand (every actuated joint at its lower limit): the constraint grasp's hand."""
    return hand.ACTUATED_RANGE[:, 0].copy()


def hand_pose_of_constraint(
    grasp: ConstraintGrasp, joints: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(hand_pos, hand_quat) of the hand whose index tip is on the constraint's point, with the
    constraint's orientation and the given (default: open) joints: the hand pose a constraint
    target implies (the env places its nominal start there)."""
    joints = open_hand_joints() if joints is None else np.asarray(joints, dtype=np.float64)
    frame = Rotation.from_quat(grasp.hand_quat, scalar_first=True).as_matrix()
    tip = hand.finger_points(joints)["tip"][_INDEX]
    return np.asarray(grasp.index_tip) - frame @ tip, np.asarray(grasp.hand_quat)


def approach_table_clearance(
    frames: np.ndarray, pos: np.ndarray, table_z: float, back=None, joints=None
) -> np.ndarray:
    """Lowest point above the table of the hand (default: open) moving straight in from
    ``APPROACH_DISTANCE`` before the pose along the unit ``back`` (default: minus its palm normal)
    to the pose (exact: every point's height is affine in the distance, so the path's lowest
    point is at one of its ends)."""
    frames, pos = np.asarray(frames), np.asarray(pos)
    joints = open_hand_joints() if joints is None else joints
    back = -frames[..., :, 2] if back is None else back
    return np.minimum(
        hand_table_clearance(frames, pos, joints, table_z),
        hand_table_clearance(frames, pos + APPROACH_DISTANCE * back, joints, table_z),
    )


def grasps_table_clearance(
    grasps: Grasps, table_z: float, hulls: np.ndarray | None = None
) -> dict[str, float]:
    """Lowest hand point above the table plane ``table_z`` per representation: ``explicit`` (the
    hand at its target joints), ``constraint`` (the open hand with its index tip on the target),
    and ``<kind>_approach``: the straight approach to that pose, the open hand's along its palm
    normal (:func:`approach_table_clearance`), or with the collision ``hulls`` the stage-1 start's
    own way and hand (:func:`start_approach` with the explicit grasp's joints; a hook grasp's
    pre-shaped hand comes in along its fingers)."""
    poses = {}
    shape = None if grasps.explicit is None else np.asarray(grasps.explicit.joints)
    if grasps.explicit is not None:
        e = grasps.explicit
        poses["explicit"] = (np.asarray(e.hand_pos), e.hand_quat, shape)
    if grasps.constraint is not None:
        pos, quat = hand_pose_of_constraint(grasps.constraint)
        poses["constraint"] = (pos, quat, open_hand_joints())
    out = {}
    for kind, (pos, quat, joints) in poses.items():
        frame = Rotation.from_quat(quat, scalar_first=True).as_matrix()
        out[kind] = float(hand_table_clearance(frame, pos, joints, table_z))
        if hulls is None:
            out[f"{kind}_approach"] = float(approach_table_clearance(frame, pos, table_z))
            continue
        opposition = 0.0 if shape is None else float(shape[0])
        start = start_approach(hulls, pos, quat, opposition, APPROACH_DISTANCE, shape)
        out[f"{kind}_approach"] = float(
            approach_table_clearance(frame, pos, table_z, start.back, start.joints)
        )
    return out


# --------------------------------------------------------------------------- automatic annotation


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def quat_from_frame(frame: np.ndarray) -> Vec:
    """(w, x, y, z) of the rotation whose columns are the hand axes expressed in the object frame."""
    q = Rotation.from_matrix(frame).as_quat(scalar_first=True)
    return tuple(float(v) for v in (q if q[0] >= 0 else -q))


def functional_frame(obj: GeneratedObject) -> np.ndarray:
    """Hand axes (columns x, y, z) in the object frame for the category's functional grasp.

    Every category is a power grasp of its grip (drill and spray bottle: the grip; mug: the
    handle's outer bar): palm behind the grip facing forward (z_hand = the tool direction, or from
    the handle towards the mug's body, made perpendicular to ``grip_axis``), thumb side up along the
    grip (y_hand = -grip_axis), fingers (x_hand = y_hand x z_hand, i.e. -y) wrapping round the
    grip's -y side to the trigger or through the handle's opening.
    """
    if obj.category not in ("drill", "spray_bottle", "mug"):
        raise DatasetError(f"{obj.instance_id}: no functional grasp rule for category {obj.category!r}")
    g = _unit(obj.parts["grip_axis"])
    forward = np.asarray(obj.parts.get("tool_axis", [1.0, 0.0, 0.0]), dtype=np.float64)
    z = _unit(forward - forward.dot(g) * g)
    y = -g
    return np.column_stack([np.cross(y, z), y, z])


def index_target(obj: GeneratedObject) -> np.ndarray:
    """Where the index fingertip point goes: one finger radius in front of the trigger face (the
    pad touches the face there), or the centre of the mug's handle opening."""
    if obj.category in ("drill", "spray_bottle"):
        press = _unit(obj.parts["trigger_press_dir"])
        return np.asarray(obj.parts["trigger_point"], dtype=np.float64) - hand.INDEX.radius * press
    return np.asarray(obj.parts["handle_opening_center"], dtype=np.float64)


class _Surface:
    """Signed distance to a closed mesh (negative inside), via libigl; any leading batch shape."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        flat = np.ascontiguousarray(np.reshape(points, (-1, 3)), dtype=np.float64)
        dist = igl.signed_distance(
            flat, self.vertices, self.faces, sign_type=igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL
        )[0]
        return dist.reshape(np.shape(points)[:-1])


class _HullSurface:
    """Signed distance to the union of convex hulls ``[K, V, 3]`` (the physics' collision shape):
    the smallest of the per-hull signed distances (exact outside; negative inside any hull)."""

    def __init__(self, hulls: np.ndarray):
        from scipy.spatial import ConvexHull

        self.parts = []
        for points in np.asarray(hulls, dtype=np.float64):
            hull = ConvexHull(points)
            faces = hull.simplices.copy()
            centre = points[hull.vertices].mean(axis=0)
            normals = np.cross(
                points[faces[:, 1]] - points[faces[:, 0]], points[faces[:, 2]] - points[faces[:, 0]]
            )
            flip = np.einsum("ij,ij->i", normals, points[faces[:, 0]] - centre) < 0  # outward winding
            faces[flip] = faces[flip][:, ::-1]
            self.parts.append(_Surface(points, faces))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        return np.min([part(points) for part in self.parts], axis=0)


# The palm box as a grid of points on its front (palm surface) and back faces, hand frame.
_PALM_GRID = np.array(
    [
        [x, y, z]
        for x in np.linspace(-hand.PALM_HALF_SIZE[0], hand.PALM_HALF_SIZE[0], 8)
        for y in np.linspace(-hand.PALM_HALF_SIZE[1], hand.PALM_HALF_SIZE[1], 6)
        for z in (0.0, -2 * hand.PALM_HALF_SIZE[2])
    ]
)
_CAPSULE_SAMPLES = np.linspace(0.0, 1.0, 6)
_INDEX = hand.DIGIT_NAMES.index("index")
PALM_CLEARANCE = 0.002  # wanted gap between palm and object
CONTACT_TOLERANCE = 0.002  # a digit touches when within this of the surface
PENETRATION_LIMIT = 0.003  # candidates with a digit deeper than this inside the object rank last
# Hand rotations about the grip axis that keep the grasp's function: a pistol grip may roll the
# palm from the grip's back to its side; on a mug handle the palm stays on the outer bar.
ROLL_LIMIT_DEG = {"drill": 90.0, "spray_bottle": 90.0, "mug": 45.0}
ROLL_STEP_DEG = 10.0
# Enclosing grasps first: up to this roll the palm lies on the grip's back and the thumb wraps its
# other side, opposing the fingers (the close-and-lift test holds them); a palm rolled further onto
# the grip's side leaves the thumb pointing up the grip, opposing nothing, and the object slips out.
ENCLOSING_ROLL_DEG = 40.0
# Pitching the hand about its finger axis (hand x; negative: the palm faces down onto the handle,
# the wrist higher) keeps the index through a mug's opening and the fingers round its bar, and
# lifts the palm's little-finger edge off the table, as a human grasps a low handle; a pistol
# grip keeps its palm flat on the grip (the tools' grips are far above the table).
PITCH_LIMIT_DEG = {"drill": 0.0, "spray_bottle": 0.0, "mug": 30.0}
PITCH_STEP_DEG = 5.0
PITCH_PENALTY = 0.04  # metres of palm gap per radian of pitch (10 deg: 7 mm, more than the contact band)
# A mug's index curls through the handle's opening (straight, it would only poke into the hole
# from the side with the palm beside the mug).
MIN_INDEX_FLEXION = {"mug": 1.2}
SLIDE_STEP = 0.004  # index target positions along a mug handle's opening or down a trigger's face
# ... and across a mug's opening (towards the body or the bar): CoACD cuts a C handle into an upper
# and a lower piece whose hulls fill the opening but for a wedge, which lies off the opening's
# centre line on some mugs (measured: the collision hulls leave 8.5 mm (a finger's radius) free
# at no point of that line on 4 of 13 default mugs).
ACROSS_STEP = 0.005
# A trigger's lower part: the index may press up to this far below the trigger's centre (the
# drills' and sprays' triggers are 20-48 mm tall), on its face (_trigger_targets).
TRIGGER_SLIDE_LIMIT = 0.012
TRIGGER_SEAT_RANGE = 0.002  # per SLIDE_STEP: an 18 deg lever slant moves the face 1.3 mm
TRIGGER_SEAT_STEP = 0.00025
TRIGGER_FACE_PROBE = 0.001
TRIGGER_FACE_COS = 0.8  # the face's normal within 37 deg of the trigger's press direction
SLIDE_PENALTY = 0.2  # metres of palm gap per metre of slide (1 cm: 2 mm)
ROLL_PENALTY = 0.004  # metres of palm gap one radian of roll away from the nominal approach costs
PALM_CONTACT_BAND = 0.006  # candidates whose palm is within this of the object
MAX_CANDIDATES = 16  # the best-placed palms whose digits get closed
# The mug's hook grasp (:func:`hook_candidates`): the index through the opening just under the
# handle's top arm, its tip this far beyond the handle's far face, this far below the highest
# target that fits; index and middle flexed by these angles; the hand rolled about the grip axis
# and pitched about its finger axis within HOOK_TURN_DEG. At most HOOK_CANDIDATES (one per roll
# and pitch, the least turned first) go to the grip check, ahead of the wrap grasps. Measured on
# mug_004 (all 90 feasible poses of a broader scan, session 12): with the middle closed out of the
# opening (12 of them entering from the other side, thumb down) none of 66 held; with index and
# middle flexed together 17 of 24 (15 of 19 at 0.15 rad).
HOOK_DEPTHS = (0.025, 0.02, 0.015, 0.01)
HOOK_DROPS = (0.0, SLIDE_STEP, 2 * SLIDE_STEP)
HOOK_FLEXIONS = (0.15, 0.3, 0.45)
HOOK_TURN_DEG = 30.0
HOOK_TURN_STEP_DEG = 10.0
HOOK_CANDIDATES = 12
# _hook_targets' order is drop-major; the deepest tip first survives the reach stopping short
# (the pre-grasp fires within T_p = 1 cm of the pose, along the finger axis here), then the highest
_HOOK_DEEPEST_FIRST = np.arange(len(HOOK_DROPS) * len(HOOK_DEPTHS)).reshape(len(HOOK_DROPS), -1).T.ravel()
APPROACH_SAMPLES = 6  # poses along the open hand's approach where the open thumb is checked
_CLOSE_STEPS = 61  # joint values tried from open to closed (0.025 rad apart for the fingers)


def _capsule_clearance(
    surface: _Surface, frames: np.ndarray, pos: np.ndarray, joints: np.ndarray, digits: Sequence[int]
) -> np.ndarray:
    """[..., len(digits)]: per digit, min over its two phalanges of (surface distance - radius).

    ``frames`` [..., 3, 3], ``pos`` [..., 3] and ``joints`` [..., 5] broadcast against each other;
    a negative value means the digit penetrates the object."""
    start, end, radius = hand.phalanx_capsules(joints)  # [..., 10, 3]
    caps = np.array([[2 * d, 2 * d + 1] for d in digits]).ravel()
    start, end, radius = start[..., caps, :], end[..., caps, :], radius[caps]
    pts = start[..., None, :] + _CAPSULE_SAMPLES[:, None] * (end - start)[..., None, :]  # [..., C, S, 3]
    world = (frames[..., None, None, :, :] @ pts[..., None])[..., 0] + pos[..., None, None, :]
    dist = surface(world) - radius[:, None]
    return dist.reshape(*dist.shape[:-2], len(digits), -1).min(axis=-1)


def _palm_gap(surface: _Surface, frames: np.ndarray, pos: np.ndarray) -> np.ndarray:
    world = (frames[..., None, :, :] @ _PALM_GRID[:, :, None])[..., 0] + pos[..., None, :]
    return surface(world).min(axis=-1)


def _hand_clearance(surface: _Surface, frames: np.ndarray, pos: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """[...]: the whole hand's smallest clearance, palm grid and every phalanx capsule (negative:
    inside the object); arguments broadcast as in :func:`_capsule_clearance`."""
    return np.minimum(
        _capsule_clearance(surface, frames, pos, joints, range(5)).min(axis=-1),
        _palm_gap(surface, frames, pos),
    )


def _first_contact(clearance: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Along the last axis of ``clearance`` (joint values ``grid``, increasing): the first value
    where the digit touches, and whether it touches at all (else the last value: fully closed)."""
    touching = clearance <= CONTACT_TOLERANCE
    first = np.where(touching.any(axis=-1), touching.argmax(axis=-1), len(grid) - 1)
    return grid[first], touching.any(axis=-1)


def _rotation_about(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(np.outer(angles, _unit(axis))).as_matrix()


def functional_axis(obj: GeneratedObject) -> np.ndarray:
    """The axis the hand may roll about without changing the grasp's function: the grip axis."""
    return _unit(obj.parts["grip_axis"])


def _close_digits(surface: _Surface, frames: np.ndarray, pos: np.ndarray, joints: np.ndarray):
    """Close middle, ring+little and thumb of N candidate hands until contact.

    ``frames`` [N, 3, 3], ``pos`` [N, 3], ``joints`` [N, 5] (index set). Returns the closed joints
    [N, 5], contact flags [N, 3] (middle, ring_little, thumb) and the thumb's alternatives
    ``(oppositions [O], contact flexion [N, O], open thumb clear [N, O])``. The thumb takes the
    largest of 7 oppositions whose open thumb does not penetrate and whose flexion reaches contact;
    every opposition whose open thumb is clear is an alternative the grip test
    (:func:`checked_grasps`) may try instead (at its contact flexion, else open)."""
    lim = hand.ACTUATED_RANGE
    out = joints.copy()
    n = len(joints)
    fine = np.linspace(0.0, 1.0, _CLOSE_STEPS)
    contacts = np.zeros((n, 3), dtype=bool)
    for k, (name, digits) in enumerate((("middle", [2]), ("ring_little", [3, 4]))):
        j = hand.ACTUATED.index(name)
        grid = lim[j, 0] + fine * (lim[j, 1] - lim[j, 0])
        trial = np.repeat(out[:, None], len(grid), axis=1)
        trial[..., j] = grid
        clear = _capsule_clearance(surface, frames[:, None], pos[:, None], trial, digits).min(axis=-1)
        out[:, j], contacts[:, k] = _first_contact(clear, grid)
    oppositions = np.linspace(lim[0, 1], lim[0, 0], 7)
    flexions = lim[1, 0] + fine * (lim[1, 1] - lim[1, 0])
    trial = np.repeat(out[:, None, None], len(oppositions), axis=1).repeat(len(flexions), axis=2)
    trial[..., 0] = oppositions[:, None]
    trial[..., 1] = flexions
    clear = _capsule_clearance(surface, frames[:, None, None], pos[:, None, None], trial, [0])[
        ..., 0
    ]  # [N, O, F]
    flex, touched = _first_contact(clear, flexions)  # [N, O]
    usable = touched & (clear[..., 0] >= -CONTACT_TOLERANCE)
    choice = np.where(usable.any(axis=1), usable.argmax(axis=1), len(oppositions) - 1)
    rows = np.arange(n)
    out[:, 0] = np.where(usable.any(axis=1), oppositions[choice], lim[0, 0])
    out[:, 1] = np.where(usable.any(axis=1), flex[rows, choice], lim[1, 0])
    contacts[:, 2] = usable.any(axis=1)
    # alternatives: every opposition whose open thumb stays out of the object, touching or not (the
    # eval's close flexes it anyway; the grip test judges)
    return out, contacts, (oppositions, flex, clear[..., 0] >= -CONTACT_TOLERANCE)


def hand_mesh_clearance(mesh, frame: np.ndarray, pos: np.ndarray, joints: np.ndarray) -> dict[str, float]:
    """How far one hand pose (object frame) stays out of a closed mesh (``vertices``, ``faces``):
    ``palm`` the palm grid's smallest signed distance, ``digits`` the phalanx capsules' smallest
    surface distance minus radius; negative = penetration. What the explicit grasp's limits
    (palm >= 0, digits >= -``PENETRATION_LIMIT``) are judged on."""
    surface = _Surface(mesh.vertices, mesh.faces)
    frame, pos = np.asarray(frame, dtype=np.float64), np.asarray(pos, dtype=np.float64)
    digits = _capsule_clearance(surface, frame, pos, np.asarray(joints, dtype=np.float64), range(5))
    return {"palm": float(_palm_gap(surface, frame, pos)), "digits": float(digits.min())}


def _approach_path(pos: np.ndarray, back: np.ndarray, distance: float = APPROACH_DISTANCE) -> np.ndarray:
    """[..., APPROACH_SAMPLES, 3]: the hand positions of a straight approach, from the grasp
    position ``pos`` [..., 3] to ``distance`` behind it along the unit ``back`` [..., 3]."""
    steps = np.linspace(0.0, distance, APPROACH_SAMPLES)[:, None]
    return pos[..., None, :] + steps * back[..., None, :]


def _open_thumb_clearance(surface: _Surface, frames: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """[N]: the open thumb's smallest clearance along the open hand's straight approach to each
    pose (``APPROACH_DISTANCE`` before it along the palm normal, in ``APPROACH_SAMPLES`` steps):
    the stage-1 start and the reference controller move the open hand in along that line, and
    an open thumb inside the object there knocks it over."""
    starts = _approach_path(pos, -frames[..., :, 2])  # [N, B, 3]
    clear = _capsule_clearance(surface, frames[:, None], starts, open_hand_joints(), [0])[..., 0]
    return clear.min(axis=1)


START_GRID = (7, 5)  # thumb oppositions x flexions tried for the start hand (start_approach)
START_CLEARANCE = 0.004  # m: the start hand this far from the object (it drops 2 mm onto the table)


@dataclass(frozen=True)
class StartApproach:
    """How the stage-1 start backs away from a grasp (object frame; :func:`start_approach`)."""

    back: np.ndarray  # [3] unit direction from the grasp pose to the start hand pose
    joints: np.ndarray  # [5] the start hand's actuated joints
    thumb_clearance: float  # m, the thumb's (out along the fingers: the hand's) least clearance on the way
    start_clearance: float  # m, the whole hand's smallest clearance at the start pose


def _start_thumb(surface, frame, path, target_opposition: float) -> tuple[np.ndarray, float]:
    """The open hand when its thumb is clear along ``path`` [B, 3] (from the grasp to the start:
    ``CONTACT_TOLERANCE`` on the way, ``START_CLEARANCE`` at the start); else the open fingers
    with the clear (opposition, flexion) of a ``START_GRID`` closest to ``target_opposition`` with
    the least flexion; if none is clear, the largest clearance. Returns the joints and the
    thumb's smallest clearance along the path."""
    lim = hand.ACTUATED_RANGE
    opp, flex = np.meshgrid(np.linspace(lim[0, 0], lim[0, 1], START_GRID[0]),
                            np.linspace(lim[1, 0], lim[1, 1], START_GRID[1]), indexing="ij")  # fmt: skip
    joints = np.repeat(open_hand_joints()[None], opp.size, axis=0)
    joints[:, 0], joints[:, 1] = opp.ravel(), flex.ravel()
    along = _capsule_clearance(surface, frame, path[:, None], joints[None], [0])[..., 0]  # [B, C]
    clear = along.min(axis=0)
    ok = (clear >= CONTACT_TOLERANCE) & (along[-1] >= START_CLEARANCE)
    if ok[0]:  # candidate 0 is the open hand
        return joints[0], float(clear[0])
    cost = np.abs(joints[:, 0] - target_opposition) + (joints[:, 1] - lim[1, 0])
    best = int(np.argmin(np.where(ok, cost, np.inf))) if ok.any() else int(np.argmax(clear))
    return joints[best], float(clear[best])


def start_approach(
    hulls: np.ndarray,
    hand_pos,
    hand_quat,
    target_opposition: float = 0.0,
    distance: float = APPROACH_DISTANCE,
    joints=None,
) -> StartApproach:
    """The stage-1 start of a grasp pose (object frame ``hand_pos``, ``hand_quat``; the object
    upright, its z axis up): the hand ``distance`` behind the grasp, clear of the collision
    ``hulls`` [K, V, 3].

    SPEC.md's stage 1 puts the object 5 cm from the inner side of the open hand: the hand backs
    away along its palm normal. Two things can put that start inside the object, measured on the
    enclosing drill grasps: the open thumb points up the grip into the drill's body, and on a
    slanted grip the palm normal points down, so backing away raises the palm's top edge into the
    body above it. So: back along the palm normal, else along its horizontal part (the hand keeps
    its height), whichever first keeps the whole hand ``START_CLEARANCE`` clear at the start and
    the thumb (:func:`_start_thumb`, open or pre-shaped) clear along the straight way in. A hook
    grasp (:func:`hook_candidates`) faces the palm away from the mug's body, so neither clears it;
    given the grasp's ``joints``, the hand shaped so may instead back out along its finger axis
    (the fingers come out of the handle's opening the way the approach threads them in) when it
    stays ``START_CLEARANCE`` clear at the start and no deeper than ``PENETRATION_LIMIT`` on the
    way. If none does, the one with the largest start clearance."""
    surface = _HullSurface(hulls)
    frame = Rotation.from_quat(np.asarray(hand_quat, dtype=np.float64), scalar_first=True).as_matrix()
    pos = np.asarray(hand_pos, dtype=np.float64)
    normal_back = -frame[:, 2]
    flat = normal_back * np.array([1.0, 1.0, 0.0])
    backs = [normal_back] + ([flat / np.linalg.norm(flat)] if np.linalg.norm(flat) > 0.3 else [])
    options = []

    for back in backs:
        path = _approach_path(pos, back, distance)  # [B, 3]
        shape, thumb = _start_thumb(surface, frame, path, target_opposition)
        option = StartApproach(back, shape, thumb, float(_hand_clearance(surface, frame, path[-1], shape)))
        if thumb >= CONTACT_TOLERANCE and option.start_clearance >= START_CLEARANCE:
            return option
        options.append(option)
    if joints is not None:
        shape, back = np.asarray(joints, dtype=np.float64), -frame[:, 0]
        path = _approach_path(pos, back, distance)
        way = float(_hand_clearance(surface, frame, path[1:], shape).min())
        option = StartApproach(back, shape, way, float(_hand_clearance(surface, frame, path[-1], shape)))
        if way >= -PENETRATION_LIMIT and option.start_clearance >= START_CLEARANCE:
            return option
        options.append(option)
    return max(options, key=lambda o: o.start_clearance)


def _slides(obj: GeneratedObject, surface: _Surface) -> tuple[np.ndarray, np.ndarray]:
    """Offsets of the index target along :func:`functional_axis` that keep its function, and the
    targets ``[S, 3]`` there.

    A mug's index may pass anywhere through the handle's opening: ``SLIDE_STEP`` steps along the
    line from the opening centre along the handle bar, and from each of them ``ACROSS_STEP``
    steps across the opening in the handle's plane (towards the body or the bar), each up to one
    index radius (+ ``CONTACT_TOLERANCE``) short of where its line leaves the hole (found on the
    mesh; :func:`_opening_offsets`). The slide (the cost's term) is the along-the-bar part; the
    collision hulls decide which targets the index fits (:func:`explicit_candidates`). A trigger
    may be pressed on any part of its face below its centre (:func:`_trigger_targets`)."""
    centre, axis = index_target(obj), functional_axis(obj)
    if obj.category != "mug":
        return _trigger_targets(centre, axis, -_unit(obj.parts["trigger_press_dir"]), surface)
    slides = _opening_offsets(surface, centre, axis, SLIDE_STEP)
    across = _unit(np.cross(obj.parts["handle_axis"], axis))  # in the handle's plane, across the bar
    along, targets = [], []
    for slide in slides:
        point = centre + slide * axis
        for offset in _opening_offsets(surface, point, across, ACROSS_STEP):
            along.append(slide)
            targets.append(point + offset * across)
    return np.array(along), np.array(targets)


def _opening_offsets(surface: _Surface, point: np.ndarray, direction: np.ndarray, step: float) -> np.ndarray:
    """Offsets (multiples of ``step``, 0 included) from ``point`` along +-``direction`` that keep the
    index one index radius (+ ``CONTACT_TOLERANCE``) short of where the line leaves the hole."""
    probe = np.arange(0.0, 0.1, 0.001)
    reach = []
    for sign in (1.0, -1.0):
        inside = surface(point + sign * probe[:, None] * direction) < 0.0
        wall = probe[inside.argmax()] if inside.any() else 0.0  # open to that side: no offset there
        reach.append(max(wall - hand.INDEX.radius - CONTACT_TOLERANCE, 0.0))
    return np.arange(-np.floor(reach[1] / step), np.floor(reach[0] / step) + 1) * step


def _trigger_targets(
    centre: np.ndarray, axis: np.ndarray, outward: np.ndarray, surface: _Surface
) -> tuple[np.ndarray, np.ndarray]:
    """Index targets down a trigger's face: from ``centre`` (one finger radius off the face along
    its ``outward`` normal) every ``SLIDE_STEP`` down the grip ``axis``, re-seated along ``outward``
    one finger radius off the ``surface`` (within ``TRIGGER_SEAT_RANGE`` of the previous seat: a
    slanted or curved lever), while the face there still faces ``outward`` (within
    ``TRIGGER_FACE_COS``; past the trigger's end the seat would lie on its rounded edge or beyond)
    and at most ``TRIGGER_SLIDE_LIMIT`` down. A finger pressing the lower part of a trigger leaves
    the palm's top edge clear of the body above the trigger and lets the hand sit lower on the
    grip. Returns the slides (0, then negative: down) and the targets ``[S, 3]``."""
    seats = np.arange(-TRIGGER_SEAT_RANGE, TRIGGER_SEAT_RANGE + 1e-9, TRIGGER_SEAT_STEP)
    slides, targets = [0.0], [np.asarray(centre, dtype=np.float64)]
    while -slides[-1] + SLIDE_STEP <= TRIGGER_SLIDE_LIMIT + 1e-9:
        probes = targets[-1] - SLIDE_STEP * axis + seats[:, None] * outward
        touching = surface(probes) <= hand.INDEX.radius
        if not touching.any() or touching.all():  # the face receded or came out beyond the range
            break
        seat = probes[len(seats) - 1 - int(np.argmax(touching[::-1]))]  # the outermost touching
        rise = surface(seat + TRIGGER_FACE_PROBE * outward) - surface(seat)
        if rise < TRIGGER_FACE_COS * TRIGGER_FACE_PROBE:  # the surface there does not face outward
            break
        slides.append(slides[-1] - SLIDE_STEP)
        targets.append(seat)
    return np.array(slides), np.array(targets)


def _pitched(frames: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """[R, T, 3, 3]: every frame turned by every angle about its own finger axis (hand x)."""
    return frames[:, None] @ Rotation.from_rotvec(np.outer(angles, [1.0, 0.0, 0.0])).as_matrix()[None]


def hook_frame(obj: GeneratedObject) -> np.ndarray:
    """Hand axes (columns) of a mug's hook grasp: the fingers along the handle's axis through the
    opening (x_hand), the palm normal from the body towards the outer bar (z_hand: the fingers
    curl round the bar), the thumb side up (y_hand = z x x, down the grip): the index just under
    the top arm, the middle below it in the opening, ring and little below. The top arm rests on
    the index and middle: the mug hangs from them when lifted."""
    g, h = _unit(obj.parts["grip_axis"]), _unit(obj.parts["handle_axis"])
    outward = -_unit(np.cross(h, g))
    return np.column_stack([h, np.cross(outward, h), outward])


def _hook_targets(obj: GeneratedObject, surface: _Surface) -> np.ndarray:
    """[K, 3] index targets of the hook grasp (``HOOK_DROPS`` x ``HOOK_DEPTHS``): from the opening
    centre up the grip axis to the highest point where the index fits under the top arm
    (:func:`_opening_offsets`), then along the handle's axis to ``depth`` beyond the top arm's far
    face (found on the mesh: where the line through the arm, 3 mm above the opening's top, leaves
    the handle)."""
    centre, g, h = index_target(obj), functional_axis(obj), _unit(obj.parts["handle_axis"])
    top = _opening_offsets(surface, centre, g, SLIDE_STEP).max()
    probe = np.arange(0.0, 0.1, 0.001)
    inside = surface(centre + probe[:, None] * g) < 0.0
    if not inside.any():
        raise DatasetError(f"{obj.instance_id}: the handle's opening has no top arm above its centre")
    arm = centre + (probe[inside.argmax()] + 0.003) * g
    solid = surface(arm + probe[:, None] * h) < 0.0
    face = probe[solid.argmin()] if not solid.all() else probe[-1]
    return np.array(
        [centre + (top - drop) * g + (face + depth) * h for drop in HOOK_DROPS for depth in HOOK_DEPTHS]
    )


def hook_candidates(
    obj: GeneratedObject, surface: _Surface, mesh_surface: _Surface, table_z: float
) -> list[tuple[ExplicitGrasp, dict[str, Any]]]:
    """A mug's hook grasps (:func:`hook_frame`), best first. The wrap grasp (palm on the outer bar,
    fingers round it into the opening) holds a mug only by squeezing the bar, which the fully
    closed fingers of this hand cannot do round an 11-16 mm bar: on 7 of the 13 default mugs none
    of its candidates held (docs/dataset.md). Hooked under the top arm, the mug hangs from the
    index and middle instead.

    Every roll about the grip axis and pitch about the finger axis within ``HOOK_TURN_DEG``, every
    target (:func:`_hook_targets`) and flexion of index and middle (``HOOK_FLEXIONS``) fixes a hand
    pose with the index tip on the target; ring and little are closed out of the opening, the
    thumb open (eval's close flexes every digit). Kept: no digit deeper than ``PENETRATION_LIMIT``
    and the palm out of the object (``surface``: the hulls or the mesh), the hand and its straight
    approach along its finger axis (how the stage-1 start threads it in, :func:`start_approach`)
    ``TABLE_MARGIN`` above the table and that approach no deeper than ``PENETRATION_LIMIT`` in the
    object. One per (roll, pitch): the least flexion, then the deepest and highest target; the
    least turned first, at most ``HOOK_CANDIDATES``. May be empty (2 of the 13 default mugs: no
    straight way in)."""
    lim = hand.ACTUATED_RANGE
    turns = np.radians(np.arange(-HOOK_TURN_DEG, HOOK_TURN_DEG + 1e-9, HOOK_TURN_STEP_DEG))
    frames = _pitched(_rotation_about(functional_axis(obj), turns) @ hook_frame(obj), turns)  # [R, T, 3, 3]
    targets = _hook_targets(obj, mesh_surface)  # [K, 3]
    joints = np.repeat(open_hand_joints()[None], len(HOOK_FLEXIONS), axis=0)  # [Q, 5]
    joints[:, 2] = joints[:, 3] = HOOK_FLEXIONS
    joints[:, 4] = lim[4, 1]
    tips = hand.finger_points(joints)["tip"][:, _INDEX]  # [Q, 3]
    pos = (
        targets[None, None, :, None] - np.einsum("rtij,qj->rtqi", frames, tips)[:, :, None]
    )  # [R, T, K, Q, 3]
    f = np.broadcast_to(frames[:, :, None, None], (*pos.shape[:-1], 3, 3))
    q = np.broadcast_to(joints, (*pos.shape[:-1], 5))

    clear = _hand_clearance(surface, f, pos, q)
    ok = (clear >= -PENETRATION_LIMIT) & (
        approach_table_clearance(f, pos, table_z, -f[..., :, 0], q) >= TABLE_MARGIN
    )
    for back in np.linspace(APPROACH_DISTANCE / APPROACH_SAMPLES, APPROACH_DISTANCE, APPROACH_SAMPLES):
        ok &= _hand_clearance(surface, f, pos - back * f[..., :, 0], q) >= -PENETRATION_LIMIT
    out = []
    turned = np.abs(turns)[:, None] + np.abs(turns)[None, :]  # [R, T]
    for rt in np.argsort(turned.ravel(), kind="stable"):
        r, t = np.unravel_index(rt, turned.shape)
        usable = ok[r, t].any(axis=0)  # [Q]
        if not usable.any():
            continue
        qi = int(np.argmax(usable))  # the least flexion
        k = int(_HOOK_DEEPEST_FIRST[np.argmax(ok[r, t, _HOOK_DEEPEST_FIRST, qi])])
        frame, hand_pos, target = frames[r, t], pos[r, t, k, qi], targets[k]
        open_pos = target - frame @ hand.finger_points(open_hand_joints())["tip"][_INDEX]
        touch = _capsule_clearance(surface, frame, hand_pos, joints[qi], range(5)) <= CONTACT_TOLERANCE
        out.append(_candidate(surface, obj, frame, hand_pos, joints[qi], target, open_pos, table_z, {
            "kind": "hook", "roll_deg": float(np.degrees(turns[r])), "pitch_deg": float(np.degrees(turns[t])),
            "slide": 0.0, "palm_gap": float(_palm_gap(surface, frame, hand_pos)),
            "contacts": {"middle": bool(touch[2]), "ring_little": bool(touch[3] | touch[4]), "thumb": bool(touch[0])},
            "palm_rank": len(out), "thumb_variant": 0,
        }))  # fmt: skip
        if len(out) == HOOK_CANDIDATES:
            break
    return out


def _surfaces(obj: GeneratedObject, hulls: np.ndarray | None) -> tuple[_Surface, _Surface, float]:
    """What the candidates are placed against (the mesh, or the ``hulls`` the physics uses), the
    mesh (where the trigger or opening is found) and the table's height under the upright object
    (its lowest mesh point, or hull vertex as the env stands it)."""
    mesh_surface = _Surface(obj.mesh.vertices, obj.mesh.faces)
    if hulls is None:
        return mesh_surface, mesh_surface, float(obj.mesh.bounds[0][2])
    return _HullSurface(hulls), mesh_surface, float(np.asarray(hulls)[..., 2].min())


def explicit_candidates(
    obj: GeneratedObject, hulls: np.ndarray | None = None
) -> list[tuple[ExplicitGrasp, dict[str, Any]]]:
    """Explicit grasps, best first: for a mug its hook grasps (:func:`hook_candidates`), then its
    wrap grasps; for the tools the wrap grasps of their grip (:func:`wrap_candidates`). Each
    report's ``kind`` says which. Raises :class:`DatasetError` when there are none."""
    hooks = hook_candidates(obj, *_surfaces(obj, hulls)) if obj.category == "mug" else []
    try:
        return hooks + wrap_candidates(obj, hulls)
    except DatasetError:
        if not hooks:
            raise
        return hooks


def wrap_candidates(
    obj: GeneratedObject, hulls: np.ndarray | None = None
) -> list[tuple[ExplicitGrasp, dict[str, Any]]]:
    """Hand poses and joint targets with the index fingertip exactly on its target, best first.
    Digits and palm are placed against the visual mesh, or with ``hulls`` against the collision
    hulls the physics uses (a hull is the convex hull of at most V mesh vertices, so it lies
    inside the mesh: fingers closed to the mesh would not touch it).

    1. Scan the hand's roll about :func:`functional_axis` (from the nominal
       :func:`functional_frame`, within ``ROLL_LIMIT_DEG``), its pitch about the finger axis (within
       ``PITCH_LIMIT_DEG``), the target's slide along the grip (:func:`_slides`) and the index
       flexion; each combination fixes the hand position (index tip on the target). Candidates:
       with the object upright on the table (plane at its lowest point), this hand (index at its
       flexion) and the open hand's approach to this pose and to the constraint's pose it implies
       (:func:`approach_table_clearance`) at least ``TABLE_MARGIN`` above the table;
       palm and index not penetrating, no other open finger deeper than ``PENETRATION_LIMIT``
       (the thumb's opposition is chosen in step 2), palm within ``PALM_CONTACT_BAND`` of the
       object.
    2. For every candidate close the middle, ring+little and thumb until they touch
       (:func:`_close_digits`).
    3. Rank the candidates whose closed hand stays ``TABLE_MARGIN`` above the table: first those
       without a digit deeper than ``PENETRATION_LIMIT`` in the object, then the enclosing ones
       (roll within ``ENCLOSING_ROLL_DEG``; they are also the first of the ``MAX_CANDIDATES``
       palms closed), then those whose open thumb (opposition 0) stays out of the object along
       the open hand's approach (:func:`_open_thumb_clearance`: the stage-1 start and the
       reference controller can reach them), then the most digits in contact, then
       the palm closest to ``PALM_CLEARANCE`` (small penalties favour the nominal roll, no pitch
       and no slide). Each palm candidate comes with its default thumb (the largest
       usable opposition) followed by its other usable thumb oppositions (``thumb_variant`` > 0).
    If no candidate has the palm near the object, the closest feasible palms are used; if none
    clears the table, :class:`DatasetError` names the instance. Returns ``[(grasp, report)]``; a
    report holds roll, pitch, slide, palm gap, index tip error, contacts, worst digit clearance,
    table clearance (explicit and constraint hand), the index target, ``palm_rank`` and
    ``thumb_variant``. Geometry only: :func:`checked_grasps` tries them in physics.
    """
    surface, mesh_surface, table_z = _surfaces(obj, hulls)
    lim = hand.ACTUATED_RANGE
    i_index = hand.ACTUATED.index("index")
    q_grid = np.linspace(lim[i_index, 0], lim[i_index, 1], 31)
    q_grid = q_grid[q_grid >= MIN_INDEX_FLEXION.get(obj.category, 0.0) - 1e-9]
    roll_limit, pitch_limit = ROLL_LIMIT_DEG[obj.category], PITCH_LIMIT_DEG[obj.category]
    rolls = np.radians(np.arange(-roll_limit, roll_limit + 1e-9, ROLL_STEP_DEG))
    pitches = np.radians(np.arange(-pitch_limit, pitch_limit + 1e-9, PITCH_STEP_DEG))
    slides, targets = _slides(obj, mesh_surface)  # [S], [S, 3]: the trigger or opening is the mesh's
    axis = functional_axis(obj)
    frames = _pitched(_rotation_about(axis, rolls) @ functional_frame(obj), pitches)  # [R, T, 3, 3]

    joints = np.zeros((len(q_grid), 5))
    joints[:, i_index] = q_grid
    tips = hand.finger_points(joints)["tip"][:, _INDEX]  # [Q, 3]
    # pos [R, T, S, Q, 3]; the constraint's open hand at [R, T, S, 3]
    pos = targets[None, None, :, None] - np.einsum("rtij,qj->rtqi", frames, tips)[:, :, None]
    open_tip = hand.finger_points(open_hand_joints())["tip"][_INDEX]
    open_pos = targets[None, None] - (frames @ open_tip)[:, :, None]
    table_ok = hand_table_clearance(frames[:, :, None, None], pos, joints, table_z) >= TABLE_MARGIN
    table_ok &= approach_table_clearance(frames[:, :, None, None], pos, table_z) >= TABLE_MARGIN
    table_ok &= (approach_table_clearance(frames[:, :, None], open_pos, table_z) >= TABLE_MARGIN)[..., None]
    cost = (
        ROLL_PENALTY * np.abs(rolls)[:, None, None, None]
        + PITCH_PENALTY * np.abs(pitches)[None, :, None, None]
        + SLIDE_PENALTY * np.abs(slides)[None, None, :, None]
    ) + np.zeros(pos.shape[:-1])
    cand = np.argwhere(table_ok)  # [N, 4] (r, t, s, q): only these meet the object test
    if len(cand) == 0:
        raise DatasetError(
            f"{obj.instance_id}: no functional hand pose (roll within {roll_limit:.0f} deg, pitch within "
            f"{pitch_limit:.0f} deg, slide {slides.min() * 1000:.0f}..{slides.max() * 1000:.0f} mm) keeps the hand "
            f"{TABLE_MARGIN * 1000:.0f} mm above the table with the object upright"
        )
    r, t, s_, q = cand.T
    c_frames, c_pos, c_joints = frames[r, t], pos[r, t, s_, q], joints[q]
    gap = _palm_gap(surface, c_frames, c_pos)
    # the other fingers open; the thumb's opposition is chosen against the object (_close_digits)
    open_clear = _capsule_clearance(surface, c_frames, c_pos, c_joints, range(1, 5))
    feasible = (gap >= 0.0) & (open_clear[:, _INDEX - 1] >= -CONTACT_TOLERANCE)
    feasible &= open_clear.min(axis=-1) >= -PENETRATION_LIMIT  # the fingers can open there
    c_cost = np.where(feasible, np.abs(gap - PALM_CLEARANCE) + cost[r, t, s_, q], np.inf)
    near = np.flatnonzero(feasible & (gap <= PALM_CONTACT_BAND))
    if len(near) == 0:  # the palm cannot reach the object: take the closest feasible palms
        near = np.flatnonzero(feasible)
    if len(near) == 0:
        raise DatasetError(
            f"{obj.instance_id}: no hand pose above the table puts the index fingertip on its target "
            "without penetrating"
        )
    side = np.abs(rolls[r]) > np.radians(ENCLOSING_ROLL_DEG)
    near = near[np.lexsort((c_cost[near], side[near]))[:MAX_CANDIDATES]]  # enclosing palms first
    closed, contacts, (oppositions, thumb_flex, usable) = _close_digits(
        surface, c_frames[near], c_pos[near], c_joints[near]
    )
    worst = _capsule_clearance(surface, c_frames[near], c_pos[near], closed, range(5)).min(axis=1)
    penetrating = worst < -PENETRATION_LIMIT  # e.g. a digit already inside the object when open
    in_table = hand_table_clearance(c_frames[near], c_pos[near], closed, table_z) < TABLE_MARGIN
    thumb_blocked = _open_thumb_clearance(surface, c_frames[near], c_pos[near]) < -PENETRATION_LIMIT
    order = np.lexsort(
        (c_cost[near], -contacts.sum(axis=1), thumb_blocked, side[near], penetrating, in_table)
    )
    if in_table[order[0]]:
        raise DatasetError(
            f"{obj.instance_id}: every closed functional grasp puts the hand less than "
            f"{TABLE_MARGIN * 1000:.0f} mm above the table with the object upright"
        )
    out = []
    for k in order[~in_table[order]]:
        n = near[k]
        frame, hand_pos = c_frames[n], c_pos[n]
        target = targets[s_[n]]
        open_pos_n = open_pos[r[n], t[n], s_[n]]
        # the default thumb first, then the other usable oppositions (largest first)
        thumbs = [closed[k]] + [
            np.concatenate(
                [
                    [oppositions[o], thumb_flex[k, o] if thumb_flex[k, o] < lim[1, 1] else lim[1, 0]],
                    closed[k, 2:],
                ]
            )
            for o in np.flatnonzero(usable[k])
            if not np.isclose(oppositions[o], closed[k, 0])
        ]
        for variant, joints in enumerate(thumbs):
            if variant and hand_table_clearance(frame, hand_pos, joints, table_z) < TABLE_MARGIN:
                continue
            out.append(_candidate(surface, obj, frame, hand_pos, joints, target, open_pos_n, table_z, {
                "roll_deg": float(np.degrees(rolls[r[n]])),
                "pitch_deg": float(np.degrees(pitches[t[n]])),
                "slide": float(slides[s_[n]]),
                "palm_gap": float(gap[n]),
                "contacts": dict(zip(("middle", "ring_little", "thumb"), map(bool, contacts[k]), strict=True)),
                "kind": "wrap",
                "palm_rank": int(np.flatnonzero(order == k)[0]),
                "thumb_variant": variant,
            }))  # fmt: skip
    return out


def _candidate(surface, obj, frame, hand_pos, joints, target, open_pos, table_z, report):
    """One explicit grasp and its report (see :func:`explicit_candidates`)."""
    tip = frame @ hand.finger_points(joints)["tip"][_INDEX] + hand_pos
    report = {
        **report,
        "index_tip_error": float(np.linalg.norm(tip - target)),
        "min_clearance": float(_capsule_clearance(surface, frame, hand_pos, joints, range(5)).min()),
        "table_clearance": float(hand_table_clearance(frame, hand_pos, joints, table_z)),
        "constraint_table_clearance": float(
            hand_table_clearance(frame, open_pos, open_hand_joints(), table_z)
        ),
        "approach_table_clearance": float(
            min(
                approach_table_clearance(frame, hand_pos, table_z),
                approach_table_clearance(frame, open_pos, table_z),
            )
        ),
        "index_target": [float(v) for v in target],
    }
    grasp = ExplicitGrasp(
        hand_pos=tuple(float(v) for v in hand_pos),
        hand_quat=quat_from_frame(frame),
        joints=tuple(float(v) for v in joints),
    )
    return grasp, report


def explicit_grasp(obj: GeneratedObject) -> tuple[ExplicitGrasp, dict[str, Any]]:
    """The best-ranked of :func:`explicit_candidates` (geometry only, no physics)."""
    return explicit_candidates(obj)[0]


def _both(obj: GeneratedObject, explicit: ExplicitGrasp, report: dict) -> Grasps:
    """Both annotations from one explicit grasp, validated against the bounding box. The
    constraint's orientation is the explicit grasp's, so a hand configuration meeting it exists."""
    constraint = ConstraintGrasp(index_tip=tuple(report["index_target"]), hand_quat=explicit.hand_quat)
    grasps = Grasps(explicit=explicit, constraint=constraint)
    return parse_grasps(grasps.to_dict(), obj.instance_id, (obj.mesh.bounds[0], obj.mesh.bounds[1]))


def auto_grasps(obj: GeneratedObject) -> Grasps:
    """Both annotations of a generated instance from the best-ranked geometric candidate (no
    physics; the bake uses :func:`checked_grasps`)."""
    return _both(obj, *explicit_grasp(obj))


def checked_grasps(obj: GeneratedObject, hulls: np.ndarray, config=None) -> tuple[Grasps, dict[str, Any]]:
    """Both annotations from the first geometric candidate (placed against the collision hulls,
    then against the visual mesh) that holds and is reached in physics
    (:func:`fcg.dataset_tools.grip.select_grasp`: eval mode's close-and-lift at the category's
    heavy mass, the reference controller's approach from the stage-1 start), with the grip
    report (``ok`` False: no candidate tried passed both; the best one is kept and the bake
    records the failure in meta.json ``grip``, which ``fcg dataset validate`` reports).

    The report's ``candidates`` are the first ``MJX_CANDIDATES`` that pass, the chosen one first
    (each: both annotations, its kind, palm rank, thumb variant, surface and after-reach index
    error): the bake's MJX check (``fcg.dataset_tools.mjx_check``) may pick another of them."""
    from fcg.dataset_tools.grip import MJX_CANDIDATES, select_grasp

    candidates, errors = [], []
    for surface, shape in (("hulls", hulls), ("mesh", None)):  # what the physics touches first
        try:
            candidates += [(g, {**r, "surface": surface}) for g, r in explicit_candidates(obj, shape)]
        except DatasetError as exc:  # e.g. the trigger's target inside a hull: the mesh's may still do
            errors.append(f"{surface}: {exc}")
    if not candidates:
        raise DatasetError("; ".join(errors))
    kept, report = select_grasp([g for g, _ in candidates], hulls, obj.category, config, keep=MJX_CANDIDATES)
    keys = ("kind", "palm_rank", "thumb_variant", "surface")
    both = [_both(obj, *candidates[i]) for i in kept]
    passed = report.pop("passed")
    records = [
        {"grasps": b.to_dict(), **{k: candidates[i][1][k] for k in keys}, "index_error": e}
        for i, b, e in zip(kept, both, passed, strict=False)  # none passed: no record
    ]
    return both[0], {**report, **{k: candidates[kept[0]][1][k] for k in keys}, "candidates": records}


__all__ = [
    "APPROACH_DISTANCE",
    "TABLE_MARGIN",
    "TABLE_TOLERANCE",
    "ConstraintGrasp",
    "ExplicitGrasp",
    "Grasps",
    "StartApproach",
    "approach_table_clearance",
    "auto_grasps",
    "checked_grasps",
    "explicit_candidates",
    "hook_candidates",
    "hook_frame",
    "wrap_candidates",
    "functional_axis",
    "index_target",
    "explicit_grasp",
    "functional_frame",
    "grasps_table_clearance",
    "hand_mesh_clearance",
    "hand_pose_of_constraint",
    "hand_table_clearance",
    "load_grasps",
    "open_hand_joints",
    "parse_grasps",
    "quat_from_frame",
    "save_grasps",
    "start_approach",
]


def _main(argv: Sequence[str] | None = None) -> None:
    """``python -m fcg.dataset_tools.grasps [--per-category N] [--seed S]``: solve the automatic
    explicit grasps of the generated instances and print each report plus a summary per category."""
    import argparse
    import time

    from fcg.dataset_tools.generators import CATEGORIES, generate

    parser = argparse.ArgumentParser(description=_main.__doc__.splitlines()[0])
    parser.add_argument("--per-category", type=int, default=13)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--categories", nargs="+", default=list(CATEGORIES))
    args = parser.parse_args(argv)
    for category in args.categories:
        reports, seconds = [], []
        for index in range(args.per_category):
            obj = generate(category, index, args.seed)
            start = time.perf_counter()
            grasp, report = explicit_grasp(obj)
            seconds.append(time.perf_counter() - start)
            reports.append(report)
            print(f"{obj.instance_id}: joints {np.round(grasp.joints, 2).tolist()} {report}")
        gaps = np.array([r["palm_gap"] for r in reports]) * 1000
        worst = -min(r["min_clearance"] for r in reports) * 1000
        touching = {d: sum(r["contacts"][d] for r in reports) for d in reports[0]["contacts"]}
        rolls = [r["roll_deg"] for r in reports]
        pitches = [r["pitch_deg"] for r in reports]
        slides = np.array([r["slide"] for r in reports]) * 1000
        keys = ("table_clearance", "constraint_table_clearance", "approach_table_clearance")
        table = min(min(r[k] for k in keys) for r in reports) * 1000
        print(
            f"== {category}: palm gap {gaps.min():.1f}-{gaps.max():.1f} mm, worst penetration {worst:.1f} mm, "
            f"in contact {touching} of {len(reports)}, roll {min(rolls):.0f}..{max(rolls):.0f} deg, "
            f"pitch {min(pitches):.0f}..{max(pitches):.0f} deg, slide {slides.min():.0f}..{slides.max():.0f} mm, "
            f"lowest hand point {table:.1f} mm above the table, "
            f"{np.mean(seconds):.2f} s/instance (max {np.max(seconds):.2f})"
        )


if __name__ == "__main__":
    _main()
