"""``grasps.json`` of one instance (docs/architecture.md), read, validated and written atomically.

Schema, object frame: ``{"explicit": {"hand_pos": [3], "hand_quat": [4], "joints": [5]},
"constraint": {"index_tip": [3], "hand_quat": [4]}}``; either representation may be absent.
Until ``fcg.dataset_tools.grasps`` (branch datagen) is merged this is the viewer's own reader and
writer; the two must agree on the schema above.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from fcg.errors import DatasetError
from fcg.utils.atomic import write_json

FIELDS = {
    "explicit": {"hand_pos": 3, "hand_quat": 4, "joints": 5},
    "constraint": {"index_tip": 3, "hand_quat": 4},
}
MAX_DISTANCE = 1.0  # metres from the object origin: anything further is a mistake, not a grasp


def validate_grasps(
    grasps: Any, source: str, joint_range: np.ndarray | None = None
) -> dict[str, dict[str, list[float]]]:
    """The grasps with unit quaternions, or :class:`DatasetError` naming ``source`` and the bad key."""
    if not isinstance(grasps, dict) or not grasps or set(grasps) - set(FIELDS):
        raise DatasetError(
            f"{source}: expected an object with keys among {sorted(FIELDS)}, got {grasps!r:.80}"
        )
    out: dict[str, dict[str, list[float]]] = {}
    for kind, entry in grasps.items():
        fields = FIELDS[kind]
        if not isinstance(entry, dict) or set(entry) != set(fields):
            raise DatasetError(f"{source}: {kind} must have exactly the keys {sorted(fields)}")
        clean = {}
        for key, n in fields.items():
            value = entry[key]
            if (
                not isinstance(value, list | tuple)
                or len(value) != n
                or not all(
                    isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value
                )
            ):
                raise DatasetError(f"{source}: {kind}.{key} must be {n} finite numbers, got {value!r:.80}")
            clean[key] = [float(v) for v in value]
        norm = float(np.linalg.norm(clean["hand_quat"]))
        if not 0.9 < norm < 1.1:  # a typo, not rounding: refuse rather than guess
            raise DatasetError(f"{source}: {kind}.hand_quat is not a unit quaternion (norm {norm:.3g})")
        clean["hand_quat"] = [v / norm for v in clean["hand_quat"]]
        point = clean.get("hand_pos", clean.get("index_tip"))
        if np.linalg.norm(point) > MAX_DISTANCE:
            raise DatasetError(
                f"{source}: {kind} lies {np.linalg.norm(point):.2f} m from the object (> {MAX_DISTANCE} m)"
            )
        if kind == "explicit" and joint_range is not None:
            lo, hi = joint_range[:, 0] - 1e-9, joint_range[:, 1] + 1e-9
            bad = [i for i, q in enumerate(clean["joints"]) if not lo[i] <= q <= hi[i]]
            if bad:
                raise DatasetError(
                    f"{source}: explicit.joints[{bad[0]}] = {clean['joints'][bad[0]]:.3f} "
                    f"outside [{lo[bad[0]]:.3f}, {hi[bad[0]]:.3f}]"
                )
        out[kind] = clean
    return out


def load_grasps(path: str | Path) -> dict[str, dict[str, list[float]]] | None:
    """The validated grasps at ``path``, or None when the instance has no annotation yet."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: unreadable grasps file ({exc})") from exc
    return validate_grasps(data, str(path))


def save_grasps(
    path: str | Path, grasps: dict[str, Any], joint_range: np.ndarray | None = None
) -> dict[str, Any]:
    clean = validate_grasps(grasps, str(path), joint_range)
    write_json(path, clean)
    return clean
