"""Signed distances from a baked ``sdf.npz`` grid (docs/architecture.md), trilinear, in numpy.

The viewer only needs a few hundred lookups per GUI update, so plain numpy is enough here; the
env has its own JAX lookup.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fcg.errors import DatasetError


@dataclass(frozen=True)
class SdfGrid:
    sdf: np.ndarray  # [nx, ny, nz], negative inside
    origin: np.ndarray  # [3] centre of voxel (0, 0, 0)
    voxel_size: float

    @classmethod
    def load(cls, path: str | Path) -> SdfGrid:
        path = Path(path)
        try:
            with np.load(path) as z:
                sdf, origin, voxel = (
                    np.asarray(z["sdf"], dtype=np.float64),
                    np.asarray(z["origin"], dtype=np.float64),
                    float(z["voxel_size"]),
                )
        except (OSError, KeyError, ValueError) as exc:
            raise DatasetError(f"{path}: not a readable SDF grid ({exc})") from exc
        if sdf.ndim != 3 or min(sdf.shape) < 2 or origin.shape != (3,) or not voxel > 0:
            raise DatasetError(f"{path}: sdf must be [nx, ny, nz] (each >= 2), origin [3], voxel_size > 0")
        return cls(sdf, origin, voxel)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Signed distance at ``points [N, 3]`` (object frame). Outside the grid: the value at the
        nearest grid point plus the distance to the grid (positive, never an underestimate of being outside)."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        upper = np.array(self.sdf.shape) - 1
        g = (points - self.origin) / self.voxel_size
        gc = np.clip(g, 0, upper)
        outside = np.linalg.norm((g - gc) * self.voxel_size, axis=1)
        i0 = np.minimum(np.floor(gc).astype(np.int64), upper - 1)
        t = gc - i0
        value = np.zeros(len(points))
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    w = (
                        (t[:, 0] if dx else 1 - t[:, 0])
                        * (t[:, 1] if dy else 1 - t[:, 1])
                        * (t[:, 2] if dz else 1 - t[:, 2])
                    )
                    value += w * self.sdf[i0[:, 0] + dx, i0[:, 1] + dy, i0[:, 2] + dz]
        return value + outside
