"""What r_orient pays the reference controller from the upright starts, around the base and around
the hand (``reward.orient_reference``): the controller drives the hand to the target grasp and
does not mean to turn the object, so what it earns is what the reward gives for the approach.

One episode of N train-mode envs from the `upright` stage's starts (the three-stage curriculum of
GPU runs 6 and 7), the reference controller's actions (:func:`fcg.env.scripted.
grasp_approach_action`) with each reference in turn; per category, over each env's first episode
until its pre-grasp: the summed r_orient (scaled, x500) and the 99th percentile of its
per-step size, the summed r_hp, the pre-grasp rate (r_T, under the upright rule) and
the object's tilt at the end.

    python docs/analysis/orient_reference.py [--dataset .data/paper] [--envs 60] [--steps 120]

Session 20 (docs/results.md "GPU run 7"): GPU run 7's policy, trained around the base, learnt to
push the standing objects round; the hand reference is meant to pay for going round instead.
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from fcg.config import load_config
from fcg.env.scripted import grasp_approach_action
from fcg.train.trainer import make_env

STAGES = (
    "curriculum.stages=[{name: nominal, placement: near, max_tilt: 0.3, disabled_terms: [r_man]}, "
    "{name: upright, placement: upright, max_tilt: 0.3}, {name: full, placement: full}]"
)


def play(reference: str, dataset: str, envs: int, steps: int):
    cfg = load_config(
        "paper-explicit", [f"dataset.root={dataset}", STAGES, f"reward.orient_reference={reference}"]
    )
    env = make_env(cfg, "train", num_envs=envs)

    def body(s, _):
        s2 = env.step(s, grasp_approach_action(env, s))
        return s2, {"m": s2.metrics, "done": s2.done}

    @jax.jit
    def episode(rng):
        s0 = env.reset(rng, 1)
        return s0.info["instance_id"], jax.lax.scan(body, s0, None, length=steps)[1]

    inst, trace = episode(jax.random.PRNGKey(3))
    return env, np.asarray(inst), jax.tree.map(np.asarray, trace)


def report(reference: str, env, inst, trace) -> None:
    m, done = trace["m"], trace["done"]
    first = np.cumsum(done, 0) - done == 0  # each env's first episode, its last step included
    cats = np.array([env.instances[i].category for i in inst])
    for cat in ("drill", "spray_bottle", "mug"):
        cols = cats == cat
        orient = (m["reward/r_orient"] * first)[:, cols].sum(0)
        per_step = np.abs(m["reward/r_orient"][:, cols][first[:, cols]])  # its noise: r_hp is <= 1
        hp = (m["reward/r_hp"] * first)[:, cols].sum(0)
        reached = (m["reward/r_T"] * first)[:, cols].max(0) > 0
        last = np.argmax(np.cumsum(first[:, cols], 0), 0)
        tilt = m["dist/tilt"][last, np.flatnonzero(cols)]
        print(
            f"{reference:4s} {cat:12s} n={cols.sum():2d} | r_orient sum {np.median(orient):7.1f} "
            f"(mean {orient.mean():7.1f}), per step |r_orient| p99 {np.percentile(per_step, 99):5.1f} "
            f"| r_hp sum {np.median(hp):5.1f} | pre-grasp {reached.mean():.2f} "
            f"| tilt at the end {np.median(tilt):.2f} rad"
        )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset", default=".data/paper")
    p.add_argument("--envs", type=int, default=60)
    p.add_argument("--steps", type=int, default=120)
    a = p.parse_args()
    for reference in ("base", "hand"):
        started = time.time()
        env, inst, trace = play(reference, a.dataset, a.envs, a.steps)
        print(f"{reference}: {a.envs} envs x {a.steps} steps in {time.time() - started:.0f} s")
        report(reference, env, inst, trace)


if __name__ == "__main__":
    main()
