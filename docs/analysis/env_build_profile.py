"""Where the env build's time goes (``cProfile`` of ``make_env``, the functions of this project and
MJX's model upload), and the closed-form arm check evaluated sample by sample, eagerly (its form
before session 23), against ``fcg.env.starts.is_ur5e_arm`` (one jitted, vmapped call), alternating
``--rounds`` times in this process on the scene the build made.

    FCG_HOME=/tmp/fcghome python docs/analysis/env_build_profile.py [--dataset .data/paper] [--rounds 2]

Session 23 (docs/performance.md "Session 23") ran it on the 2-core CPU with paper-explicit and
4,096 envs.
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import time

import jax
import mujoco
import numpy as np

from fcg.config import load_config
from fcg.env import starts
from fcg.robot import kinematics
from fcg.robot.model import ARM_RANGE
from fcg.train.trainer import make_env


def eager_arm_check(m, chain, base_pos, samples: int = 16, tol: float = 1e-5) -> bool:
    """The arm check as it was: one eager DH-chain evaluation per sample (the reference of the A/B)."""
    d = mujoco.MjData(m)
    for q in np.random.default_rng(0).uniform(ARM_RANGE[:, 0], ARM_RANGE[:, 1], (samples, 6)):
        d.qpos[:] = m.qpos0
        d.qpos[chain.arm_qpos] = q
        mujoco.mj_kinematics(m, d)
        pos, rot = kinematics.hand_pose(np.asarray(q, np.float64), np.asarray(base_pos, np.float64))
        if (
            np.abs(np.asarray(pos) - d.site_xpos[chain.hand_site]).max() > tol
            or np.abs(np.asarray(rot) - d.site_xmat[chain.hand_site].reshape(3, 3)).max() > tol
        ):
            return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", default=os.path.join(os.getcwd(), ".data/paper"))
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    cfg = load_config(
        "paper-explicit",
        [f"dataset.root={os.path.abspath(args.dataset)}", "ppo.num_envs=4096", "env.max_geom_pairs=12",
         "env.max_contact_points=48", "reward.orient_reference=hand"],
    )  # fmt: skip
    seen = {}
    check = starts.is_ur5e_arm

    def spy(m, chain, base_pos, *rest, **kw):  # the scene the build checks, for the A/B below
        seen["args"] = (m, chain, base_pos)
        return check(m, chain, base_pos, *rest, **kw)

    starts.is_ur5e_arm = spy
    profile = cProfile.Profile()
    started = time.perf_counter()
    profile.enable()
    make_env(cfg, "train")
    profile.disable()
    starts.is_ur5e_arm = check
    print(f"make_env: {time.perf_counter() - started:.1f} s")
    pstats.Stats(profile).sort_stats("cumulative").print_stats("platform|mjx/_src/io|compiler", 30)
    for _ in range(args.rounds):
        for name, fn in (("eager, per sample", eager_arm_check), ("is_ur5e_arm, one jit", check)):
            jax.clear_caches()
            t = time.perf_counter()
            answer = fn(*seen["args"])
            print(f"{name}: {answer}, {time.perf_counter() - t:.2f} s")


if __name__ == "__main__":
    main()
