"""Small CSG building blocks over manifold3d shared by the category generators.

Every constructor takes its tessellation explicitly (no manifold3d global state), so a shape
depends only on its arguments and the generators stay deterministic. Results are closed
two-manifolds by construction; :func:`to_trimesh` converts the final union for the pipeline.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh
from manifold3d import CrossSection, Manifold, OpType

Array = np.ndarray


def union(parts: Sequence[Manifold]) -> Manifold:
    return Manifold.batch_boolean(list(parts), OpType.Add)


def ellipsoid(center: Sequence[float], radii: Sequence[float], segments: int = 16) -> Manifold:
    return Manifold.sphere(1.0, segments).scale(tuple(float(r) for r in radii)).translate(tuple(center))


def hull_of_points(points: Array) -> Manifold:
    return Manifold.hull_points(np.asarray(points, dtype=np.float64))


def tube(path: Array, radii: Array, segments: int = 16) -> Manifold:
    """A swept tube: the union of convex hulls of consecutive axis-aligned ellipsoids on ``path``.

    ``radii`` is ``[3]`` (the same for every point) or ``[N, 3]``. Hulling neighbours keeps each
    piece convex, so the union follows curved paths without gaps.
    """
    path = np.asarray(path, dtype=np.float64)
    radii = np.broadcast_to(np.asarray(radii, dtype=np.float64), path.shape)
    balls = [ellipsoid(p, r, segments) for p, r in zip(path, radii, strict=True)]
    return union([Manifold.batch_hull([a, b]) for a, b in zip(balls[:-1], balls[1:], strict=True)])


def rounded_box(lo: Sequence[float], hi: Sequence[float], radius: float, segments: int = 16) -> Manifold:
    """Axis-aligned box ``[lo, hi]`` with every edge and corner rounded by ``radius``."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if np.any(hi - lo <= 2 * radius):
        raise ValueError(f"rounded_box: radius {radius} too large for size {hi - lo}")
    corners = [
        ellipsoid([x, y, z], [radius] * 3, segments)
        for x in (lo[0] + radius, hi[0] - radius)
        for y in (lo[1] + radius, hi[1] - radius)
        for z in (lo[2] + radius, hi[2] - radius)
    ]
    return Manifold.batch_hull(corners)


def cylinder_z(z0: float, z1: float, r0: float, r1: float, segments: int, x: float = 0.0, y: float = 0.0):
    """Cylinder (cone for r0 != r1) along +z from z0 to z1, axis through (x, y)."""
    return Manifold.cylinder(z1 - z0, r0, r1, segments).translate((x, y, z0))


def cylinder_x(x0: float, x1: float, r0: float, r1: float, segments: int, y: float = 0.0, z: float = 0.0):
    """Cylinder (cone for r0 != r1) along +x from x0 to x1, axis through (y, z)."""
    return Manifold.cylinder(x1 - x0, r0, r1, segments).rotate((0.0, 90.0, 0.0)).translate((x0, y, z))


def revolve_z(profile_rz: Array, segments: int) -> Manifold:
    """Solid of revolution about +z of a closed ``(r, z)`` polygon with ``r >= 0``."""
    return CrossSection([np.asarray(profile_rz, dtype=np.float64)]).revolve(segments)


def revolve_x(profile_ru: Array, segments: int) -> Manifold:
    """Solid of revolution about +x of a closed ``(r, u)`` polygon, ``u`` the coordinate along x."""
    return revolve_z(profile_ru, segments).rotate((0.0, 90.0, 0.0))


def superellipse(half_x: float, half_y: float, exponent: float, n: int) -> Array:
    """``n`` points of ``|x/a|^p + |y/b|^p = 1`` counter-clockwise: p = 2 is an ellipse, p -> inf a box."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    e = 2.0 / exponent
    return np.stack([half_x * np.sign(c) * np.abs(c) ** e, half_y * np.sign(s) * np.abs(s) ** e], axis=1)


def extrude_profile(profile_2d: Array, thickness: float, frame: Array, origin: Sequence[float]) -> Manifold:
    """Extrude a 2D polygon ``(u, v)`` symmetrically by ``thickness`` along its normal, then place it.

    ``frame`` is a 3x3 matrix whose columns are the world directions of the local u, v and
    extrusion axes (must be a rotation).
    """
    section = CrossSection([np.asarray(profile_2d, dtype=np.float64)])
    if section.area() <= 0.0:
        raise ValueError("extrude_profile: the outline must be counter-clockwise and non-degenerate")
    solid = section.extrude(thickness)
    solid = solid.translate((0.0, 0.0, -thickness / 2.0))
    return transform(solid, np.asarray(frame, float), origin)


def transform(solid: Manifold, linear: Array, offset: Sequence[float]) -> Manifold:
    """Apply ``x -> linear @ x + offset``."""
    return solid.transform(np.column_stack([np.asarray(linear, float), np.asarray(offset, float)]))


def rounded_rect(u0: float, u1: float, v0: float, v1: float, radius: float, per_corner: int = 6) -> Array:
    """Counter-clockwise outline of the rectangle ``[u0, u1] x [v0, v1]`` with rounded corners."""
    centres = [
        (u1 - radius, v0 + radius),
        (u1 - radius, v1 - radius),
        (u0 + radius, v1 - radius),
        (u0 + radius, v0 + radius),
    ]
    points = []
    for k, (cu, cv) in enumerate(centres):
        a = np.linspace(-np.pi / 2 + k * np.pi / 2, k * np.pi / 2, per_corner)
        points.append(np.stack([cu + radius * np.cos(a), cv + radius * np.sin(a)], axis=1))
    return np.concatenate(points)


def to_trimesh(solid: Manifold) -> trimesh.Trimesh:
    if solid.status().name != "NoError" or solid.is_empty():
        raise RuntimeError(f"CSG produced an invalid solid: {solid.status()}")
    mesh = solid.to_mesh64()
    vertices = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=True)
