"""Would a constraint target taken from the lifted grasp be met in the air? The constraint
representation's r_T in the lift stage needs the index tip within 1 cm and the hand within 0.15
rad of the target, in the object's frame, with the object 15 cm up. The target is the pre-grasp
(the explicit grasp's orientation, the trigger point), and closing the hand and lifting moves the
object in the hand by more than that: the scripted lift meets r_T for 6 of 39 default objects
(docs/results.md, "The constraint representation's scripted ceiling").

This plays the scripted lift (``fcg.env.scripted.grasp_lift_action``) in the eval-mode env at the
preset's `lift` stage, one slot per instance, noise off, once per seed (each seed draws the
object masses from the category's distribution, as training does), and records where the index
tip and the hand are in the object's frame when the object first clears the table by r_T's 15 cm.
Per instance it prints the spread of that lifted pose over the seeds and how many seeds meet r_T
(a) with the dataset's target and (b) with the target moved to the mean lifted pose of the
*other* seeds (leave one out, so that a seed is not scored against its own pose): the ceiling a
target baked from the lifted grasp would give the scripted lift. Then the reach stage (on the
table, the object standing, no lift): does the reference approach meet r_T with the dataset's
target, and with the mean lifted pose as both the target and the grasp it approaches (the hand
then closes to the lifted joints)? A lifted target is only worth baking if the first stage can
still be met with it.

    python docs/analysis/lifted_targets.py [--dataset .data/paper] [--seeds 4] [--steps 300]
"""

from __future__ import annotations

import argparse
import copy
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from fcg.config import load_config
from fcg.env.math import point_to_frame, pose_in_frame, quat_distance
from fcg.env.scripted import grasp_approach_action, grasp_lift_action
from fcg.env.starts import FINGERS
from fcg.evaluate.evaluate import eval_env


def lifted_poses(env, stage: int, seed: int, steps: int) -> tuple[np.ndarray, ...]:
    """Per slot, over its first attempt: the lifted pose ``[15]`` (index tip 3, hand position 3
    and quaternion 4 in the object's frame, hand joints 5) at the first step the object is r_T's
    height up, whether it got there (else NaN), whether the attempt met r_T (the env's own
    success), and the slot's instance."""
    index = env.tip_sites[FINGERS.index("index")]
    height = env.cfg.reward.lift_offset

    def local(d):
        obj_pos, obj_quat = d.xpos[:, env.object_body], d.xquat[:, env.object_body]
        hand_pos, hand_quat = jax.vmap(env._hand_pose)(d)
        tip = jax.vmap(point_to_frame)(obj_pos, obj_quat, d.site_xpos[:, index])
        pos_o, quat_o = jax.vmap(pose_in_frame)(obj_pos, obj_quat, hand_pos, hand_quat)
        return jnp.concatenate([tip, pos_o, quat_o, d.qpos[:, env.hand_qpos]], axis=-1)

    @jax.jit
    def advance(state):
        before = local(state.data)
        state = env.step(state, grasp_lift_action(env, state))
        # an attempt that meets r_T ends, and the returned data is the next attempt's reset: take
        # the pose of the step before (one control step, < 1.5 cm of lift, earlier)
        pose = jnp.where(state.done[:, None], before, local(state.data))
        lifted = state.metrics["lift_clearance"] >= height
        return state, pose, lifted, state.done & (state.metrics["success"] > 0.5)

    state = jax.jit(env.reset)(jax.random.PRNGKey(seed), stage)
    poses = np.full((env.num_envs, 15), np.nan)
    up = np.zeros(env.num_envs, bool)
    met = np.zeros(env.num_envs, bool)
    ended = np.zeros(env.num_envs, bool)
    for _ in range(steps):
        state, pose, lifted, success = advance(state)
        new = np.asarray(lifted) & ~up & ~ended
        poses[new] = np.asarray(pose)[new]
        up |= new
        met |= np.asarray(success) & ~ended
        ended |= np.asarray(state.done)
        if ended.all():
            break
    return poses, up, met, np.asarray(state.info["instance_id"])


def reach_with_lifted_targets(env, lifted: dict[int, np.ndarray], seeds: int, steps: int) -> np.ndarray:
    """Per slot and seed ``[N, seeds]``: does the reference approach meet the reach stage's r_T
    (on the table, the object standing) when the constraint target and the grasp it approaches
    are the lifted ones (``lifted``: instance -> mean lifted pose ``[15]``)? The starts stay the
    dataset grasp's; instances without a lifted pose keep their own target."""
    env = copy.copy(env)
    targets = np.asarray(env.targets).copy()
    instances = list(env.instances)
    for i, pose in lifted.items():
        targets[i] = np.concatenate([pose[:3], pose[6:10]])
        instances[i] = dataclasses.replace(instances[i], grasp_explicit=np.asarray(pose[3:15], np.float32))
    env.targets, env.instances = jnp.asarray(targets, jnp.float32), instances

    @jax.jit
    def advance(state):
        state = env.step(state, grasp_approach_action(env, state))
        return state, state.done & (state.metrics["success"] > 0.5)

    out = np.zeros((env.num_envs, seeds), bool)
    for k in range(seeds):
        state = jax.jit(env.reset)(jax.random.PRNGKey(k), 0)
        ended = np.zeros(env.num_envs, bool)
        for _ in range(steps):
            state, success = advance(state)
            out[:, k] |= np.asarray(success) & ~ended
            ended |= np.asarray(state.done)
            if ended.all():
                break
    return out


def mean_quat(quats: np.ndarray) -> np.ndarray:
    """Sign-aligned normalised mean (fine for the small spreads this is used on)."""
    q = quats * np.sign(quats @ quats[0])[:, None]
    m = q.mean(axis=0)
    return m / np.linalg.norm(m)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset", default=".data/paper")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    cfg = load_config("paper-constraint", [f"dataset.root={args.dataset}", "eval.num_envs=1"])
    cfg.env.noise.enabled = False  # the controller reads the true state
    env = eval_env(cfg, "all")
    stage = [s.lift_required for s in cfg.curriculum.stages].index(True)
    runs = [lifted_poses(env, stage, k, args.steps) for k in range(args.seeds)]
    poses, up, met, ids = (np.stack(x, axis=1) for x in zip(*runs, strict=True))  # [N, S, ...]
    tips, quats = poses[..., :3], poses[..., 6:10]
    assert (ids == ids[:, :1]).all(), "eval slots hold the same instance for every seed"
    targets = np.asarray(env.targets)
    t_p, t_r = cfg.reward.threshold_position, cfg.reward.threshold_rotation

    def meets(tip, quat, target_tip, target_quat) -> bool:
        return bool(
            np.linalg.norm(tip - target_tip) < t_p
            and float(quat_distance(jnp.asarray(quat), jnp.asarray(target_quat))) < t_r
        )

    print(
        f"{env.num_envs} instances x {args.seeds} seeds; lifted = the object {100 * cfg.reward.lift_offset:.0f} cm up"
    )
    print(
        "instance | lifted | D_ip / D_hr to the target (median) | spread cm / rad (max to mean) | r_T: target | r_T: leave-one-out lifted target"
    )
    totals = np.zeros(3, int)
    per_category: dict[str, np.ndarray] = {}
    for i in range(env.num_envs):
        inst, target, ok = env.instances[ids[i, 0]], targets[ids[i, 0]], up[i]
        row = [inst.name, f"{ok.sum()}/{args.seeds}"]
        if ok.sum() == 0:
            print(" | ".join([*row, "-", "-", "0", "0"]))
            continue
        t, q = tips[i][ok], quats[i][ok]
        d_ip = np.linalg.norm(t - target[:3], axis=-1)
        d_hr = np.asarray(jax.vmap(quat_distance, (0, None))(jnp.asarray(q), jnp.asarray(target[3:7])))
        mt, mq = t.mean(axis=0), mean_quat(q)
        spread_p = np.linalg.norm(t - mt, axis=-1).max()
        spread_r = float(
            np.asarray(jax.vmap(quat_distance, (0, None))(jnp.asarray(q), jnp.asarray(mq))).max()
        )
        direct = int(met[i].sum())
        loo = 0
        if len(t) > 1:
            for k in range(len(t)):
                rest = np.arange(len(t)) != k
                loo += meets(t[k], q[k], t[rest].mean(axis=0), mean_quat(q[rest]))
        row += [f"{100 * np.median(d_ip):.1f} / {np.median(d_hr):.2f}", f"{100 * spread_p:.1f} / {spread_r:.2f}",
                str(direct), str(loo)]  # fmt: skip
        print(" | ".join(row))
        counts = np.array([ok.sum(), direct, loo])
        totals += counts
        per_category[inst.category] = per_category.get(inst.category, np.zeros(3, int)) + counts
    print(
        f"attempts lifted / r_T with the target / r_T with a leave-one-out lifted target, of {env.num_envs * args.seeds}:"
    )
    for c, v in sorted(per_category.items()):
        print(f"  {c}: {v[0]} / {v[1]} / {v[2]}")
    print(f"  all: {totals[0]} / {totals[1]} / {totals[2]}")

    # the reach stage (on the table, the object standing) with the mean lifted pose as the target
    lifted = {}
    for i in range(env.num_envs):
        if up[i].any():
            p = poses[i][up[i]]
            pose = p.mean(axis=0)
            pose[6:10] = mean_quat(p[:, 6:10])
            lifted[int(ids[i, 0])] = pose
    ours = reach_with_lifted_targets(env, {}, args.seeds, args.steps)
    moved = reach_with_lifted_targets(env, lifted, args.seeds, args.steps)
    has = np.array([int(ids[i, 0]) in lifted for i in range(env.num_envs)])
    print(
        f"reach stage, the reference approach, of the attempts on the {has.sum()} instances with a lifted pose:"
    )
    print("category | attempts | r_T, the dataset's target | r_T, the mean lifted target")
    for c in sorted({inst.category for inst in env.instances}):
        rows = has & np.array([env.instances[ids[i, 0]].category == c for i in range(env.num_envs)])
        print(f"{c} | {rows.sum() * args.seeds} | {ours[rows].sum()} | {moved[rows].sum()}")
    print(f"all | {has.sum() * args.seeds} | {ours[has].sum()} | {moved[has].sum()}")


if __name__ == "__main__":
    main()
