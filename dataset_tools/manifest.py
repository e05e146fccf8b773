"""The dataset manifest (``<root>/manifest.json``) and ``validate``: does every instance hold what
training needs, and do the files still match their recorded hashes?

The manifest is derived from the instance folders on disk (their ``meta.json``), never edited by
hand: ``write_manifest`` rescans and rewrites it atomically.
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fcg.errors import DatasetError
from fcg.utils.atomic import write_json

MANIFEST = "manifest.json"
FORMAT = 1
ARTIFACTS = ("visual.obj", "collision.npz", "sdf.npz", "meta.json")  # grasps.json is optional on disk
GRASPS = "grasps.json"
NPZ_ERRORS = (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile)  # a truncated or edited .npz
META_KEYS = ("category", "split", "source", "bbox_min", "bbox_max", "mass", "collision", "parts")


def sha256_path(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def instance_dirs(root: Path) -> list[Path]:
    """Every ``<root>/<category>/<instance>/`` holding a meta.json (temporary folders excluded)."""
    return sorted(
        p.parent
        for p in root.glob("*/*/meta.json")
        if not p.parent.name.startswith(".") and not p.parent.parent.name.startswith(".")
    )


def read_meta(folder: Path) -> dict:
    try:
        return json.loads((folder / "meta.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{folder / 'meta.json'}: unreadable ({exc})") from None


UNRECORDED_PALM = "box"  # grip reports from before the bake recorded the palm (session 8) all used the box


def grip_palm(grip: dict) -> str:
    """The palm collision shape (``robot.palm_collision``) a grip report was made with."""
    return grip.get("palm_collision", UNRECORDED_PALM)


def grip_palms(root: Path) -> set[str]:
    """The palm shapes the grasps of the dataset at ``root`` were checked with (its manifest)."""
    try:
        instances = json.loads((Path(root) / MANIFEST).read_text())["instances"].values()
    except (OSError, json.JSONDecodeError, KeyError) as exc:
        raise DatasetError(f"{Path(root) / MANIFEST}: unreadable ({exc})") from None
    return {entry.get("grip_palm", UNRECORDED_PALM) for entry in instances if "grip_ok" in entry}


def _mjx_held(mjx: dict) -> str:
    """'held/seeds' of the grasp the bake's MJX grip check kept (``fcg.dataset_tools.mjx_check``)."""
    return f"{mjx['held'][mjx['chosen']]}/{mjx['seeds']}"


def build_manifest(root: Path, name: str, settings: dict) -> dict:
    """The manifest of what is on disk now; ``settings`` records the collision and SDF settings."""
    instances: dict[str, dict] = {}
    splits: dict[str, list[str]] = {"train": [], "test": []}
    for folder in instance_dirs(root):
        meta = read_meta(folder)
        files = [f for f in (*ARTIFACTS, GRASPS) if (folder / f).exists()]
        instances[folder.name] = {
            "category": meta["category"],
            "split": meta["split"],
            "source": meta["source"],
            "path": f"{folder.parent.name}/{folder.name}",
            "artifacts": {f: sha256_path(folder / f) for f in files},
            **(
                {"grip_ok": bool(meta["grip"]["ok"]), "grip_palm": grip_palm(meta["grip"])}
                if "grip" in meta
                else {}
            ),
            **({"grip_mjx": _mjx_held(meta["grip"]["mjx"])} if "mjx" in meta.get("grip", {}) else {}),
        }
        splits.setdefault(meta["split"], []).append(folder.name)
    categories = sorted({entry["category"] for entry in instances.values()})
    return {
        "format": FORMAT,
        "name": name,
        "settings": settings,
        "categories": categories,
        "splits": splits,
        "instances": instances,
    }


def write_manifest(root: Path, name: str, settings: dict) -> dict:
    manifest = build_manifest(root, name, settings)
    path = root / MANIFEST
    if not path.exists() or json.loads(path.read_text()) != manifest:
        write_json(path, manifest)
    return manifest


def load_manifest(root: Path) -> dict:
    path = Path(root) / MANIFEST
    if not path.exists():
        raise DatasetError(f"{path}: no manifest (bake the dataset first: fcg dataset bake)")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc})") from None
    if manifest.get("format") != FORMAT:
        raise DatasetError(f"{path}: manifest format {manifest.get('format')!r}, expected {FORMAT}")
    return manifest


@dataclass(frozen=True)
class Problem:
    instance: str
    reason: str
    warning: bool = False  # trainable but flawed (a grasp that fails the grip test); not an error


def _grasps_in_table(folder: Path, meta: dict, grasps) -> list[str]:
    """Target hands (and the stage-1 start hand's straight approach to them, the curriculum's
    first stage: ``grasps.start_approach`` against the collision hulls) below the table with the
    object upright (object frame z up, its lowest point on the table:
    the lowest collision vertex, as the env stands it, else the mesh's): such a target is
    unreachable from the curriculum's nominal start, so it is a problem, not a warning."""
    from fcg.dataset_tools.collision import load_collision
    from fcg.dataset_tools.grasps import APPROACH_DISTANCE, TABLE_TOLERANCE, grasps_table_clearance

    table_z, hulls = float(meta["bbox_min"][2]), None
    try:
        hulls = load_collision(folder / "collision.npz")
        table_z = float(hulls[..., 2].min())
    except NPZ_ERRORS:
        pass  # reported by the collision check; the mesh's lowest point and the open hand stand in

    def what(key: str) -> str:
        kind, _, approach = key.partition("_")
        return (
            f"the stage-1 start hand's {APPROACH_DISTANCE * 100:.0f} cm approach to the {kind} target"
            if approach
            else (f"the {kind} target hand")
        )

    return [
        f"{GRASPS}: {what(key)} reaches {-clear * 1000:.1f} mm into the table with the object upright "
        f"(more than {TABLE_TOLERANCE * 1000:.0f} mm allowed): unreachable, re-annotate it"
        for key, clear in grasps_table_clearance(grasps, table_z, hulls).items()
        if clear < -TABLE_TOLERANCE
    ]


def _grip_problem(grip: dict) -> str:
    """The bake's grip test failed (meta.json ``grip``, ``fcg.dataset_tools.grip.select_grasp``)."""
    h, r = grip["hold"], grip["reach"]
    why = []
    if not h["holds"]:
        why.append(
            f"drops or slips in the close-and-lift test at {h['mass']:.2f} kg (object risen "
            f"{h['lifted'] * 1000:.0f} mm, slip {h['slip_pos'] * 1000:.0f} mm / {math.degrees(h['slip_rot']):.0f} deg)"
        )
    if not r["reached"]:
        why.append(
            f"is not reached from the stage-1 start (object pushed {r['push'] * 1000:.0f} mm, "
            f"closest {r['dpos'] * 1000:.0f} mm)"
        )
    after = grip.get("reach_hold")
    if h["holds"] and r["reached"] and after is not None and not after["holds"]:
        why.append(
            f"holds when placed but not after the scripted reach (object risen {after['lifted'] * 1000:.0f} mm, "
            f"index tip {after['index_error'] * 1000:.0f} mm from its target)"
        )
    return f"{GRASPS}: the explicit target grasp {' and '.join(why)}; best of {grip['tried']} tried"


def _mjx_problem(grip: dict) -> str:
    """The CPU check passed, but the bake's MJX grip check saw none of its grasps held."""
    mjx = grip["mjx"]
    return (
        f"{GRASPS}: the explicit target grasp passes the CPU grip check, but the scripted approach held "
        f"none of its CPU-passing candidates ({len(mjx['held'])}) in MJX ({mjx['seeds']} attempts each; "
        "meta.json grip.mjx): the policy's physics drops it"
    )


def validate(root: Path) -> tuple[dict, list[Problem]]:
    """(manifest, problems). Problems: missing or tampered artifacts, wrong collision shape, bad
    SDF, incomplete meta, no grasp annotation, a target hand in the table with the object upright
    (:func:`_grasps_in_table`), folders the manifest does not know."""
    from fcg.dataset_tools.collision import check_batchable, load_collision
    from fcg.dataset_tools.grasps import load_grasps
    from fcg.dataset_tools.sdf import load_sdf

    root = Path(root)
    manifest = load_manifest(root)
    settings = manifest.get("settings", {})
    problems: list[Problem] = []
    for instance, entry in manifest["instances"].items():
        folder = root / entry["path"]

        def bad(reason: str, instance: str = instance) -> None:
            problems.append(Problem(instance, reason))

        if not folder.is_dir():
            bad(f"folder {folder} is missing")
            continue
        for name in ARTIFACTS:
            if not (folder / name).exists():
                bad(f"{name} is missing")
        for name, digest in entry["artifacts"].items():
            path = folder / name
            if path.exists() and sha256_path(path) != digest:
                bad(f"{name} does not match its hash in the manifest (modified after the bake)")
        if not (folder / GRASPS).exists():
            bad(f"no {GRASPS}: no target grasp yet (annotate it in the viewer)")
        elif GRASPS not in entry["artifacts"]:
            bad(f"{GRASPS} is not in the manifest (re-run fcg dataset bake to record it)")
        if (folder / "meta.json").exists():
            try:
                meta = read_meta(folder)
                missing = [k for k in META_KEYS if k not in meta]
                if missing:
                    bad(f"meta.json lacks {', '.join(missing)}")
                elif (folder / GRASPS).exists():
                    grasps = load_grasps(folder / GRASPS, bounds=(meta["bbox_min"], meta["bbox_max"]))
                    for reason in _grasps_in_table(folder, meta, grasps):
                        bad(reason)
                    grip = meta.get("grip", {})
                    if grip and not grip["ok"]:
                        problems.append(Problem(instance, _grip_problem(grip), warning=True))
                    elif grip.get("mjx", {}).get("held") and not max(grip["mjx"]["held"]):
                        problems.append(Problem(instance, _mjx_problem(grip), warning=True))
            except DatasetError as exc:
                bad(str(exc))
        if (folder / "collision.npz").exists():
            try:
                hulls = load_collision(folder / "collision.npz")
                for reason in check_batchable(
                    hulls, settings["hulls_per_object"], settings["vertices_per_hull"]
                ):
                    bad(f"collision.npz: {reason}")
            except NPZ_ERRORS as exc:
                bad(f"collision.npz unreadable: {exc}")
        if (folder / "sdf.npz").exists():
            try:
                grid = load_sdf(folder / "sdf.npz")
                if grid.sdf.ndim != 3 or not np.isfinite(grid.sdf).all():
                    bad("sdf.npz: not a finite 3-D grid")
                elif not (grid.sdf < 0).any():
                    bad("sdf.npz: no voxel inside the object")
            except NPZ_ERRORS as exc:
                bad(f"sdf.npz unreadable: {exc}")
    known = {entry["path"] for entry in manifest["instances"].values()}
    for folder in instance_dirs(root):
        if f"{folder.parent.name}/{folder.name}" not in known:
            problems.append(Problem(folder.name, "folder on disk is not in the manifest"))
    return manifest, problems
