"""Cordless drills: a revolved motor/gearbox body along +x with a clutch collar and chuck at +x, a
slanted pistol grip below it, a trigger on the grip's front just under the body, and a battery
pack (with the tool's foot plate) at the bottom of the grip.

Varied: overall length, width and height, body height/width (elliptic section), rear-cap
shape, gearbox taper, collar and chuck sizes, grip position, slant, thickness and taper,
trigger size and protrusion, battery size, corner rounding and fore/aft offset.
"""

from __future__ import annotations

import numpy as np
from manifold3d import CrossSection

from . import csg
from .base import Built, Sampler, unit

SEGMENTS = 48


def _body_profile(
    length: float, radius: float, rear_cap: float, motor_frac: float, nose_radius: float
) -> np.ndarray:
    """(r, u) outline of the housing from the rear (u = 0) to the nose (u = length), closed on the axis."""
    phi = np.linspace(0.0, np.pi / 2, 7)
    cap = np.stack([radius * np.sin(phi), rear_cap * (1.0 - np.cos(phi))], axis=1)
    u_motor = rear_cap + motor_frac * (length - rear_cap)
    u_taper = np.linspace(u_motor, length, 6)
    # Gearbox: a smooth (cosine) step from the motor radius down to the nose radius.
    r_taper = nose_radius + (radius - nose_radius) * 0.5 * (
        1 + np.cos(np.pi * (u_taper - u_motor) / (length - u_motor))
    )
    return np.concatenate([[[0.0, 0.0]], cap[1:], np.stack([r_taper, u_taper], 1), [[0.0, length]]])


def _chuck_profile(
    u0: float, collar_len: float, collar_r: float, chuck_len: float, chuck_r: float, tip_r: float
):
    """(r, u) outline of clutch collar + chuck from u0 to the tool tip."""
    u1 = u0 + collar_len
    u_tip = u1 + chuck_len
    return np.array([
        [0.0, u0], [collar_r, u0], [collar_r, u1], [chuck_r, u1], [chuck_r, u1 + 0.55 * chuck_len],
        [0.75 * chuck_r + 0.25 * tip_r, u1 + 0.8 * chuck_len], [tip_r, u_tip], [0.0, u_tip],
    ])  # fmt: skip


def build(rng: np.random.Generator) -> Built:
    p = Sampler(rng)
    length = p.uniform("length_x", 0.234, 0.266)
    width = p.uniform("width_y", 0.072, 0.088)  # the battery is the widest part
    height = p.uniform("height_z", 0.234, 0.296)

    # Housing along x; its top is the top of the bounding box.
    body_h = p.uniform("body_height", 0.060, 0.080)
    body_w = min(p.uniform("body_width", 0.052, 0.066), width - 0.008)
    collar_len = p.uniform("collar_length", 0.010, 0.020)
    chuck_len = p.uniform("chuck_length", 0.040, 0.058)
    chuck_r = p.uniform("chuck_radius", 0.013, 0.019)
    body_len = length - collar_len - chuck_len
    r_body = body_h / 2.0
    nose_r = p.uniform("nose_radius_frac", 0.62, 0.85) * r_body
    collar_r = min(nose_r, chuck_r + p.uniform("collar_extra_radius", 0.002, 0.008))
    z_axis = height - r_body
    housing = csg.revolve_x(
        _body_profile(
            body_len, r_body, p.uniform("rear_cap", 0.008, 0.028), p.uniform("motor_frac", 0.55, 0.8), nose_r
        ),
        SEGMENTS,
    )
    housing = housing.scale((1.0, body_w / body_h, 1.0)).translate((0.0, 0.0, z_axis))
    chuck = csg.revolve_x(
        _chuck_profile(
            body_len - 0.002,
            collar_len + 0.002,
            collar_r,
            chuck_len,
            chuck_r,
            p.uniform("tip_radius", 0.004, 0.007),
        ),
        SEGMENTS,
    ).translate((0.0, 0.0, z_axis))

    # Battery at the bottom, foot plate above it, grip from the foot into the body.
    grip_len_v = p.uniform("grip_span", 0.10, 0.14)  # vertical distance body bottom -> battery top
    batt_h = float(np.clip(height - body_h - grip_len_v, 0.045, 0.085))
    grip_len_v = height - body_h - batt_h
    p.record("battery_height", batt_h)
    slant = np.radians(p.uniform("grip_slant_deg", 6.0, 22.0))  # top forward of the bottom
    grip_top_x = p.uniform("grip_position", 0.3, 0.48) * body_len
    # The grip section the hand (fcg.robot.hand) can wrap with its palm on the grip's back and its
    # index on the trigger: the fingers' bases lie 4.8 cm ahead of the palm centre, so the index
    # (radius 8.5 mm) passes the grip's side only if the grip axis is at most 4.8 - 0.85 -
    # half_width cm along the palm; there its coupled flexion reaches about 5 cm in front of the
    # palm, which must cover the grip's depth, the trigger's protrusion and one finger radius
    # (3.0-3.6 cm deep, 2.5-3.0 cm wide: a slim pistol grip).
    half_depth = p.uniform("grip_half_depth", 0.015, 0.018)
    half_width = min(p.uniform("grip_half_width", 0.0125, 0.015), body_w / 2 - 0.004)
    grip_taper = p.uniform("grip_taper", 0.88, 1.08)  # bottom section scale
    z_joint = z_axis - r_body  # body bottom line
    z_grip_bot = batt_h - 0.004
    section = csg.superellipse(half_depth, half_width, 2.2, 40)
    grip = CrossSection([section]).extrude(z_axis - z_grip_bot, 0, 0.0, (1.0 / grip_taper, 1.0 / grip_taper))
    grip = grip.scale((grip_taper, grip_taper, 1.0))
    shear = np.array([[1.0, 0.0, np.tan(slant)], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    x_grip_bot = grip_top_x - np.tan(slant) * (z_joint - z_grip_bot)
    grip = csg.transform(grip, shear, (x_grip_bot, 0.0, z_grip_bot))

    batt_len = p.uniform("battery_length", 0.085, 0.115)
    batt_r = p.uniform("battery_rounding", 0.005, 0.014)
    batt_x = x_grip_bot + p.uniform("battery_offset", -0.015, 0.03)
    batt_x = float(np.clip(batt_x, batt_len / 2 + 0.001, length - batt_len / 2 - 0.001))
    battery = csg.rounded_box(
        (batt_x - batt_len / 2, -width / 2, 0.0), (batt_x + batt_len / 2, width / 2, batt_h), batt_r
    )
    foot_h = p.uniform("foot_height", 0.008, 0.016)
    foot_len = batt_len * p.uniform("foot_length_frac", 0.7, 0.92)
    foot_w = 2 * half_width * grip_taper + 0.012
    foot = csg.rounded_box(
        (batt_x - foot_len / 2, -foot_w / 2, batt_h - 0.004),
        (batt_x + foot_len / 2, foot_w / 2, batt_h + foot_h),
        0.004,
    )

    # Trigger: a rounded block on the grip's front face, just under the body, in the grip's frame.
    g_axis = unit([np.sin(slant), 0.0, np.cos(slant)])  # up along the grip
    front = unit([np.cos(slant), 0.0, -np.sin(slant)])  # grip front normal (perpendicular to g_axis)
    joint = np.array([grip_top_x, 0.0, z_joint])  # grip axis meets the body's bottom line
    t_h = p.uniform("trigger_height", 0.02, 0.032)
    t_depth = p.uniform("trigger_depth", 0.006, 0.010)  # protrusion: see the grip section above
    t_w = min(p.uniform("trigger_width", 0.010, 0.016), 2 * half_width - 0.004)
    # below the body: the palm's top edge lies 1.4 cm above the index line, behind the grip; with
    # the index on the trigger's lower half (grasps._trigger_targets) it stays clear of the body
    t_gap = p.uniform("trigger_gap", 0.008, 0.016)
    t_round = min(0.0045, t_h / 4, t_depth / 3)
    face = half_depth * np.cos(slant)  # grip front face distance from the grip axis
    w_top = -t_gap / np.cos(slant)
    outline = csg.rounded_rect(face - 0.006, face + t_depth, w_top - t_h, w_top, t_round)
    trigger = csg.extrude_profile(outline, t_w, np.column_stack([front, g_axis, [0.0, -1.0, 0.0]]), joint)
    trigger_point = joint + (face + t_depth) * front + (w_top - t_h / 2) * g_axis

    solid = csg.union([housing, chuck, grip, battery, foot, trigger])
    grip_center = joint - g_axis * (grip_len_v / np.cos(slant) / 2.0)
    return Built(
        solid=solid,
        points={"trigger_point": trigger_point, "grip_center": grip_center},
        directions={"trigger_press_dir": -front, "grip_axis": g_axis, "tool_axis": np.array([1.0, 0.0, 0.0])},
        params=p.params,
    )
