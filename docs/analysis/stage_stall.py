"""Which instances hold a curriculum stage back, and how: a run's newest policy (deterministic,
noise as configured) plays one episode from a stage's starts in N train-mode envs; per instance,
the success rate, whether the pre-grasp (D_hp < 1 cm, D_hr < 0.15 rad, D_hj < 0.1 rad) is ever
met without the stage's upright rule and the object's tilt there, and at the closest approach
D_hp, D_hr, D_hj and the tilt. ``--scripted fingers`` replaces the policy's finger actions by the
reference controller's (the start hand until the hand is at the grasp, then the grasp's joints:
:func:`fcg.env.scripted.grasp_approach_action`), ``--scripted hand`` its hand-pose actions, to
tell which half of the policy stops short.

    python docs/analysis/stage_stall.py RUN [--root runs] [--dataset .data/paper] [--stage 0] [--envs 300]
        [--scripted fingers|hand]

Session 19 (docs/results.md "GPU run 6"): the six hook-grasp mugs that held GPU run 6 in its
first stage stop 1.3-3.3 cm short with the fingers 0.13-0.22 rad off, the mug standing.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from fcg.env.scripted import grasp_approach_action
from fcg.evaluate.evaluate import deterministic_policy, load_policy_state
from fcg.runs.registry import Registry
from fcg.train.checkpoint import list_checkpoints
from fcg.train.trainer import make_env


def play(
    run_name: str, root: str, dataset: str, stage: int, envs: int, scripted: str | None, steps: int = 200
):
    run = Registry(root).get(run_name)
    cfg = run.config().model_copy(deep=True)
    cfg.dataset.root = dataset
    env = make_env(cfg, "train", num_envs=envs)
    state, _ = load_policy_state(cfg, env, list_checkpoints(run.checkpoints)[-1])
    act = deterministic_policy(cfg, state)

    def body(s, key):
        a = act(s.obs, key)
        if scripted is not None:
            ref, hand = grasp_approach_action(env, s), jnp.arange(a.shape[-1]) < 6  # 6 pose, 5 finger actions
            a = jnp.where(hand, a, ref) if scripted == "fingers" else jnp.where(hand, ref, a)
        s2 = env.step(s, a)
        return s2, {"m": s2.metrics, "inst": s.info["instance_id"], "done": s2.done}

    @jax.jit
    def episode(rng):
        return jax.lax.scan(body, env.reset(rng, stage), jax.random.split(rng, steps))[1]

    return env, jax.tree.map(np.asarray, episode(jax.random.PRNGKey(5)))


def report(env, trace) -> None:
    m, inst, done = trace["m"], trace["inst"][0], trace["done"]
    first = np.cumsum(done, 0) - done == 0  # the steps of each env's first episode
    dp, dr, dj, tilt = m["dist/pos"], m["dist/rot"], m["dist/joints"], m["dist/tilt"]
    t = env.cfg.reward  # the pre-grasp's thresholds (r_T's)
    reach = (dp < t.threshold_position) & (dr < t.threshold_rotation) & (dj < t.threshold_joints) & first
    for k, inst_k in enumerate(env.instances):
        cols = np.flatnonzero(inst == k)
        if len(cols) == 0:
            continue
        success = (m["success"][:, cols] * first[:, cols]).max(0).mean()
        masked = np.where(first[:, cols], dp[:, cols], np.inf)
        t = masked.argmin(0)
        reached = reach[:, cols].any(0)
        tilt_there = [tilt[np.argmax(reach[:, j]), j] for j in cols[reached]]
        print(f"{inst_k.category}/{inst_k.name:18s} n={len(cols):2d} success {success:.2f} | pre-grasp without "
              f"the upright rule {reached.mean():.2f}, tilt there {np.median(tilt_there) if tilt_there else float('nan'):.2f} "
              f"| closest D_hp {np.median(masked.min(0)) * 100:.1f} cm, D_hr {np.median(dr[t, cols]):.2f}, "
              f"D_hj {np.median(dj[t, cols]):.2f}, tilt {np.median(tilt[t, cols]):.2f}")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--root", default="runs")
    p.add_argument("--dataset", default=".data/paper")
    p.add_argument("--stage", type=int, default=0)
    p.add_argument("--envs", type=int, default=300)
    p.add_argument(
        "--scripted", choices=["fingers", "hand"], help="the reference controller's actions for that part"
    )
    a = p.parse_args()
    started = time.time()
    env, trace = play(a.run, a.root, a.dataset, a.stage, a.envs, a.scripted)
    print(f"{a.envs} envs x 200 steps in {time.time() - started:.0f} s")
    report(env, trace)


if __name__ == "__main__":
    main()
