"""Signed distance field on a regular grid, correct in sign for meshes that are not watertight.

Exact point-to-triangle distances and winding numbers for all N^3 voxels cost seconds (libigl:
~1.4 s unsigned + ~1.3 s winding at 64^3 here, mostly for far voxels). The field is piecewise
simple, so we spend exact work only where it matters:

1. band: voxels within about one voxel of the surface (found by rasterising surface samples and
   dilating). They get libigl's exact distance and closest point, signed by fast winding number.
2. elsewhere: the distance to the closest point of the nearest band voxel (a feature transform,
   scipy's EDT with indices). That point lies on the surface, so the value is an upper bound of
   the true distance and is exact whenever the nearest surface point projects into the band near
   the nearest band voxel (the error is measured in the tests against analytic fields).
3. sign away from the band is constant on each connected component of non-band voxels; it is
   read from winding numbers at a few voxels of each component. A component whose samples
   disagree (an open mesh whose hole joins inside and outside) gets winding numbers for every voxel.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import igl
import numpy as np
import trimesh
from scipy import ndimage

from fcg.utils.atomic import atomic_open

SAMPLES_PER_COMPONENT = 32


@dataclass(frozen=True)
class SdfGrid:
    """``sdf[i, j, k]`` is the signed distance (negative inside) at ``origin + (i, j, k) * voxel_size``."""

    sdf: np.ndarray  # float32 [nx, ny, nz]
    origin: np.ndarray  # float64 [3], centre of voxel (0, 0, 0)
    voxel_size: float

    def points(self) -> np.ndarray:
        """Voxel centres, [nx, ny, nz, 3]."""
        axes = [self.origin[a] + self.voxel_size * np.arange(n) for a, n in enumerate(self.sdf.shape)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def grid_for_bounds(
    lo: np.ndarray, hi: np.ndarray, resolution: int, padding: float
) -> tuple[np.ndarray, float, tuple]:
    """(origin, voxel size, shape): ``resolution`` voxels along the longest padded side, cubic voxels,
    the grid centred on the box."""
    lo = np.asarray(lo, float) - padding
    hi = np.asarray(hi, float) + padding
    size = hi - lo
    voxel = float(size.max() / resolution)
    shape = tuple(int(max(1, np.ceil(s / voxel - 1e-9))) for s in size)
    span = np.array(shape) * voxel
    origin = (lo + hi) / 2 - span / 2 + voxel / 2
    return origin, voxel, shape


def _surface_band(
    vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, voxel: float, shape
) -> np.ndarray:
    """Boolean mask of voxels whose cell or a 26-neighbour's cell touches the surface."""
    points = _sample_surface(vertices, faces, spacing=voxel / 3)
    index = np.floor((points - origin) / voxel + 0.5).astype(np.int64)
    index = np.clip(index, 0, np.array(shape) - 1)
    band = np.zeros(shape, bool)
    band[index[:, 0], index[:, 1], index[:, 2]] = True
    return ndimage.binary_dilation(band, structure=np.ones((3, 3, 3), bool))


def _sample_surface(vertices: np.ndarray, faces: np.ndarray, spacing: float) -> np.ndarray:
    """Points on every triangle on a barycentric lattice no coarser than ``spacing``."""
    tri = vertices[faces]
    longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    steps = np.maximum(1, np.ceil(longest / spacing)).astype(np.int64)
    out = [tri.reshape(-1, 3)]
    for n in np.unique(steps):
        if n == 1:
            continue
        sel = tri[steps == n]
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        bary = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], axis=1) / n  # [m, 3]
        out.append(np.einsum("mk,fkd->fmd", bary, sel).reshape(-1, 3))
    return np.concatenate(out)


def compute_sdf(mesh: trimesh.Trimesh, resolution: int = 64, padding: float = 0.03) -> SdfGrid:
    """SDF of ``mesh`` on a padded grid with ``resolution`` voxels along its longest side."""
    vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    origin, voxel, shape = grid_for_bounds(vertices.min(0), vertices.max(0), resolution, padding)
    grid = SdfGrid(np.zeros(shape, np.float32), origin, voxel)
    centres = grid.points()

    band = _surface_band(vertices, faces, origin, voxel, shape)
    band_points = centres[band]
    unsigned, _, closest, _ = igl.signed_distance(
        band_points, vertices, faces, sign_type=igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_UNSIGNED
    )
    inside = np.zeros(shape, bool)
    inside[band] = igl.fast_winding_number(vertices, faces, band_points) > 0.5

    closest_grid = np.zeros(shape + (3,))
    closest_grid[band] = closest
    distance = np.zeros(shape)
    distance[band] = np.abs(unsigned)
    _, nearest = ndimage.distance_transform_edt(~band, return_indices=True)
    far = ~band
    nearest_closest = closest_grid[nearest[0][far], nearest[1][far], nearest[2][far]]
    distance[far] = np.linalg.norm(centres[far] - nearest_closest, axis=1)

    labels, count = ndimage.label(far)
    if count:
        inside |= _sign_components(labels, count, centres, vertices, faces)
    sdf = np.where(inside, -distance, distance).astype(np.float32)
    return SdfGrid(sdf, origin, voxel)


def _sign_components(labels: np.ndarray, count: int, centres: np.ndarray, vertices, faces) -> np.ndarray:
    """Inside mask for non-band voxels: one winding-number vote per component, or all voxels of a
    component whose votes disagree."""
    inside = np.zeros(labels.shape, bool)
    rng = np.random.default_rng(0)
    flat = labels.ravel()
    order = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[order], np.arange(1, count + 2))
    flat_centres = centres.reshape(-1, 3)
    for c in range(count):
        members = order[starts[c] : starts[c + 1]]
        pick = (
            members
            if len(members) <= SAMPLES_PER_COMPONENT
            else rng.choice(members, SAMPLES_PER_COMPONENT, replace=False)
        )
        votes = igl.fast_winding_number(vertices, faces, flat_centres[pick]) > 0.5
        if votes.all():
            inside.ravel()[members] = True
        elif votes.any():
            inside.ravel()[members] = igl.fast_winding_number(vertices, faces, flat_centres[members]) > 0.5
    return inside


def save_sdf(path: str | Path, grid: SdfGrid) -> None:
    with atomic_open(path, "wb") as handle:
        np.savez_compressed(
            handle,
            sdf=grid.sdf.astype(np.float32),
            origin=grid.origin.astype(np.float64),
            voxel_size=np.float64(grid.voxel_size),
        )


def load_sdf(path: str | Path) -> SdfGrid:
    with np.load(path) as data:
        return SdfGrid(data["sdf"], data["origin"], float(data["voxel_size"]))
