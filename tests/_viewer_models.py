"""Small MuJoCo models for the recorder/viewer tests: a table, a free object and the SIH-like hand on a 1-DoF arm."""

from __future__ import annotations

import mujoco
from fcg.viewer.hand_model import hand_mjcf

_SCENE_HEAD = """
  <asset>
    <mesh name="wedge" vertex="0 0 0  0.06 0 0  0 0.04 0  0 0 0.05  0.06 0.04 0.05"/>
  </asset>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="table" pos="0.6 0 0.35">
      <geom name="table_top" type="box" size="0.4 0.5 0.02" rgba="0.6 0.45 0.3 1"/>
      <geom name="table_leg" type="cylinder" size="0.03 0.17" pos="0 0 -0.19" rgba="0.5 0.4 0.3 1"/>
    </body>
    <body name="object" pos="0.6 0 0.45">
      <freejoint name="object"/>
      <geom name="object_hull" type="mesh" mesh="wedge" rgba="0.1 0.5 0.9 1"/>
      <geom name="object_knob" type="ellipsoid" size="0.02 0.01 0.015" pos="0 0 0.06" rgba="0.9 0.2 0.2 1"/>
      <geom name="hidden_collision" type="sphere" size="0.05" group="3"/>
    </body>
    <body name="arm" pos="0.3 0 0.6">
      <joint name="arm_yaw" type="hinge" axis="0 0 1" range="-3 3"/>
      <geom name="arm_link" type="capsule" fromto="0 0 0 0 0 0.1" size="0.02" rgba="0.7 0.7 0.7 1"/>
"""


def scene_xml() -> str:
    """The hand MJCF with a floor, table, object and a 1-DoF arm carrying the palm."""
    text = hand_mjcf()
    text = text.replace("<worldbody>", _SCENE_HEAD, 1)
    return text.replace("</worldbody>", "</body>\n  </worldbody>", 1)


def scene_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(scene_xml())


def hand_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(hand_mjcf())
