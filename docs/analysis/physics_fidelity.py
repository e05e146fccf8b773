"""Does cheaper physics keep the grasps? The eval-mode env (the protocol's close-and-lift test),
one slot per train and test instance, driven by the scripted reference controller from the
stage-1 starts, for each physics setting given: pre-grasps reached, attempts held (the protocol's
success), NaN resets, and the step time on this machine, so that a cut of substeps or solver
iterations (docs/performance.md) is judged on what it does to the task, not only on its speed.

    python docs/analysis/physics_fidelity.py [--dataset .data/paper] [--steps 400] \
        [--variant NAME=key=value,key=value ...]

Without ``--variant`` it compares the default (4 substeps, 5 Newton iterations, 8 line-search
iterations) with 2 and 3 substeps and with 3 / 4 solver / line-search iterations.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

from fcg.config import load_config
from fcg.evaluate.evaluate import eval_env
from fcg.evaluate.scripted import scripted_attempts

DEFAULT_VARIANTS = {
    "default": [],
    "substeps-3": ["env.substeps=3"],
    "substeps-2": ["env.substeps=2"],
    "solver-3-4": ["env.solver_iterations=3", "env.ls_iterations=4"],
}  # session 10 also ran the GPU runs' caps and a tight pre-grasp: docs/performance.md


def grip_ok(env) -> list[bool]:
    """Per instance: did its grasp pass the bake's CPU-MuJoCo grip check (meta.json ``grip.ok``)?"""
    root = Path(env.cfg.dataset.root)
    return [
        json.loads((root / i.category / i.name / "meta.json").read_text())["grip"]["ok"]
        for i in env.instances
    ]


def scripted_protocol(overrides: list[str], dataset: str, steps: int, seeds: int = 1,
                      preset: str = "paper-explicit") -> dict:  # fmt: skip
    cfg = load_config(preset, [f"dataset.root={dataset}", *overrides])
    cfg.env.noise.enabled = False  # the controller reads the true state
    cfg.eval.num_envs = 1
    env = eval_env(cfg, "all")  # one slot per instance
    # explicit: stage 1 (the object upright in front of the hand); constraint: the first stage
    # whose success needs the lift (the paper's r_T; the reach stage's does not)
    lifts = [i for i, st in enumerate(cfg.curriculum.stages) if st.lift_required]
    stage = lifts[0] if cfg.env.representation == "constraint" and lifts else 0
    play = scripted_attempts(env, steps, stage)
    started = time.time()
    r = play(jax.random.PRNGKey(0))  # the first call compiles
    first_call_s = time.time() - started  # compiles, then plays
    started = time.time()
    r = play(jax.random.PRNGKey(0))
    ms_per_step = 1000 * (time.time() - started) / int(r["steps"][0])
    held_per_seed = [int(r["held"].sum())] + [
        int(play(jax.random.PRNGKey(k))["held"].sum()) for k in range(1, seeds)
    ]
    categories = np.array([i.category for i in env.instances])
    e = cfg.eval
    tested = r["pregrasp"] & r["finished"]
    return {
        "instances": env.num_envs,
        "finished": int(r["finished"].sum()),
        "pregrasp": int(r["pregrasp"].sum()),
        "held": int(r["held"].sum()),
        "held_by_category": {c: int(r["held"][categories == c].sum()) for c in np.unique(categories)},
        "not_lifted": int((tested & (r["lift_clearance"] < e.lift_fraction * e.lift_height)).sum()),
        "index_off_target": int((tested & (r["index_error"] >= e.index_tolerance)).sum()),
        "index_error_cm_median": round(100 * float(np.median(r["index_error"][tested])), 1)
        if tested.any()
        else None,
        "grip_ok_dropped": [
            i.name for i, ok, s in zip(env.instances, grip_ok(env), r["held"], strict=True) if ok and not s
        ],
        "nan_resets": int(r["nan_resets"].sum()),
        "held_per_seed": held_per_seed,  # seed 0 (the rest of this dict) and keys 1.. (the mass, drawn per attempt)
        "first_call_s": round(first_call_s, 1),
        "ms_per_step": round(ms_per_step, 1),
    }


def cpu_protocol(overrides: list[str], dataset: str) -> dict:
    """The same in CPU MuJoCo (``fcg.dataset_tools.grip``'s scene, the category's heavy mass): per
    instance the bake's reach test (the reference controller from the stage-1 start until the
    pre-grasp thresholds hold), then eval's close-and-lift from where it stopped, judged with the
    index fingertip against the grasp's index target (eval's rule) and, beside it, against where
    the tip was at the pre-grasp (the rule before session 10); and the bake's own hold test, which
    places the hand exactly at the grasp first."""
    from fcg.dataset_tools.collision import load_collision
    from fcg.dataset_tools.grasps import load_grasps
    from fcg.dataset_tools.grip import GripScene, close_and_lift, heavy_mass, hold_test, reach_test
    from fcg.env.env import load_split
    from fcg.env.scripted import grasp_held

    cfg = load_config("paper-explicit", [f"dataset.root={dataset}", *overrides])
    e = cfg.eval
    counts = {k: {} for k in ("placed_held", "reached", "held", "held_pregrasp_rule")}
    for inst in load_split(Path(dataset), "all", tuple(cfg.dataset.categories)):
        folder = Path(dataset) / inst.category / inst.name
        grasps = load_grasps(folder / "grasps.json")
        hulls, g, target = (
            load_collision(folder / "collision.npz"),
            grasps.explicit,
            grasps.constraint.index_tip,
        )
        mass = heavy_mass(inst.category, cfg)
        scene = GripScene(hulls, mass, cfg)
        placed = hold_test(scene, g.hand_pos, g.hand_quat, g.joints, mass).holds
        reach = reach_test(scene, g.hand_pos, g.hand_quat, g.joints)
        tip_at_pregrasp = scene.index_tip_local()
        after = (
            close_and_lift(scene, scene.d.ctrl[scene.hand_act].copy(), mass, target)
            if reach.reached
            else None
        )
        shift = float(np.linalg.norm(scene.index_tip_local() - tip_at_pregrasp))
        kept = bool(after) and bool(
            grasp_held(shift, after.lifted, e.lift_height, e.lift_fraction, e.index_tolerance)
        )
        outcome = {"placed_held": placed, "reached": reach.reached, "held": bool(after and after.holds),
                   "held_pregrasp_rule": kept}  # fmt: skip
        for key, ok in outcome.items():
            counts[key][inst.category] = counts[key].get(inst.category, 0) + ok
        print(f"  {inst.name}: {outcome}, pre-grasp D_hp {100 * reach.dpos:.2f} cm, D_hr {reach.dhr:.3f}, "
              f"D_hj {reach.dhj:.3f}, index tip {100 * np.linalg.norm(tip_at_pregrasp - target):.1f} cm "
              "from its target" + (f"; after the lift: {100 * after.lifted:.1f} cm up, index tip "
              f"{100 * after.index_error:.1f} cm from its target" if after else ""), flush=True)  # fmt: skip
    return counts


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--dataset", default=".data/paper")
    p.add_argument("--steps", type=int, default=400, help="control steps (approach, then 300 at most)")
    p.add_argument("--variant", action="append", default=[], help="NAME=key=value,key=value")
    p.add_argument("--cpu", action="store_true", help="CPU MuJoCo instead of the MJX env")
    p.add_argument("--seeds", type=int, default=1, help="MJX: attempts per instance (keys 0..N-1)")
    p.add_argument("--preset", default="paper-explicit", help="MJX: paper-constraint for that representation")
    args = p.parse_args()
    variants = DEFAULT_VARIANTS
    if args.variant:
        variants = {v.split("=", 1)[0]: [s for s in v.split("=", 1)[1].split(",") if s] for v in args.variant}
    for name, overrides in variants.items():
        result = (
            cpu_protocol(overrides, args.dataset)
            if args.cpu
            else scripted_protocol(overrides, args.dataset, args.steps, args.seeds, args.preset)
        )
        print(name, overrides, result, flush=True)


if __name__ == "__main__":
    main()
