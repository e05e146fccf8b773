"""Mugs: a revolved body with a real cavity and a floor, and a swept handle at -x with a through hole.

Varied: overall size, body silhouette (straight, tapered either way, barrel), wall and floor
thickness, handle height and placement, handle outline (elliptic C to boxy D, top- or
bottom-heavy "ear"), handle tube cross-section (round to flat and wide).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from . import csg
from .base import Built, Sampler

SEGMENTS = 64  # around the body
HANDLE_POINTS = 15


def _radius_profile(z: np.ndarray, height: float, r_max: float, taper: float, bulge: float) -> np.ndarray:
    """Outer radius along the height: linear taper (+ = wider at the top) plus a mid-height bulge,
    scaled so that the widest point is ``r_max``."""

    def shape(s):
        return 1.0 + taper * (s - 0.5) + bulge * np.sin(np.pi * s)

    return r_max * shape(z / height) / np.max(shape(np.linspace(0.0, 1.0, 201)))


def build(rng: np.random.Generator) -> Built:
    p = Sampler(rng)
    width = p.uniform("width_y", 0.093, 0.117)  # = widest body diameter
    height = p.uniform("height_z", 0.123, 0.147)
    taper = p.uniform("taper", -0.18, 0.22)
    bulge = p.choice("bulge_on", (0.0, 1.0)) * p.uniform("bulge", 0.02, 0.10)
    wall = p.uniform("wall", 0.0035, 0.006)
    floor = p.uniform("floor", 0.006, 0.012)
    r_max = width / 2.0

    def radius(z):
        return _radius_profile(np.asarray(z, float), height, r_max, taper, bulge)

    # Body cross-section (r, z): outer wall up, rounded rim, inner wall down, floor, axis.
    zs = np.linspace(0.004, height - wall / 2.0, 14)
    outer = np.stack([radius(zs), zs], axis=1)
    r_top = float(radius(height - wall / 2.0))
    arc = np.linspace(0.0, np.pi, 7)[1:-1]
    rim = np.stack(
        [r_top - wall / 2.0 + wall / 2.0 * np.cos(arc), height - wall / 2.0 + wall / 2.0 * np.sin(arc)], 1
    )
    zi = np.linspace(height - wall / 2.0, floor + 0.004, 12)
    inner = np.stack([radius(zi) - wall, zi], axis=1)
    fillet = np.array([[float(radius(floor)) - wall - 0.004, floor]])
    profile = np.concatenate(
        [[[0.0, 0.0], [float(radius(0.0)) - 0.003, 0.0]], outer, rim, inner, fillet, [[0.0, floor]]]
    )
    body = csg.revolve_z(profile, SEGMENTS)

    # Handle: a tube along a curve in the xz-plane from the upper to the lower attachment.
    length = p.uniform("length_x", 0.146, 0.174)
    tube_r = p.uniform("tube_radius", 0.0055, 0.008)  # in the handle's plane
    tube_w = p.uniform("tube_half_width", 0.0065, 0.012)  # along y
    z_top = p.uniform("handle_top", 0.72, 0.86) * height
    z_bot = p.uniform("handle_bottom", 0.16, 0.34) * height
    z_bot = min(z_bot, z_top - 2 * tube_r - 0.045)  # keep at least a 4.5 cm tall hole
    squareness = p.uniform("handle_exponent", 0.35, 1.0)  # 1 = elliptic C, small = boxy D
    ear = p.uniform("handle_ear", -0.25, 0.3)  # > 0: the top protrudes more than the bottom
    z_mid, half_h = (z_top + z_bot) / 2.0, (z_top - z_bot) / 2.0
    overlap = 0.7 * wall  # tube ends sink into the wall but never reach the cavity

    def wall_x(z):
        return -(radius(z) + tube_r - overlap)

    # Protrusion so that the bounding box spans `length` in x (the handle's outermost point).
    theta = np.linspace(0.0, np.pi, HANDLE_POINTS)
    shape = np.sin(theta) ** squareness * (1.0 + ear * np.cos(theta))
    z_path = z_mid + half_h * np.cos(theta)
    x_outer = r_max - length + tube_r  # the tube's centre line at its outermost point
    depth = brentq(lambda d: np.min(wall_x(z_path) - d * shape) - x_outer, 0.0, length)
    x_path = wall_x(z_path) - depth * shape
    path = np.stack([x_path, np.zeros_like(x_path), z_path], axis=1)
    handle = csg.tube(path, (tube_r, tube_w, tube_r), segments=16)
    solid = csg.union([body, handle])

    # The hole at mid-height: between the wall and the tube's inner edge.
    x_mid_tube = float(np.interp(z_mid, z_path[::-1], x_path[::-1]))
    slope = float(np.interp(z_mid, z_path[::-1], np.gradient(x_path, z_path)[::-1]))  # dx/dz of the bar
    x_inner_edge = x_mid_tube + tube_r
    x_wall = -float(radius(z_mid))
    opening = np.array([(x_inner_edge + x_wall) / 2.0, 0.0, z_mid])
    p.record("hole_width_x", x_wall - x_inner_edge)
    p.record("hole_height_z", 2 * half_h - 2 * tube_r)
    return Built(
        solid=solid,
        points={"handle_opening_center": opening, "grip_center": np.array([x_mid_tube, 0.0, z_mid])},
        # A right hand wrapping the handle's outer bar (palm outside, thumb on top) passes its
        # fingers round the bar's -y side into the hole along +y (docs/dataset-generators.md).
        directions={"handle_axis": np.array([0.0, 1.0, 0.0]), "grip_axis": np.array([slope, 0.0, 1.0])},
        heights={"rim_height": height},
        params=p.params,
    )
