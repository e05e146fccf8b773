"""Foxglove's well-known message types, JSON-encoded, so that Foxglove opens our MCAP files.

Foxglove recognises a channel by its schema *name* (``foxglove.SceneUpdate``,
``foxglove.FrameTransforms``); the JSON-schema text describes the fields. The schemas here are
written from Foxglove's published field lists (foxglove-sdk ``schemas/jsonschema``) for the
fields we emit; every entity carries every required field (empty lists where unused).
Quaternions are ``{x, y, z, w}`` in Foxglove and ``(w, x, y, z)`` everywhere else in fcg.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

SCENE_UPDATE = "foxglove.SceneUpdate"
FRAME_TRANSFORMS = "foxglove.FrameTransforms"
WORLD_FRAME = "world"


def _obj(title: str, props: dict[str, Any], required: Sequence[str] | None = None) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props, "required": list(required or props)}


def _num() -> dict[str, str]:
    return {"type": "number"}


_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_DURATION = {
    "type": "object",
    "title": "duration",
    "properties": {
        "sec": {"type": "integer"},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_VECTOR3 = _obj("foxglove.Vector3", {"x": _num(), "y": _num(), "z": _num()})
_POINT3 = _obj("foxglove.Point3", {"x": _num(), "y": _num(), "z": _num()})
_QUATERNION = _obj("foxglove.Quaternion", {"x": _num(), "y": _num(), "z": _num(), "w": _num()})
_COLOR = _obj("foxglove.Color", {"r": _num(), "g": _num(), "b": _num(), "a": _num()})
_POSE = _obj("foxglove.Pose", {"position": _VECTOR3, "orientation": _QUATERNION})


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


_ENTITY = _obj(
    "foxglove.SceneEntity",
    {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _DURATION,
        "frame_locked": {"type": "boolean"},
        "metadata": _array(
            _obj("foxglove.KeyValuePair", {"key": {"type": "string"}, "value": {"type": "string"}})
        ),
        "arrows": {"type": "array"},
        "cubes": _array(_obj("foxglove.CubePrimitive", {"pose": _POSE, "size": _VECTOR3, "color": _COLOR})),
        "spheres": _array(
            _obj("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VECTOR3, "color": _COLOR})
        ),
        "cylinders": _array(
            _obj(
                "foxglove.CylinderPrimitive",
                {
                    "pose": _POSE,
                    "size": _VECTOR3,
                    "bottom_scale": _num(),
                    "top_scale": _num(),
                    "color": _COLOR,
                },
            )
        ),
        "lines": {"type": "array"},
        "triangles": _array(
            _obj(
                "foxglove.TriangleListPrimitive",
                {
                    "pose": _POSE,
                    "points": _array(_POINT3),
                    "color": _COLOR,
                    "colors": _array(_COLOR),
                    "indices": _array({"type": "integer", "minimum": 0}),
                },
            )
        ),
        "texts": {"type": "array"},
        "models": {"type": "array"},
    },
)

SCENE_UPDATE_SCHEMA = _obj(
    SCENE_UPDATE,
    {
        "deletions": _array(
            _obj(
                "foxglove.SceneEntityDeletion",
                {"timestamp": _TIME, "type": {"type": "integer"}, "id": {"type": "string"}},
            )
        ),
        "entities": _array(_ENTITY),
    },
    required=[],
)

FRAME_TRANSFORMS_SCHEMA = _obj(
    FRAME_TRANSFORMS,
    {
        "transforms": _array(
            _obj(
                "foxglove.FrameTransform",
                {
                    "timestamp": _TIME,
                    "parent_frame_id": {"type": "string"},
                    "child_frame_id": {"type": "string"},
                    "translation": _VECTOR3,
                    "rotation": _QUATERNION,
                },
            )
        )
    },
    required=[],
)


def time_dict(t_ns: int) -> dict[str, int]:
    return {"sec": int(t_ns // 1_000_000_000), "nsec": int(t_ns % 1_000_000_000)}


def vec3(v: Sequence[float]) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def quat_wxyz_to_dict(q: Sequence[float]) -> dict[str, float]:
    return {"x": float(q[1]), "y": float(q[2]), "z": float(q[3]), "w": float(q[0])}


def quat_dict_to_wxyz(d: dict[str, float]) -> np.ndarray:
    return np.array([d["w"], d["x"], d["y"], d["z"]], dtype=np.float64)


def vec3_from_dict(d: dict[str, float]) -> np.ndarray:
    return np.array([d["x"], d["y"], d["z"]], dtype=np.float64)


def pose_dict(pos: Sequence[float], quat_wxyz: Sequence[float]) -> dict[str, Any]:
    return {"position": vec3(pos), "orientation": quat_wxyz_to_dict(quat_wxyz)}


def color_dict(rgba: Sequence[float]) -> dict[str, float]:
    return {"r": float(rgba[0]), "g": float(rgba[1]), "b": float(rgba[2]), "a": float(rgba[3])}


def frame_transforms(
    t_ns: int, names: Sequence[str], pos: np.ndarray, quat_wxyz: np.ndarray
) -> dict[str, Any]:
    """One ``foxglove.FrameTransforms`` message: every body's pose in the world frame."""
    stamp = time_dict(t_ns)
    return {
        "transforms": [
            {
                "timestamp": stamp,
                "parent_frame_id": WORLD_FRAME,
                "child_frame_id": name,
                "translation": vec3(p),
                "rotation": quat_wxyz_to_dict(q),
            }
            for name, p, q in zip(names, pos, quat_wxyz, strict=True)
        ]
    }


def empty_entity(t_ns: int, frame_id: str, entity_id: str) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` with every required field; callers append primitives."""
    return {
        "timestamp": time_dict(t_ns),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": True,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        "spheres": [],
        "cylinders": [],
        "lines": [],
        "triangles": [],
        "texts": [],
        "models": [],
    }


SDF_COLOR_RANGE = 0.02  # metres: signed distances beyond +-2 cm get the end colours
HOLD_RGBA = (0.98, 0.78, 0.16, 1.0)
TARGET_RGBA = (1.0, 0.47, 0.0, 1.0)
MARKER_SIZE = 0.012  # metres: sphere diameter of the point markers


def signed_distance_colors(distances: np.ndarray, scale: float = SDF_COLOR_RANGE) -> np.ndarray:
    """RGB uint8 per distance: red inside (< 0), white on the surface, blue outside; NaN grey."""
    d = np.clip(np.asarray(distances, dtype=np.float64) / scale, -1.0, 1.0)
    white = np.array([255.0, 255.0, 255.0])
    red, blue = np.array([220.0, 30.0, 30.0]), np.array([30.0, 80.0, 220.0])
    t = np.abs(np.nan_to_num(d))[:, None]
    colors = np.where((d < 0)[:, None], white + t * (red - white), white + t * (blue - white))
    colors[np.isnan(d)] = 128.0
    return np.round(colors).astype(np.uint8)


def point_markers(t_ns: int, entity_id: str, points: np.ndarray, rgba: np.ndarray) -> dict[str, Any]:
    """A world-frame entity of small spheres, one per point, ``rgba`` [N, 4] in 0..1."""
    entity = empty_entity(t_ns, WORLD_FRAME, entity_id)
    entity["frame_locked"] = False
    identity = quat_wxyz_to_dict((1.0, 0.0, 0.0, 0.0))
    size = vec3((MARKER_SIZE, MARKER_SIZE, MARKER_SIZE))
    entity["spheres"] = [
        {"pose": {"position": vec3(p), "orientation": identity}, "size": size, "color": color_dict(c)}
        for p, c in zip(np.nan_to_num(points), rgba, strict=True)
    ]
    return entity
