"""Every env its own object in one compiled MJX model.

MJX has no supported heterogeneous models (NOTES.md): collision functions are specialised per
mesh *shape*. When every instance has the same K hulls of V vertices in general position, the
per-instance models share every array shape, so we compile one MjModel per instance, put each on
the device, and stack only the leaves whose values differ (``geom_size``, ``body_inertia``, ...,
and the private ``model._impl.mesh_convex`` vertex/face/edge arrays). Each env's model is
``instance_model(stacked, axes, id)``: under ``jax.vmap`` over envs that is a gather, and the MJX
step then runs on each env's own object.

Static numpy fields of the model (``mesh_vert``, ``mesh_face``, ``geom_dataid``...) live in the
pytree's treedef and are NOT batched: anything that reads them (MJX rendering, ray casts) sees
instance 0's object. The env itself reads object geometry only through the batched leaves and
its own SDF bank.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from fcg.errors import DatasetError

# Bookkeeping leaves that differ between instances without any effect on JAX physics.
_NOT_BATCHED = ("._sizes",)

# Mass-dependent leaves: always batched, so a per-episode mass can be written per env.
MASS_FIELDS = ("body_mass", "body_subtreemass", "body_inertia", "body_invweight0", "dof_invweight0", "dof_M0")


def _pad_convex(arrays: list[np.ndarray]) -> list[np.ndarray]:
    """Bring one ``mesh_convex`` field of every instance to a common shape by repeating entries.

    MJX merges coplanar hull triangles into polygons (``mjx/_src/mesh.py``), so two hulls of the
    same vertex count can have different face/edge counts and polygon sizes. Repeating the last
    polygon vertex (as MJX pads polygons itself), the last face with its normal, or the last edge
    with its face normals adds only duplicate separating-axis candidates: the collision result is
    unchanged. Vertex counts must still agree (K hulls of V vertices from the bake).
    """
    ndim = arrays[0].ndim
    target = [max(a.shape[d] for a in arrays) for d in range(ndim)]
    out = []
    for a in arrays:
        pad = [(0, t - n) for n, t in zip(a.shape, target, strict=True)]
        out.append(np.pad(a, pad, mode="edge") if any(p for _, p in pad) else a)
    return out


def _leaves(model: mjx.Model):
    flat, treedef = jax.tree_util.tree_flatten_with_path(model)
    return [(jax.tree_util.keystr(path), leaf) for path, leaf in flat], treedef


def stack_models(
    models: list[mujoco.MjModel], names: list[str] | None = None
) -> tuple[mjx.Model, Any, list[str]]:
    """Stack per-instance models into one MJX model.

    Returns ``(stacked, axes, varying)``: ``stacked`` is instance 0's MJX model whose varying
    leaves carry a leading instance axis, ``axes`` the matching pytree of 0 / None, and
    ``varying`` the leaf paths that were stacked. A leaf whose *shape* differs between instances
    cannot be batched: that is a :class:`DatasetError` naming the instance and the field (a hull
    vertex count that differs); convex face/edge arrays are padded to a common shape
    (:func:`_pad_convex`).
    """
    names = names or [f"instance {i}" for i in range(len(models))]
    puts = [mjx.put_model(m) for m in models]
    base, treedef = _leaves(puts[0])
    others = [_leaves(p)[0] for p in puts[1:]]
    stacked_leaves, axes_leaves, varying = [], [], []
    for j, (path, leaf) in enumerate(base):
        column = [leaf] + [o[j][1] for o in others]
        for i, other in enumerate(others, start=1):
            if other[j][0] != path:
                raise DatasetError(f"{names[i]}: model structure differs from {names[0]} at {path}")
        arrays = [np.asarray(x) for x in column]
        differs = any(a.shape != arrays[0].shape or not np.array_equal(a, arrays[0]) for a in arrays[1:])
        mass_field = any(path == f".{f}" for f in MASS_FIELDS)
        if path in _NOT_BATCHED or not (differs or mass_field):
            stacked_leaves.append(leaf)
            axes_leaves.append(None)
            continue
        if "mesh_convex" in path and not path.endswith(".vert"):
            arrays = _pad_convex(arrays)
        for i, a in enumerate(arrays):
            if a.shape != arrays[0].shape:
                raise DatasetError(
                    f"{names[i]}: model field {path} has shape {a.shape}, {names[0]} has {arrays[0].shape}; "
                    "every instance needs the same hull count and vertex count, vertices in general position"
                )
        stacked_leaves.append(jnp.stack([jnp.asarray(a) for a in arrays]))
        axes_leaves.append(0)
        varying.append(path)
    stacked = jax.tree_util.tree_unflatten(treedef, stacked_leaves)
    axes = jax.tree_util.tree_unflatten(treedef, axes_leaves)
    return stacked, axes, varying


def instance_model(stacked: mjx.Model, axes: Any, instance: jnp.ndarray) -> mjx.Model:
    """The model of one instance (a gather when ``instance`` is batched under vmap)."""
    return jax.tree_util.tree_map(
        lambda leaf, axis: leaf if axis is None else leaf[instance],
        stacked,
        axes,
        is_leaf=lambda x: x is None,
    )


def with_object_mass(
    model: mjx.Model, body: int, dof_adr: int, mass: jnp.ndarray, world_body: int = 0
) -> mjx.Model:
    """Set the object body's mass, scaling its inertia with it (same shape, same density field).

    The solver's inverse weights and ``dof_M0`` of the object's 6 free dofs scale with 1/mass and
    mass respectively (exact for a free body: translation by mass, rotation by the scaled inertia).
    """
    scale = mass / model.body_mass[body]
    dofs = jnp.arange(dof_adr, dof_adr + 6)
    delta = mass - model.body_mass[body]
    return model.replace(
        body_mass=model.body_mass.at[body].set(mass),
        body_subtreemass=model.body_subtreemass.at[body].set(mass).at[world_body].add(delta),
        body_inertia=model.body_inertia.at[body].multiply(scale),
        body_invweight0=model.body_invweight0.at[body].divide(scale),
        dof_invweight0=model.dof_invweight0.at[dofs].divide(scale),
        dof_M0=model.dof_M0.at[dofs].multiply(scale),
    )
