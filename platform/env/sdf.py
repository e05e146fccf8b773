"""Signed distances from each env's own pre-baked object SDF grid (trilinear, in JAX).

All instances' grids are padded to one array ``[N, nx, ny, nz]`` and indexed by the env's
instance id; each keeps its own origin, voxel size and grid shape, so padding is never read.
Negative inside the object (docs/architecture.md). A point outside the grid box is clamped to the
box and the distance from the point to the box is added: far points stay positive and grow
monotonically with distance, so differential terms (r_reach) keep a useful gradient.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from fcg.errors import DatasetError


class SdfBank(NamedTuple):
    grid: jnp.ndarray  # [N, nx, ny, nz] float32, padded per instance
    origin: jnp.ndarray  # [N, 3] centre of voxel (0, 0, 0), object frame
    voxel: jnp.ndarray  # [N] voxel edge length
    shape: jnp.ndarray  # [N, 3] int32, each instance's own grid shape


def stack_sdfs(
    grids: list[np.ndarray], origins: list[np.ndarray], voxels: list[float], names=None
) -> SdfBank:
    """Pad per-instance grids to one array. ``names`` label instances in error messages."""
    names = names or [f"instance {i}" for i in range(len(grids))]
    for grid, name in zip(grids, names, strict=True):
        if grid.ndim != 3 or min(grid.shape) < 2:
            raise DatasetError(f"{name}: sdf must be a 3-D grid with >= 2 voxels per axis, got {grid.shape}")
        if not np.all(np.isfinite(grid)):
            raise DatasetError(f"{name}: sdf holds non-finite values")
    for voxel, name in zip(voxels, names, strict=True):
        if not float(voxel) > 0:
            raise DatasetError(f"{name}: sdf voxel_size must be > 0, got {voxel}")
    dims = np.array([g.shape for g in grids], dtype=np.int32)
    full = np.zeros((len(grids), *dims.max(axis=0)), dtype=np.float32)
    for i, grid in enumerate(grids):
        full[i, : grid.shape[0], : grid.shape[1], : grid.shape[2]] = grid
    return SdfBank(
        grid=jnp.asarray(full),
        origin=jnp.asarray(np.asarray(origins, dtype=np.float32).reshape(-1, 3)),
        voxel=jnp.asarray(np.asarray(voxels, dtype=np.float32).reshape(-1)),
        shape=jnp.asarray(dims),
    )


def sdf_query(bank: SdfBank, instance: jnp.ndarray, points: jnp.ndarray) -> jnp.ndarray:
    """Signed distance of ``points [P, 3]`` (object frame) to instance ``instance`` (scalar int).

    The 8 corners are gathered from the flattened bank by one index each: ``bank.grid[instance]``
    would, under the env's vmap, copy each env's whole grid before the lookup (64 x 28 x 64 floats
    per env and query for the default dataset)."""
    nx, ny, nz = bank.grid.shape[1:]
    flat = bank.grid.reshape(-1)
    origin = bank.origin[instance]
    voxel = bank.voxel[instance]
    top = (bank.shape[instance] - 1).astype(points.dtype)
    coord = (points - origin) / voxel  # continuous voxel coordinates
    clamped = jnp.clip(coord, 0.0, top)
    outside = jnp.linalg.norm(coord - clamped, axis=-1) * voxel
    lower = jnp.clip(jnp.floor(clamped), 0.0, jnp.maximum(top - 1.0, 0.0)).astype(jnp.int32)
    frac = clamped - lower
    base = instance * (nx * ny * nz) + lower[..., 0] * (ny * nz) + lower[..., 1] * nz + lower[..., 2]
    value = jnp.zeros(points.shape[:-1], points.dtype)
    for dx in (0, 1):
        wx = frac[..., 0] if dx else 1.0 - frac[..., 0]
        for dy in (0, 1):
            wy = frac[..., 1] if dy else 1.0 - frac[..., 1]
            for dz in (0, 1):
                wz = frac[..., 2] if dz else 1.0 - frac[..., 2]
                corner = flat[base + dx * (ny * nz) + dy * nz + dz]
                value = value + wx * wy * wz * corner
    return value + outside
