"""Training throughput: the learner alone, or the trainer's whole update over 1..N devices.

``python -m fcg.train.bench --envs 64 --hidden 512,256,128`` prints milliseconds per update and
env steps per second of the learner alone (policy, GAE, SGD) at the real env's sizes, on the toy
physics: the toy env's observations are zero-padded to the explicit representation's 57 inputs
(60 for the critic) so the network cost matches the robot task; the physics cost of the real env
comes on top.

``python -m fcg.train.bench --preset P --devices 1,2,4,8 --per-device-envs 4096 [--set k=v]
[--out F.json]`` times the trainer's jitted update (``devices.Placement``, the configured env) on
each device count with ``ppo.num_envs = per-device envs x devices`` (weak scaling) and reports
env steps/s and the scaling efficiency ``steps/s(N) / (N x steps/s(1))``.
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import jax.numpy as jnp

from fcg.config import load_config
from fcg.train import ppo
from fcg.train.devices import Placement, check_batch_divides, local_mesh
from fcg.train.toy import ToyReachEnv
from fcg.utils.atomic import write_json

OBS, CRITIC_OBS = 57, 60


class PaddedToy:
    """The toy env with observations padded to ``OBS`` / ``CRITIC_OBS`` numbers."""

    def __init__(self, env: ToyReachEnv):
        self.env = env
        self.num_instances, self.action_size = env.num_instances, env.action_size
        self.obs_size, self.privileged_obs_size = OBS, CRITIC_OBS

    def _pad(self, state):
        pad = lambda x, n: jnp.pad(x, ((0, 0), (0, n - x.shape[1])))  # noqa: E731
        return state.replace(obs=pad(state.obs, OBS), privileged_obs=pad(state.privileged_obs, CRITIC_OBS))

    def reset(self, rng, stage=0):
        return self._pad(self.env.reset(rng, stage))

    def step(self, state, action):
        return self._pad(self.env.step(state, action))


def measure(num_envs: int, hidden: list[int], updates: int = 10) -> float:
    """Seconds per update (after compiling)."""
    config = load_config("toy", [f"ppo.num_envs={num_envs}", f"ppo.hidden_sizes={hidden}"])
    env = PaddedToy(ToyReachEnv(config, num_envs))
    state = ppo.init_train_state(jax.random.PRNGKey(0), OBS, CRITIC_OBS, env.action_size, config.ppo)
    carry = ppo.start_carry(env, jax.random.PRNGKey(1), 0)
    update = jax.jit(ppo.make_update(env, config.ppo))
    state, carry, _ = update(state, carry, jnp.float32(0))
    jax.block_until_ready(state)
    start = time.perf_counter()
    for _ in range(updates):
        state, carry, _ = update(state, carry, jnp.float32(0))
    jax.block_until_ready(state)
    return (time.perf_counter() - start) / updates


def measure_devices(preset: str, sets: list[str], devices: int, per_device_envs: int, updates: int) -> dict:
    """Compile time and env steps/s of the trainer's update on ``devices`` local devices."""
    from fcg.train.trainer import make_env

    config = load_config(preset, [*sets, f"ppo.num_envs={per_device_envs * devices}"])
    cfg = config.ppo
    check_batch_divides(cfg.num_envs, cfg.rollout_steps, cfg.num_minibatches, devices)
    placement = Placement(local_mesh(devices), cfg.num_envs)
    env = make_env(config, "train")
    k_init, k_env = jax.random.split(jax.random.PRNGKey(config.seed))
    state = placement.init_state(env, cfg, k_init)
    carry = placement.start_carry(env, k_env, 0)
    update = placement.jit_update(env, cfg, config.env.privileged_critic)
    shared = placement.put_state(env.shared_arrays())
    start = time.perf_counter()
    state, carry, _ = jax.block_until_ready(update(state, carry, jnp.float32(0), shared))
    first = time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(updates):
        state, carry, _ = update(state, carry, jnp.float32(0), shared)
    jax.block_until_ready((state, carry))
    seconds = (time.perf_counter() - start) / updates
    steps = cfg.num_envs * cfg.rollout_steps
    return {
        "devices": devices, "num_envs": cfg.num_envs, "per_device_envs": per_device_envs,
        "steps_per_update": steps, "first_update_s": round(first, 2), "s_per_update": seconds,
        "steps_per_s": steps / seconds, "device_kind": jax.local_devices()[0].device_kind,
    }  # fmt: skip


def scaling(rows: list[dict]) -> list[dict]:
    """Adds ``speedup`` and ``efficiency`` (steps/s against the 1-device row's, x devices)."""
    base = next((r for r in rows if r["devices"] == 1), None)
    for row in rows:
        if base is not None:
            row["speedup"] = row["steps_per_s"] / base["steps_per_s"]
            row["efficiency"] = row["speedup"] / row["devices"]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=64, help="learner-only mode: env count")
    parser.add_argument("--hidden", default="512,256,128", help="learner-only mode: hidden sizes")
    parser.add_argument("--preset", help="device-scaling mode: time the trainer's update of this preset")
    parser.add_argument("--set", action="append", default=[], dest="sets", help="override (repeatable)")
    parser.add_argument("--devices", default="1", help="comma-separated device counts, e.g. 1,2,4,8")
    parser.add_argument("--per-device-envs", type=int, default=4096)
    parser.add_argument("--updates", type=int, default=5, help="timed updates after the first")
    parser.add_argument("--out", help="JSON file for the device-scaling rows")
    args = parser.parse_args()
    if args.preset:
        if os.environ.get("FCG_HOME"):  # a re-run on a warm machine loads the compiled updates
            from fcg.train.trainer import enable_compilation_cache

            enable_compilation_cache(".")
        rows = []
        for n in [int(d) for d in args.devices.split(",")]:
            rows.append(measure_devices(args.preset, args.sets, n, args.per_device_envs, args.updates))
            row = rows[-1]
            print(f"{n} x {row['device_kind']}: {row['num_envs']} envs, first update {row['first_update_s']} s, "
                  f"{1000 * row['s_per_update']:.0f} ms/update, {row['steps_per_s']:,.0f} env steps/s", flush=True)  # fmt: skip
        rows = scaling(rows)
        for row in rows:
            if "efficiency" in row:
                print(
                    f"{row['devices']} devices: speedup {row['speedup']:.2f}, efficiency {row['efficiency']:.2f}"
                )
        if args.out:
            write_json(args.out, {"preset": args.preset, "sets": args.sets, "rows": rows})
        return
    hidden = [int(h) for h in args.hidden.split(",")]
    seconds = measure(args.envs, hidden)
    steps = args.envs * load_config("toy").ppo.rollout_steps
    print(f"{jax.devices()[0].device_kind}: {args.envs} envs, hidden {hidden}: "
          f"{1000 * seconds:.0f} ms/update, {steps / seconds:,.0f} env steps/s (learner only)")  # fmt: skip


if __name__ == "__main__":
    main()
