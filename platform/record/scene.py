"""A MuJoCo model as a static scene description: every drawn geom, in its body's frame, with its colour.

Converted once per recording; per step only body poses change. The description maps 1:1 onto
Foxglove's ``SceneUpdate`` primitives (cube, sphere-as-ellipsoid, cylinder, triangle list), so the
viewer and Foxglove draw the same thing. Capsules have no Foxglove primitive and are tessellated.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fcg.errors import RecordingError
from fcg.record import foxglove as fx

# MuJoCo's viewer shows geom groups 0-2 by default; groups 3-5 hold collision-only copies.
DEFAULT_GEOM_GROUPS = (0, 1, 2)
_INFINITE_PLANE_HALF_SIZE = 1.5  # metres: what a plane of size 0 (infinite) is drawn as
_PLANE_THICKNESS = 0.002
_DECIMALS = 6  # micrometres: enough for geometry, keeps the JSON small


@dataclass(frozen=True)
class Geom:
    """One drawn shape. ``size`` is the full extent along x, y, z of the geom frame (a cylinder's axis is z)."""

    body: str
    kind: str  # "box" | "ellipsoid" | "cylinder" | "mesh"
    pos: np.ndarray
    quat: np.ndarray
    size: np.ndarray
    rgba: np.ndarray
    vertices: np.ndarray | None = None  # mesh only, geom frame
    faces: np.ndarray | None = None

    def shape_key(self) -> str:
        """Geoms with equal keys share one batched mesh in the viewer (same shape and colour)."""
        h = hashlib.sha1()
        h.update(self.kind.encode())
        h.update(np.round(self.size, _DECIMALS).tobytes())
        h.update(np.round(self.rgba, 3).tobytes())
        if self.vertices is not None:
            h.update(np.round(self.vertices, _DECIMALS).astype(np.float64).tobytes())
            h.update(np.asarray(self.faces, dtype=np.int64).tobytes())
        return h.hexdigest()


@dataclass
class SceneDescription:
    """Frames (bodies) that move, and the geoms attached to them. ``"world"`` never moves."""

    frames: list[str]
    geoms: list[Geom] = field(default_factory=list)


def body_frame_names(model: Any) -> list[str]:
    """A unique frame name per body: the body's name, or ``body<i>`` when it has none; body 0 is ``world``."""
    names = []
    for i in range(model.nbody):
        name = model.body(i).name if i else fx.WORLD_FRAME
        names.append(name or f"body{i}")
    return names


def capsule_mesh(
    radius: float, half_length: float, segments: int = 16, rings: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """A closed capsule along z (MuJoCo's capsule frame): two hemispheres of ``rings`` latitude
    bands each, joined by the cylinder. (trimesh's capsule takes ~0.1 s each: too slow for a robot.)"""
    # latitude angles from the top pole to the equator, then from the equator to the bottom pole
    top = np.linspace(0.0, np.pi / 2, rings + 1)[1:]
    lats = [(a, half_length) for a in top] + [(a, -half_length) for a in np.pi - top[::-1]]
    azimuth = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    verts = [[0.0, 0.0, half_length + radius]]
    for lat, dz in lats:
        r, z = radius * np.sin(lat), radius * np.cos(lat) + dz
        verts += [[r * np.cos(a), r * np.sin(a), z] for a in azimuth]
    verts.append([0.0, 0.0, -half_length - radius])
    faces = []
    n_rings, last = len(lats), len(verts) - 1
    for j in range(segments):
        k = (j + 1) % segments
        faces.append([0, 1 + j, 1 + k])
        bottom = 1 + (n_rings - 1) * segments
        faces.append([last, bottom + k, bottom + j])
        for i in range(n_rings - 1):
            a0, a1 = 1 + i * segments, 1 + (i + 1) * segments
            faces += [[a0 + j, a1 + j, a1 + k], [a0 + j, a1 + k, a0 + k]]
    return np.asarray(verts, dtype=np.float64), np.asarray(faces, dtype=np.int64)


def scene_from_model(model: Any, geom_groups: tuple[int, ...] = DEFAULT_GEOM_GROUPS) -> SceneDescription:
    """Every visible geom (alpha > 0, group in ``geom_groups``) of ``model`` as a :class:`Geom`.

    Height fields and SDF geoms are not drawn (no use in this project; they raise so nothing goes
    silently missing).
    """
    import mujoco

    names = body_frame_names(model)
    geoms: list[Geom] = []
    gt = mujoco.mjtGeom
    for g in range(model.ngeom):
        rgba = np.array(model.geom_rgba[g], dtype=np.float64)
        if model.geom_matid[g] >= 0 and np.allclose(rgba, [0.5, 0.5, 0.5, 1.0]):
            rgba = np.array(model.mat_rgba[model.geom_matid[g]], dtype=np.float64)
        if rgba[3] <= 0 or int(model.geom_group[g]) not in geom_groups:
            continue
        kind_id = int(model.geom_type[g])
        size = np.array(model.geom_size[g], dtype=np.float64)
        common = dict(
            body=names[model.geom_bodyid[g]],
            pos=np.array(model.geom_pos[g], dtype=np.float64),
            quat=np.array(model.geom_quat[g], dtype=np.float64),
            rgba=rgba,
        )
        if kind_id == gt.mjGEOM_PLANE:
            half = [s if s > 0 else _INFINITE_PLANE_HALF_SIZE for s in size[:2]]
            geoms.append(
                Geom(kind="box", size=np.array([2 * half[0], 2 * half[1], _PLANE_THICKNESS]), **common)
            )
        elif kind_id == gt.mjGEOM_BOX:
            geoms.append(Geom(kind="box", size=2.0 * size, **common))
        elif kind_id == gt.mjGEOM_SPHERE:
            geoms.append(Geom(kind="ellipsoid", size=np.full(3, 2.0 * size[0]), **common))
        elif kind_id == gt.mjGEOM_ELLIPSOID:
            geoms.append(Geom(kind="ellipsoid", size=2.0 * size, **common))
        elif kind_id == gt.mjGEOM_CYLINDER:
            geoms.append(
                Geom(kind="cylinder", size=np.array([2 * size[0], 2 * size[0], 2 * size[1]]), **common)
            )
        elif kind_id == gt.mjGEOM_CAPSULE:
            verts, faces = capsule_mesh(size[0], size[1])
            geoms.append(Geom(kind="mesh", size=np.ones(3), vertices=verts, faces=faces, **common))
        elif kind_id == gt.mjGEOM_MESH:
            mesh_id = model.geom_dataid[g]
            v0, nv = model.mesh_vertadr[mesh_id], model.mesh_vertnum[mesh_id]
            f0, nf = model.mesh_faceadr[mesh_id], model.mesh_facenum[mesh_id]
            geoms.append(
                Geom(
                    kind="mesh",
                    size=np.ones(3),
                    vertices=np.array(model.mesh_vert[v0 : v0 + nv], dtype=np.float64),
                    faces=np.array(model.mesh_face[f0 : f0 + nf], dtype=np.int64),
                    **common,
                )
            )
        else:
            raise RecordingError(
                f"geom {g} ({model.geom(g).name or 'unnamed'}): type {kind_id} cannot be drawn"
            )
    return SceneDescription(frames=names, geoms=geoms)


def _r(x: float) -> float:
    return round(float(x), _DECIMALS)


def _rv(v: np.ndarray) -> list[float]:
    return [_r(x) for x in v]


def scene_update(scene: SceneDescription, t_ns: int = 0) -> dict[str, Any]:
    """The scene as one ``foxglove.SceneUpdate`` message: one entity per frame that carries geoms."""
    entities: dict[str, dict[str, Any]] = {}
    for geom in scene.geoms:
        entity = entities.setdefault(geom.body, fx.empty_entity(t_ns, geom.body, f"body/{geom.body}"))
        pose = fx.pose_dict(_rv(geom.pos), _rv(geom.quat))
        color = fx.color_dict(np.round(geom.rgba, 4))
        size = fx.vec3(_rv(geom.size))
        if geom.kind == "box":
            entity["cubes"].append({"pose": pose, "size": size, "color": color})
        elif geom.kind == "ellipsoid":
            entity["spheres"].append({"pose": pose, "size": size, "color": color})
        elif geom.kind == "cylinder":
            entity["cylinders"].append(
                {"pose": pose, "size": size, "bottom_scale": 1.0, "top_scale": 1.0, "color": color}
            )
        else:
            entity["triangles"].append(
                {
                    "pose": pose,
                    "points": [fx.vec3(_rv(p)) for p in geom.vertices],
                    "color": color,
                    "colors": [],
                    "indices": [int(i) for i in np.asarray(geom.faces).reshape(-1)],
                }
            )
    return {"deletions": [], "entities": list(entities.values())}


def scene_from_update(message: dict[str, Any], frames: list[str]) -> SceneDescription:
    """Inverse of :func:`scene_update` (capsules come back as the meshes they were drawn as)."""
    geoms: list[Geom] = []
    for entity in message.get("entities", []):
        body = entity["frame_id"]
        for kind, key in (
            ("box", "cubes"),
            ("ellipsoid", "spheres"),
            ("cylinder", "cylinders"),
            ("mesh", "triangles"),
        ):
            for prim in entity.get(key, []):
                c = prim["color"]
                common = dict(
                    body=body,
                    kind=kind,
                    pos=fx.vec3_from_dict(prim["pose"]["position"]),
                    quat=fx.quat_dict_to_wxyz(prim["pose"]["orientation"]),
                    rgba=np.array([c["r"], c["g"], c["b"], c["a"]]),
                )
                if kind == "mesh":
                    verts = np.array([[p["x"], p["y"], p["z"]] for p in prim["points"]], dtype=np.float64)
                    idx = np.asarray(prim["indices"], dtype=np.int64)
                    faces = idx.reshape(-1, 3) if idx.size else np.arange(len(verts)).reshape(-1, 3)
                    geoms.append(Geom(size=np.ones(3), vertices=verts, faces=faces, **common))
                else:
                    geoms.append(Geom(size=fx.vec3_from_dict(prim["size"]), **common))
    return SceneDescription(frames=frames, geoms=geoms)


def geom_mesh(geom: Geom) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a geom in its own frame (for drawing)."""
    import trimesh

    if geom.kind == "mesh":
        return np.asarray(geom.vertices), np.asarray(geom.faces)
    if geom.kind == "box":
        mesh = trimesh.creation.box(extents=geom.size)
    elif geom.kind == "ellipsoid":
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(geom.size / 2.0)
    elif geom.kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=0.5, height=1.0, sections=24)
        mesh.apply_scale(geom.size)
    else:
        raise RecordingError(f"unknown geom kind {geom.kind!r} on frame {geom.body!r}")
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)
