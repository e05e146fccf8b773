"""A stand-in scene for the env tests only (the real one is ``fcg.robot.scene.build_scene``).

Same contract as the robot's scene builder: ``build_scene(hulls [K,V,3], robot_cfg) -> MjSpec``
with body ``object``, free joint ``object_free``, geoms ``object_hull_k``, sites ``hand``,
``tip_<finger>`` and ``mid_<finger>``, 6 position-controlled arm joints on the hand's kinematic
chain and 5 hand actuators in the documented order. The "arm" is a gantry (3 slides + 3 hinges)
and the hand a box with capsule fingers: enough to test batching, IK, obs and rewards.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

FINGERS = ("thumb", "index", "middle", "ring", "little")
STANDIN_ARM_KP, STANDIN_ARM_KV = 400.0, 40.0  # position gain and joint damping of the gantry (SI units)


def random_hulls(seed: int, k: int, v: int, half_extent) -> np.ndarray:
    """K hulls of exactly V vertices in general position (points on an ellipsoid)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(k):
        while True:
            p = rng.normal(size=(v, 3))
            p /= np.linalg.norm(p, axis=1, keepdims=True)
            p = p * np.asarray(half_extent) + np.array([0.0, 0.0, 0.02 * i])
            if len(ConvexHull(p).vertices) == v and len(ConvexHull(p).simplices) == 2 * v - 4:
                out.append(p)
                break
    return np.asarray(out, dtype=np.float32)


def build_scene(hulls: np.ndarray, robot_cfg) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    wb = spec.worldbody
    top = robot_cfg.table_height
    wb.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.6, 0.02], pos=[0.6, 0.0, top - 0.02],
        contype=1, conaffinity=3,
    )  # fmt: skip
    # gantry arm: slides x, y, z then hinges z, y, x; its own gains (robot.arm_kp/kv are the UR5e's,
    # 4000 / 150 for links of kilograms, and drive these 0.1 kg links unstable: NaN resets in 10 steps)
    parent = wb.add_body(name="arm_base", pos=[0.0, 0.0, top])
    axes = [("slide", [1, 0, 0]), ("slide", [0, 1, 0]), ("slide", [0, 0, 1]),
            ("hinge", [0, 0, 1]), ("hinge", [0, 1, 0]), ("hinge", [1, 0, 0])]  # fmt: skip
    ranges = [(0.0, 1.2), (-0.7, 0.7), (0.0, 0.8), (-4.0, 4.0), (-4.0, 4.0), (-4.0, 4.0)]
    for i, ((kind, axis), rng) in enumerate(zip(axes, ranges, strict=True)):
        body = parent.add_body(name=f"arm_link{i}", gravcomp=1.0)
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01], mass=0.1, contype=0, conaffinity=0)
        jtype = mujoco.mjtJoint.mjJNT_SLIDE if kind == "slide" else mujoco.mjtJoint.mjJNT_HINGE
        body.add_joint(name=f"arm_j{i}", type=jtype, axis=axis, range=list(rng), damping=STANDIN_ARM_KV)
        kp = STANDIN_ARM_KP
        spec.add_actuator(
            name=f"act_arm_j{i}", target=f"arm_j{i}", trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[kp] + [0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0, -kp, 0] + [0] * 7,
            ctrlrange=list(rng), ctrllimited=1,
        )  # fmt: skip
        parent = body
    # hand frame = palm surface centre: x to the fingers, z palm normal, thumb on -y
    palm = parent.add_body(name="palm", pos=[0, 0, 0], gravcomp=1.0)
    palm.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.045, 0.04, 0.01], pos=[0, 0, -0.01], mass=0.4,
                  contype=2, conaffinity=1)  # fmt: skip
    palm.add_site(name="hand", pos=[0, 0, 0])
    hand_kp = robot_cfg.hand_kp

    def finger(name, pos, joint_names, length):
        body = palm.add_body(name=f"{name}_base", pos=pos, gravcomp=1.0)
        for j in joint_names:
            body.add_joint(name=j, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, -1, 0], range=[0, 2.0],
                           damping=robot_cfg.hand_kv)  # fmt: skip
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, length, 0, 0], size=[0.009],
                      mass=0.03, contype=2, conaffinity=1)  # fmt: skip
        body.add_site(name=f"mid_{name}", pos=[length / 2, 0, 0.009])
        body.add_site(name=f"tip_{name}", pos=[length, 0, 0.009])
        return body

    # thumb at the palm's rear edge pointing back (-x), curling down towards the fingers: the
    # object can be pinched between the thumb and the four fingers
    thumb = palm.add_body(name="thumb_base", pos=[-0.045, 0.0, 0.0], gravcomp=1.0)
    thumb.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01], mass=0.01, contype=2, conaffinity=1)
    thumb.add_joint(name="thumb_opp", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], range=[0, 2.0],
                    damping=robot_cfg.hand_kv)  # fmt: skip
    tflex = thumb.add_body(name="thumb_link", gravcomp=1.0)
    tflex.add_joint(name="thumb_flex", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0], range=[0, 2.0],
                    damping=robot_cfg.hand_kv)  # fmt: skip
    tflex.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, -0.06, 0, 0], size=[0.009], mass=0.03,
                   contype=2, conaffinity=1)  # fmt: skip
    tflex.add_site(name="mid_thumb", pos=[-0.03, 0, 0.009])
    tflex.add_site(name="tip_thumb", pos=[-0.06, 0, 0.009])
    finger("index", [0.045, -0.03, 0.0], ["index_j"], 0.08)
    finger("middle", [0.045, -0.01, 0.0], ["middle_j"], 0.085)
    finger("ring", [0.045, 0.01, 0.0], ["ring_j"], 0.08)
    finger("little", [0.045, 0.03, 0.0], ["little_j"], 0.07)
    spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name1="little_j", name2="ring_j",
                      data=[0, 1, 0, 0, 0] + [0] * 7)  # fmt: skip
    for j in ("thumb_opp", "thumb_flex", "index_j", "middle_j", "ring_j"):
        spec.add_actuator(
            name=f"act_{j}", target=j, trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED, gainprm=[hand_kp] + [0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=[0, -hand_kp, 0] + [0] * 7,
            ctrlrange=[0, 2.0], ctrllimited=1,
        )  # fmt: skip
    obj = wb.add_body(name="object", pos=[0.6, 0.0, top + 0.1])
    obj.add_freejoint(name="object_free")
    for k, hull in enumerate(np.asarray(hulls, dtype=np.float64)):
        spec.add_mesh(name=f"object_mesh_{k}", uservert=hull.ravel().tolist())
        obj.add_geom(name=f"object_hull_{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"object_mesh_{k}",
                     contype=1, conaffinity=3, density=500.0)  # fmt: skip
    # neutral: hand 25 cm above the table at x = 0.45, palm facing down (rotated pi about x)
    spec.add_key(name="neutral", qpos=NEUTRAL_ARM.tolist() + [0.0] * 6 + [0.6, 0.0, top + 0.1, 1, 0, 0, 0])
    return spec


NEUTRAL_ARM = np.array([0.45, 0.0, 0.25, 0.0, 0.0, np.pi])  # palm down (hand z pointing to the table)


def convex_union_sdf(hulls: np.ndarray, voxel: float = 0.01, padding: float = 0.03):
    """SDF grid of a union of convex hulls: max of face planes per hull (exact inside, a lower
    bound outside), min over hulls. Returns ``(sdf, origin)``."""
    lo = hulls.reshape(-1, 3).min(0) - padding
    hi = hulls.reshape(-1, 3).max(0) + padding
    n = np.ceil((hi - lo) / voxel).astype(int) + 1
    axes = [lo[i] + voxel * np.arange(n[i]) for i in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    per_hull = []
    for h in hulls:
        eq = ConvexHull(h).equations  # n . x + b <= 0 inside
        per_hull.append((pts @ eq[:, :3].T + eq[:, 3]).max(1))
    return np.min(per_hull, axis=0).reshape(n).astype(np.float32), lo


def standin_instance(name: str, category: str, seed: int, half_extent, k: int = 2, v: int = 16):
    """An ``fcg.env.env.Instance`` with a pre-grasp 7 cm above the object, palm down."""
    from fcg.env.env import Instance

    hulls = random_hulls(seed, k, v, half_extent)
    centre = 0.5 * (hulls.reshape(-1, 3).min(0) + hulls.reshape(-1, 3).max(0))
    hulls = (hulls - centre).astype(np.float32)  # object frame origin = bbox centre
    sdf, origin = convex_union_sdf(hulls)
    top = float(hulls[..., 2].max())
    hand_pos = [0.0, 0.0, top + 0.07]
    palm_down = [0.0, 1.0, 0.0, 0.0]  # pi about x: hand z points down
    explicit = np.array(hand_pos + palm_down + [0.3] * 5, np.float32)
    constraint = np.array([0.125, 0.03, top + 0.07 - 0.009] + palm_down, np.float32)
    return Instance(name, category, hulls, sdf, origin, 0.01, explicit, constraint)
