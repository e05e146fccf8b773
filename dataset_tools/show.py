"""``fcg dataset show ID``: one PNG contact sheet per instance (mesh, hulls, SDF slices, targets)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fcg.dataset_tools.collision import hull_meshes, load_collision
from fcg.dataset_tools.manifest import GRASPS
from fcg.dataset_tools.sdf import load_sdf
from fcg.utils.atomic import atomic_open

VIEWS = (("side (x-z)", 0, 2), ("top (x-y)", 0, 1), ("front (y-z)", 1, 2))


def _targets(folder: Path, meta: dict) -> dict[str, np.ndarray]:
    """Named points to mark: functional parts (3-vectors that are points) and grasp targets."""
    from fcg.dataset_tools.bake import point_parts

    points = point_parts(meta.get("parts", {}))
    if (folder / GRASPS).exists():
        grasps = json.loads((folder / GRASPS).read_text())
        if "explicit" in grasps:
            points["grasp hand_pos"] = np.asarray(grasps["explicit"]["hand_pos"], float)
        if "constraint" in grasps:
            points["grasp index_tip"] = np.asarray(grasps["constraint"]["index_tip"], float)
    return points


def contact_sheet(folder: Path, out: Path) -> Path:
    """Render ``folder`` (an instance) to ``out``: a 3 x 3 grid of projections and SDF slices."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    from fcg.dataset_tools.bake import read_visual

    meta = json.loads((folder / "meta.json").read_text())
    mesh = read_visual(folder / "visual.obj")
    hulls = load_collision(folder / "collision.npz")
    grid = load_sdf(folder / "sdf.npz")
    targets = _targets(folder, meta)
    fig, axes = plt.subplots(3, 3, figsize=(13, 12))
    colours = plt.cm.tab10(np.arange(len(hulls)) % 10)
    for col, (title, a, b) in enumerate(VIEWS):
        ax = axes[0, col]
        tri = mesh.vertices[mesh.faces][:, :, [a, b]]
        ax.add_collection(
            PolyCollection(
                tri, facecolor=(0.5, 0.5, 0.6, 0.15), edgecolor=(0.2, 0.2, 0.3, 0.25), linewidth=0.2
            )
        )
        for name, p in targets.items():
            ax.plot(p[a], p[b], "o", ms=7, label=name)
        ax.set_title(f"mesh, {title}")
        ax = axes[1, col]
        for k, part in enumerate(hull_meshes(hulls)):
            tri = part.vertices[part.faces][:, :, [a, b]]
            ax.add_collection(
                PolyCollection(tri, facecolor=(*colours[k][:3], 0.12), edgecolor=colours[k], linewidth=0.4)
            )
        ax.set_title(f"{len(hulls)} hulls x {hulls.shape[1]} vertices, {title}")
        for ax in axes[:2, col]:
            ax.set_xlim(mesh.bounds[0][a] - 0.01, mesh.bounds[1][a] + 0.01)
            ax.set_ylim(mesh.bounds[0][b] - 0.01, mesh.bounds[1][b] + 0.01)
            ax.set_aspect("equal")
        normal = 3 - a - b
        index = int(
            np.argmin(np.abs(grid.origin[normal] + grid.voxel_size * np.arange(grid.sdf.shape[normal])))
        )
        plane = np.take(grid.sdf, index, axis=normal)
        lo = grid.origin[[a, b]] - grid.voxel_size / 2
        hi = lo + grid.voxel_size * np.array(plane.shape)
        limit = float(np.abs(plane).max())
        ax = axes[2, col]
        image = ax.imshow(
            plane.T, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), cmap="RdBu", vmin=-limit, vmax=limit
        )
        ax.contour(
            plane.T,
            levels=[0],
            colors="k",
            linewidths=0.8,
            extent=(lo[0], hi[0], lo[1], hi[1]),
            origin="lower",
        )
        ax.set_title(f"SDF slice through the origin, {title}")
        fig.colorbar(image, ax=ax, fraction=0.046, label="m")
    if targets:
        axes[0, 0].legend(fontsize=7, loc="upper left")
    report = meta.get("collision", {})
    fig.suptitle(
        f"{folder.name} ({meta['category']}, {meta['split']}, {meta['source']}): IoU {report.get('volume_iou', float('nan')):.3f}, "
        f"surface mean {1000 * report.get('mesh_to_hulls_mean_m', float('nan')):.1f} mm / p95 "
        f"{1000 * report.get('mesh_to_hulls_p95_m', float('nan')):.1f} mm, volume {meta['mass']['volume'] * 1e6:.0f} cm^3"
        f" ({meta['mass']['method']}){'' if (folder / GRASPS).exists() else ', NO GRASP ANNOTATION'}"
    )
    fig.tight_layout()
    with atomic_open(out, "wb") as handle:
        fig.savefig(handle, format="png", dpi=80)
    plt.close(fig)
    return out
