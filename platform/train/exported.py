"""A warm start that skips tracing: the PPO update kept as a serialized ``jax.export`` module.

XLA's persistent cache (``trainer.enable_compilation_cache``) keeps the compiled update, but a new
process (a resumed run, the next GPU call) still traces and lowers the update in Python to find
that cache entry: 14 s + 4 s of the smoke preset's 23 s warm start on a 2-core CPU
(docs/performance.md, "The warm start"). Here the first process exports the traced update
(StableHLO, ~2 MB) next to the XLA cache, keyed by everything the trace depends on; a later one
deserializes it, lowers a call to it and loads the executable from the persistent cache, without
running the update's Python at all. The env's large arrays (the SDF bank) are an argument of the
update, not constants of it (``Env.shared_arrays``), so neither the export nor the executable
holds them.

The key (:func:`update_key`) covers the code (the import closure of the trainer), the config (all
but ``logging``, the dataset's path, the seed and the run's length, none of which the trace
reads: another seed of a config loads the first one's update), the dataset (its manifest hash), the shapes and
structure of the arguments, and the JAX / MuJoCo versions and backend: a hit is the same program.
Only the one-device update is exported; over a device mesh the update is jitted as before.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jaxlib
import mujoco

from fcg.errors import OutputError
from fcg.utils.atomic import write_bytes
from fcg.utils.code_version import closure_hash

FORMAT = 1
SUFFIX = ".jaxexport"


def update_key(config, data_hash: str | None, example: tuple) -> str:
    """The export's key: 24 hex digits of a sha256 over what the traced update depends on;
    ``example`` is ``(state, carry, shared)`` as :func:`warm_update` takes it."""
    settings = config.model_dump(mode="json")
    settings.pop("logging", None)  # where and how often a run writes: not the program
    settings.get("dataset", {}).pop("root", None)  # the same files elsewhere (data_hash is their content)
    settings.get("ppo", {}).pop("total_env_steps", None)  # the run's length: progress is an argument
    settings.pop("seed", None)  # the initial parameters and keys, which are arguments too
    leaves = jax.tree_util.tree_flatten_with_path(example)[0]  # names, not treedef reprs (object ids)
    parts = {
        "format": FORMAT,
        "code": closure_hash("fcg.train.trainer"),
        "config": settings,
        "dataset": data_hash,
        "leaves": [[jax.tree_util.keystr(path), list(x.shape), str(x.dtype)] for path, x in leaves],
        "versions": [jax.__version__, jaxlib.__version__, mujoco.__version__],
        "backend": [jax.default_backend(), jax.devices()[0].device_kind],
        "flags": [
            str(getattr(jax.config, f, None)) for f in ("jax_enable_x64", "jax_threefry_partitionable")
        ],
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:24]


def warm_update(update: Callable, example: tuple, folder: Path, key: str, log: Callable[[str], None]):
    """``update(state, carry, progress, shared) -> (state, carry, stats)`` (``devices.Placement.
    jit_update``) through the export ``folder/key``: loaded when it is there (no trace), else
    traced once and written (atomically). ``example = (state, carry, shared)`` gives the argument
    structure; each call must pass the same structure and shapes. An export that cannot be read is
    traced again and replaced; one that cannot be made or written leaves the plain jitted
    ``update`` or the unsaved export in use, and ``log`` says so."""
    state, carry, shared = example
    state_def, carry_def, shared_def = (jax.tree.structure(x) for x in example)

    def flat_update(state_leaves, carry_leaves, progress, shared_leaves):
        new_state, new_carry, stats = update(
            jax.tree.unflatten(state_def, state_leaves),
            jax.tree.unflatten(carry_def, carry_leaves),
            progress,
            jax.tree.unflatten(shared_def, shared_leaves),
        )
        if jax.tree.structure(new_state) != state_def or jax.tree.structure(new_carry) != carry_def:
            raise TypeError("the update's state or carry changed structure: it cannot be exported")
        return jax.tree.leaves(new_state), jax.tree.leaves(new_carry), stats

    args = (jax.tree.leaves(state), jax.tree.leaves(carry), jax.numpy.float32(0), jax.tree.leaves(shared))
    path = Path(folder) / f"{key}{SUFFIX}"
    exported = None
    if path.is_file():
        t0 = time.perf_counter()
        try:
            exported = jax.export.deserialize(bytearray(path.read_bytes()))
            log(f"update: loaded {path} ({time.perf_counter() - t0:.1f} s), not traced")
        except Exception as exc:  # a truncated or foreign file: trace and write it again
            log(f"update: {path} cannot be read ({type(exc).__name__}: {exc}); tracing again")
    if exported is None:
        t0 = time.perf_counter()
        try:
            exported = jax.export.export(jax.jit(flat_update))(*args)
            blob = exported.serialize()
        except Exception as exc:  # e.g. a host callback (no serialized form): the plain jit
            log(f"update: not exported ({type(exc).__name__}: {exc}); a new process traces it again")
            return update
        seconds = time.perf_counter() - t0
        try:
            write_bytes(path, bytes(blob))
            log(f"update: traced in {seconds:.1f} s, exported to {path} ({len(blob) / 1e6:.1f} MB)")
        except (OutputError, OSError) as exc:
            log(f"update: traced in {seconds:.1f} s, export not written: {exc}")
    call = jax.jit(exported.call)
    device = jax.devices()[0]

    def run(state, carry, progress, shared):
        # committed to the device, as the call's outputs are: else the second call compiles again
        state_leaves, carry_leaves, shared_leaves = jax.device_put(
            (jax.tree.leaves(state), jax.tree.leaves(carry), jax.tree.leaves(shared)), device
        )
        state_leaves, carry_leaves, stats = call(state_leaves, carry_leaves, progress, shared_leaves)
        return jax.tree.unflatten(state_def, state_leaves), jax.tree.unflatten(carry_def, carry_leaves), stats

    return run
