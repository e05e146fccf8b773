"""The paper's protocol (eval mode, close-and-lift) for a committed policy with the observation
noise on and then off: does the noise's 0.2 rad / 1-2 cm of observed error (docs/env.md) stop it?

    python docs/analysis/pregrasp_noise.py RUN [--stage 1] [--per-instance 4] [--root runs] [--dataset .data/paper]

One batch of attempts per setting: every train and test instance ``--per-instance`` times, from
the stage's starts (1: the full stage, the protocol's), 300 steps, the deterministic policy.
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from fcg.evaluate.evaluate import deterministic_policy, eval_env, load_policy_state
from fcg.evaluate.protocol import make_batch_runner
from fcg.runs.registry import Registry
from fcg.train.checkpoint import list_checkpoints


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run")
    p.add_argument("--root", default="runs")
    p.add_argument("--dataset", default=".data/paper")
    p.add_argument("--stage", type=int, default=1)
    p.add_argument("--per-instance", type=int, default=4)
    args = p.parse_args()
    run = Registry(args.root).get(args.run)
    checkpoint = list_checkpoints(run.checkpoints)[-1]
    for noise in (True, False):
        cfg = run.config().model_copy(deep=True)
        cfg.dataset.root = args.dataset
        cfg.env.noise.enabled = noise
        env = eval_env(cfg, "all")
        if env.num_envs != args.per_instance * env.num_instances:
            cfg.eval.num_envs = args.per_instance * env.num_instances
            env = eval_env(cfg, "all")
        state, _ = load_policy_state(cfg, env, checkpoint)
        runner = make_batch_runner(env, deterministic_policy(cfg, state), args.stage, cfg.eval.episode_steps)
        started = time.time()
        _, success, pregrasp, _, _, _ = runner(jax.random.PRNGKey(1))
        pregrasp, success = np.asarray(pregrasp), np.asarray(success)
        print(f"{args.run}, stage {args.stage}, noise {'on' if noise else 'off'}: pre-grasp {pregrasp.mean():.3f}, "
              f"success {success.mean():.3f} of {len(pregrasp)} attempts ({time.time() - started:.0f} s)", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
