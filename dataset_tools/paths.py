"""Where datasets and caches live: one function each, so every command resolves them alike."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from fcg.config import DatasetConfig
from fcg.dataset_tools.manifest import MANIFEST, load_manifest
from fcg.errors import DatasetError


def fcg_home() -> Path:
    """``$FCG_HOME``, default ``~/.cache/fcg``."""
    return Path(os.environ.get("FCG_HOME") or Path.home() / ".cache" / "fcg").expanduser()


def dataset_root(config: DatasetConfig) -> Path:
    """``config.root`` if set, else ``$FCG_HOME/datasets/<name>``."""
    if config.root:
        return Path(config.root).expanduser()
    return fcg_home() / "datasets" / config.name


def cache_dir() -> Path:
    """Content-addressed cache shared by all datasets (CoACD results): ``$FCG_HOME/cache``."""
    return fcg_home() / "cache"


def resolve_dataset(name_or_path: str) -> Path:
    """A dataset given by folder (one with a manifest.json) or by name (under $FCG_HOME/datasets)."""
    candidate = Path(name_or_path).expanduser()
    if (candidate / "manifest.json").exists():
        return candidate
    return dataset_root(DatasetConfig(name=name_or_path))


# the artifacts training and evaluation read besides meta.json's category and split
# (fcg.env.env.load_instance); meta.json itself is provenance: it holds the cache keys of the
# bake's checks, which hash the code that ran them
CONTENT_ARTIFACTS = ("collision.npz", "sdf.npz", "grasps.json")


def dataset_hash(root: str | Path) -> str:
    """What a run, an export and a recording name as the dataset they used: the first 16 hex
    digits of the SHA-256 of the manifest's content view, each instance's category, split and the
    hashes of its collision hulls, SDF and grasps ('' without a manifest). Provenance is left out
    (meta.json, the visual mesh, source paths, the grip checks' summaries), so a re-bake that gives
    the same objects and grasps after an unrelated code change names the same dataset, and a
    dataset with its visual meshes removed (``make gpu-data``) is the same dataset."""
    if not (Path(root) / MANIFEST).is_file():
        return ""
    manifest = load_manifest(Path(root))  # DatasetError naming the file: not JSON, another format
    try:
        content = {
            name: {
                "category": entry["category"],
                "split": entry["split"],
                "artifacts": {f: entry["artifacts"][f] for f in CONTENT_ARTIFACTS if f in entry["artifacts"]},
            }
            for name, entry in sorted(manifest["instances"].items())
        }
    except (KeyError, TypeError, AttributeError) as exc:
        raise DatasetError(
            f"{Path(root) / MANIFEST}: not a dataset manifest ({exc!r}); bake the dataset again"
        ) from None
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:16]
