"""``fcg runs export``: a trained policy as a small, self-contained run that can live in git.

The export is a run folder of its own (new id, the given name) holding the source run's resolved
config, metrics and eval tables, and one checkpoint in the usual format whose optimiser state
(Adam's moments and step count) is zeroed and whose file is compressed: the policy (network
parameters, observation normaliser) is exact, the Adam state is gone. ``fcg eval`` and ``fcg view`` use it as they use any run;
``fcg train --resume`` refuses it (a resume would silently restart Adam). The config's
``dataset.root`` is cleared and its ``dataset.name`` is the baked dataset's own, so the policy looks
for its dataset where ``fcg dataset bake`` puts it by default, and ``meta.json`` records the hash
of the dataset it was trained on (``fcg eval`` refuses a different one).
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import numpy as np

from fcg.dataset_tools.manifest import load_manifest
from fcg.dataset_tools.paths import dataset_hash, dataset_root
from fcg.errors import DatasetError, RunError
from fcg.runs.registry import Registry, Run, now_iso
from fcg.train.checkpoint import OPTIMISER_DROPPED, list_checkpoints, read_checkpoint
from fcg.utils.atomic import atomic_open

OPTIMISER_LEAF = ".opt_state"  # leaf paths of TrainState.opt_state start with this (ppo.TrainState)


def strip_optimiser(source: Path, target: Path) -> dict:
    """Copy checkpoint ``source`` to ``target`` with every optimiser leaf zeroed, compressed; returns
    its meta. The leaf list, shapes and dtypes stay, so ``load_checkpoint`` reads it. The step count
    goes too: zero moments under a kept count would be a state Adam never has (its bias correction
    off, the first steps several times the learning rate; docs/training.md "Fork")."""
    arrays, meta = read_checkpoint(source)
    for i, leaf in enumerate(meta["leaves"]):
        key = f"leaf_{i:05d}"
        if leaf["path"].startswith(OPTIMISER_LEAF):
            arrays[key] = np.zeros_like(arrays[key])
    meta[OPTIMISER_DROPPED] = "dropped by fcg runs export"
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    with atomic_open(target, "wb") as handle:
        handle.write(buffer.getvalue())
    return meta


def _manifest_name(root: Path) -> str | None:
    """The name the dataset was baked under (its manifest's), where it says one: a run trained on
    ``dataset.root`` with another preset's config (the smoke PPO on the default dataset) then
    exports a config that names the dataset it learned on."""
    try:
        name = load_manifest(root).get("name")
    except (OSError, DatasetError):
        return None
    return name if isinstance(name, str) and name else None


def export_policy(
    run: Run, registry: Registry, name: str, checkpoint: Path | None = None, dataset: Path | None = None
) -> Run:
    """Export ``run``'s newest (or the given) checkpoint as a new run named ``name`` in ``registry``.

    ``dataset`` is the folder the policy was trained on (default: the hash the run recorded when it
    trained, else the run's ``dataset.root``); its manifest hash goes into the export's meta (the
    toy env uses no dataset)."""
    checkpoints = list_checkpoints(run.checkpoints)
    checkpoint = checkpoint or (checkpoints[-1] if checkpoints else None)
    if checkpoint is None:
        raise RunError(f"{run.checkpoints}: the run has no checkpoint to export")
    config = run.config()
    source_meta = run.meta()
    trained_on = Path(dataset) if dataset else dataset_root(config.dataset)
    digest = None  # the toy env has none
    if config.env.kind == "mjx":
        recorded = None if dataset else source_meta.get("dataset_hash")
        digest = recorded or dataset_hash(trained_on)
    if digest == "":
        raise RunError(
            f"{trained_on / 'manifest.json'}: missing, so the policy's dataset cannot be identified "
            "(pass --dataset FOLDER: the baked dataset the run trained on)"
        )
    config.dataset.root = None
    config.dataset.name = _manifest_name(trained_on) or config.dataset.name
    export = registry.create(
        config,
        name=name,
        tags=source_meta.get("tags", []),
        group=None,
        extra_meta={
            "exported_from": {
                "run": run.id, "name": source_meta.get("name"), "checkpoint": checkpoint.name,
                "host": source_meta.get("host"), "device": source_meta.get("device"),
                "code": source_meta.get("code"), "packages": source_meta.get("packages"),
                "train_wall_time": source_meta.get("train_wall_time"),
            },
            "dataset_hash": digest,
        },
    )  # fmt: skip
    meta = strip_optimiser(checkpoint, export.checkpoints / checkpoint.name)
    if (run.path / "metrics.jsonl").is_file():
        shutil.copy2(run.path / "metrics.jsonl", export.path / "metrics.jsonl")
    for item in run.eval_dir.glob("*"):
        if item.is_file():
            shutil.copy2(item, export.eval_dir / item.name)
    # the eval tables' recorded attempts (results.json names them)
    for item in run.rollouts.glob("eval*.mcap"):
        shutil.copy2(item, export.rollouts / item.name)
    export.update_meta(
        status="finished", end_time=now_iso(), env_steps=meta.get("env_steps"),
        updates=meta.get("update"), curriculum_stage=(meta.get("curriculum") or {}).get("stage"),
    )  # fmt: skip
    return export
