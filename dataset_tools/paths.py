"""Where datasets and caches live: one function each, so every command resolves them alike."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from fcg.config import DatasetConfig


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


def dataset_hash(root: str | Path) -> str:
    """First 16 hex digits of the SHA-256 of the dataset's ``manifest.json`` ('' without one): what
    a run, an export and a recording name as the dataset they used."""
    manifest = Path(root) / "manifest.json"
    return hashlib.sha256(manifest.read_bytes()).hexdigest()[:16] if manifest.is_file() else ""
