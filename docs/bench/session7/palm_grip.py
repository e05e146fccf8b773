"""Usage: python palm_grip.py DATASET. The bake's close-and-lift hold test (CPU MuJoCo) of each instance's explicit grasp, palm box vs
capsule slab, side by side."""

import sys
from pathlib import Path

import numpy as np

from fcg.config import load_config
from fcg.dataset_tools import grip
from fcg.dataset_tools.collision import load_collision
from fcg.dataset_tools.grasps import load_grasps
from fcg.dataset_tools.manifest import read_meta

folders = sorted(p.parent for p in Path(sys.argv[1]).rglob("grasps.json"))
res = {}
for palm in ("box", "capsules"):
    cfg = load_config("paper-explicit", [f"robot.palm_collision={palm}"])
    rows = []
    for f in folders:
        g = load_grasps(f / "grasps.json").explicit
        cat = read_meta(f)["category"]
        mass = grip.heavy_mass(cat, cfg)
        h = grip.hold_test(
            grip.GripScene(load_collision(f / "collision.npz"), mass, cfg),
            g.hand_pos,
            g.hand_quat,
            g.joints,
            mass,
        )
        rows.append((f.name, h.holds, h.index_error, h.lifted, h.settle_push))
    res[palm] = rows
    print(
        palm,
        "holds",
        sum(r[1] for r in rows),
        "of",
        len(rows),
        "median index shift mm",
        round(1e3 * float(np.nanmedian([r[2] for r in rows])), 1),
        flush=True,
    )
diff = [
    (a[0], a[1], b[1], round(1e3 * a[2], 1), round(1e3 * b[2], 1))
    for a, b in zip(res["box"], res["capsules"], strict=False)
    if a[1] != b[1]
]
print("differ:", diff)
print(
    "index shift |box - capsules| mm: median",
    round(
        1e3
        * float(np.nanmedian([abs(a[2] - b[2]) for a, b in zip(res["box"], res["capsules"], strict=False)])),
        2,
    ),
    "max",
    round(
        1e3 * float(np.nanmax([abs(a[2] - b[2]) for a, b in zip(res["box"], res["capsules"], strict=False)])),
        1,
    ),
)
