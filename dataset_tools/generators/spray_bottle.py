"""Spray bottles: a lofted bottle, shoulder, neck and screw cap, a trigger-sprayer head with a nozzle
at +x, and a curved trigger lever hanging below the head's front.

Varied: height, width and depth, cross-section from round (superellipse exponent ~2) to rounded
box (exponent 3-5), taper and an optional waist, shoulder height, neck and cap radii, head
height/width and how far it reaches forward, nozzle size, trigger length, width, thickness,
slant and curvature, and where the trigger hangs.
"""

from __future__ import annotations

import numpy as np

from . import csg
from .base import Built, Sampler, unit

SECTION_POINTS = 48
SEGMENTS = 40


def _lever_outline(length: float, thickness: float, bend: float, embed: float, n: int = 9):
    """Side outline (u forward, v up) of a trigger lever hanging from v = 0 down to v = -length.

    Its back edge follows u = bend * (v / length)^2 (curving forward towards the bottom); the
    bottom end is a half-round. Returns the outline and the v samples of the front edge.
    """
    v = np.linspace(embed, -length, n)
    back = bend * (v / length) ** 2
    a = np.linspace(np.pi, 2 * np.pi, 7)[1:-1]
    bottom = np.stack(
        [back[-1] + thickness / 2 + thickness / 2 * np.cos(a), -length + thickness / 2 * np.sin(a)], 1
    )
    outline = np.concatenate([np.stack([back, v], 1), bottom, np.stack([back + thickness, v], 1)[::-1]])
    return outline, v  # counter-clockwise


def build(rng: np.random.Generator) -> Built:
    p = Sampler(rng)
    height = p.uniform("height_z", 0.245, 0.284)  # the grip below the head takes 10 cm (below)
    width = p.uniform("width_y", 0.053, 0.077)
    length = p.uniform("length_x", 0.097, 0.123)
    by = width / 2.0
    reach = p.uniform("head_reach", 0.06, 0.08)  # nozzle tip ahead of the bottle axis
    reach = float(np.clip(reach, length - 1.35 * by, length - 0.65 * by))
    p.record("head_reach_clipped", reach)
    bx = length - reach  # the bottle's back defines the rear of the bounding box
    round_section = p.choice("section_round", (0.0, 1.0))
    exponent = p.uniform("section_exponent", *((2.0, 2.3) if round_section else (3.0, 5.0)))

    # The grip: the bottle's slim upper part right below the screw cap. The hand (fcg.robot.hand)
    # wraps it with its palm on the grip's back and its index on the trigger hanging in front of
    # it, as on the drills (generators/drill.py): the fingers' bases lie 4.8 cm ahead of the palm
    # centre, so the index (radius 8.5 mm) passes the grip's side only with the grip axis at most
    # 4.8 - 0.85 - half_width cm along the palm; there its flexion reaches about 5.3 cm in front
    # of the palm, which must cover the grip's depth, the trigger's gap, thickness and slant and
    # one finger radius: a 2.8-3.1 cm deep, 2.5-2.9 cm wide grip (a sprayer's 28 mm neck).
    grip_hd = p.uniform("grip_half_depth", 0.014, 0.0155)
    grip_hw = p.uniform("grip_half_width", 0.0125, 0.0145)  # the bottle is >= 5.3 cm wide
    grip_exponent = p.uniform("grip_exponent", 2.0, 3.0)
    # The hand spans 7.1 cm below its index (the palm's edge; the little finger 5.7 cm) and the
    # index presses 1.7-3.4 cm below the cap's top (the trigger point, then down the trigger:
    # grasps._trigger_targets): the grip reaches 9.5-10.5 cm below the cap's top before the
    # shoulder widens to the body.
    grip_len = p.uniform("grip_length", 0.095, 0.105)
    head_h = p.uniform("head_height", 0.04, 0.05)
    head_w = min(p.uniform("head_width", 0.024, 0.034), width - 0.004)
    # Cap and neck no wider than the grip: the palm's top edge (1.4 cm above the index) is at
    # their height.
    r_cap = grip_hd - p.uniform("cap_inset", 0.0005, 0.0025)
    r_neck = r_cap - p.uniform("cap_extra_radius", 0.002, 0.004)
    neck_h = p.uniform("neck_height", 0.003, 0.008)
    cap_h = p.uniform("cap_height", 0.01, 0.016)
    shoulder_h = p.uniform("shoulder_height", 0.015, 0.03)
    z_cap_top = height - head_h
    z_cap_bot = z_cap_top - cap_h
    z_neck_bot = z_cap_bot - neck_h
    z_grip_bot = z_cap_top - grip_len
    z_body_top = z_grip_bot - shoulder_h

    # Bottle: lofted superellipse sections (hulls of neighbours), taper and optional waist; the
    # shoulder narrows to the grip's section.
    top_scale = p.uniform("taper_top_scale", 0.85, 1.05)
    waist = p.choice("waist_on", (0.0, 1.0)) * p.uniform("waist_depth", 0.05, 0.16)
    z_waist = p.uniform("waist_height", 0.35, 0.65) * z_body_top
    levels = np.concatenate([[0.0, 0.005, 0.012], np.linspace(0.03, z_body_top, 6)])
    taper = 1.0 + (top_scale - 1.0) * levels / z_body_top
    dip = 1.0 - waist * np.exp(-(((levels - z_waist) / (0.22 * z_body_top)) ** 2))
    scale = taper * dip * np.array([0.9, 0.975, 1.0] + [1.0] * 6)
    scale = scale / np.max(scale)  # the widest section is exactly (bx, by)
    section = csg.superellipse(bx, by, exponent, SECTION_POINTS)
    grip_section = csg.superellipse(grip_hd, grip_hw, grip_exponent, SECTION_POINTS)
    sections = (
        [section * s for s in scale] + [0.5 * (section * scale[-1] + grip_section)] + [grip_section] * 2
    )
    levels = np.concatenate([levels, [z_body_top + 0.45 * shoulder_h, z_grip_bot, z_neck_bot]])
    rings = [np.column_stack([c, np.full(SECTION_POINTS, z)]) for c, z in zip(sections, levels, strict=True)]
    bottle = csg.union(
        [csg.hull_of_points(np.vstack([a, b])) for a, b in zip(rings[:-1], rings[1:], strict=True)]
    )

    neck = csg.cylinder_z(z_neck_bot - 0.002, z_cap_bot + 0.002, r_neck, r_neck, SEGMENTS)
    cap = csg.cylinder_z(z_cap_bot, z_cap_top, r_cap, r_cap, SEGMENTS)

    # Head: hull of a block over the cap and a lower block at the front, plus the nozzle.
    x_tip = reach
    nozzle_len = p.uniform("nozzle_length", 0.005, 0.012)
    nozzle_r = p.uniform("nozzle_radius", 0.004, 0.007)
    # its back at most 3 mm ahead of the grip's back (the palm's top edge may reach its height)
    x_rear = -grip_hd + p.uniform("head_rear_inset", 0.0, 0.003)
    x_block_front = r_cap + 0.008
    front_h = p.uniform("head_front_height", 0.017, 0.026)
    front_drop = p.uniform("head_front_drop", 0.0, 0.015)  # the top slopes down towards the nozzle
    rear_block = csg.rounded_box(
        (x_rear, -head_w / 2, z_cap_top - 0.004), (x_block_front, head_w / 2, height), 0.006
    )
    fw = head_w * p.uniform("head_front_width", 0.6, 0.9)
    z_front_top = height - front_drop
    front_block = csg.rounded_box(
        (x_tip - nozzle_len - 0.022, -fw / 2, z_front_top - front_h),
        (x_tip - nozzle_len, fw / 2, z_front_top),
        0.004,
    )
    head = csg.Manifold.batch_hull([rear_block, front_block])
    z_nozzle = z_front_top - front_h / 2
    nozzle = csg.cylinder_x(
        x_tip - nozzle_len - 0.003, x_tip, nozzle_r, nozzle_r * 0.85, 24, y=0.0, z=z_nozzle
    )

    # Trigger lever below the head front; the head's underside slopes between the two blocks.
    def head_bottom_z(x):
        xs = (x_block_front, x_tip - nozzle_len - 0.022)
        return float(np.interp(x, xs, (z_cap_top - 0.004, z_front_top - front_h)))

    # The lever hangs right in front of the grip (the gap: its stroke), thin and nearly upright,
    # so that the index reaches its front (see the grip above); > 0 slant: the bottom swings
    # forward, away from the grip.
    x_trig = grip_hd + p.uniform("trigger_gap", 0.0025, 0.004)
    t_len = p.uniform("trigger_length", 0.028, 0.04)
    t_thick = p.uniform("trigger_thickness", 0.0055, 0.0075)
    t_width = min(p.uniform("trigger_width", 0.012, 0.02), head_w)
    slant = np.radians(p.uniform("trigger_slant_deg", 0.0, 6.0))
    bend = p.uniform("trigger_bend", 0.0, 0.004)
    up = np.array([-np.sin(slant), 0.0, np.cos(slant)])
    fwd = np.array([np.cos(slant), 0.0, np.sin(slant)])
    frame = np.column_stack([fwd, up, [0.0, -1.0, 0.0]])
    origin = np.array([x_trig, 0.0, head_bottom_z(x_trig)])
    outline, v = _lever_outline(t_len, t_thick, bend, embed=0.008)
    trigger = csg.extrude_profile(outline, t_width, frame, origin)

    # Where the fingertip presses: the front edge sample nearest 45 % down the lever.
    k = int(np.argmin(np.abs(v + 0.45 * t_len)))
    u_front = bend * (v[k] / t_len) ** 2 + t_thick
    trigger_point = origin + u_front * fwd + v[k] * up
    slope = 2.0 * bend * v[k] / t_len**2  # du/dv of the front edge
    press = -unit(fwd - slope * up)

    solid = csg.union([bottle, neck, cap, head, nozzle, trigger])
    # on the grip where the middle, ring and little fingers wrap it (1.9-5.7 cm below the index),
    # below the lever's end
    z_grip = trigger_point[2] - 0.035
    return Built(
        solid=solid,
        points={"trigger_point": trigger_point, "grip_center": np.array([0.0, 0.0, z_grip])},
        directions={
            "trigger_press_dir": press,
            "grip_axis": np.array([0.0, 0.0, 1.0]),
            "tool_axis": np.array([1.0, 0.0, 0.0]),
        },
        params=p.params,
    )
