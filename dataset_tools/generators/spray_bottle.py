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
    height = p.uniform("height_z", 0.226, 0.284)
    width = p.uniform("width_y", 0.053, 0.077)
    length = p.uniform("length_x", 0.097, 0.123)
    by = width / 2.0
    reach = p.uniform("head_reach", 0.06, 0.08)  # nozzle tip ahead of the bottle axis
    reach = float(np.clip(reach, length - 1.35 * by, length - 0.65 * by))
    p.record("head_reach_clipped", reach)
    bx = length - reach  # the bottle's back defines the rear of the bounding box
    round_section = p.choice("section_round", (0.0, 1.0))
    exponent = p.uniform("section_exponent", *((2.0, 2.3) if round_section else (3.0, 5.0)))

    head_h = p.uniform("head_height", 0.042, 0.058)
    head_w = min(p.uniform("head_width", 0.024, 0.034), width - 0.004)
    r_neck = p.uniform("neck_radius", 0.011, 0.0155)
    neck_h = p.uniform("neck_height", 0.008, 0.018)
    r_cap = r_neck + p.uniform("cap_extra_radius", 0.002, 0.006)
    cap_h = p.uniform("cap_height", 0.012, 0.02)
    shoulder_h = p.uniform("shoulder_height", 0.02, 0.045)
    z_cap_top = height - head_h
    z_cap_bot = z_cap_top - cap_h
    z_neck_bot = z_cap_bot - neck_h
    z_body_top = z_neck_bot - shoulder_h

    # Bottle: lofted superellipse sections (hulls of neighbours), taper and optional waist.
    top_scale = p.uniform("taper_top_scale", 0.85, 1.05)
    waist = p.choice("waist_on", (0.0, 1.0)) * p.uniform("waist_depth", 0.05, 0.16)
    z_waist = p.uniform("waist_height", 0.35, 0.65) * z_body_top
    levels = np.concatenate([[0.0, 0.005, 0.012], np.linspace(0.03, z_body_top, 9)])
    taper = 1.0 + (top_scale - 1.0) * levels / z_body_top
    dip = 1.0 - waist * np.exp(-(((levels - z_waist) / (0.22 * z_body_top)) ** 2))
    scale = taper * dip * np.array([0.9, 0.975, 1.0] + [1.0] * 9)
    scale = scale / np.max(scale)  # the widest section is exactly (bx, by)
    section = csg.superellipse(bx, by, exponent, SECTION_POINTS)
    rings = [
        np.column_stack([section * s, np.full(SECTION_POINTS, z)]) for s, z in zip(scale, levels, strict=True)
    ]
    neck_ring = np.column_stack(
        [csg.superellipse(r_neck, r_neck, 2.0, SECTION_POINTS), np.full(SECTION_POINTS, z_neck_bot)]
    )
    s_mid = 0.5 * (scale[-1] + r_neck / min(bx, by))
    mid_ring = np.column_stack([section * s_mid, np.full(SECTION_POINTS, z_body_top + 0.45 * shoulder_h)])
    rings += [mid_ring, neck_ring]
    bottle = csg.union(
        [csg.hull_of_points(np.vstack([a, b])) for a, b in zip(rings[:-1], rings[1:], strict=True)]
    )

    neck = csg.cylinder_z(z_neck_bot - 0.002, z_cap_bot + 0.002, r_neck, r_neck, SEGMENTS)
    cap = csg.cylinder_z(z_cap_bot, z_cap_top, r_cap, r_cap, SEGMENTS)

    # Head: hull of a block over the cap and a lower block at the front, plus the nozzle.
    x_tip = reach
    nozzle_len = p.uniform("nozzle_length", 0.005, 0.012)
    nozzle_r = p.uniform("nozzle_radius", 0.004, 0.007)
    x_rear = max(-bx + 0.001, -r_cap - p.uniform("head_rear_overhang", 0.002, 0.015))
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

    x_trig = r_cap + p.uniform("trigger_gap", 0.011, 0.02)
    t_len = p.uniform("trigger_length", 0.03, 0.048)
    t_thick = p.uniform("trigger_thickness", 0.007, 0.012)
    t_width = min(p.uniform("trigger_width", 0.012, 0.02), head_w)
    slant = np.radians(p.uniform("trigger_slant_deg", -8.0, 18.0))  # > 0: the bottom swings forward
    bend = p.uniform("trigger_bend", 0.0, 0.008)
    # Keep the lever's bottom clear of the shoulder (which widens below the cap).
    t_len = min(t_len, head_bottom_z(x_trig) - z_neck_bot - 0.004)
    p.record("trigger_length_clipped", t_len)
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
    z_grip = max(trigger_point[2] - 0.025, z_body_top)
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
