"""Where datasets and caches live: one function each, so every command resolves them alike."""

from __future__ import annotations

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
