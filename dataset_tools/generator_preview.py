"""Preview grid of generated instances (matplotlib, no display needed).

``python -m fcg.dataset_tools.generator_preview OUT.png [--per-category 13] [--seed 0]`` renders
every default instance in its nominal pose with its functional points marked (red: trigger point
or handle opening, blue: grip centre, with the trigger press direction / grip axis as short lines).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from fcg.dataset_tools.generators import CATEGORIES, GeneratedObject, generate  # noqa: E402
from fcg.utils.atomic import atomic_open  # noqa: E402

_LIGHT = np.array([0.3, -0.6, 0.75]) / np.linalg.norm([0.3, -0.6, 0.75])
_BASE = {"drill": (0.95, 0.62, 0.15), "spray_bottle": (0.35, 0.65, 0.9), "mug": (0.8, 0.8, 0.75)}


def _draw(ax, obj: GeneratedObject, elev: float, azim: float, half: float, alpha: float = 1.0) -> None:
    mesh = obj.mesh
    tris = mesh.triangles
    shade = 0.35 + 0.65 * np.clip(mesh.face_normals @ _LIGHT, 0.0, 1.0)
    colors = np.clip(np.asarray(_BASE[obj.category])[None, :] * shade[:, None], 0, 1)
    ax.add_collection3d(
        Poly3DCollection(tris, facecolors=colors, edgecolors="none", linewidths=0, alpha=alpha)
    )
    parts = obj.parts
    for key, colour in (("trigger_point", "red"), ("handle_opening_center", "red"), ("grip_center", "blue")):
        if key in parts:
            pt = np.asarray(parts[key])
            ax.scatter(*pt, color=colour, s=14, depthshade=False, zorder=10)
    for origin, direction in (
        ("trigger_point", "trigger_press_dir"),
        ("grip_center", "grip_axis"),
        ("handle_opening_center", "handle_axis"),
    ):
        if origin in parts and direction in parts:
            a = np.asarray(parts[origin])
            b = a + 0.04 * np.asarray(parts[direction])
            ax.plot(*np.stack([a, b], axis=1), color="k", lw=1.2, zorder=11)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_zlim(-half, half)
    ax.set_box_aspect((1, 1, 1), zoom=1.35)
    ax.set_proj_type("ortho")
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()
    ext = mesh.extents * 100
    ax.set_title(f"{obj.instance_id}\n{ext[0]:.1f} x {ext[1]:.1f} x {ext[2]:.1f} cm", fontsize=7, pad=-4)


def render_grid(
    objects: Sequence[GeneratedObject],
    path: str | Path,
    columns: int = 13,
    elev: float = 12.0,
    azim: float = -80.0,
    dpi: int = 80,
    tile: float = 1.6,
) -> None:
    """One tile per object, ``columns`` per row, written atomically as PNG. Tiles of one category
    share a scale, so the size spread within a category stays visible."""
    rows = -(-len(objects) // columns)
    half = {}
    for obj in objects:
        half[obj.category] = max(half.get(obj.category, 0.0), 0.53 * float(np.max(obj.mesh.extents)))
    fig = plt.figure(figsize=(columns * tile, rows * tile * 1.1))
    for k, obj in enumerate(objects):
        ax = fig.add_subplot(rows, columns, k + 1, projection="3d")
        _draw(ax, obj, elev, azim, half[obj.category])
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.95, wspace=0, hspace=0.1)
    with atomic_open(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=dpi)
    plt.close(fig)


def _draw_hand(ax, grasp) -> None:
    """The explicit grasp's hand: phalanx capsules as thick lines, the palm outline, the wrist."""
    from scipy.spatial.transform import Rotation

    from fcg.robot import hand

    rot = Rotation.from_quat(grasp.hand_quat, scalar_first=True).as_matrix()
    pos = np.asarray(grasp.hand_pos)
    start, end, _ = hand.phalanx_capsules(np.asarray(grasp.joints))
    for a, b in zip(start @ rot.T + pos, end @ rot.T + pos, strict=True):
        ax.plot(*np.stack([a, b], axis=1), color="k", lw=3.5, zorder=20, solid_capstyle="round")
    hx, hy, _ = hand.PALM_HALF_SIZE
    outline = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0], [-hx, -hy, 0]])
    ax.plot(*(outline @ rot.T + pos).T, color="tab:blue", lw=2, zorder=20)
    ax.scatter(*(rot @ np.asarray(hand.WRIST_POS) + pos), color="tab:blue", s=20, zorder=21)


def render_grasps(
    objects: Sequence[GeneratedObject],
    path: str | Path,
    views=((20.0, -60.0), (20.0, 30.0), (75.0, -90.0)),
    dpi: int = 80,
) -> None:
    """One row per object: its automatic explicit grasp from each view (mesh half transparent)."""
    from fcg.dataset_tools.grasps import auto_grasps

    fig = plt.figure(figsize=(3.2 * len(views), 3.2 * len(objects)))
    for row, obj in enumerate(objects):
        grasp = auto_grasps(obj).explicit
        for col, (elev, azim) in enumerate(views):
            ax = fig.add_subplot(len(objects), len(views), row * len(views) + col + 1, projection="3d")
            _draw(ax, obj, elev, azim, 0.55 * float(np.max(obj.mesh.extents)) + 0.04, alpha=0.45)
            _draw_hand(ax, grasp)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.97, wspace=0, hspace=0.08)
    with atomic_open(path, "wb") as handle:
        fig.savefig(handle, format="png", dpi=dpi)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--per-category", type=int, default=13)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--categories", nargs="+", default=list(CATEGORIES))
    parser.add_argument("--azim", type=float, default=-80.0)
    parser.add_argument("--elev", type=float, default=12.0)
    parser.add_argument("--tile", type=float, default=1.6, help="inches per tile")
    parser.add_argument("--grasps", type=Path, help="also render the automatic explicit grasps of instance 0")
    args = parser.parse_args(argv)
    objects = [generate(c, i, args.seed) for c in args.categories for i in range(args.per_category)]
    render_grid(objects, args.out, columns=args.per_category, elev=args.elev, azim=args.azim, tile=args.tile)
    if args.grasps:
        render_grasps([generate(c, 0, args.seed) for c in args.categories], args.grasps)


if __name__ == "__main__":
    main()
