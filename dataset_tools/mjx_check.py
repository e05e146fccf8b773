"""The bake's MJX grip check: of each instance's grasps that pass the CPU check (meta.json
``grip.candidates``, at most ``fcg.dataset_tools.grip.MJX_CANDIDATES``, best-ranked first), keep
in grasps.json the one the reference controller holds most often in MJX, the physics the policy
trains and is evaluated in.

Why: the CPU check runs in CPU MuJoCo, whose collision routines differ from MJX's, and grasps that
pass it by a few millimetres of eval's index tolerance drop in MJX (docs/results.md, "The
protocol's ceiling"). One eval-mode env holds a slot per (instance, candidate); it plays the
explicit protocol's attempt from the stage-1 start (``fcg.evaluate.scripted``) once per seed,
each attempt with the object mass drawn from the category's distribution as in training, noise
off. Ties keep the better-ranked candidate, so a dataset whose first candidates hold is unchanged.

The result is recorded in each instance's meta.json ``grip.mjx`` (``held``: per candidate, of
``seeds``; ``chosen``: the index into ``grip.candidates``; ``key``). The key covers every
instance's candidates, the grip check's config and this code: a bake that changes nothing skips
the check, and any change runs it again over the whole dataset (one env, one compile).
"""

from __future__ import annotations

import dataclasses
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fcg.config import Config
from fcg.dataset_tools.manifest import GRASPS, instance_dirs, read_meta, sha256_path
from fcg.errors import DatasetError
from fcg.utils.atomic import atomic_dir, write_json

MJX_STEPS = 400  # control steps per attempt at most: eval's 300-step approach and the 75-step test
# the code the attempts run: the key hashes these modules and every fcg module they import
# (fcg.utils.code_version.import_closure), and this file, so that an edit of a CLI, a renderer or
# the trainer does not re-run the check
CODE = ("fcg.dataset_tools.grip", "fcg.env.env", "fcg.evaluate.scripted")


def choose(held: list[int] | np.ndarray) -> int:
    """The candidate to keep: the most holds, the better-ranked (lower index) on a tie."""
    return int(np.argmax(np.asarray(held)))


def check_key(metas: dict[str, dict], grip: Config, seeds: int) -> str:
    """What the check's outcome depends on: each instance's candidates, the config, the code."""
    from fcg.dataset_tools.bake import _key
    from fcg.utils.code_version import closure_hash, source_hash

    candidates = {name: meta["grip"]["candidates"] for name, meta in sorted(metas.items())}
    return _key(
        "mjx",
        candidates,
        grip.model_dump(mode="json"),
        seeds,
        MJX_STEPS,
        closure_hash(*CODE),
        source_hash(__name__),
    )


def _candidates(folder: Path, meta: dict) -> list:
    from fcg.env.env import grasp_arrays

    return [
        grasp_arrays(c["grasps"], f"{folder / 'meta.json'} grip.candidates[{i}]")
        for i, c in enumerate(meta["grip"]["candidates"])
    ]


def mjx_check(
    root: str | Path, run: Config | None = None, seeds: int = 3,
    progress: Callable[[str, int, int], None] | None = None,
) -> dict:  # fmt: skip
    """Run the check over the baked instances of ``root`` that have CPU-passing candidates and
    rewrite the grasps.json (and meta.json) of those whose choice changes, each folder atomically.
    ``run``: the robot the grasps were checked with (``fcg.dataset_tools.grip.grip_config``).
    Returns ``{"instances", "slots", "held": {name: [per candidate]}, "changed": [names], "skipped",
    "seconds"}``; ``skipped`` True when the recorded key matched (nothing played)."""
    import jax

    from fcg.dataset_tools.grip import grip_config
    from fcg.env.env import Env, load_instance
    from fcg.evaluate.scripted import scripted_attempts

    started = time.perf_counter()
    root = Path(root)
    grip = grip_config(run)
    folders = {f.name: f for f in instance_dirs(root)}
    metas = {name: read_meta(f) for name, f in folders.items()}
    metas = {name: m for name, m in metas.items() if m.get("grip", {}).get("candidates")}
    summary = {"instances": len(metas), "slots": 0, "held": {}, "changed": [], "skipped": False}
    if not metas or seeds == 0:
        return {**summary, "seconds": 0.0}
    key = check_key(metas, grip, seeds)
    if all(m["grip"].get("mjx", {}).get("key") == key for m in metas.values()):
        held = {name: m["grip"]["mjx"]["held"] for name, m in metas.items()}
        return {**summary, "held": held, "skipped": True, "seconds": round(time.perf_counter() - started, 2)}

    slots, owners = [], []
    for name, meta in metas.items():
        instance = load_instance(folders[name])
        for explicit, constraint in _candidates(folders[name], meta):
            if explicit is None or constraint is None:
                raise DatasetError(f"{folders[name] / 'meta.json'}: a grip candidate lacks a grasp kind")
            slots.append(dataclasses.replace(instance, grasp_explicit=explicit, grasp_constraint=constraint))
            owners.append(name)
    cfg = grip.model_copy(deep=True)
    cfg.env.representation = "explicit"
    cfg.env.noise.enabled = False  # the reference controller reads the true state
    env = Env(cfg, slots, len(slots), mode="eval")
    play = scripted_attempts(env, MJX_STEPS)
    held = np.zeros(len(slots), np.int64)
    for seed in range(seeds):
        if progress:
            progress(f"MJX grip check, {len(slots)} grasps, seed", seed, seeds)
        held += play(jax.random.PRNGKey(seed))["held"]
    if progress:
        progress(f"MJX grip check, {len(slots)} grasps, seed", seeds, seeds)
    owners_arr = np.asarray(owners)
    for name, meta in metas.items():
        counts = [int(h) for h in held[owners_arr == name]]
        chosen = choose(counts)
        summary["held"][name] = counts
        if _record(folders[name], meta, {"key": key, "seeds": seeds, "held": counts, "chosen": chosen}):
            summary["changed"].append(name)
    summary["slots"] = len(slots)
    return {**summary, "seconds": round(time.perf_counter() - started, 2)}


def _record(folder: Path, meta: dict, result: dict) -> bool:
    """Write the check's result into ``folder`` (atomically: a copy with the new grasps.json and
    meta.json replaces it). Returns whether grasps.json changed."""
    from fcg.dataset_tools.bake import _readable

    chosen = meta["grip"]["candidates"][result["chosen"]]["grasps"]
    previous = meta["grip"].get("mjx", {}).get("chosen", 0)  # meta: the folder's meta.json as read
    with atomic_dir(folder) as tmp:
        for path in folder.iterdir():
            if path.name not in (GRASPS, "meta.json"):
                shutil.copy2(path, tmp / path.name)
        write_json(tmp / GRASPS, chosen)
        new_meta = {**meta, "grip": {**meta["grip"], "mjx": result}}
        if "grasps_sha256" in meta:
            new_meta["grasps_sha256"] = sha256_path(tmp / GRASPS)
        write_json(tmp / "meta.json", new_meta)
        _readable(tmp)
    return result["chosen"] != previous
