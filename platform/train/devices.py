"""Training over several local devices with JAX's own SPMD partitioning (``jax.sharding``).

One 1-D mesh of the chosen local devices with the axis ``"envs"``. The jitted PPO update is the
same global program as on one device; only the placement of its arrays is declared:

- the env state (every leaf with a leading ``num_envs`` axis) is sharded over ``"envs"``, so each
  device steps its own slice of the env batch and keeps it between updates (in and out shardings
  of the update agree);
- the training state (params, Adam moments, normalisers, learning rate, RNG key) and the update's
  statistics are replicated;
- the rollout's transitions are gathered once per update (one all-gather over ``"envs"``), so
  every minibatch is drawn with the one-device code's global permutation, then each minibatch is
  constrained to be sharded over ``"envs"`` along its batch axis: every device computes the loss
  of its ``1/N`` of the minibatch, and XLA's partitioner all-reduces the gradients (and the loss
  statistics, advantage and normaliser moments) over the mesh.

Because the program is the one-device program (same random numbers: ``jax_threefry_partitionable``
draws a sharded array's values independently of its sharding), N devices give the one-device
result up to float32 summation order (tests/test_train_multidevice.py).
"""

from __future__ import annotations

import os
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from fcg.errors import ConfigError
from fcg.train import ppo

AXIS = "envs"


def local_mesh(devices: int | None) -> Mesh:
    """A 1-D mesh over the first ``devices`` local devices (all of them when None)."""
    available = jax.local_devices()
    n = len(available) if devices is None else devices
    if n < 1:
        raise ConfigError(f"--devices must be >= 1, got {n}")
    if n > len(available):
        raise ConfigError(
            f"--devices {n}: only {len(available)} local {jax.default_backend()} device(s); on a CPU, "
            f"start with XLA_FLAGS=--xla_force_host_platform_device_count={n} (docs/training.md)"
        )
    return Mesh(np.array(available[:n]), (AXIS,))


def request_host_devices(devices: int) -> None:
    """Give the CPU backend ``devices`` host devices (``jax_num_cpu_devices``) if JAX has not
    started its backends yet and ``XLA_FLAGS`` does not already choose a count: ``fcg train
    --devices 2`` then runs on a CPU as is. Only the CPU client is affected (a GPU machine keeps
    its GPUs); once the backends are up this is a no-op and :func:`local_mesh` says what is missing."""
    from jax._src import xla_bridge  # private: no public "has the backend started" query

    started = getattr(xla_bridge, "backends_are_initialized", lambda: True)  # unknown: leave JAX alone
    if devices <= 1 or started():
        return
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return
    jax.config.update("jax_num_cpu_devices", devices)


def check_batch_divides(num_envs: int, rollout_steps: int, num_minibatches: int, devices: int) -> None:
    """The env batch and every minibatch must split evenly over the devices."""
    if devices < 1:
        raise ConfigError(f"--devices must be >= 1, got {devices}")
    if num_envs % devices:
        raise ConfigError(f"ppo.num_envs ({num_envs}) is not divisible by --devices {devices}")
    minibatch = num_envs * rollout_steps // num_minibatches
    if minibatch % devices:
        raise ConfigError(
            f"the minibatch (ppo.num_envs * ppo.rollout_steps / ppo.num_minibatches = {minibatch}) "
            f"is not divisible by --devices {devices}"
        )


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec())


def env_batch_shardings(tree: Any, mesh: Mesh, num_envs: int) -> Any:
    """Sharding of every leaf of an env-state pytree (arrays or ``jax.eval_shape`` structs):
    split over ``"envs"`` along a leading ``num_envs`` axis, replicated otherwise (scalars, keys
    shared by the batch). The choice only places data: the results do not depend on it."""
    split = NamedSharding(mesh, PartitionSpec(AXIS))
    return jax.tree.map(lambda x: split if x.ndim >= 1 and x.shape[0] == num_envs else replicated(mesh), tree)


class BatchLayout:
    """Sharding constraints inside the jitted update (see the module docstring)."""

    def __init__(self, mesh: Mesh):
        self.mesh = mesh

    def gathered(self, tree: Any) -> Any:
        """Every device holds the whole array (the rollout's transitions, before shuffling)."""
        return jax.lax.with_sharding_constraint(tree, replicated(self.mesh))

    def split_minibatches(self, tree: Any) -> Any:
        """``[num_minibatches, minibatch, ...]`` arrays split along the minibatch axis."""
        spec = NamedSharding(self.mesh, PartitionSpec(None, AXIS))
        return jax.lax.with_sharding_constraint(tree, spec)


class Placement:
    """Where the learner's arrays live and how its functions are jitted: on one device without any
    sharding (the single-device program, unchanged), or over ``mesh`` as the module docstring
    says. The trainer and ``fcg.train.bench`` build the update through this, so the bench times
    the trainer's program."""

    def __init__(self, mesh: Mesh, num_envs: int):
        self.mesh, self.num_envs = mesh, num_envs
        self.sharded = mesh.size > 1
        self.state_sharding = replicated(mesh) if self.sharded else None
        self.carry_sharding = None  # known once the carry's structure is (start_carry)

    def init_state(self, env, cfg, key: jax.Array):
        """A fresh training state (jitted: op by op, the init would compile dozens of tiny kernels)."""
        init = lambda k: ppo.init_train_state(k, env.obs_size, env.privileged_obs_size, env.action_size, cfg)  # noqa: E731
        return jax.jit(init, out_shardings=self.state_sharding)(key)

    def put_state(self, state):
        """A host (checkpoint) state or the env's shared arrays on the device(s), replicated over a mesh."""
        if self.sharded:
            return jax.device_put(state, self.state_sharding)
        return jax.tree.map(jax.numpy.asarray, state)

    def start_carry(self, env, key: jax.Array, stage: int):
        """The first episodes' carry (the env's shared arrays an argument, as in :meth:`jit_update`;
        the stage one too, so that a resume in a later stage loads the same compiled reset: a
        constant stage compiled it again, 18 s of an H100 call after an advance)."""
        start = lambda k, shared, s: ppo.start_carry(env.with_shared(shared), k, s)  # noqa: E731
        shared, stage = env.shared_arrays(), np.int32(stage)
        if not self.sharded:
            return jax.jit(start)(key, shared, stage)
        self.carry_sharding = env_batch_shardings(
            jax.eval_shape(start, key, shared, stage), self.mesh, self.num_envs
        )
        return jax.jit(start, out_shardings=self.carry_sharding)(key, shared, stage)

    def put_carry(self, carry):
        """Back to the carry's shardings after a host-side edit (``ppo.set_stage``)."""
        return jax.device_put(carry, self.carry_sharding) if self.sharded else carry

    def jit_update(self, env, cfg, privileged_critic: bool):
        """The jitted ``update(state, carry, progress, shared)`` of ``ppo.make_update``, ``shared``
        being ``env.shared_arrays()`` (an argument, so that the program does not embed them); call
        :meth:`start_carry` first."""
        layout = BatchLayout(self.mesh) if self.sharded else None

        def update(state, carry, progress, shared):
            return ppo.make_update(env.with_shared(shared), cfg, privileged_critic, layout)(
                state, carry, progress
            )

        if not self.sharded:
            return jax.jit(update)
        state, carry = self.state_sharding, self.carry_sharding
        return jax.jit(update, in_shardings=(state, carry, state, state), out_shardings=(state, carry, state))


def collective_counts(hlo_text: str) -> dict[str, int]:
    """How many all-reduce / all-gather / all-to-all / collective-permute / reduce-scatter
    instructions a compiled HLO module holds (to check where the communication is)."""
    names = ("all-reduce", "all-gather", "all-to-all", "collective-permute", "reduce-scatter")
    counts = {}
    for name in names:
        counts[name] = sum(
            1 for line in hlo_text.splitlines() if f" {name}(" in line or f" {name}-start(" in line
        )
    return counts
