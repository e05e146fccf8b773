"""Resting stability of an object's collision form on the table (MuJoCo, the env's robot scene).

The env's curriculum starts objects upright or on their left or right side (roll -90 / +90 deg
about the object x axis); an object that falls over from such a start is a different task than
the one posed. :func:`rest_tilt` puts the hulls in ``fcg.robot.scene.build_scene`` (the env's
physics options, table and contact parameters; uniform density over the hulls, as the env) with
the lowest hull vertex ``DROP_CLEARANCE`` above the table, steps ``seconds`` of free motion and
reports how far the object's up direction turned (tilt; a spin about the vertical is not tilt)
and how far its origin moved.

``python -m fcg.dataset_tools.stability <dataset folder> [--limit 5]`` prints a row per instance
(upright, left, right) and exits 1 if an upright tilt is over the limit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from fcg.config import RobotConfig
from fcg.robot.scene import build_scene

DROP_CLEARANCE = 0.002  # m between the lowest hull vertex and the table at the start
TILT_LIMIT_DEG = 5.0  # upright, after 2 s: the bound the tests and the CLI hold objects to
POSES_DEG = {"upright": 0.0, "left": -90.0, "right": 90.0}  # roll about object x (env's initial poses)


def tilt_deg(start: Rotation, end: Rotation) -> float:
    """Angle between the world-up direction seen in the object frame at ``start`` and at ``end``."""
    up_start = start.inv().apply([0.0, 0.0, 1.0])
    up_end = end.inv().apply([0.0, 0.0, 1.0])
    return math.degrees(math.acos(float(np.clip(up_start @ up_end, -1.0, 1.0))))


def rest_tilt(
    hulls: np.ndarray, robot_cfg: RobotConfig, roll_deg: float = 0.0, seconds: float = 2.0
) -> dict[str, float]:
    """Tilt (deg) and displacement (m) after ``seconds`` resting free on the table, from the pose
    rolled ``roll_deg`` about the object x axis (0: upright), at the env's table point (0.6, 0)."""
    model = build_scene(hulls, robot_cfg).compile()
    data = mujoco.MjData(model)
    joint = model.joint("object_free")
    adr = model.jnt_qposadr[joint.id]
    start = Rotation.from_euler("x", roll_deg, degrees=True)
    lowest = start.apply(np.asarray(hulls, float).reshape(-1, 3))[:, 2].min()
    data.qpos[adr : adr + 3] = [0.6, 0.0, robot_cfg.table_height - lowest + DROP_CLEARANCE]
    data.qpos[adr + 3 : adr + 7] = np.roll(start.as_quat(), 1)  # MuJoCo: w first
    origin = data.qpos[adr : adr + 3].copy()
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    end = Rotation.from_quat(np.roll(data.qpos[adr + 3 : adr + 7], -1))
    return {
        "tilt_deg": tilt_deg(start, end),
        "moved_m": float(np.linalg.norm(data.qpos[adr : adr + 3] - origin)),
    }


def _main(argv: Sequence[str] | None = None) -> int:
    import argparse

    from fcg.config import load_config
    from fcg.dataset_tools.collision import load_collision
    from fcg.dataset_tools.manifest import instance_dirs, read_meta

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", type=Path)
    parser.add_argument("--limit", type=float, default=TILT_LIMIT_DEG, help="upright tilt bound, deg")
    args = parser.parse_args(argv)
    robot_cfg = load_config().robot
    failed = []
    print("| instance | upright tilt deg (moved mm) | left | right |\n|---|---|---|---|")
    for folder in instance_dirs(args.root):
        hulls = load_collision(folder / "collision.npz")
        cells = []
        for pose, roll in POSES_DEG.items():
            result = rest_tilt(hulls, robot_cfg, roll)
            cells.append(f"{result['tilt_deg']:.1f} ({result['moved_m'] * 1000:.0f})")
            if pose == "upright" and result["tilt_deg"] > args.limit:
                failed.append(folder.name)
        print(f"| {read_meta(folder)['id']} | " + " | ".join(cells) + " |", flush=True)
    print(f"{len(failed)} over {args.limit} deg upright: {', '.join(failed) or 'none'}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(_main())
