"""Bake instances into the dataset folder: visual mesh, batchable hulls, SDF, mass, grasps, meta.

Layout (docs/architecture.md): ``<root>/<category>/<instance>/{visual.obj, collision.npz, sdf.npz,
meta.json, grasps.json}`` plus ``<root>/manifest.json``. Every instance folder is written with
``atomic_dir``, so a crash leaves the previous version or none, never half of one.

Caching, so that a re-bake with nothing changed is a no-op:
- an instance whose ``bake_key`` (generator inputs or source mesh, code of the bake steps, the
  config sections used) equals the one in its meta.json, and whose files still have the hashes
  recorded there, is skipped without generating anything;
- otherwise each artifact is reused from the old folder when its own key (mesh content, step
  code, step config) is unchanged, and CoACD results come from a content-addressed cache.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import re
import shutil
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import trimesh

from fcg.config import Config, DatasetConfig
from fcg.dataset_tools import collision as collision_step
from fcg.dataset_tools.decompose import coacd_params, decompose, mesh_hash
from fcg.dataset_tools.manifest import GRASPS, instance_dirs, read_meta, sha256_path, write_manifest
from fcg.dataset_tools.mass import mass_properties
from fcg.dataset_tools.paths import cache_dir, dataset_root
from fcg.dataset_tools.sdf import compute_sdf, load_sdf, save_sdf
from fcg.errors import DatasetError
from fcg.utils.atomic import atomic_dir, write_bytes, write_json
from fcg.utils.code_version import source_hash

STEP_MODULES = {
    "collision": ("fcg.dataset_tools.decompose", "fcg.dataset_tools.collision"),
    "sdf": ("fcg.dataset_tools.sdf",),
    "instance": (
        "fcg.dataset_tools.bake", "fcg.dataset_tools.mass", "fcg.dataset_tools.manifest",
        "fcg.dataset_tools.decompose", "fcg.dataset_tools.collision", "fcg.dataset_tools.sdf",
    ),
    # generated meshes, parts and grasps: the generators, the grasp annotator and the hand it uses
    "generated": ("fcg.dataset_tools.generators", "fcg.dataset_tools.grasps", "fcg.robot.hand",
                  "fcg.dataset_tools.grip", "fcg.robot.model", "fcg.robot.scene", "fcg.env.scripted"),
}  # fmt: skip
HASHED_ARTIFACTS = ("visual.obj", "collision.npz", "sdf.npz")  # grasps.json may be re-annotated later


def _key(*parts) -> str:
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


def settings(config: DatasetConfig) -> dict:
    """The config the artifacts depend on; recorded in the manifest and in every bake key."""
    return {
        "hulls_per_object": config.collision.hulls_per_object,
        "vertices_per_hull": config.collision.vertices_per_hull,
        "coacd": coacd_params(config.coacd),
        "sdf": config.sdf.model_dump(),
    }


def export_obj(mesh: trimesh.Trimesh) -> bytes:
    bare = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)  # no name/metadata: export(read(x)) == x
    text = trimesh.exchange.obj.export_obj(
        bare, include_normals=False, include_color=False, include_texture=False, digits=8, header=None
    )
    return text.encode()


def read_visual(path: Path) -> trimesh.Trimesh:
    """The instance mesh exactly as stored (vertex order kept): every artifact derives from it."""
    return trimesh.load(path, force="mesh", process=False)


def _json_ready(value):
    """Plain JSON types (numpy arrays and scalars from generators become lists and numbers)."""
    return json.loads(json.dumps(value, default=lambda v: v.tolist() if hasattr(v, "tolist") else str(v)))


def _artifacts_intact(folder: Path, meta: dict) -> bool:
    recorded = meta.get("artifact_sha256", {})
    return set(recorded) == set(HASHED_ARTIFACTS) and all(
        (folder / name).exists() and sha256_path(folder / name) == digest for name, digest in recorded.items()
    )


def is_current(folder: Path, bake_key: str) -> bool:
    """True when the instance at ``folder`` was baked with ``bake_key`` and is intact."""
    meta = _meta_or_empty(folder)
    return bool(meta) and meta.get("bake_key") == bake_key and _artifacts_intact(folder, meta)


def point_parts(parts: dict) -> dict[str, np.ndarray]:
    """The functional parts that are points (not directions or heights)."""
    return {
        name: np.asarray(value, float)
        for name, value in parts.items()
        if isinstance(value, list)
        and len(value) == 3
        and not name.endswith(("axis", "dir", "direction", "normal"))
    }


def keep_out_points(parts: dict) -> np.ndarray:
    """[n, 3] functional openings the collision hulls should leave free (parts named ``*opening*``,
    e.g. a mug's handle_opening_center): the free space in sight of them is kept out of the hulls
    where the hull count allows (``collision.batchable_hulls``)."""
    points = [p for name, p in point_parts(parts).items() if "opening" in name]
    return np.stack(points) if points else np.zeros((0, 3))


def _parts_inside(parts: dict, hulls: np.ndarray) -> dict[str, bool]:
    """Which functional points the collision hulls cover: a handle opening inside means a closed handle."""
    points = point_parts(parts)
    if not points:
        return {}
    inside = collision_step.inside_hulls(np.stack(list(points.values())), hulls)
    return {name: bool(flag) for name, flag in zip(points, inside, strict=True)}


def _meta_or_empty(folder: Path) -> dict:
    """The instance's meta.json, or {} when it is missing or unreadable (then nothing is reused)."""
    try:
        return read_meta(folder) if (folder / "meta.json").exists() else {}
    except DatasetError:
        return {}


def _reusable(
    folder: Path, previous: dict, step: str, key: str, name: str = "", recorded: str | None = None
) -> bool:
    """The old artifact ``name`` (default ``<step>.npz``) was made with the same key and is
    byte-for-byte what was recorded: ``recorded``, its sha256, defaults to meta.json's
    ``artifact_sha256`` entry (grasps.json's is kept apart, ``grasps_sha256``: a re-annotation may
    change that file, and a changed one is made again by the bake)."""
    name = name or f"{step}.npz"
    path = folder / name
    if recorded is None:
        recorded = previous.get("artifact_sha256", {}).get(name)
    return (
        previous.get("artifact_keys", {}).get(step) == key and path.exists() and recorded == sha256_path(path)
    )


def write_instance(
    folder: Path,
    mesh: trimesh.Trimesh,
    meta: dict,
    config: DatasetConfig,
    bake_key: str,
    write_grasps: Callable[[Path, np.ndarray], dict | None] | None = None,
    grasps_key: str = "",
) -> dict:
    """Bake one instance into ``folder`` atomically; reuse the old folder's artifacts whose keys match.

    ``write_grasps(path, hulls)`` writes grasps.json (it may test them on the collision hulls) and
    returns a report stored as meta.json ``grip`` (or None); without it an existing grasps.json (an
    annotation) is carried over. ``grasps_key`` names everything ``write_grasps`` reads besides the
    hulls: when it and the hulls are unchanged and the old grasps.json is the one it wrote, that file
    and its report are reused (an SDF setting changes no grasp, and the grip check is most of a
    bake's time).
    """
    previous = _meta_or_empty(folder)
    name = folder.name
    with atomic_dir(folder) as tmp:
        write_bytes(tmp / "visual.obj", export_obj(mesh))
        mesh = read_visual(tmp / "visual.obj")
        content = mesh_hash(mesh)
        keep_out = keep_out_points(meta.get("parts", {}))
        keys = {
            "collision": _key(
                keep_out.tolist(),
                content,
                coacd_params(config.coacd),
                config.collision.model_dump(),
                source_hash(*STEP_MODULES["collision"]),
            ),
            "sdf": _key(content, config.sdf.model_dump(), source_hash(*STEP_MODULES["sdf"])),
        }
        if _reusable(folder, previous, "collision", keys["collision"]):
            shutil.copy2(folder / "collision.npz", tmp / "collision.npz")
            report = previous["collision"]
            hulls = collision_step.load_collision(tmp / "collision.npz")
        else:
            raw = decompose(mesh, config.coacd, cache=cache_dir(), name=name)
            hulls = collision_step.batchable_hulls(
                raw, config.collision.hulls_per_object, config.collision.vertices_per_hull, keep_out, mesh
            )
            collision_step.save_collision(tmp / "collision.npz", hulls)
            report = {
                "coacd_hulls": len(raw),
                "coacd_vertices_per_hull": [int(len(h)) for h in raw],
                "hulls": int(hulls.shape[0]),
                "vertices_per_hull": int(hulls.shape[1]),
                **collision_step.fidelity(mesh, hulls),
            }  # no timings: meta.json's bytes are in the dataset hash, which must not change with them
        report = {**report, "parts_inside_collision": _parts_inside(meta.get("parts", {}), hulls)}
        if _reusable(folder, previous, "sdf", keys["sdf"]):
            shutil.copy2(folder / "sdf.npz", tmp / "sdf.npz")
            grid = load_sdf(tmp / "sdf.npz")
        else:
            grid = compute_sdf(mesh, config.sdf.resolution, config.sdf.padding)
            save_sdf(tmp / "sdf.npz", grid)
        grip = None
        if write_grasps is not None:  # tested on the hulls as stored (float32), as the env loads them
            keys["grasps"] = _key(grasps_key, sha256_path(tmp / "collision.npz"))
            if _reusable(
                folder, previous, "grasps", keys["grasps"], GRASPS, previous.get("grasps_sha256", "")
            ):
                shutil.copy2(folder / GRASPS, tmp / GRASPS)
                grip = previous.get("grip")
            else:
                grip = write_grasps(tmp / GRASPS, collision_step.load_collision(tmp / "collision.npz"))
        elif (folder / GRASPS).exists():
            shutil.copy2(folder / GRASPS, tmp / GRASPS)
        full = {
            **meta,
            "bbox_min": mesh.bounds[0].tolist(),
            "bbox_max": mesh.bounds[1].tolist(),
            "faces": int(len(mesh.faces)),
            "watertight": bool(mesh.is_watertight),
            "mass": mass_properties(mesh, grid).to_dict(),
            "collision": report,
            "sdf": {
                "shape": list(grid.sdf.shape),
                "voxel_size": grid.voxel_size,
                "origin": grid.origin.tolist(),
            },
            **({"grip": grip} if grip is not None else {}),
            "bake_key": bake_key,
            "artifact_keys": keys,
            "artifact_sha256": {f: sha256_path(tmp / f) for f in HASHED_ARTIFACTS},
            **({"grasps_sha256": sha256_path(tmp / GRASPS)} if write_grasps is not None else {}),
        }
        full = _json_ready(full)
        write_json(tmp / "meta.json", full)
        _readable(tmp)
    return full


def _readable(folder: Path) -> None:
    """Temporary files and folders are created private (0600/0700); a dataset is for every user."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(folder, 0o777 & ~umask)
    for path in folder.iterdir():
        os.chmod(path, 0o666 & ~umask)


# --------------------------------------------------------------------------- generated instances


def generated_key(category: str, index: int, split: str, config: DatasetConfig, grip: Config) -> str:
    """``grip``: the grip check's config (``fcg.dataset_tools.grip.grip_config``); the grasps depend on it."""
    from fcg.dataset_tools.grip import grip_settings

    return _key("generated", category, index, config.seed, split, source_hash(*STEP_MODULES["generated"]),
                source_hash(*STEP_MODULES["instance"]), settings(config), grip_settings(grip))  # fmt: skip


def split_of(index: int, config: DatasetConfig) -> str:
    return "train" if index < config.train_per_category else "test"


def bake_generated(category: str, index: int, config_json: str, grip_json: str, root: str) -> dict:
    """Generate and bake one instance (runs in a worker process); ``grip_json``: the grip check's Config."""
    from fcg.dataset_tools.generators import generate
    from fcg.dataset_tools.grasps import checked_grasps, save_grasps
    from fcg.dataset_tools.grip import grip_settings

    config = DatasetConfig.model_validate_json(config_json)
    grip = Config.model_validate_json(grip_json)
    started = time.perf_counter()
    obj = generate(category, index, seed=config.seed)
    split = split_of(index, config)
    meta = {
        "id": obj.instance_id,
        "category": category,
        "split": split,
        "source": "generated",
        "generator": {"index": index, "seed": config.seed, "params": obj.params},
        "source_sha256": mesh_hash(obj.mesh),
        "parts": obj.parts,
    }

    checked = []

    def write_grasps(path: Path, hulls: np.ndarray) -> dict:
        checked.append(True)
        grasps, report = checked_grasps(obj, hulls, grip)
        save_grasps(path, grasps)
        return {**report, "palm_collision": grip.robot.palm_collision}

    full = write_instance(
        Path(root) / category / obj.instance_id, obj.mesh, meta, config,
        generated_key(category, index, split, config, grip), write_grasps,
        grasps_key=_key("grasps", mesh_hash(obj.mesh), obj.parts, source_hash(*STEP_MODULES["generated"]),
                        grip_settings(grip)),
    )  # fmt: skip
    return {
        "id": obj.instance_id,
        "seconds": round(time.perf_counter() - started, 2),
        "collision": full["collision"],
        "grip_ok": full["grip"]["ok"],
        "grip_checked": bool(checked),
    }


def _clean_leftovers(root: Path) -> None:
    """Remove temporary folders a killed bake left behind (atomic_dir's ``.<name>.*.tmp``)."""
    for tmp in root.glob("*/.*.tmp"):
        shutil.rmtree(tmp, ignore_errors=True)
    for old in root.glob("*/.*.old-*"):
        shutil.rmtree(old, ignore_errors=True)


def bake_dataset(
    config: DatasetConfig, progress: Callable[[str, int, int], None] | None = None, run: Config | None = None
) -> dict:
    """Bake the generated instances of ``config`` (and refresh the manifest); their grasps are
    checked with ``run``'s robot (``fcg.dataset_tools.grip.grip_config``; None: the default robot).
    Then the MJX grip check (``config.mjx_seeds``, :func:`fcg.dataset_tools.mjx_check.mjx_check`)
    picks among each instance's CPU-passing grasps. Returns a summary: ``{"root", "baked": [...],
    "skipped": [...], "failed": {id: reason}, "mjx": {...}, "seconds"}``."""
    from fcg.dataset_tools.generators import instance_id
    from fcg.dataset_tools.grip import grip_config
    from fcg.dataset_tools.mjx_check import mjx_check

    grip = grip_config(run)

    started = time.perf_counter()
    root = dataset_root(config)
    root.mkdir(parents=True, exist_ok=True)
    _clean_leftovers(root)
    wanted = [(c, i) for c in config.categories for i in range(config.instances_per_category)]
    todo, skipped = [], []
    for category, index in wanted:
        folder = root / category / instance_id(category, index)
        if is_current(folder, generated_key(category, index, split_of(index, config), config, grip)):
            skipped.append(folder.name)
        else:
            todo.append((category, index))
    wanted_ids = {instance_id(c, i) for c, i in wanted}
    for folder in instance_dirs(root):  # generated instances no longer wanted
        if folder.parent.name in config.categories and folder.name not in wanted_ids:
            if _meta_or_empty(folder).get("source") == "generated":
                shutil.rmtree(folder)

    baked, failed = [], {}
    done = len(skipped)
    if progress:
        progress("", done, len(wanted))
    if todo:
        workers = min(config.workers or os.cpu_count() or 1, len(todo))
        config_json, grip_json = config.model_dump_json(), grip.model_dump_json()
        # spawn, not fork: the parent runs rich's refresh thread, and forking a threaded process can deadlock
        with ProcessPoolExecutor(
            max_workers=workers, mp_context=multiprocessing.get_context("spawn")
        ) as pool:
            futures = {
                pool.submit(bake_generated, c, i, config_json, grip_json, str(root)): instance_id(c, i)
                for c, i in todo
            }
            for future in as_completed(futures):
                name = futures[future]
                try:
                    baked.append(future.result())
                except DatasetError as exc:
                    failed[name] = str(exc)
                done += 1
                if progress:
                    progress(name, done, len(wanted))
    rebaked = rebake_imported(config)
    mjx = mjx_check(root, run, config.mjx_seeds, progress)
    write_manifest(root, config.name, settings(config))
    return {
        "root": str(root),
        "baked": baked,
        "rebaked_imported": rebaked,
        "mjx": mjx,
        "skipped": skipped,
        "failed": failed,
        "grip_failed": sorted(b["id"] for b in baked if not b["grip_ok"]),
        "seconds": round(time.perf_counter() - started, 2),
    }


# --------------------------------------------------------------------------- imported instances


def imported_key(visual_sha: str, split: str, parts: dict, config: DatasetConfig) -> str:
    """``parts`` count: an annotated opening (``*opening*``) changes how the hulls are merged."""
    return _key(
        "imported", visual_sha, split, parts, source_hash(*STEP_MODULES["instance"]), settings(config)
    )


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_") or "mesh"


def import_files(
    paths: list[str | Path],
    category: str,
    config: DatasetConfig,
    up: str = "z",
    forward: str = "x",
    scale: str = "auto",
    split: str = "test",
    ids: list[str] | None = None,
) -> list[dict]:
    """Import and bake mesh files as instances of ``category``. Every file is read and checked
    before anything is written; each instance folder is then written atomically."""
    from fcg.dataset_tools.mesh_io import import_mesh

    if category not in ("drill", "spray_bottle", "mug"):
        raise DatasetError(f"--category '{category}': expected drill, spray_bottle or mug")
    if split not in ("train", "test"):
        raise DatasetError(f"--split '{split}': expected train or test")
    ids = ids or [f"{category}_import_{slug(Path(p).stem)}" for p in paths]
    if len(ids) != len(paths) or len(set(ids)) != len(ids):
        raise DatasetError(f"instance ids {ids} must be unique, one per file")
    imported = [import_mesh(p, up=up, forward=forward, scale=scale) for p in paths]
    root = dataset_root(config)
    results = []
    for item, name in zip(imported, ids, strict=True):
        meta = {
            "id": name,
            "category": category,
            "split": split,
            "source": "imported",
            "source_file": item.source,
            "source_sha256": item.source_sha256,
            "import": item.report,
            "warnings": item.warnings,
            "parts": {},
        }
        visual_sha = hashlib.sha256(export_obj(item.mesh)).hexdigest()
        full = write_instance(
            root / category / name,
            item.mesh,
            meta,
            config,
            imported_key(visual_sha, split, meta["parts"], config),
        )
        results.append(full)
    write_manifest(root, config.name, settings(config))
    return results


def rebake_imported(config: DatasetConfig) -> list[str]:
    """Re-bake imported instances whose settings changed, from their stored visual.obj."""
    root = dataset_root(config)
    rebaked = []
    for folder in instance_dirs(root):
        meta = read_meta(folder)
        if meta.get("source") != "imported":
            continue
        key = imported_key(sha256_path(folder / "visual.obj"), meta["split"], meta.get("parts", {}), config)
        if not is_current(folder, key):
            keep = {
                k: meta[k]
                for k in (
                    "id",
                    "category",
                    "split",
                    "source",
                    "source_file",
                    "source_sha256",
                    "import",
                    "warnings",
                    "parts",
                )
                if k in meta
            }
            write_instance(folder, read_visual(folder / "visual.obj"), keep, config, key)
            rebaked.append(folder.name)
    return rebaked


def refresh_manifest(root: str | Path) -> dict:
    """Rewrite the manifest after an edit outside the bake (e.g. a grasp annotation), keeping its settings."""
    from fcg.dataset_tools.manifest import load_manifest

    root = Path(root)
    manifest = load_manifest(root)
    return write_manifest(root, manifest["name"], manifest["settings"])
