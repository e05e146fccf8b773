"""Can a pre-grasp chosen by the policy meet the constraint target in the air, where the grasp's
own pose does not? The constraint representation succeeds when, with the object 15 cm up, the
index fingertip is within 1 cm of its target and the hand within 0.15 rad of the target
orientation (object frame). Closing the hand at the explicit grasp and lifting turns the object
in the hand by 0.25-0.6 rad (the bake's grip check), so a scripted approach to the grasp itself
fails. But the policy picks its own pre-grasp: this script asks whether some pre-grasp near the
grasp lands the lifted object on the target.

For each instance (CPU MuJoCo, ``fcg.dataset_tools.grip``'s scene, the category's mean mass): the
reference approach from the stage-1 start to a pre-grasp pose P, eval's close (every flexion joint
to its limit) and lift, then the lifted hand pose H and index fingertip in the object frame against
the targets. P starts at the grasp and is corrected by fixed-point iteration, P <- (T H^-1) P for
the orientation and P + (T - H) for the position, each
times ``--gain``,, so that a pose offset the lift adds is taken
off beforehand. Prints one row per iteration.

    python docs/analysis/constraint_offsets.py .data/paper [--instances spray_bottle_000 drill_000] [--iterations 4]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from fcg.config import Config
from fcg.dataset_tools import grip
from fcg.dataset_tools.collision import load_collision
from fcg.dataset_tools.grasps import load_grasps
from fcg.env.math import quat_conj, quat_mul, quat_rotate
from fcg.robot import hand


def lifted_pose(scene: grip.GripScene, pos, quat, joints, mass: float, index_extra: float | None):
    """Reach ``(pos, quat)`` (object frame) from the stage-1 start, close and lift: (reached,
    clearance m, hand position and quaternion in the object frame, index tip in the object frame).
    ``index_extra``: the index closes only this far past the grasp's joint (None: to its limit,
    as eval's close does), so that its tip stays on the target while the other fingers squeeze."""
    reach = grip.reach_test(scene, pos, quat, joints)
    if not reach.reached:
        return False, float("nan"), None, None, None
    index = hand.ACTUATED.index("index")
    limit = scene.hand_range[index, 1]
    if index_extra is not None:
        scene.hand_range[index, 1] = min(limit, joints[index] + index_extra)
    grip.close_and_lift(scene, scene.d.ctrl[scene.hand_act].copy(), mass, np.zeros(3))
    scene.hand_range[index, 1] = limit
    h_pos, h_quat = scene.hand_pose()
    o_pos, o_quat = scene.object_pose()
    local_pos = np.asarray(quat_rotate(quat_conj(o_quat), h_pos - o_pos))
    local_quat = np.asarray(quat_mul(quat_conj(o_quat), h_quat))
    return True, scene.clearance(), local_pos, local_quat, scene.index_tip_local()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--instances", nargs="*", default=None, help="default: every instance")
    parser.add_argument("--iterations", type=int, default=4)
    parser.add_argument(
        "--gain", type=float, default=0.5, help="share of the correction applied per iteration"
    )
    parser.add_argument(
        "--index-extra",
        type=float,
        default=None,
        help="close the index only this far past the grasp's joint, rad (default: to its limit)",
    )
    parser.add_argument(
        "--lift", type=float, default=0.2, help="hand lift, m (r_T needs the object 15 cm up)"
    )
    args = parser.parse_args()
    config = Config()
    config.eval.lift_height = args.lift
    config.eval.lift_steps = int(round(config.eval.lift_steps * args.lift / 0.15))
    r = config.reward
    folders = sorted(p.parent for p in args.dataset.glob("*/*/grasps.json"))
    if args.instances:
        folders = [f for f in folders if f.name in args.instances]
    summary = []
    for folder in folders:
        meta = json.loads((folder / "meta.json").read_text())
        category = meta["category"]
        g = load_grasps(folder / "grasps.json")
        e, c = g.explicit, g.constraint
        mass = float(config.env.mass.mean[category])
        scene = grip.GripScene(load_collision(folder / "collision.npz"), mass, config)
        t_pos, t_quat = np.asarray(e.hand_pos, float), np.asarray(e.hand_quat, float)
        index_target = np.asarray(c.index_tip, float)
        p_pos, p_quat = t_pos.copy(), t_quat.copy()
        best, first = None, None
        for it in range(args.iterations):
            ok, lifted, h_pos, h_quat, tip = lifted_pose(
                scene, p_pos, p_quat, np.asarray(e.joints, float), mass, args.index_extra
            )
            if not ok:
                print(f"{folder.name:18s} it {it}: pre-grasp not reached")
                break
            dhr = grip._quat_distance(h_quat, c.hand_quat)
            dip = float(np.linalg.norm(tip - index_target))
            met = lifted > r.lift_offset and dip < r.threshold_position and dhr < r.threshold_rotation
            offset = grip._quat_distance(p_quat, t_quat)
            first = h_quat if first is None else first
            moved = grip._quat_distance(h_quat, first)
            print(f"{folder.name:18s} it {it}: pre-grasp {offset:.2f} rad / {100 * np.linalg.norm(p_pos - t_pos):.1f} cm "
                  f"off the grasp -> lifted {100 * lifted:.1f} cm, D_hr {dhr:.3f} rad, D_ip {100 * dip:.2f} cm, "
                  f"{moved:.3f} rad from the first lifted pose"
                  f"{'  r_T met' if met else ''}")  # fmt: skip
            if best is None or (met, -dhr) > (best[0], -best[1]):
                best = (met, dhr, dip, it)
            # fixed point: take the lift's pose change off the pre-grasp
            correction = Rotation.from_quat(np.roll(quat_mul(t_quat, quat_conj(h_quat)), -1)).as_rotvec()
            step = Rotation.from_rotvec(args.gain * correction).as_quat()
            p_quat = np.asarray(quat_mul(np.roll(step, 1), p_quat), float)
            p_quat /= np.linalg.norm(p_quat)
            p_pos = p_pos + args.gain * (t_pos - h_pos)
        summary.append((folder.name, best))
    met = sum(1 for _, b in summary if b and b[0])
    print(f"\nr_T met from some pre-grasp: {met} of {len(summary)}")
    for name, b in summary:
        print(
            f"  {name}: "
            + (
                "not reached"
                if b is None
                else f"best D_hr {b[1]:.3f} rad, D_ip {100 * b[2]:.2f} cm (it {b[3]})"
            )
        )


if __name__ == "__main__":
    main()
