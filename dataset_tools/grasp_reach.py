"""Reachability check of a baked dataset's target grasps with the real robot scene (MuJoCo).

For every instance and target: the object stands upright on the table (its lowest collision
vertex on the table plane, object frame z up, yawed as the env's nominal start), the arm is
solved by the env's IK (``fcg.env.starts.nominal_starts``) to the target hand pose (offset 0;
explicit: target joints; constraint: the open hand, whose index tip the constraint places) and
to the curriculum's first-stage start (the open hand ``APPROACH_DISTANCE`` before it along the
palm normal), and ``mj_forward`` lists the contacts. Reported per case: the deepest hand-table,
hand-hulls and arm-table contact (mm, 0 when none), the hand against the visual mesh
(:func:`~fcg.dataset_tools.grasps.hand_mesh_clearance`: the measure the automatic grasps' limits
use; the hulls fill a mug's cavity and may close its handle), the hand's lowest point above the
table (MuJoCo geoms, and ``fcg.robot.hand`` as ``fcg dataset validate`` computes it) and the IK
residual.

``python -m fcg.dataset_tools.grasp_reach <dataset folder> [--table-limit 0.002]`` prints the
cases and a per-category summary, and exits 1 if any hand is deeper than the limit in the table,
or an explicit target's palm is inside the mesh or a digit more than ``PENETRATION_LIMIT``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from fcg.dataset_tools.bake import read_visual
from fcg.dataset_tools.collision import load_collision
from fcg.dataset_tools.grasps import (
    APPROACH_DISTANCE,
    PENETRATION_LIMIT,
    hand_mesh_clearance,
    hand_pose_of_constraint,
    hand_table_clearance,
    load_grasps,
    start_approach,
)
from fcg.dataset_tools.manifest import instance_dirs, read_meta
from fcg.robot import hand

_CASES = ("explicit", "explicit_approach", "constraint", "constraint_approach")


def _subtree_geoms(m: mujoco.MjModel, root_body: int) -> set[int]:
    bodies = {root_body}
    for b in range(root_body + 1, m.nbody):
        if int(m.body_parentid[b]) in bodies:
            bodies.add(b)
    return {g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in bodies}


def check_instance(folder: Path, robot_cfg) -> dict[str, dict]:
    """{case: {hand_table, hand_object, arm_table (deepest contact, m; 0 when none), mesh_palm,
    mesh_digits (against the visual mesh, m), hand_low (lowest hand geom point above the table, m),
    hand_low_analytic (the same from ``fcg.robot.hand``), ik_pos (m)}} for one baked instance.
    Cases: ``explicit`` (target joints), ``constraint`` (open hand, index tip on the target) and
    ``<kind>_approach``: the curriculum's first-stage start, ``APPROACH_DISTANCE`` before that
    target (``grasps.start_approach`` with the explicit grasp's joints: the open or pre-shaped hand
    back along the palm normal, or a hook grasp's hand out along its fingers)."""
    from fcg.env.starts import arm_chain, nominal_starts
    from fcg.robot.model import NEUTRAL_ARM_Q
    from fcg.robot.scene import build_scene

    hulls = load_collision(folder / "collision.npz")
    mesh = read_visual(folder / "visual.obj")
    grasps = load_grasps(folder / "grasps.json")
    m = build_scene(hulls, robot_cfg).compile()
    chain = arm_chain(m)
    obj_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
    obj_geoms = {g for g in range(m.ngeom) if int(m.geom_bodyid[g]) == obj_body}
    hand_geoms = _subtree_geoms(m, chain.hand_body) & {g for g in range(m.ngeom) if m.geom_contype[g]}
    robot_geoms = _subtree_geoms(m, 1) - obj_geoms
    table_geoms = {g for g in range(m.ngeom) if int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_PLANE)}
    arm_geoms = robot_geoms - hand_geoms - table_geoms
    free = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
    verts = hulls.reshape(-1, 3)
    table_z = float(verts[:, 2].min())
    hand_joint_qpos = [
        m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)] for name in hand.JOINT_NAMES
    ]
    open_joints = np.asarray(chain.open_fingers, float)
    targets = {}
    if grasps.explicit is not None:
        e = grasps.explicit
        targets["explicit"] = (np.array(e.hand_pos), np.array(e.hand_quat), np.array(e.joints))
    if grasps.constraint is not None:
        targets["constraint"] = (*hand_pose_of_constraint(grasps.constraint, open_joints), open_joints)
    shape = None if grasps.explicit is None else np.array(grasps.explicit.joints)
    out = {}
    for kind, (pos, quat, target_joints) in targets.items():
        frame = Rotation.from_quat(quat, scalar_first=True).as_matrix()
        way = start_approach(
            hulls, pos, quat, 0.0 if shape is None else float(shape[0]), APPROACH_DISTANCE, shape
        )
        for case, offset, joints in (
            (kind, 0.0, target_joints),
            (f"{kind}_approach", APPROACH_DISTANCE, way.joints),
        ):
            start = nominal_starts(
                m, chain, np.asarray(NEUTRAL_ARM_Q), np.asarray(robot_cfg.base_pos), robot_cfg.table_height,
                0.0, [verts], [(pos, quat)], offset, [way.back],
            )  # fmt: skip
            d = mujoco.MjData(m)
            d.qpos[:] = m.qpos0
            d.qpos[chain.arm_qpos] = start.arm_q[0]
            d.qpos[hand_joint_qpos] = hand.expand_joints(joints)
            adr = m.jnt_qposadr[free]
            d.qpos[adr : adr + 3] = start.obj_pos[0]
            d.qpos[adr + 3 : adr + 7] = start.obj_quat[0]
            mujoco.mj_forward(m, d)
            worst = {"hand_table": 0.0, "hand_object": 0.0, "arm_table": 0.0}
            for c in d.contact[: d.ncon]:
                pair = {int(c.geom1), int(c.geom2)}
                for name, a, b in (
                    ("hand_table", hand_geoms, table_geoms),
                    ("hand_object", hand_geoms, obj_geoms),
                    ("arm_table", arm_geoms, table_geoms),
                ):
                    if pair & a and pair & b:
                        worst[name] = min(worst[name], float(c.dist))
            hand_pos = pos + offset * way.back
            mesh_clear = hand_mesh_clearance(mesh, frame, hand_pos, joints)
            out[case] = {
                **worst,
                **{f"mesh_{k}": v for k, v in mesh_clear.items()},
                "hand_low": _lowest_hand_point(m, d, hand_geoms) - robot_cfg.table_height,
                "hand_low_analytic": float(hand_table_clearance(frame, hand_pos, joints, table_z)),
                "ik_pos": float(start.residual_pos[0]),
            }
    return out


def _lowest_hand_point(m: mujoco.MjModel, d: mujoco.MjData, geoms: set[int]) -> float:
    """Lowest world z of the hand's collision geoms (boxes: corners; capsules: ends - radius)."""
    low = np.inf
    for g in geoms:
        centre, rot, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        if int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX):
            corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * size
            low = min(low, float(np.min((corners @ rot.T + centre)[:, 2])))
        elif int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
            half = rot[:, 2] * size[1]
            low = min(low, float(min(centre[2] + half[2], centre[2] - half[2]) - size[0]))
    return low


def _main(argv: Sequence[str] | None = None) -> int:
    import argparse

    from fcg.config import load_config

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path)
    parser.add_argument("--table-limit", type=float, default=0.002)
    args = parser.parse_args(argv)
    robot_cfg = load_config().robot
    rows = []
    for folder in instance_dirs(args.root):
        category = read_meta(folder)["category"]
        for kind, r in check_instance(folder, robot_cfg).items():
            rows.append((category, folder.name, kind, r))
            print(
                f"{folder.name:22s} {kind:19s} hand-table {r['hand_table'] * 1000:6.1f} mm  "
                f"hand-hulls {r['hand_object'] * 1000:6.1f} mm  arm-table {r['arm_table'] * 1000:6.1f} mm  "
                f"lowest hand point {r['hand_low'] * 1000:6.1f} mm (validate: {r['hand_low_analytic'] * 1000:6.1f})  "
                f"mesh: palm {r['mesh_palm'] * 1000:6.1f} digits {r['mesh_digits'] * 1000:6.1f} mm  IK {r['ik_pos'] * 1000:.2f} mm"
            )
    failed = 0
    for category in sorted({r[0] for r in rows}):
        for kind in _CASES:
            sel = [r[3] for r in rows if r[0] == category and r[2] == kind]
            if not sel:
                continue
            table = np.array([s["hand_table"] for s in sel]) * 1000
            low = np.array([s["hand_low"] for s in sel]) * 1000
            obj = np.array([s["hand_object"] for s in sel]) * 1000
            palm = np.array([s["mesh_palm"] for s in sel]) * 1000
            digits = np.array([s["mesh_digits"] for s in sel]) * 1000
            bad = table < -args.table_limit * 1000
            if kind == "explicit":  # the generator's limits; a constraint's open hand may overlap the object
                bad |= (palm < 0.0) | (digits < -PENETRATION_LIMIT * 1000)
            bad = int(bad.sum())
            failed += bad
            print(
                f"== {category} {kind}: {len(sel)} instances, lowest hand point {low.min():.1f}..{low.max():.1f} mm "
                f"above the table, worst hand-table {table.min():.1f} mm, worst hand-hulls {obj.min():.1f} mm, "
                f"mesh palm {palm.min():.1f}..{palm.max():.1f} mm, worst mesh digit {digits.min():.1f} mm, "
                f"worst arm-table {min(s['arm_table'] for s in sel) * 1000:.1f} mm, "
                f"max IK residual {max(s['ik_pos'] for s in sel) * 1000:.2f} mm, {bad} over the limits"
            )
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(_main())
