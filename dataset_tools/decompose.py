"""CoACD convex decomposition: one subprocess per mesh (a crash or a hang costs that mesh only),
results cached by the content hash of mesh + parameters + CoACD version. Meshes run in parallel
because the bake runs instances in parallel worker processes (``bake.bake_dataset``).

Run as ``python -m fcg.dataset_tools.decompose IN.npz OUT.npz PARAMS_JSON``: the worker side.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np
import trimesh

from fcg.config import CoacdConfig
from fcg.errors import DatasetError
from fcg.utils.atomic import atomic_open

# CoACD's own name for each config field; `timeout_s` is ours, not CoACD's.
_COACD_ARGS = (
    "threshold", "max_convex_hull", "preprocess_mode", "preprocess_resolution", "resolution", "mcts_nodes",
    "mcts_iterations", "mcts_max_depth", "decimate", "max_ch_vertex", "seed",
)  # fmt: skip


def coacd_params(config: CoacdConfig) -> dict:
    """The keyword arguments passed to ``coacd.run_coacd`` (also the cache key's parameter part)."""
    dumped = config.model_dump()
    return {name: dumped[name] for name in _COACD_ARGS if name in dumped}


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    """sha256 of the vertex and face arrays (float64 / int64, C order): equal meshes, equal hash."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()


def cache_key(mesh: trimesh.Trimesh, config: CoacdConfig) -> str:
    text = json.dumps(
        {"mesh": mesh_hash(mesh), "params": coacd_params(config), "coacd": metadata.version("coacd")}
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _save_hulls(path: Path, hulls: list[np.ndarray]) -> None:
    with atomic_open(path, "wb") as handle:
        np.savez(handle, **{f"hull_{i:03d}": h.astype(np.float64) for i, h in enumerate(hulls)})


def _load_hulls(path: Path) -> list[np.ndarray]:
    with np.load(path) as data:
        return [data[k] for k in sorted(data.files)]


def decompose(
    mesh: trimesh.Trimesh, config: CoacdConfig, cache: str | Path | None = None, name: str = "mesh"
) -> list[np.ndarray]:
    """Convex hulls (vertex arrays, [n_i, 3]) of ``mesh`` by CoACD in a subprocess, from cache if there."""
    key = cache_key(mesh, config)
    cached = Path(cache) / "coacd" / f"{key}.npz" if cache is not None else None
    if cached is not None and cached.exists():
        return _load_hulls(cached)
    with tempfile.TemporaryDirectory(prefix="fcg-coacd-") as tmp:
        src, out = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(src, vertices=np.asarray(mesh.vertices, np.float64), faces=np.asarray(mesh.faces, np.int32))
        command = [
            sys.executable,
            "-m",
            "fcg.dataset_tools.decompose",
            str(src),
            str(out),
            json.dumps(coacd_params(config)),
        ]
        try:
            proc = subprocess.run(command, capture_output=True, text=True, timeout=config.timeout_s)
        except subprocess.TimeoutExpired:
            raise DatasetError(
                f"{name}: CoACD did not finish within {config.timeout_s:g} s (dataset.coacd.timeout_s)"
            ) from None
        if proc.returncode != 0 or not out.exists():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["no output"]
            raise DatasetError(f"{name}: CoACD failed (exit {proc.returncode}): {tail[0]}")
        hulls = _load_hulls(out)
    if not hulls:
        raise DatasetError(f"{name}: CoACD returned no hulls")
    if cached is not None:
        _save_hulls(cached, hulls)
    return hulls


def _worker(src: str, out: str, params_json: str) -> None:
    import coacd

    coacd.set_log_level("error")
    with np.load(src) as data:
        mesh = coacd.Mesh(data["vertices"], data["faces"])
    parts = coacd.run_coacd(mesh, **json.loads(params_json))
    _save_hulls(Path(out), [np.asarray(vertices) for vertices, _ in parts])


if __name__ == "__main__":
    _worker(*sys.argv[1:4])
