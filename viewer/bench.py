"""``python -m fcg.viewer.bench [MJCF] [--steps N]``: recorder, reader and replay timings.

Steps the model with random controls (real MuJoCo poses), records every step with the full
per-step payload an eval writes (11 actions, an observation, 10 reward terms, target grasp, 10 SDF
points, 6 hold points, stage), reads the file back and times the replay server's frame update.
Default model: the project's robot (``fcg.robot.model``, UR5e + hand).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

TERMS = ("r_hp", "r_hr", "r_hj", "r_ip", "r_reach", "r_hold", "r_orient", "r_MP", "r_lift", "r_T")


def main(argv: list[str] | None = None) -> None:
    import mujoco

    from fcg.config import RobotConfig
    from fcg.record import EpisodeWriter, read_recording
    from fcg.robot.model import robot_spec
    from fcg.viewer.replay import ReplayApp

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mjcf", nargs="?", help="MJCF file (default: the UR5e + hand robot)")
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args(argv)
    model = mujoco.MjModel.from_xml_path(args.mjcf) if args.mjcf else robot_spec(RobotConfig()).compile()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    meta = {"run_id": "bench", "checkpoint": "-", "dataset_hash": "-", "object_instance": "-", "seed": 0}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        t0 = time.perf_counter()
        with EpisodeWriter(path, model, meta) as writer:
            for k in range(args.steps):
                data.ctrl[:] = rng.uniform(model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1])
                mujoco.mj_step(model, data, nstep=4)
                writer.add_mj_step(
                    data, action=rng.uniform(-1, 1, 11), observation=rng.normal(size=60),
                    rewards={t: float(rng.normal()) for t in TERMS}, success=k == args.steps - 1,
                    target={"kind": "constraint", "index_tip": [0.1, 0.0, 0.1], "hand_quat": [1, 0, 0, 0]},
                    sdf_points=rng.normal(size=(10, 3)) * 0.1, sdf_distances=rng.normal(size=10) * 0.01,
                    hold_points=rng.normal(size=(6, 3)) * 0.1, stage=k * 4 // args.steps,
                )  # fmt: skip
        write_s = time.perf_counter() - t0
        size = path.stat().st_size
        t0 = time.perf_counter()
        recording = read_recording(path)
        read_s = time.perf_counter() - t0
        app = ReplayApp([path], port=0)
        try:
            t0 = time.perf_counter()
            for k in range(args.steps):
                app.show_frame(k)
            frame_s = (time.perf_counter() - t0) / args.steps
        finally:
            app.stop()
    n = recording.episodes[0].n_steps
    print(f"model: {model.nbody} bodies, {model.ngeom} geoms; {n} steps")
    print(
        f"write: {1e3 * write_s / n:.2f} ms/step; file {size / 1024:.0f} KiB ({size / n / 1024:.2f} KiB/step)"
    )
    print(f"read:  {1e3 * read_s:.0f} ms for the file ({1e3 * read_s / n:.2f} ms/step)")
    print(f"replay frame update (server side): {1e3 * frame_s:.2f} ms")


if __name__ == "__main__":
    main()
