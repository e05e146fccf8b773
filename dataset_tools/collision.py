"""The batchable collision form: exactly K convex hulls of exactly V vertices, in general position.

MJX specialises convex collision per mesh shape, so every object must present hulls of one shape
(NOTES.md). With V points in general position (no 4 coplanar) and all of them extreme, the hull is
a triangulated polytope with F = 2V - 4 faces and E = 3V - 6 edges, the same for every hull of every
object. CoACD's hulls are brought to that form:

- functional openings (keep-out points, e.g. a mug handle's hole): CoACD's hulls that cover the
  opening's free space (:func:`opening_points`) are cut into pieces rebuilt from the solid they
  hold until they cover none (:func:`open_pieces`); objects without keep-out points skip this;
- more than K hulls: merge the pair whose joint hull adds the least volume, opening space it
  newly covers counted ``OPENING_WEIGHT`` times, repeatedly;
- fewer than K: split the largest hull by a plane through its centroid, normal to its longest axis;
- each hull to V vertices: too many, the corners of its polygons on the object's resting planes
  (flat faces of the object's hull under its centre of mass: where it stands or lies on a table),
  then the vertices that grow the hull's volume most, greedily; too few, face centroids
  pushed slightly outward; then a tiny deterministic jitter for general position, verified with
  scipy's ConvexHull after rounding to float32.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import igl
import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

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


def _in_halfspaces(points: np.ndarray, equations: np.ndarray, tolerance: float = 0.0) -> np.ndarray:
    """[n] bool: ``points`` on the inner side (within ``tolerance``) of every plane of a hull's
    ``equations``; planes a few at a time, dropping the points already outside (most are)."""
    inside = np.arange(len(points))
    for start in range(0, len(equations), 32):
        planes = equations[start : start + 32]
        inside = inside[(points[inside] @ planes[:, :3].T + planes[:, 3] <= tolerance).all(axis=1)]
    mask = np.zeros(len(points), bool)
    mask[inside] = True
    return mask


def _hull_cover(points: np.ndarray, opening: np.ndarray) -> tuple[np.ndarray, float]:
    """(which ``opening`` points the convex hull of ``points`` contains [m] bool, its volume);
    (all False, 0) for a flat or too small point set."""
    covered = np.zeros(len(opening), bool)
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return covered, 0.0
    box = np.flatnonzero(((opening >= points.min(axis=0)) & (opening <= points.max(axis=0))).all(axis=1))
    covered[box] = _in_halfspaces(opening[box], hull.equations)
    return covered, float(hull.volume)


def _covered(points: np.ndarray, opening: np.ndarray) -> np.ndarray:
    """[m] bool: which ``opening`` points the convex hull of ``points`` contains."""
    return _hull_cover(points, opening)[0]


def _merge_cost(newly_covered: int, added_volume: float, point_volume: float) -> tuple[float, float]:
    if np.isinf(point_volume):
        return float(newly_covered), added_volume
    return 0.0, added_volume + point_volume * newly_covered


def merge_to(
    hulls: list[np.ndarray], count: int, opening: np.ndarray | None = None, point_volume: float = np.inf
) -> list[np.ndarray]:
    """Merge hulls pairwise until ``count`` remain, the cheapest first: the added volume plus
    ``point_volume`` (m^3) for each ``opening`` point no hull covered yet (the free space of a
    functional opening such as a mug handle's hole, where fingers must pass: :func:`opening_points`).
    ``point_volume`` inf: the merge that covers the fewest such points first, then the least added
    volume.
    """
    pool = [np.asarray(h, float) for h in hulls]
    opening = np.zeros((0, 3)) if opening is None else np.asarray(opening, float).reshape(-1, 3)
    volumes = [hull_volume(h) for h in pool]
    covered = np.zeros(len(opening), bool)
    for h in pool:
        covered |= _covered(h, opening)
    alive = list(range(len(pool)))  # ascending: a merged hull joins the pool's end
    joint: dict[tuple[int, int], tuple[np.ndarray, float]] = {}  # pair -> (opening it covers, added volume)
    while len(alive) > count:
        pairs = list(itertools.combinations(alive, 2))
        for i, j in pairs:
            if (i, j) not in joint:
                cover, volume = _hull_cover(np.vstack([pool[i], pool[j]]), opening)
                joint[i, j] = (cover, volume - volumes[i] - volumes[j])
        newly = {pair: int((joint[pair][0] & ~covered).sum()) for pair in pairs}
        i, j = min(pairs, key=lambda pair: _merge_cost(newly[pair], joint[pair][1], point_volume))
        merged = np.vstack([pool[i], pool[j]])
        pool.append(merged[ConvexHull(merged).vertices])
        volumes.append(hull_volume(pool[-1]))
        covered |= joint[i, j][0]
        alive = [k for k in alive if k not in (i, j)] + [len(pool) - 1]
    return [pool[k] for k in alive]


# --------------------------------------------------------------------------- functional openings

OPENING_CELLS = 48  # grid cells along the object's longest side for the openings' free space
OPENING_CLEARANCE = 2.0  # cells: free space nearer the surface is not counted (a curved tube's sagitta)
# A merge pays this much added hull volume per unit of opening volume it blocks (a cell per point):
# blocking 1 cm^3 of a handle's hole costs as much as 100 cm^3 more hull. Measured (docs/dataset.md):
# at K = 4 the hulls of "fewest opening points first" on 11 of the 13 default mugs; at K = 6 and 8
# the real mug keeps its IoU (0.19, 0.37) where "fewest first" filled its cavity (0.14).
OPENING_WEIGHT = 100.0
CUT_DEPTH = 3  # a hull covering an opening is cut at most this deep (into <= 8 pieces)
CUT_QUANTILES = np.linspace(0.125, 0.875, 7)  # cut plane offsets along each normal, of the piece's points
# cut plane normals besides the piece's principal axes: the 13 directions of a cube's face, edge
# and corner centres
CUT_NORMALS = np.array(
    [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1], [0, 1, 1], [0, 1, -1],
     [1, 1, 1], [1, 1, -1], [1, -1, 1], [1, -1, -1]], float,
)  # fmt: skip
CUT_NORMALS /= np.linalg.norm(CUT_NORMALS, axis=1, keepdims=True)


def _solid_grid(mesh: trimesh.Trimesh, cells: int) -> tuple[np.ndarray, float, np.ndarray]:
    """(lower corner [3], cell size, bool grid): cells whose centre is inside the mesh or that the
    surface passes through (surface samples at half the cell size), so a wall thinner than a cell
    still blocks."""
    lo, hi = mesh.bounds
    spacing = float((hi - lo).max()) / cells
    lo = lo - spacing
    shape = np.ceil((hi + spacing - lo) / spacing).astype(int)
    centres = lo + (np.indices(shape).reshape(3, -1).T + 0.5) * spacing
    solid = inside_mesh(centres, mesh).reshape(shape)
    surface, _ = trimesh.sample.sample_surface(mesh, int(np.ceil(4 * mesh.area / spacing**2)), seed=0)
    solid[tuple(np.clip(((surface - lo) // spacing).astype(int), 0, shape - 1).T)] = True
    return lo, spacing, solid


def opening_points(
    mesh: trimesh.Trimesh,
    keep_out: np.ndarray,
    cells: int = OPENING_CELLS,
    clearance: float = OPENING_CLEARANCE,
) -> np.ndarray:
    """[n, 3] the free space of the functional openings marked by ``keep_out`` points, which the
    collision hulls should leave free: the keep-out points and the centres of the grid cells
    (``cells`` along the longest side) that are outside the mesh, inside its convex hull, in line
    of sight of a keep-out point (no solid cell on the segment) and at least ``clearance`` cells
    from the surface.

    For a handle that is its hole and the space beside it up to the object's convex hull: where
    fingers pass. It is found from the mesh alone, whatever the object.
    """
    keep_out = np.asarray(keep_out, float).reshape(-1, 3)
    if len(keep_out) == 0:
        return keep_out
    lo, spacing, solid = _solid_grid(mesh, cells)
    shape = np.array(solid.shape)
    depth = ndimage.distance_transform_edt(~solid).ravel()  # cells to the nearest solid cell
    hull = mesh.vertices[ConvexHull(mesh.vertices).vertices]
    index = np.flatnonzero(depth >= clearance)
    centres = lo + (np.stack(np.unravel_index(index, shape), axis=1) + 0.5) * spacing
    centres = centres[Delaunay(hull).find_simplex(centres) >= 0]
    visible = np.zeros(len(centres), bool)
    for start in keep_out if len(centres) else ():  # a convex solid has no free space in its hull
        for chunk in np.array_split(np.arange(len(centres)), max(1, len(centres) // 4096)):
            ends = centres[chunk]
            steps = int(np.ceil(np.linalg.norm(ends - start, axis=1).max() / (spacing / 2))) + 1
            line = start + np.linspace(0, 1, steps)[None, :, None] * (ends - start)[:, None]
            cell = np.clip(((line - lo) // spacing).astype(int), 0, shape - 1)
            visible[chunk] |= ~solid[cell[..., 0], cell[..., 1], cell[..., 2]].any(axis=1)
    return np.vstack([keep_out, centres[visible]])


def _cut(points: np.ndarray, normal: np.ndarray, offset: float, band: float) -> tuple[np.ndarray, np.ndarray]:
    """The points on each side of a plane; points within ``band`` of it, projected onto it, join
    both sides so that the two pieces meet at the plane."""
    side = points @ normal - offset
    near = points[np.abs(side) < band] - np.outer(side[np.abs(side) < band], normal)
    return np.vstack([points[side > 0], near]), np.vstack([points[side < 0], near])


def _best_cut(points: np.ndarray, opening: np.ndarray, band: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The cut of a piece (its solid's points) into two whose hulls cover the fewest ``opening``
    points, then the least volume; planes normal to the piece's principal axes and ``CUT_NORMALS``,
    at ``CUT_QUANTILES`` of the points along the normal. None when no cut covers fewer than the
    piece's own hull."""
    _, _, axes = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    best, result = (int(_covered(points, opening).sum()), -np.inf), None  # only a cut covering fewer
    for normal in np.vstack([axes, CUT_NORMALS]):
        for offset in np.quantile(points @ normal, CUT_QUANTILES):
            a, b = _cut(points, normal, float(offset), band)
            (cover_a, volume_a), (cover_b, volume_b) = _hull_cover(a, opening), _hull_cover(b, opening)
            if min(volume_a, volume_b) <= 0:
                continue
            score = (int((cover_a | cover_b).sum()), volume_a + volume_b)
            if score < best:
                best, result = score, (a, b)
    return result


def open_pieces(
    hulls: list[np.ndarray], opening: np.ndarray, mesh: trimesh.Trimesh,
    cells: int = OPENING_CELLS, depth: int = CUT_DEPTH,
) -> list[np.ndarray]:  # fmt: skip
    """Cut the hulls that cover ``opening`` points until they cover none (or ``depth`` cuts deep).

    A convex piece of a curved part (a CoACD piece holding a handle's arm and bar) fills the
    opening between them; cutting its hull by a plane would keep that fill. So each such piece is
    rebuilt from the solid it holds, its hull's vertices and the mesh's vertices and surface
    samples (about a grid cell apart, ``cells`` along the longest side) inside its hull, and each
    cut piece is the hull of its side's points (those within half a cell of the plane join both
    sides, projected onto it, so that the pieces meet). Hulls that cover no opening point are
    returned as they were.
    """
    opening = np.asarray(opening, float).reshape(-1, 3)
    spacing = float(np.ptp(mesh.bounds, axis=0).max()) / cells
    samples, _ = trimesh.sample.sample_surface(mesh, int(np.ceil(mesh.area / spacing**2)), seed=0)
    surface = np.vstack([np.asarray(mesh.vertices, float), samples])
    out = []
    for hull in hulls:
        hull = np.asarray(hull, float)
        if not _covered(hull, opening).any():
            out.append(hull)
            continue
        tolerance = 1e-3 * float(np.ptp(hull, axis=0).max())
        pieces = [np.vstack([hull, surface[_in_halfspaces(surface, ConvexHull(hull).equations, tolerance)]])]
        for _ in range(depth):
            cut = []
            for piece in pieces:
                inside = opening[_covered(piece, opening)]
                cut.extend((_best_cut(piece, inside, spacing / 2) if len(inside) else None) or [piece])
            pieces = cut
        out.extend(piece[ConvexHull(piece).vertices] for piece in pieces)
    return out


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
    hulls: list[np.ndarray], hulls_per_object: int, vertices_per_hull: int,
    keep_out: np.ndarray | None = None, mesh: trimesh.Trimesh | None = None,
) -> np.ndarray:  # fmt: skip
    """CoACD's hulls -> float32 [K, V, 3] (see the module docstring). ``keep_out`` points mark
    functional openings of ``mesh`` (needed with them) that the hulls keep free where they can:
    hulls covering an opening's free space are cut (:func:`open_pieces`) and merges pay
    ``OPENING_WEIGHT`` times the opening volume they cover (:func:`merge_to`). Without keep-out
    points the mesh is not used."""
    hulls = [h for h in hulls if len(h) >= 4 and hull_volume(h) > 0]
    if not hulls:
        raise DatasetError("no hull with volume to build collision shapes from")
    planes = resting_planes(hulls)
    opening = np.zeros((0, 3))
    if keep_out is not None and len(keep_out):
        if mesh is None:
            raise ValueError("keep-out points need the mesh their opening is found in")
        opening = opening_points(mesh, keep_out)
        hulls = open_pieces(hulls, opening, mesh)
    cell = float(np.ptp(mesh.bounds, axis=0).max()) / OPENING_CELLS if len(opening) else 0.0
    hulls = merge_to(hulls, hulls_per_object, opening, OPENING_WEIGHT * cell**3)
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
