"""Usage: python slab_select.py DATASET OUT.json. What the bake's grasp selection (checked_grasps: close-and-lift hold + reach tests over up to 24
candidates) gives with the palm slab, against the box, on the default dataset's instances."""

import json
import sys
import time
from pathlib import Path

from fcg.config import load_config
from fcg.dataset_tools.collision import load_collision
from fcg.dataset_tools.generators import generate
from fcg.dataset_tools.grasps import checked_grasps
from fcg.dataset_tools.manifest import read_meta

root = Path(sys.argv[1])
out = {}
for palm in ("capsules", "box"):
    cfg = load_config("paper-explicit", [f"robot.palm_collision={palm}"])
    rows = {}
    t0 = time.perf_counter()
    for f in sorted(p.parent for p in root.rglob("grasps.json")):
        meta = read_meta(f)
        obj = generate(meta["category"], meta["generator"]["index"], seed=meta["generator"]["seed"])
        _, grip = checked_grasps(obj, load_collision(f / "collision.npz"), cfg)
        rows[f.name] = {"ok": grip["ok"], "tried": grip["tried"], "held": grip["held"]}
    out[palm] = rows
    print(
        palm,
        "ok",
        sum(r["ok"] for r in rows.values()),
        "of",
        len(rows),
        "failing",
        [k for k, r in rows.items() if not r["ok"]],
        f"{time.perf_counter() - t0:.0f} s",
        flush=True,
    )
json.dump(out, open(sys.argv[2], "w"), indent=1)
