"""The SIH-like hand alone as a MuJoCo model, built from ``fcg.robot.hand``'s numbers, for the annotation UI.

Interim: the robot branch's ``fcg.robot.model`` builds the full robot from the same constants; once
it is merged, the annotation app should take the hand from there and this module can go. The
kinematics must agree with :func:`fcg.robot.hand.finger_points` (a test checks the sites).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from fcg.robot import hand

_SKIN = "0.85 0.75 0.65 1"
_PALM = "0.30 0.30 0.35 1"


def _v(x) -> str:
    return " ".join(f"{float(c):.12g}" for c in np.ravel(x))


def _quat_from_matrix(rot: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.asarray(rot, dtype=np.float64).reshape(9))
    return q


def _digit_xml(d: hand.Digit, prefix: str) -> str:
    """Proximal link (hinge at its base) and distal link; sites mid_/tip_ as in finger_points."""
    r = d.radius
    lo_p, hi_p = hand.JOINT_RANGE[hand.JOINT_NAMES.index(d.proximal_joint)]
    lo_d, hi_d = hand.JOINT_RANGE[hand.JOINT_NAMES.index(d.distal_joint)]
    return f"""{prefix}<joint name="{d.proximal_joint}" axis="{_v(hand.FLEXION_AXIS)}" range="{lo_p:.12g} {hi_p:.12g}"/>
{prefix}<geom type="capsule" fromto="0 0 0 {d.proximal_length:.12g} 0 0" size="{r:.12g}" rgba="{_SKIN}"/>
{prefix}<body name="{d.name}_distal" pos="{d.proximal_length:.12g} 0 0">
{prefix}  <joint name="{d.distal_joint}" axis="{_v(hand.FLEXION_AXIS)}" range="{lo_d:.12g} {hi_d:.12g}"/>
{prefix}  <geom type="capsule" fromto="0 0 0 {d.distal_length - r:.12g} 0 0" size="{r:.12g}" rgba="{_SKIN}"/>
{prefix}  <site name="mid_{d.name}" pos="0 0 0"/>
{prefix}  <site name="tip_{d.name}" pos="{d.distal_length:.12g} 0 0"/>
{prefix}</body>"""


def hand_mjcf() -> str:
    """MJCF text: palm body carrying site ``hand`` at the origin, 11 hinges, 6 couplings, 5 actuators."""
    digits = []
    for d in hand.DIGITS:
        if d is hand.THUMB:
            lo, hi = hand.JOINT_RANGE[hand.JOINT_NAMES.index("thumb_opposition")]
            rest = _quat_from_matrix(hand.THUMB_REST_ROTATION)
            digits.append(f"""      <body name="thumb_base" pos="{_v(d.base_pos)}">
        <joint name="thumb_opposition" axis="{_v(hand.THUMB_OPPOSITION_AXIS)}" range="{lo:.12g} {hi:.12g}"/>
        <inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>
        <body name="thumb_proximal" quat="{_v(rest)}">
{_digit_xml(d, "          ")}
        </body>
      </body>""")
        else:
            digits.append(f"""      <body name="{d.name}_proximal" pos="{_v(d.base_pos)}">
{_digit_xml(d, "        ")}
      </body>""")
    couplings = "\n".join(
        f'    <joint joint1="{f}" joint2="{leader}" polycoef="0 {ratio:.12g} 0 0 0"/>'
        for f, leader, ratio in hand.COUPLINGS
    )
    actuators = "\n".join(
        f'    <position name="{name}" joint="{joint}" kp="2" ctrlrange="{lo:.12g} {hi:.12g}"/>'
        for name, joint, (lo, hi) in zip(
            hand.ACTUATED, hand.ACTUATED_LEADER_JOINT, hand.ACTUATED_RANGE, strict=True
        )
    )
    return f"""<mujoco model="sih_hand">
  <compiler angle="radian"/>
  <default>
    <joint type="hinge" damping="0.1"/>
    <geom mass="0.02"/>
    <site size="0.004" rgba="1 0 0 1" group="4"/>
  </default>
  <worldbody>
    <body name="palm">
      <geom name="palm" type="box" size="{_v(hand.PALM_HALF_SIZE)}" pos="{_v(hand.PALM_CENTER)}" rgba="{_PALM}" mass="0.3"/>
      <site name="hand" pos="0 0 0"/>
{chr(10).join(digits)}
    </body>
  </worldbody>
  <equality>
{couplings}
  </equality>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""


def hand_model() -> Any:
    import mujoco

    return mujoco.MjModel.from_xml_string(hand_mjcf())
