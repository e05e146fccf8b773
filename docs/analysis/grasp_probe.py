"""Why does a generated instance's grasp not hold? Its explicit candidates through the bake's
close-and-lift test (CPU MuJoCo, ``fcg.dataset_tools.grip.hold_test``, the category's heavy mass
unless ``--mass``), one row per candidate: what the hand touches after the lift, how far the
object rose, the index fingertip's error against its target, and how the object turned against
the hand (angle and axis in the object's frame), so that a failure shows as a push, a slip or a
pivot. ``--reach`` adds the reach test from the stage-1 start (``grip.reach_test``: how far the
approach pushed the object, the joint error left). ``--depth MM`` moves every index target that
far along the mug handle's axis (the fingertip through the opening instead of in its centre
plane: the experiment of docs/results.md, session 11).

    python docs/analysis/grasp_probe.py .data/paper/mug/mug_001 [--depth 18] [--reach] [--candidates 12]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fcg.dataset_tools import grasps, grip
from fcg.dataset_tools.collision import load_collision
from fcg.dataset_tools.generators import generate


def deeper_targets(depth: float):
    """``grasps._slides`` with every target moved ``depth`` metres along the handle's axis."""
    slides = grasps._slides

    def shifted(obj, surface):
        along, targets = slides(obj, surface)
        return along, targets + depth * grasps._unit(obj.parts["handle_axis"])

    return shifted


def touching(scene: grip.GripScene) -> list[str]:
    """Bodies of the hand in contact with the object."""
    m, d, names = scene.m, scene.d, set()
    for c in d.contact[: d.ncon]:
        bodies = {int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])}
        if scene.obj_body in bodies and len(bodies) == 2:
            other = (bodies - {scene.obj_body}).pop()
            if other != 0:  # the table (world) is not the hand
                names.add(m.body(other).name)
    return sorted(names)


def probe(scene: grip.GripScene, grasp, mass: float) -> dict:
    """hold_test of one candidate, with the object's turn against its placed pose."""
    scene.place(grasp.hand_pos, grasp.hand_quat, 0.0, grasp.joints)
    placed = Rotation.from_quat(scene.object_pose()[1], scalar_first=True)
    result = grip.hold_test(scene, grasp.hand_pos, grasp.hand_quat, grasp.joints, mass)
    after = Rotation.from_quat(scene.object_pose()[1], scalar_first=True)
    axis = placed.inv().apply((after * placed.inv()).as_rotvec())
    angle = float(np.linalg.norm(axis))
    return {
        "holds": result.holds, "lifted": result.lifted, "index_error": result.index_error,
        "turn": angle, "axis": axis / max(angle, 1e-9), "touching": touching(scene),
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("instance", type=Path, help="a baked generated instance's folder")
    parser.add_argument("--depth", type=float, default=0.0, help="mm along the handle's axis (mugs)")
    parser.add_argument("--reach", action="store_true", help="also the reach test from the stage-1 start")
    parser.add_argument("--candidates", type=int, default=grip.MAX_GRIP_TRIALS)
    parser.add_argument("--mass", type=float, default=None, help="kg (default: the category's heavy end)")
    args = parser.parse_args()

    meta = json.loads((args.instance / "meta.json").read_text())
    source = meta["generator"]
    obj = generate(meta["category"], source["index"], source["seed"])
    hulls = load_collision(args.instance / "collision.npz")
    if args.depth:
        grasps._slides = deeper_targets(args.depth / 1000.0)
    config = grip.grip_config()
    mass = grip.heavy_mass(meta["category"], config) if args.mass is None else args.mass
    scene = grip.GripScene(hulls, mass, config)
    candidates = grasps.explicit_candidates(obj, hulls)
    print(f"{meta['id']}: {len(candidates)} candidates, mass {mass:g} kg, index targets {args.depth:g} mm "
          f"along the handle's axis; the bake's verdict: ok={meta['grip']['ok']}")  # fmt: skip
    print(" #  roll pitch  opp  holds  lifted  index err   turn  axis (object frame)   touching after the lift"
          + ("  | reach: pushed, joint error" if args.reach else ""))  # fmt: skip
    rows = []
    for k, (grasp, report) in enumerate(candidates[: args.candidates]):
        row = probe(scene, grasp, mass)
        rows.append(row)
        line = (f"{k:2d} {report['roll_deg']:5.0f} {report['pitch_deg']:5.0f} {grasp.joints[0]:4.2f}  {row['holds']!s:5}"
                f" {row['lifted'] * 100:5.1f} cm {row['index_error'] * 1000:6.0f} mm {row['turn']:5.2f} rad"
                f"  {np.array2string(row['axis'], precision=2, suppress_small=True):20s} "
                f"{','.join(row['touching']) or '-'}")  # fmt: skip
        if args.reach:
            reach = grip.reach_test(scene, grasp.hand_pos, grasp.hand_quat, grasp.joints)
            line += f"  | {reach.reached!s:5} {reach.push * 1000:5.1f} mm {reach.dhj:5.3f} rad"
        print(line)
    risen = [r for r in rows if r["lifted"] >= config.eval.lift_fraction * config.eval.lift_height]
    print(f"held {sum(r['holds'] for r in rows)} of {len(rows)}; risen {len(risen)}"
          + (f", their median turn {np.median([r['turn'] for r in risen]):.2f} rad" if risen else ""))  # fmt: skip


if __name__ == "__main__":
    main()
