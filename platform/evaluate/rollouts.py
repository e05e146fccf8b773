"""Evaluation attempts to MCAP (``<run>/rollouts/eval_<split>_<k>.mcap``) for ``fcg view``.

The protocol traces a few slots of its first batch (``Attempts.trace``, distinct objects spread
over the env's list, since slot ``i`` holds instance ``i % num_instances``); each becomes one file with that
instance's scene. Frame ``t`` shows the state in which action ``t`` was taken, with the reward and
flags that action earned: the env auto-resets a finished episode inside its step, so the state
after the last action is not kept and the last frame is the one before it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fcg.errors import RecordingError


def _target(trace: dict, t: int, k: int, representation: str) -> dict:
    if representation == "explicit":
        return {
            "kind": "explicit",
            "hand_pos": trace["target_pos"][t, k],
            "hand_quat": trace["target_quat"][t, k],
            "joints": trace["target_joints"][t, k],
        }
    return {
        "kind": "constraint",
        "index_tip": trace["target_pos"][t, k],
        "hand_quat": trace["target_quat"][t, k],
    }


def write_rollouts(env, trace: dict, folder: Path, metadata: dict, prefix: str = "eval") -> list[Path]:
    """One MCAP file per traced slot, ``<prefix>_<split>_<k>.mcap`` with the instance's split;
    ``metadata`` holds run_id, checkpoint, dataset_hash, seed."""
    from fcg.record import EpisodeWriter

    if not hasattr(env, "recording_model"):
        raise RecordingError(f"{type(env).__name__} has no recording_model: it cannot be recorded")
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k, instance in enumerate(np.asarray(trace["instance"]).tolist()):
        steps = int(trace["steps"][k])
        inst = env.instances[instance]
        split = inst.split or "all"
        path = folder / f"{prefix}_{split}_{k:03d}.mcap"
        meta = {**metadata, "object_instance": f"{inst.category}/{inst.name}", "split": split}
        model = env.recording_model(instance)
        with EpisodeWriter(path, model, meta, control_dt=env.cfg.env.control_dt) as writer:
            writer.begin_episode({"instance": meta["object_instance"], "split": split, "attempt": k})
            for t in range(steps):
                success = bool(trace["success"][t, k] > 0.5)
                truncated = bool(trace["truncated"][t, k])
                terminated = bool(trace["done"][t, k]) and not (success or truncated)
                writer.add_step(
                    body_pos=trace["xpos"][t, k], body_quat=trace["xquat"][t, k], qpos=trace["qpos"][t, k],
                    action=trace["action"][t, k], reward_total=float(trace["reward"][t, k]),
                    success=success, terminated=terminated, truncated=truncated, target=_target(trace, t, k, env.representation),
                    sdf_points=trace["sdf_points"][t, k], sdf_distances=trace["sdf_distances"][t, k],
                    hold_points=trace["hold_points"][t, k], stage=int(trace["stage"][t, k]),
                )  # fmt: skip
        paths.append(path)
    return paths
