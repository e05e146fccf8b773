"""Mass properties at unit density (1 kg/m^3): the env scales them by the mass drawn per episode.

A watertight mesh gets trimesh's exact surface integrals, over the union of its pieces: closed pieces
that reach into each other (CAD parts exported as one file) would otherwise count the shared
volume twice. A mesh that is not watertight has no
well-defined enclosed volume by integrals, so it is measured on its SDF grid instead: each voxel
counts by its inside fraction ``clip(0.5 - sdf / voxel, 0, 1)`` (sub-voxel accurate at the
surface), plus the voxel's own inertia. ``method`` in the result says which was used.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import trimesh

from fcg.dataset_tools.sdf import SdfGrid


@dataclass(frozen=True)
class MassProperties:
    volume: float  # m^3, also the mass in kg at unit density
    center_of_mass: list[float]  # [3], object frame
    inertia: list[list[float]]  # [3, 3] about the centre of mass, object-frame axes, kg m^2 at unit density
    method: str  # "mesh" (exact integrals) or "sdf_occupancy"

    def to_dict(self) -> dict:
        return asdict(self)


def mass_from_mesh(mesh: trimesh.Trimesh) -> MassProperties:
    """Exact for a closed, consistently oriented mesh (trimesh's divergence-theorem integrals)."""
    props = mesh.mass_properties  # density 1
    return MassProperties(
        volume=float(props.volume),
        center_of_mass=[float(c) for c in props.center_mass],
        inertia=np.asarray(props.inertia, float).tolist(),
        method="mesh",
    )


def mass_from_sdf(grid: SdfGrid) -> MassProperties:
    """Voxel estimate from the inside fraction of each voxel of an SDF grid."""
    h = grid.voxel_size
    fraction = np.clip(0.5 - grid.sdf.astype(np.float64) / h, 0.0, 1.0).ravel()
    keep = fraction > 0
    points = grid.points().reshape(-1, 3)[keep]
    mass = fraction[keep] * h**3
    volume = float(mass.sum())
    if volume <= 0:
        raise ValueError("SDF grid has no inside voxels")
    com = (points * mass[:, None]).sum(0) / volume
    r = points - com
    inertia = np.eye(3) * (mass[:, None] * r**2).sum() - (
        mass[:, None, None] * r[:, :, None] * r[:, None, :]
    ).sum(0)
    inertia += np.eye(3) * volume * h**2 / 6  # each voxel is a cube of side h: I = m h^2 / 6 about its centre
    return MassProperties(volume, com.tolist(), inertia.tolist(), "sdf_occupancy")


def union_of_pieces(mesh: trimesh.Trimesh) -> trimesh.Trimesh | None:
    """The mesh with overlapping closed pieces merged (manifold3d's exact boolean union); the mesh
    itself when it is one piece or has a cavity (an inward shell: its integrals subtract it rightly,
    assumed not to overlap); None when a piece is no closed manifold."""
    pieces = mesh.split(only_watertight=False)
    if len(pieces) < 2:
        return mesh
    if any(p.volume <= 0 for p in pieces):
        return mesh
    from manifold3d import Error, Manifold, OpType
    from manifold3d import Mesh as ManifoldMesh

    solids = []
    for piece in pieces:
        solid = Manifold(
            ManifoldMesh(
                vert_properties=np.asarray(piece.vertices, np.float32),
                tri_verts=np.asarray(piece.faces, np.uint32),
            )
        )
        if solid.status() != Error.NoError or solid.is_empty():
            return None
        solids.append(solid)
    out = Manifold.batch_boolean(solids, OpType.Add).to_mesh()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts), process=False)


def mass_properties(mesh: trimesh.Trimesh, grid: SdfGrid) -> MassProperties:
    """Exact integrals over the union of the pieces when the mesh is watertight, the SDF estimate otherwise."""
    if mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0:
        union = union_of_pieces(mesh)
        if union is not None and union.volume > 0:
            return mass_from_mesh(union)
    return mass_from_sdf(grid)
