"""Read a user's mesh as it comes (OBJ, STL, PLY, GLB) and normalise it into the object frame.

Real scans and CAD exports are messy: textured OBJ files split into hundreds of pieces at UV seams,
open boundaries, stray fragments, millimetre units, other axis conventions. ``import_mesh`` repairs
what can be repaired without guessing the shape (merge vertices, drop degenerate faces and tiny
fragments, orient faces), detects units, remaps axes to the object frame (docs/architecture.md:
z up, x towards the tool tip, origin at the bounding-box centre) and refuses what cannot be used,
with a :class:`DatasetError` naming the file. Source files are only read.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from fcg.errors import DatasetError

SUPPORTED_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
AXES = {"x": 0, "y": 1, "z": 2}
# A hand-held tool is 3 cm to 1 m along its longest side; units are chosen to land there.
PLAUSIBLE_EXTENT_M = (0.03, 1.0)
UNIT_CANDIDATES = ((1.0, "m"), (0.001, "mm"), (0.01, "cm"), (0.0254, "inch"))
FRAGMENT_AREA_FRACTION = 1e-3  # connected pieces below this share of the surface area are debris
# The bake needs minutes per 100k faces (CoACD, winding numbers) and its output is 8 hulls of 32
# vertices and a 64^3 SDF: more detail than this is decimated better by the user's own tool.
MAX_FACES = 1_000_000


@dataclass
class ImportedMesh:
    """A mesh in the object frame plus what the importer did to it (kept in meta.json)."""

    mesh: trimesh.Trimesh
    source: str
    source_sha256: str
    report: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def sha256_file(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def parse_axis(text: str, what: str) -> np.ndarray:
    """``'-y'`` -> ``[0, -1, 0]``; the direction in the source file's coordinates."""
    t = text.strip().lower()
    sign = -1.0 if t.startswith("-") else 1.0
    name = t.lstrip("+-")
    if name not in AXES:
        raise DatasetError(f"--{what} '{text}': expected one of x, y, z, -x, -y, -z")
    v = np.zeros(3)
    v[AXES[name]] = sign
    return v


def axes_rotation(up: str = "z", forward: str = "x") -> np.ndarray:
    """Rotation R with ``p_object = R @ p_source``: source ``forward`` -> +x, source ``up`` -> +z."""
    z = parse_axis(up, "up")
    x = parse_axis(forward, "forward")
    if abs(float(z @ x)) > 0.5:
        raise DatasetError(f"--up {up} and --forward {forward} must be different axes")
    return np.stack([x, np.cross(z, x), z])


def read_mesh(path: str | Path) -> trimesh.Trimesh:
    """Load any supported file as one triangle mesh (a GLB scene is flattened with its transforms)."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise DatasetError(
            f"{path}: unsupported format '{suffix}' (supported: {', '.join(SUPPORTED_SUFFIXES)})"
        )
    if path.stat().st_size == 0:
        raise DatasetError(f"{path}: empty file")
    logging.getLogger("trimesh").setLevel(logging.ERROR)  # missing textures are expected, not news
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises anything from ValueError to struct.error on bad bytes
        raise DatasetError(
            f"{path}: not a readable {suffix[1:].upper()} file ({type(exc).__name__}: {exc})"
        ) from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise DatasetError(f"{path}: no triangles could be read (corrupt or not a {suffix[1:].upper()} file)")
    if len(loaded.faces) > MAX_FACES:
        raise DatasetError(
            f"{path}: {len(loaded.faces)} triangles, more than the importer takes ({MAX_FACES}); "
            "decimate it first (e.g. Blender's Decimate modifier or MeshLab's quadric edge collapse)"
        )
    return loaded


def _check_finite(mesh: trimesh.Trimesh, path: Path) -> None:
    bad = ~np.isfinite(np.asarray(mesh.vertices)).all(axis=1)
    if bad.any():
        raise DatasetError(f"{path}: {int(bad.sum())} vertices have NaN or infinite coordinates")


def _drop_fragments(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int]:
    """Remove connected pieces holding less than FRAGMENT_AREA_FRACTION of the total area."""
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=len(mesh.faces))
    areas = np.bincount(labels, weights=mesh.area_faces)
    keep_pieces = areas >= FRAGMENT_AREA_FRACTION * areas.sum()
    dropped = int((~keep_pieces).sum())
    if dropped:
        mesh = mesh.submesh([np.flatnonzero(keep_pieces[labels])], append=True, repair=False)
    return mesh, dropped


def choose_scale(extent: float, scale: str, path: Path) -> tuple[float, str | None]:
    """The factor to metres and a warning when it is not 1. ``scale`` is 'auto' or a number."""
    if scale != "auto":
        try:
            factor = float(scale)
        except ValueError:
            raise DatasetError(f"--scale '{scale}': expected auto or a number such as 1 or 0.001") from None
        if not np.isfinite(factor) or factor <= 0:
            raise DatasetError(f"--scale '{scale}': must be a positive number")
        size = extent * factor
        lo, hi = PLAUSIBLE_EXTENT_M
        note = None if lo <= size <= hi else f"{path}: after --scale {scale} the object is {size:.3g} m long"
        return factor, note
    for factor, unit in UNIT_CANDIDATES:
        if PLAUSIBLE_EXTENT_M[0] <= extent * factor <= PLAUSIBLE_EXTENT_M[1]:
            if factor == 1.0:
                return 1.0, None
            return factor, (
                f"{path}: longest side is {extent:.4g} units, read as {unit} and scaled by {factor:g} "
                f"to {extent * factor:.3f} m (pass --scale 1 to keep it)"
            )
    raise DatasetError(
        f"{path}: longest side is {extent:.4g} units, which is no hand-held object in m, mm, cm or inches; "
        "pass --scale explicitly"
    )


def import_mesh(path: str | Path, up: str = "z", forward: str = "x", scale: str = "auto") -> ImportedMesh:
    """Read, repair, scale and re-frame a mesh file; raise DatasetError if it cannot be used."""
    path = Path(path)
    rotation = axes_rotation(up, forward)
    raw = read_mesh(path)
    _check_finite(raw, path)
    report: dict = {"faces_read": int(len(raw.faces)), "vertices_read": int(len(raw.vertices))}
    mesh = trimesh.Trimesh(np.asarray(raw.vertices, dtype=np.float64), np.asarray(raw.faces), process=False)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) < 4:
        raise DatasetError(f"{path}: only {len(mesh.faces)} usable triangles; a solid needs at least 4")
    report["pieces_before_merge"] = int(raw.body_count)
    mesh, dropped = _drop_fragments(mesh)
    mesh.remove_unreferenced_vertices()
    report["fragments_dropped"] = dropped
    report["pieces"] = int(mesh.body_count)

    extents = mesh.extents
    if extents.min() <= 1e-6 * max(extents.max(), 1e-12):
        raise DatasetError(
            f"{path}: zero volume (flat along one axis, extents {np.round(extents, 6).tolist()})"
        )
    factor, scale_note = choose_scale(float(extents.max()), scale, path)
    warnings = [scale_note] if scale_note else []

    vertices = (np.asarray(mesh.vertices) * factor) @ rotation.T
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = vertices - (lo + hi) / 2
    mesh = trimesh.Trimesh(vertices, np.asarray(mesh.faces), process=False)
    trimesh.repair.fix_winding(mesh)  # consistent orientation across pieces
    edge_use = np.unique(mesh.edges_sorted, axis=0, return_counts=True)[1]
    boundary_edges = int(np.count_nonzero(edge_use == 1))
    nonmanifold_edges = int(np.count_nonzero(edge_use > 2))
    watertight = bool(mesh.is_watertight)
    if watertight and mesh.volume < 0:
        mesh.invert()
    volume = enclosed_volume(mesh)
    if volume <= 1e-9 * float(np.prod(mesh.extents)) or volume <= 0:
        raise DatasetError(f"{path}: encloses no volume (an open sheet, not a solid)")
    if not watertight:
        warnings.append(
            f"{path}: not watertight ({boundary_edges} open boundary edges, {nonmanifold_edges} non-manifold "
            "edges); inside/outside by winding number"
        )
    report.update(
        faces=int(len(mesh.faces)),
        vertices=int(len(mesh.vertices)),
        boundary_edges=boundary_edges,
        nonmanifold_edges=nonmanifold_edges,
        watertight=watertight,
        scale=factor,
        up=up,
        forward=forward,
        extents_m=[round(float(e), 6) for e in mesh.extents],
    )
    return ImportedMesh(
        mesh=mesh, source=str(path), source_sha256=sha256_file(path), report=report, warnings=warnings
    )


def enclosed_volume(mesh: trimesh.Trimesh, samples: int = 20000, seed: int = 0) -> float:
    """Volume inside the surface by winding number at random points: valid for open meshes too."""
    import igl

    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds
    points = rng.uniform(lo, hi, size=(samples, 3))
    winding = igl.fast_winding_number(
        np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64), points
    )
    return float(np.prod(hi - lo) * np.mean(winding > 0.5))
