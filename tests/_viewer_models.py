"""Models for the recorder/viewer tests: the project's robot (fcg.robot) plus a floor, a table and a
free object covering every drawable geom type (plane, box, cylinder, mesh, ellipsoid; the robot
brings capsules; a group-3 sphere that must not be drawn)."""

from __future__ import annotations

import mujoco
from fcg.config import RobotConfig
from fcg.robot.model import robot_spec

ARM_JOINT = "shoulder_pan"
_WEDGE = [0, 0, 0, 0.06, 0, 0, 0, 0.04, 0, 0, 0, 0.05, 0.06, 0.04, 0.05]


def scene_model() -> mujoco.MjModel:
    g = mujoco.mjtGeom
    spec = robot_spec(RobotConfig())
    world = spec.worldbody
    world.add_geom(
        name="floor", type=g.mjGEOM_PLANE, size=[0, 0, 0.1], pos=[0, 0, -0.38], rgba=[0.8, 0.8, 0.8, 1]
    )
    table = world.add_body(name="table", pos=[0.6, 0, -0.02])  # top at z = 0, the robot base height
    table.add_geom(name="table_top", type=g.mjGEOM_BOX, size=[0.4, 0.5, 0.02], rgba=[0.6, 0.45, 0.3, 1])
    table.add_geom(name="table_leg", type=g.mjGEOM_CYLINDER, size=[0.03, 0.17, 0], pos=[0, 0, -0.19],
                   rgba=[0.5, 0.4, 0.3, 1])  # fmt: skip
    spec.add_mesh(name="wedge", uservert=_WEDGE)
    obj = world.add_body(name="object", pos=[0.6, 0, 0.01])
    obj.add_freejoint(name="object")
    obj.add_geom(name="object_hull", type=g.mjGEOM_MESH, meshname="wedge", rgba=[0.1, 0.5, 0.9, 1])
    obj.add_geom(name="object_knob", type=g.mjGEOM_ELLIPSOID, size=[0.02, 0.01, 0.015], pos=[0, 0, 0.06],
                 rgba=[0.9, 0.2, 0.2, 1])  # fmt: skip
    obj.add_geom(name="hidden_collision", type=g.mjGEOM_SPHERE, size=[0.05, 0, 0], group=3)
    return spec.compile()


def hand_model() -> mujoco.MjModel:
    return robot_spec(RobotConfig()).compile()
