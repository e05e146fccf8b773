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
    from jax._src import xla_bridge

    if devices <= 1 or xla_bridge.backends_are_initialized():
        return
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return
    jax.config.update("jax_num_cpu_devices", devices)


def check_batch_divides(num_envs: int, rollout_steps: int, num_minibatches: int, devices: int) -> None:
    """The env batch and every minibatch must split evenly over the devices."""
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
