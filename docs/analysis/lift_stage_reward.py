"""What the lift stage's reward pays along the way to a lift. GPU run 5 approached and never lifted
in 31 M steps of the paper-constraint preset's `lift` stage, where r_man (r_reach, r_hold,
r_orient) is off. This drives the eval-mode env at that stage (one slot per instance, noise off)
with two scripted policies for up to ``--steps`` steps: ``approach`` (the reference approach,
then hover at the pre-grasp: what run 5 learnt) and ``close+lift`` (approach, close every flexion
joint, lift: ``fcg.env.scripted.grasp_lift_action``), with r_reach and r_hold switched on in the
lift stage (the next GPU call's fork), and prints each term's summed contribution per category,
so the preset's reward is the same sum without the r_reach and r_hold columns; and, for r_hold,
the deepest of the 6 hold points seen and the term's mean per step for several rho (the preset's
``reward.hold_rho`` is 1 cm: a point pays once its rho-sphere lies wholly inside the object),
for the hold points between the thumb and ``--finger`` (r_hold's: the middle finger).

    python docs/analysis/lift_stage_reward.py [--dataset DIR] [--steps 200] [--finger middle]
"""

from __future__ import annotations

import argparse

import jax
import numpy as np

from fcg.config import load_config
from fcg.env import rewards as R
from fcg.env.math import point_to_frame
from fcg.env.scripted import grasp_approach_action, grasp_lift_action
from fcg.env.sdf import sdf_query
from fcg.env.starts import FINGERS
from fcg.evaluate.evaluate import eval_env

RHOS = (0.0, 0.002, 0.005, 0.01)  # m: r_hold's rho, the preset's (0.01) last


def hold_sdf(env, state, finger: str) -> np.ndarray:
    """Per slot: the SDF at the 6 hold points between the thumb and ``finger`` ``[N, 6]`` (m,
    negative inside the object; r_hold's are the middle finger's)."""
    d = state.data
    tips, mids = d.site_xpos[:, env.tip_sites], d.site_xpos[:, env.mid_sites]
    thumb, other = FINGERS.index("thumb"), FINGERS.index(finger)
    points = R.hold_points(tips[:, thumb], tips[:, other], mids[:, other])  # [N, 6, 3]
    obj_pos, obj_quat = d.xpos[:, env.object_body], d.xquat[:, env.object_body]
    local = jax.vmap(point_to_frame)(obj_pos, obj_quat, points)
    return np.asarray(jax.vmap(lambda i, p: sdf_query(env.sdf, i, p))(state.info["instance_id"], local))


def rollout(env, step, state, policy, steps: int, finger: str, d_max) -> dict[str, np.ndarray]:
    """Per slot: each reward term's summed contribution until the slot's first episode ends, the
    step it ended on (-1: it did not), the object's highest clearance over the table, the
    deepest hold point seen (m inside the object) and, per rho of ``RHOS``, r_hold's mean per
    step (unscaled), both for the hold points between the thumb and ``finger`` (``d_max``: their
    d_k_max)."""
    sums = {k: np.zeros(env.num_envs) for k in state.metrics if k.startswith("reward/")}
    ended = np.full(env.num_envs, -1)
    clearance = np.full(env.num_envs, -np.inf)
    depth = np.full(env.num_envs, -np.inf)
    hold = {rho: np.zeros(env.num_envs) for rho in RHOS}
    for t in range(steps):
        state = step(state, policy(state))
        live = ended < 0
        sdf = hold_sdf(env, state, finger)
        depth = np.where(live, np.maximum(depth, -sdf.min(axis=-1)), depth)
        for rho in RHOS:
            hold[rho] += np.where(live, np.asarray(R.r_hold(sdf, rho, d_max)), 0.0)
        for k in sums:
            sums[k] += np.where(live, np.asarray(state.metrics[k]), 0.0)
        clearance = np.where(
            live, np.maximum(clearance, np.asarray(state.metrics["lift_clearance"])), clearance
        )
        ended[live & np.asarray(state.done)] = t
        if np.all(ended >= 0):
            break
    played = np.where(ended >= 0, ended + 1, steps)
    return {**sums, "ended": ended, "clearance": clearance, "depth": depth,
            **{f"hold@{rho}": hold[rho] / played for rho in RHOS}}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset", default=".data/paper")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument(
        "--finger",
        default="middle",
        choices=FINGERS[1:],
        help="hold points between the thumb and this finger",
    )
    args = parser.parse_args()
    cfg = load_config(
        "paper-constraint",
        [f"dataset.root={args.dataset}", "curriculum.stages.1.disabled_terms=[r_orient]", "eval.num_envs=1"],
    )
    cfg.env.noise.enabled = False  # the controllers read the true state
    env = eval_env(cfg, "all")
    stage = [s.name for s in cfg.curriculum.stages].index("lift")
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    state = reset(jax.random.PRNGKey(0), stage)
    categories = np.array([env.instances[i].category for i in np.asarray(state.info["instance_id"])])
    policies = {
        "approach": lambda s: grasp_approach_action(env, s),
        "close+lift": lambda s: grasp_lift_action(env, s),
    }
    terms = [f"reward/{t}" for t in env.terms]
    print(f"{env.num_envs} slots, stage 'lift' with r_reach and r_hold on; summed contributions per episode")
    d_max = np.asarray(env._hold_d_max(env.mj_model, args.finger))
    print(f"hold points thumb -> {args.finger}; d_k_max, mm:", " ".join(f"{1000 * v:.1f}" for v in d_max))
    header = [
        "policy",
        "category",
        *[t[7:] for t in terms],
        "total",
        "preset's total",
        "r_T at",
        "max lift mm",
        "deepest hold point mm (median)",
        *[f"r_hold/step rho={1000 * rho:g} mm" for rho in RHOS],
    ]
    print(" | ".join(header))
    for name, policy in policies.items():
        out = rollout(env, step, state, policy, args.steps, args.finger, d_max)
        for category in sorted(set(categories)):
            rows = categories == category
            sums = [float(np.mean(out[t][rows])) for t in terms]
            total = sum(sums)
            preset = total - float(np.mean(out["reward/r_reach"][rows] + out["reward/r_hold"][rows]))
            success = [
                int(e) for e, s in zip(out["ended"][rows], out["reward/r_T"][rows], strict=True) if s > 0
            ]
            print(
                " | ".join(
                    [name, category, *[f"{v:.1f}" for v in sums], f"{total:.1f}", f"{preset:.1f}",
                     str(success or "-"), f"{1000 * float(np.max(out['clearance'][rows])):.0f}",
                     f"{1000 * float(np.median(out['depth'][rows])):.1f}",
                     *[f"{float(np.mean(out[f'hold@{rho}'][rows])):.3f}" for rho in RHOS]]
                )
            )  # fmt: skip


if __name__ == "__main__":
    main()
