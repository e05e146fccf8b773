"""Draw a :class:`~fcg.record.scene.SceneDescription` in viser with one batched mesh per distinct shape.

Geoms with the same shape and colour (the phalanges of a hand, hull copies) share one
``BatchedMeshHandle``; a frame update sets each handle's instance poses in one message, which is
much cheaper than one message per body (NOTES: about 25x).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fcg.record.poses import compose
from fcg.record.scene import Geom, SceneDescription, geom_mesh


@dataclass
class _Group:
    handle: object
    frame_index: np.ndarray  # [G] index into the frame pose arrays
    local_pos: np.ndarray  # [G, 3]
    local_quat: np.ndarray  # [G, 4]


class SceneRenderer:
    """Every geom of ``scene`` (or only those on ``frames``) under the viser node ``prefix``.

    ``color``/``opacity`` override the geoms' own (used for the translucent ghost hand).
    """

    def __init__(
        self,
        server,
        scene: SceneDescription,
        prefix: str,
        *,
        frames: Sequence[str] | None = None,
        color: tuple[int, int, int] | None = None,
        opacity: float | None = None,
    ):
        self.frames = list(frames) if frames is not None else list(scene.frames)
        index = {name: i for i, name in enumerate(self.frames)}
        groups: dict[str, list[Geom]] = {}
        for geom in scene.geoms:
            if geom.body in index:
                groups.setdefault(geom.shape_key(), []).append(geom)
        self.groups: list[_Group] = []
        for k, geoms in enumerate(groups.values()):
            vertices, faces = geom_mesh(geoms[0])
            rgb = color or tuple(int(round(c * 255)) for c in geoms[0].rgba[:3])
            alpha = (
                opacity
                if opacity is not None
                else (float(geoms[0].rgba[3]) if geoms[0].rgba[3] < 1 else None)
            )
            frame_index = np.array([index[g.body] for g in geoms])
            local_pos = np.stack([g.pos for g in geoms])
            local_quat = np.stack([g.quat for g in geoms])
            handle = server.scene.add_batched_meshes_simple(
                f"{prefix}/shape{k}",
                vertices=vertices.astype(np.float32),
                faces=faces.astype(np.uint32),
                batched_wxyzs=local_quat,
                batched_positions=local_pos,
                batched_colors=rgb,
                opacity=alpha,
                lod="off",
                cast_shadow=False,
                receive_shadow=False,
            )
            self.groups.append(_Group(handle, frame_index, local_pos, local_quat))

    @property
    def n_instances(self) -> int:
        return sum(len(g.frame_index) for g in self.groups)

    def set_poses(self, frame_pos: np.ndarray, frame_quat: np.ndarray) -> None:
        """World poses of ``self.frames`` (arrays ``[F, 3]``, ``[F, 4]``, in that order)."""
        for group in self.groups:
            pos, quat = compose(
                frame_pos[group.frame_index], frame_quat[group.frame_index], group.local_pos, group.local_quat
            )
            group.handle.batched_positions = pos.astype(np.float32)
            group.handle.batched_wxyzs = quat.astype(np.float32)

    def set_visible(self, visible: bool) -> None:
        for group in self.groups:
            group.handle.visible = visible

    def remove(self) -> None:
        for group in self.groups:
            group.handle.remove()
        self.groups = []


def add_sphere_batch(server, name: str, n: int, radius: float, color: tuple[int, int, int]):
    """``n`` small spheres in one batched handle (SDF query points, hold points)."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=1, radius=radius)
    return server.scene.add_batched_meshes_simple(
        name,
        vertices=np.asarray(sphere.vertices, dtype=np.float32),
        faces=np.asarray(sphere.faces, dtype=np.uint32),
        batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        batched_positions=np.zeros((n, 3)),
        batched_colors=color,
        lod="off",
        cast_shadow=False,
        receive_shadow=False,
    )
