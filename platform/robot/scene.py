"""Scene builder: robot + table + one object made of K convex hull meshes, as one ``MjSpec``.

The table top is the plane ``z = robot.table_height`` (the cheapest contact in MJX); its finite
extent ``robot.table_min`` / ``robot.table_max`` only matters for drawing and for the env's
"fell off the table" test. The object is the body ``object`` with the free joint ``object_free``
and mesh geoms ``object_hull_0..K-1`` (meshes of the same names), in the object frame.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from fcg.errors import FcgError
from fcg.robot import model as M

TABLE_FRICTION = 0.8
OBJECT_FRICTION = 0.8


class SceneError(FcgError):
    pass


def _hull_volume(points: np.ndarray, index: int) -> float:
    try:
        return float(ConvexHull(points).volume)
    except QhullError as exc:
        raise SceneError(f"hulls[{index}]: degenerate convex hull ({exc.args[0].splitlines()[0]})") from None


def build_scene(
    hulls: np.ndarray | None,
    robot_cfg,
    *,
    object_mass: float = 0.5,
    object_pos: tuple[float, float, float] | None = None,
    arm_collides_with_object: bool = False,
    timestep: float = 1 / 120,
    iterations: int = 5,
    ls_iterations: int = 8,
    max_geom_pairs: int = -1,
    max_contact_points: int = -1,
) -> mujoco.MjSpec:
    """Robot, table plane and (unless ``hulls`` is None) the object, with NOTES.md's physics options.

    ``hulls``: float [K, V, 3] convex point sets in the object frame (the dataset's
    ``collision.npz``). The object's density is uniform, chosen so its mass is ``object_mass``;
    it starts at ``object_pos`` (default: above the table, 0.5 m in front of the base).
    ``max_geom_pairs`` / ``max_contact_points`` (MJX contact caps) are written as custom numerics
    when not -1.
    """
    spec = mujoco.MjSpec()
    spec.modelname = "fcg_scene"
    M.set_physics_options(spec, timestep, iterations, ls_iterations)
    for name, value in (("max_geom_pairs", max_geom_pairs), ("max_contact_points", max_contact_points)):
        if value != -1:
            spec.add_numeric(name=name, data=[float(value)])
    spec.visual.headlight.ambient = [0.4, 0.4, 0.4]
    spec.worldbody.add_light(name="top", pos=[0.5, 0, 2.0], dir=[0, 0, -1], diffuse=[0.6, 0.6, 0.6])
    (x0, y0), (x1, y1) = robot_cfg.table_min, robot_cfg.table_max
    spec.worldbody.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[(x0 + x1) / 2, (y0 + y1) / 2, robot_cfg.table_height],
        size=[(x1 - x0) / 2, (y1 - y0) / 2, 0.05], contype=M.TABLE_BIT, conaffinity=0,
        friction=[TABLE_FRICTION, 0.005, 0.0001], rgba=[0.62, 0.5, 0.38, 1],
    )  # fmt: skip
    M.add_robot(spec, robot_cfg)
    if hulls is not None:
        _add_object(spec, np.asarray(hulls, dtype=float), robot_cfg, object_mass, object_pos, arm_collides_with_object)
    return spec


def _add_object(spec, hulls, robot_cfg, mass, pos, arm_collides) -> None:
    if hulls.ndim != 3 or hulls.shape[-1] != 3 or hulls.shape[1] < 4:
        raise SceneError(f"hulls: expected shape [K, V>=4, 3], got {list(hulls.shape)}")
    if not np.isfinite(hulls).all():
        raise SceneError("hulls: contains NaN or infinite coordinates")
    if mass <= 0:
        raise SceneError(f"object_mass: must be positive, got {mass}")
    volumes = [_hull_volume(h, i) for i, h in enumerate(hulls)]
    density = mass / sum(volumes)
    if pos is None:
        base = np.asarray(robot_cfg.base_pos)
        lowest = hulls[..., 2].min()
        pos = (base[0] + 0.5, base[1], robot_cfg.table_height - lowest + 0.001)
    body = spec.worldbody.add_body(name="object", pos=list(pos))
    body.add_freejoint(name="object_free")
    affinity = M.TABLE_BIT | M.HAND_BIT | (M.ARM_BIT if arm_collides else 0)
    for k, points in enumerate(hulls):
        spec.add_mesh(name=f"object_hull_{k}", uservert=points.reshape(-1).tolist())
        body.add_geom(
            name=f"object_hull_{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"object_hull_{k}",
            density=density, contype=M.OBJECT_BIT, conaffinity=affinity, condim=3,
            friction=[OBJECT_FRICTION, 0.005, 0.0001], rgba=[0.2, 0.55, 0.85, 1],
        )  # fmt: skip
