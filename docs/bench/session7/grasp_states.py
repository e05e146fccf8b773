"""Usage: python grasp_states.py DATASET OUT.json (also writes OUT-states.npz: each instance's
most-contact state). How many touching hand-capsule/hull pairs would MJX's max_geom_pairs cap cull during the
close-and-lift of each instance's explicit grasp (CPU MuJoCo, uncapped)."""

# ruff: noqa: B023  (the recording step wraps scene.step inside its own loop iteration only)

import json
import sys
from pathlib import Path

import mujoco
import numpy as np

from fcg.config import load_config
from fcg.dataset_tools import grip
from fcg.dataset_tools.collision import load_collision
from fcg.dataset_tools.grasps import load_grasps
from fcg.dataset_tools.manifest import read_meta

cfg = load_config("paper-explicit", [])
root = Path(sys.argv[1])
KS = range(1, 11)
tot = {
    "pairs": 0,
    "dropped": {k: 0 for k in KS},
    "max_touch_per_hull": 0,
    "max_active_contacts": 0,
    "states": 0,
}
per = {}
best = {}
folders = sorted(p.parent for p in root.rglob("grasps.json"))
for folder in folders:
    g = load_grasps(folder / "grasps.json").explicit
    cat = read_meta(folder)["category"]
    mass = grip.heavy_mass(cat, cfg)
    scene = grip.GripScene(load_collision(folder / "collision.npz"), mass, cfg)
    m = scene.m
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, i) or "" for i in range(m.ngeom)]
    hulls = [i for i, n in enumerate(names) if n.startswith("object_hull")]
    caps = [
        i
        for i in range(m.ngeom)
        if m.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE
        and any(
            (m.geom_contype[i] & m.geom_conaffinity[h]) or (m.geom_contype[h] & m.geom_conaffinity[i])
            for h in hulls
        )
    ]
    assert len(caps) == 10, len(caps)
    stats = {"pairs": 0, "dropped": {k: 0 for k in KS}, "max_touch": 0, "max_active": -1}
    orig = scene.step

    def step(*a, **kw):
        orig(*a, **kw)
        d = scene.d
        touch = {h: set() for h in hulls}
        active = 0
        for c in d.contact[: d.ncon]:
            if c.dist < 0:
                active += 1
            a_, b_ = int(c.geom1), int(c.geom2)
            for h, o in ((a_, b_), (b_, a_)):
                if h in touch and o in caps and c.dist < 0:
                    touch[h].add(o)
        tot["max_active_contacts"] = max(tot["max_active_contacts"], active)
        if active > stats["max_active"]:
            stats["max_active"] = active
            best[folder.name] = (d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), mass)
        tot["states"] += 1
        for h, s in touch.items():
            if not s:
                continue
            metric = {
                c_: np.linalg.norm(d.geom_xpos[c_] - d.geom_xpos[h]) - m.geom_rbound[c_] - m.geom_rbound[h]
                for c_ in caps
            }
            order = sorted(caps, key=lambda c_: metric[c_])
            stats["pairs"] += len(s)
            stats["max_touch"] = max(stats["max_touch"], len(s))
            for k in KS:
                stats["dropped"][k] += len(s - set(order[:k]))

    scene.step = step
    res = grip.hold_test(scene, g.hand_pos, g.hand_quat, g.joints, mass)
    per[folder.name] = {**stats, "holds": res.holds}
    tot["pairs"] += stats["pairs"]
    tot["max_touch_per_hull"] = max(tot["max_touch_per_hull"], stats["max_touch"])
    for k in KS:
        tot["dropped"][k] += stats["dropped"][k]
    print(
        folder.name,
        stats["pairs"],
        stats["max_touch"],
        {k: stats["dropped"][k] for k in (3, 4, 6, 8)},
        res.holds,
        flush=True,
    )
print(json.dumps(tot))
np.savez(
    sys.argv[2].replace(".json", "-states.npz"),
    names=np.array(list(best)),
    qpos=np.array([v[0] for v in best.values()]),
    qvel=np.array([v[1] for v in best.values()]),
    ctrl=np.array([v[2] for v in best.values()]),
    mass=np.array([v[3] for v in best.values()]),
)
json.dump({"total": tot, "per_instance": per}, open(sys.argv[2], "w"), indent=1)
