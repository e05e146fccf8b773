"""Cost of the learner alone (policy, GAE, SGD) at the real env's sizes, on the toy physics.

``python -m fcg.train.bench --envs 64 --hidden 512,256,128`` prints milliseconds per update and
env steps per second. The toy env's observations are zero-padded to the explicit representation's
57 inputs (60 for the critic) so the network cost matches the robot task; the physics cost of the
real env comes on top.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp

from fcg.config import load_config
from fcg.train import ppo
from fcg.train.toy import ToyReachEnv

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--hidden", default="512,256,128")
    args = parser.parse_args()
    hidden = [int(h) for h in args.hidden.split(",")]
    seconds = measure(args.envs, hidden)
    steps = args.envs * load_config("toy").ppo.rollout_steps
    print(f"{jax.devices()[0].device_kind}: {args.envs} envs, hidden {hidden}: "
          f"{1000 * seconds:.0f} ms/update, {steps / seconds:,.0f} env steps/s (learner only)")  # fmt: skip


if __name__ == "__main__":
    main()
