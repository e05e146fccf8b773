"""Procedural, seeded generators for the three categories (drill, spray bottle, mug).

``generate(category, index, seed)`` builds one watertight instance with CSG (manifold3d) and
returns it in the object frame (docs/architecture.md): origin at the centre of the axis-aligned
bounding box, z up, x towards the tool tip (for a mug the handle is at -x), metres. Its random
stream is seeded by ``(seed, category, index)`` alone, so instance k never depends on k - 1 and
the same triple always gives a byte-identical mesh. docs/dataset-generators.md lists what each
category varies and what its functional parts mean.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
import trimesh

from fcg.errors import DatasetError

from . import csg, drill, mug, spray_bottle

CATEGORIES = ("drill", "spray_bottle", "mug")
_BUILDERS = {"drill": drill.build, "spray_bottle": spray_bottle.build, "mug": mug.build}


@dataclass(frozen=True)
class GeneratedObject:
    category: str
    instance_id: str
    seed: int
    mesh: trimesh.Trimesh
    parts: dict[str, list[float] | float]  # points/unit vectors as [x, y, z]; heights (z) as floats
    params: dict[str, float]


def instance_id(category: str, index: int) -> str:
    return f"{category}_{index:03d}"


def rng_for(category: str, index: int, seed: int) -> np.random.Generator:
    """The random stream of one instance: a function of (seed, category, index) only."""
    return np.random.default_rng(
        np.random.SeedSequence([int(seed), zlib.crc32(category.encode()), int(index)])
    )


def generate(category: str, index: int, seed: int = 0) -> GeneratedObject:
    if category not in _BUILDERS:
        raise DatasetError(f"unknown category {category!r}; expected one of {', '.join(CATEGORIES)}")
    if index < 0 or seed < 0:
        raise DatasetError(f"{category}: index and seed must be >= 0, got index={index}, seed={seed}")
    built = _BUILDERS[category](rng_for(category, index, seed))
    mesh = csg.to_trimesh(built.solid)
    offset = -(mesh.bounds[0] + mesh.bounds[1]) / 2.0
    mesh.apply_translation(offset)
    parts: dict[str, list[float] | float] = {}
    for name, point in built.points.items():
        parts[name] = [float(v) for v in np.asarray(point) + offset]
    for name, direction in built.directions.items():
        d = np.asarray(direction, dtype=np.float64)
        parts[name] = [float(v) for v in d / np.linalg.norm(d)]
    for name, z in built.heights.items():
        parts[name] = float(z + offset[2])
    return GeneratedObject(
        category=category,
        instance_id=instance_id(category, index),
        seed=int(seed),
        mesh=mesh,
        parts=parts,
        params=dict(built.params),
    )


__all__ = ["CATEGORIES", "GeneratedObject", "generate", "instance_id"]
