"""The batchable collision form: exactly K convex hulls of exactly V vertices, in general position.

MJX specialises convex collision per mesh shape, so every object must present hulls of one shape
(NOTES.md). With V points in general position (no 4 coplanar) and all of them extreme, the hull is
a triangulated polytope with F = 2V - 4 faces and E = 3V - 6 edges, the same for every hull of every
object. CoACD's hulls are brought to that form:

- more than K hulls: merge the pair whose joint hull adds the least volume, repeatedly;
- fewer than K: split the largest hull by a plane through its centroid, normal to its longest axis;
- each hull to V vertices: too many, the corners of its polygons on the object's resting planes
  (flat faces of the object's hull under its centre of mass: where it stands or lies on a table),
  then the vertices that grow the hull's volume most, greedily; too few, face centroids
  pushed slightly outward; then a tiny deterministic jitter for general position, verified with
  scipy's ConvexHull after rounding to float32.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import igl
import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError, cKDTree

from fcg.errors import DatasetError
from fcg.utils.atomic import atomic_open

JITTER = 2e-4  # of the hull's extent: ~20 um on a 10 cm hull; far above float32 round-off
PUSH_OUT = 2e-3  # of the hull's extent, for points added on a face
FLAT_FACE_FRACTION = 0.02  # of the object hull's surface: a smaller flat face is no resting face
FLAT_TOLERANCE = 1e-3  # of the hull's extent: corners this close to a face's plane belong to it
FACE_CORNERS = 6  # corners kept per flat face at most: a hexagon keeps 83 % of a disc's area
FACE_AREA_KEPT = 0.9  # fewer corners where they cover this much of the face (a rectangle: 4)
# outward normals, object frame, of the faces the env's starts put on the table: upright (z up) and
# on the left / right side (roll -90 / +90 deg about x: +y / -y down); their polygons come first
START_FACES_DOWN = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
MIN_MARGIN = 1e-5  # of the extent: every vertex at least this far off every face plane it is not on


def hull_volume(points: np.ndarray) -> float:
    try:
        return float(ConvexHull(points).volume)
    except QhullError:
        return 0.0


def _covers(points: np.ndarray, keep_out: np.ndarray) -> bool:
    """True if the convex hull of ``points`` contains any of the ``keep_out`` points."""
    if len(keep_out) == 0:
        return False
    eq = ConvexHull(points).equations
    return bool(((keep_out @ eq[:, :3].T + eq[:, 3]) <= 0).all(axis=1).any())


def merge_to(hulls: list[np.ndarray], count: int, keep_out: np.ndarray | None = None) -> list[np.ndarray]:
    """Merge hulls pairwise, cheapest added volume first, until ``count`` remain.

    A merge whose hull would cover a ``keep_out`` point (a functional opening such as a mug
    handle's hole, where fingers must pass) is taken only when every remaining merge would.
    """
    hulls = [np.asarray(h, float) for h in hulls]
    keep_out = np.zeros((0, 3)) if keep_out is None else np.asarray(keep_out, float).reshape(-1, 3)
    volumes = [hull_volume(h) for h in hulls]
    while len(hulls) > count:
        best, pair = (True, np.inf), (0, 1)
        for i in range(len(hulls)):
            for j in range(i + 1, len(hulls)):
                joint = np.vstack([hulls[i], hulls[j]])
                cost = (_covers(joint, keep_out), hull_volume(joint) - volumes[i] - volumes[j])
                if cost < best:
                    best, pair = cost, (i, j)
        i, j = pair
        merged = np.vstack([hulls[i], hulls[j]])
        merged = merged[ConvexHull(merged).vertices]
        hulls = [h for k, h in enumerate(hulls) if k not in pair] + [merged]
        volumes = [v for k, v in enumerate(volumes) if k not in pair] + [hull_volume(merged)]
    return hulls


def split_hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cut a convex hull in two by the plane through its centroid normal to its longest (principal) axis."""
    hull = ConvexHull(points)
    vertices = points[hull.vertices]
    centroid = vertices.mean(axis=0)
    _, _, axes = np.linalg.svd(vertices - centroid, full_matrices=False)
    normal = axes[0]
    side = (points - centroid) @ normal
    edges = np.concatenate([hull.simplices[:, [0, 1]], hull.simplices[:, [1, 2]], hull.simplices[:, [2, 0]]])
    a, b = side[edges[:, 0]], side[edges[:, 1]]
    crossing = (a * b) < 0
    t = (a[crossing] / (a[crossing] - b[crossing]))[:, None]
    section = points[edges[crossing, 0]] + t * (points[edges[crossing, 1]] - points[edges[crossing, 0]])
    return np.vstack([points[side > 0], section]), np.vstack([points[side < 0], section])


def split_to(hulls: list[np.ndarray], count: int) -> list[np.ndarray]:
    """Split the largest hull until ``count`` exist."""
    hulls = [np.asarray(h, float) for h in hulls]
    while len(hulls) < count:
        largest = int(np.argmax([hull_volume(h) for h in hulls]))
        hulls = hulls[:largest] + list(split_hull(hulls[largest])) + hulls[largest + 1 :]
    return hulls


def _affine_distance(points: np.ndarray, chosen: list[int]) -> np.ndarray:
    """[n] distance of each point from the affine span of ``points[chosen]``."""
    offsets = points - points[chosen[0]]
    if len(chosen) > 1:
        _, singular, basis = np.linalg.svd(points[chosen[1:]] - points[chosen[0]], full_matrices=False)
        basis = basis[singular > 1e-12 * max(float(singular[0]), 1e-300)]
        offsets = offsets - (offsets @ basis.T) @ basis
    return np.linalg.norm(offsets, axis=1)


def _facet_measures(points: np.ndarray, simplices: np.ndarray) -> np.ndarray:
    """Length of each hull edge (2-D) or area of each hull triangle (3-D)."""
    corners = points[simplices]
    if points.shape[1] == 2:
        return np.linalg.norm(corners[:, 1] - corners[:, 0], axis=1)
    return 0.5 * np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )


def max_volume_indices(points: np.ndarray, count: int, start: Sequence[int] = ()) -> list[int]:
    """Indices of ``count`` of ``points`` (2-D or 3-D) chosen greedily for the largest hull (deterministic).

    From ``start`` (default: the point farthest from the centroid), points farthest from the
    affine span are added until the chosen ones span the space; then, one at a time, the point
    whose addition grows the hull most. A point outside a convex hull adds exactly the pyramids
    from it to the facets it sees (sum of facet measure * height / dimension), so each step is one
    hull and a matrix product. Unlike a farthest-point spread, this keeps the hull's corners.
    """
    points = np.asarray(points, float)
    dims = points.shape[1]
    chosen = list(start) or [int(np.argmax(np.linalg.norm(points - points.mean(0), axis=1)))]
    tolerance = 1e-9 * float(np.ptp(points, axis=0).max())
    while len(chosen) < count and (distance := _affine_distance(points, chosen)).max() > tolerance:
        chosen.append(int(np.argmax(distance)))  # not yet spanning the space
    while len(chosen) < count:
        hull = ConvexHull(points[chosen])
        height = points @ hull.equations[:, :-1].T + hull.equations[:, -1]  # [n, F], > 0: facet seen
        gain = (np.clip(height, 0, None) * _facet_measures(points[chosen], hull.simplices)).sum(axis=1) / dims
        gain[chosen] = -1.0
        chosen.append(int(np.argmax(gain)))
    return chosen


def flat_faces(
    points: np.ndarray, min_fraction: float = FLAT_FACE_FRACTION
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(plane [4]: outward normal, offset; vertex indices) of each flat face of the hull holding at
    least ``min_fraction`` of its surface, largest first.

    A face gathers the hull triangles whose corners lie within ``FLAT_TOLERANCE`` (of the extent)
    of the plane of its largest triangle: qhull triangulates a flat base into many triangles.
    """
    hull = ConvexHull(points)
    extent = float(np.ptp(points, axis=0).max())
    area = _facet_measures(points, hull.simplices)
    corners = points[hull.simplices]  # [F, 3, 3]
    free = np.ones(len(area), bool)
    faces = []
    while free.any():
        seed = int(np.argmax(np.where(free, area, -1.0)))
        offsets = np.abs(corners @ hull.equations[seed, :3] + hull.equations[seed, 3]).max(axis=1)
        same = free & (offsets < FLAT_TOLERANCE * extent)
        same &= hull.equations[:, :3] @ hull.equations[seed, :3] > 0.99
        free &= ~same
        if area[same].sum() >= min_fraction * area.sum():
            faces.append((float(area[same].sum()), hull.equations[seed], np.unique(hull.simplices[same])))
    return [(plane, face) for _, plane, face in sorted(faces, key=lambda item: -item[0])]


def _plane_coordinates(points: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """[n, 2] coordinates of ``points`` projected into ``plane`` (any fixed in-plane basis)."""
    normal = plane[:3]
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    first = np.cross(normal, helper)
    first /= np.linalg.norm(first)
    return np.stack([points @ first, points @ np.cross(normal, first)], axis=1)


def _polygon_contains(polygon: np.ndarray, point: np.ndarray) -> bool:
    eq = ConvexHull(polygon).equations
    return bool((eq[:, :2] @ point + eq[:, 2] < 0).all())


def resting_planes(hulls: list[np.ndarray]) -> np.ndarray:
    """[P, 4] planes the object can rest on: flat faces of the convex hull of all its hulls over
    which its centre of mass (uniform density over the hulls) lies; those the env's starts put on
    the table first (``START_FACES_DOWN``), then the others, each group largest first."""
    solids = [trimesh.convex.convex_hull(np.asarray(h, float)) for h in hulls]
    volumes = np.array([solid.volume for solid in solids])
    centre = (np.array([solid.center_mass for solid in solids]) * volumes[:, None]).sum(0) / volumes.sum()
    points = np.vstack([solid.vertices for solid in solids])
    planes = [
        plane for plane, face in flat_faces(points)
        if _polygon_contains(_plane_coordinates(points[face], plane), _plane_coordinates(centre[None], plane)[0])
    ]  # fmt: skip
    planes = np.array(planes).reshape(-1, 4)
    alignment = planes[:, :3] @ START_FACES_DOWN.T > 0.95  # [P, 3]
    rank = np.where(alignment.any(axis=1), np.argmax(alignment, axis=1), len(START_FACES_DOWN))
    return planes[np.argsort(rank, kind="stable")]


def face_corners(points: np.ndarray, face: np.ndarray, plane: np.ndarray) -> list[int]:
    """Indices of the corners of one flat face, in the order of a greedy largest polygon, up to
    ``FACE_CORNERS`` and no more than needed to cover ``FACE_AREA_KEPT`` of the face."""
    in_plane = _plane_coordinates(points[face], plane)
    order = max_volume_indices(in_plane, min(FACE_CORNERS, len(face)))
    full = ConvexHull(in_plane).volume  # an area in 2-D
    for count in range(3, len(order) + 1):
        if ConvexHull(in_plane[order[:count]]).volume >= FACE_AREA_KEPT * full:
            return [int(face[k]) for k in order[:count]]
    return [int(face[k]) for k in order]


def hull_subset(points: np.ndarray, count: int, planes: np.ndarray) -> np.ndarray:
    """``count`` hull vertices that keep where the object rests on a table, then the hull's volume.

    Where the hull has a polygon on one of the object's resting ``planes`` (its base, the flat
    side it lies on), that polygon's corners are taken, in turns over the planes (in their order),
    a quadrilateral of each before any fifth corner, using at most half the budget; the rest are
    added for the largest volume.
    """
    points = np.asarray(points, float)
    extent = float(np.ptp(points, axis=0).max())
    corner_lists = []
    for plane in planes:
        on = np.flatnonzero(np.abs(points @ plane[:3] + plane[3]) < FLAT_TOLERANCE * extent)
        if (
            len(on) >= 3
            and _affine_distance(_plane_coordinates(points[on], plane), [0, 1]).max() > 1e-3 * extent
        ):
            corner_lists.append(face_corners(points, on, plane))
    seeds: list[int] = []
    for turn in range(FACE_CORNERS - 3):
        for corners in corner_lists:
            # a face's first four corners come in one turn: a quadrilateral (a rectangle, 64 % of
            # a disc) before the next face's, then one more corner each turn
            for corner in corners[:4] if turn == 0 else corners[turn + 3 : turn + 4]:
                if corner not in seeds and len(seeds) < count // 2:
                    seeds.append(corner)
    return points[max_volume_indices(points, count, seeds)]


def _augment(points: np.ndarray, count: int, extent: float) -> np.ndarray:
    """Add the centroid of the largest hull face, pushed outward, until there are ``count`` points."""
    points = points.copy()
    while len(points) < count:
        hull = ConvexHull(points)
        tri = points[hull.simplices]
        area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        face = int(np.argmax(area))
        points = np.vstack([points, tri[face].mean(0) + PUSH_OUT * extent * hull.equations[face, :3]])
    return points


def general_position_margin(points: np.ndarray) -> tuple[int, int, float]:
    """(hull vertices, hull faces, smallest distance of a vertex to a face plane it is not on)."""
    hull = ConvexHull(points)
    distance = points @ hull.equations[:, :3].T + hull.equations[:, 3]  # [n, F], <= 0 inside
    on_face = np.zeros_like(distance, bool)
    on_face[hull.simplices, np.arange(len(hull.simplices))[:, None]] = True
    margin = float(-distance[~on_face].max()) if (~on_face).any() else np.inf
    return len(hull.vertices), len(hull.simplices), margin


def to_fixed_vertices(
    points: np.ndarray, count: int, seed: int = 0, planes: np.ndarray | None = None
) -> np.ndarray:
    """Exactly ``count`` points, all extreme and in general position, spanning about the same hull;
    ``planes``: the object's resting planes (:func:`resting_planes`), whose polygons are kept."""
    points = np.asarray(points, float)
    points = points[ConvexHull(points).vertices]
    extent = float(np.ptp(points, axis=0).max())
    rng = np.random.default_rng(seed)
    for _ in range(20):
        if len(points) > count:
            points = hull_subset(points, count, np.zeros((0, 4)) if planes is None else planes)
        elif len(points) < count:
            points = _augment(points, count, extent)
        jittered = (points + rng.uniform(-1, 1, points.shape) * JITTER * extent).astype(np.float32)
        n_vertices, n_faces, margin = general_position_margin(jittered.astype(np.float64))
        if n_vertices == count and n_faces == 2 * count - 4 and margin > MIN_MARGIN * extent:
            return jittered
        hull = ConvexHull(jittered.astype(np.float64))
        points = jittered.astype(np.float64)[hull.vertices]  # drop points that fell inside, refill
    raise DatasetError(f"could not bring a hull to {count} vertices in general position")


def batchable_hulls(
    hulls: list[np.ndarray], hulls_per_object: int, vertices_per_hull: int, keep_out: np.ndarray | None = None
) -> np.ndarray:
    """CoACD's hulls -> float32 [K, V, 3] (see the module docstring); ``keep_out``: see ``merge_to``."""
    hulls = [h for h in hulls if len(h) >= 4 and hull_volume(h) > 0]
    if not hulls:
        raise DatasetError("no hull with volume to build collision shapes from")
    planes = resting_planes(hulls)
    hulls = merge_to(hulls, hulls_per_object, keep_out)
    hulls = split_to(hulls, hulls_per_object)
    hulls = sorted(hulls, key=lambda h: tuple(np.round(h.mean(0), 6)))  # stable order, independent of CoACD's
    return np.stack(
        [to_fixed_vertices(h, vertices_per_hull, seed=k, planes=planes) for k, h in enumerate(hulls)]
    )


def check_batchable(hulls: np.ndarray, hulls_per_object: int, vertices_per_hull: int) -> list[str]:
    """Problems with a [K, V, 3] hull array (empty list: fine). Used by tests and ``validate``."""
    problems = []
    if hulls.shape != (hulls_per_object, vertices_per_hull, 3):
        return [f"hulls shape {hulls.shape}, expected {(hulls_per_object, vertices_per_hull, 3)}"]
    if not np.isfinite(hulls).all():
        return ["hulls contain NaN or infinite coordinates"]
    for k, h in enumerate(hulls.astype(np.float64)):
        try:
            n_vertices, n_faces, margin = general_position_margin(h)
        except QhullError:
            problems.append(f"hull {k} is degenerate")
            continue
        extent = float(np.ptp(h, axis=0).max())
        if n_vertices != vertices_per_hull or n_faces != 2 * vertices_per_hull - 4:
            problems.append(
                f"hull {k}: {n_vertices} vertices and {n_faces} faces, expected {vertices_per_hull} and {2 * vertices_per_hull - 4}"
            )
        elif margin <= MIN_MARGIN * extent:
            problems.append(f"hull {k}: 4 vertices nearly coplanar (margin {margin:.2e} m)")
    return problems


def save_collision(path: str | Path, hulls: np.ndarray) -> None:
    with atomic_open(path, "wb") as handle:
        np.savez_compressed(handle, hulls=hulls.astype(np.float32))


def load_collision(path: str | Path) -> np.ndarray:
    with np.load(path) as data:
        return data["hulls"]


# --------------------------------------------------------------------------- fidelity


def inside_hulls(points: np.ndarray, hulls: np.ndarray) -> np.ndarray:
    """[n] bool: inside the union of convex hulls (half-space test per hull)."""
    inside = np.zeros(len(points), bool)
    for h in hulls:
        eq = ConvexHull(np.asarray(h, np.float64)).equations
        inside |= (points @ eq[:, :3].T + eq[:, 3] <= 0).all(axis=1)
    return inside


def inside_mesh(points: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """[n] bool by fast winding number: robust for meshes that are not watertight."""
    return (
        igl.fast_winding_number(
            np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64), points
        )
        > 0.5
    )


def hull_meshes(hulls: np.ndarray) -> list[trimesh.Trimesh]:
    return [trimesh.convex.convex_hull(np.asarray(h, np.float64)) for h in hulls]


def fidelity(mesh: trimesh.Trimesh, hulls: np.ndarray, samples: int = 200_000, seed: int = 0) -> dict:
    """How well the hull union stands in for the mesh.

    - ``volume_iou``: |mesh ∩ hulls| / |mesh ∪ hulls| from uniform samples in the joint bounding box
      (inside the mesh by winding number, inside the hulls by half-spaces).
    - surface distance, metres: from mesh-surface samples to the union's surface and back; mean
      and 95th percentile of each direction. Mesh points outside the union use the exact distance
      to the nearest hull; those inside use the nearest sample of the union's surface.
    """
    rng = np.random.default_rng(seed)
    flat = hulls.reshape(-1, 3).astype(np.float64)
    lo = np.minimum(mesh.bounds[0], flat.min(0))
    hi = np.maximum(mesh.bounds[1], flat.max(0))
    points = rng.uniform(lo, hi, size=(samples, 3))
    in_mesh, in_hulls = inside_mesh(points, mesh), inside_hulls(points, hulls)
    union = np.count_nonzero(in_mesh | in_hulls)
    iou = np.count_nonzero(in_mesh & in_hulls) / union if union else 0.0

    surface_count = 20_000
    parts = hull_meshes(hulls)
    hull_mesh = trimesh.util.concatenate(parts)
    mesh_points, _ = trimesh.sample.sample_surface(mesh, surface_count, seed=seed)
    hull_points, hull_faces = trimesh.sample.sample_surface(hull_mesh, surface_count * 2, seed=seed)
    # keep only hull-surface samples on the union's boundary: not strictly inside another hull
    owner = np.repeat(np.arange(len(parts)), [len(p.faces) for p in parts])[hull_faces]
    on_boundary = np.ones(len(hull_points), bool)
    for k, h in enumerate(hulls):
        eq = ConvexHull(h.astype(np.float64)).equations
        strictly = (hull_points @ eq[:, :3].T + eq[:, 3] < -1e-6).all(axis=1)
        on_boundary &= ~(strictly & (owner != k))
    boundary_points = hull_points[on_boundary]

    outside = ~inside_hulls(mesh_points, hulls)
    to_hulls = np.empty(len(mesh_points))
    if outside.any():
        d, _, _, _ = igl.signed_distance(
            mesh_points[outside], np.asarray(hull_mesh.vertices, np.float64), np.asarray(hull_mesh.faces, np.int64),
            sign_type=igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_UNSIGNED,
        )  # fmt: skip
        to_hulls[outside] = np.abs(d)
    if (~outside).any():
        to_hulls[~outside] = cKDTree(boundary_points).query(mesh_points[~outside])[0]
    d_back, _, _, _ = igl.signed_distance(
        boundary_points, np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64),
        sign_type=igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_UNSIGNED,
    )  # fmt: skip
    to_mesh = np.abs(d_back)
    return {
        "volume_iou": round(float(iou), 4),
        "mesh_to_hulls_mean_m": round(float(to_hulls.mean()), 5),
        "mesh_to_hulls_p95_m": round(float(np.percentile(to_hulls, 95)), 5),
        "hulls_to_mesh_mean_m": round(float(to_mesh.mean()), 5),
        "hulls_to_mesh_p95_m": round(float(np.percentile(to_mesh, 95)), 5),
        "mesh_volume_m3": float(np.prod(hi - lo) * in_mesh.mean()),
        "hulls_volume_m3": float(np.prod(hi - lo) * in_hulls.mean()),
    }
