"""Why does a generated instance's grasp not hold? Its explicit candidates through the bake's
close-and-lift test (CPU MuJoCo, ``fcg.dataset_tools.grip.hold_test``, the category's heavy mass
unless ``--mass``), one row per candidate: what the digits touch once closed, how far the object
rose, the index fingertip's error against its target, and how the object turned against the
hand (angle and axis in the object's frame), so that a failure is seen as a push, a slip or a
pivot. ``--depths MM,MM,...`` replaces the category's ``grasps.INDEX_DEPTHS`` (how far the index
goes on past its target: a mug's index through its opening; session 11, docs/results.md).

    python docs/analysis/grasp_probe.py .data/paper/mug/mug_001 [--depths 0,18] [--candidates 12]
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
    placed = scene.object_pose()[1]
    result = grip.hold_test(scene, grasp.hand_pos, grasp.hand_quat, grasp.joints, mass)
    wxyz = lambda q: Rotation.from_quat(np.asarray(q)[[1, 2, 3, 0]])  # noqa: E731
    turn = wxyz(scene.object_pose()[1]) * wxyz(placed).inv()
    axis = wxyz(placed).inv().apply(turn.as_rotvec())
    angle = float(np.linalg.norm(axis))
    return {
        "holds": result.holds, "lifted": result.lifted, "index_error": result.index_error,
        "turn": angle, "axis": axis / max(angle, 1e-9), "touching": touching(scene),
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("instance", type=Path, help="a baked generated instance's folder")
    parser.add_argument(
        "--depths", default=None, help="index depths, mm, comma-separated (default: the bake's)"
    )
    parser.add_argument("--candidates", type=int, default=grip.MAX_GRIP_TRIALS)
    parser.add_argument("--mass", type=float, default=None, help="kg (default: the category's heavy end)")
    args = parser.parse_args()

    meta = json.loads((args.instance / "meta.json").read_text())
    source = meta["generator"]
    obj = generate(meta["category"], source["index"], source["seed"])
    hulls = load_collision(args.instance / "collision.npz")
    if args.depths is not None:
        grasps.INDEX_DEPTHS[meta["category"]] = tuple(float(v) / 1000.0 for v in args.depths.split(","))
    depths = grasps.INDEX_DEPTHS.get(meta["category"], (0.0,))
    config = grip.grip_config()
    mass = grip.heavy_mass(meta["category"], config) if args.mass is None else args.mass
    scene = grip.GripScene(hulls, mass, config)
    candidates = grasps.explicit_candidates(obj, hulls)
    print(f"{meta['id']}: {len(candidates)} candidates, mass {mass:g} kg, index depths "
          f"{','.join(f'{d * 1000:g}' for d in depths)} mm; the bake's verdict: ok={meta['grip']['ok']}")  # fmt: skip
    print(
        " #  roll pitch depth  opp  holds  lifted  index err   turn  axis (object frame)  touching after the lift"
    )
    rows = []
    for k, (grasp, report) in enumerate(candidates[: args.candidates]):
        row = probe(scene, grasp, mass)
        rows.append(row)
        print(f"{k:2d} {report['roll_deg']:5.0f} {report['pitch_deg']:5.0f} {report.get('index_depth', 0) * 1000:5.0f}"
              f" {grasp.joints[0]:4.2f}  {row['holds']!s:5}"
              f" {row['lifted'] * 100:5.1f} cm {row['index_error'] * 1000:6.0f} mm {row['turn']:5.2f} rad"
              f"  {np.array2string(row['axis'], precision=2):20s} {','.join(row['touching']) or '-'}")  # fmt: skip
    risen = [r for r in rows if r["lifted"] >= config.eval.lift_fraction * config.eval.lift_height]
    print(f"held {sum(r['holds'] for r in rows)} of {len(rows)}; risen {len(risen)}"
          + (f", their median turn {np.median([r['turn'] for r in risen]):.2f} rad" if risen else ""))  # fmt: skip


if __name__ == "__main__":
    main()
