"""Episodes to and from MCAP files (zstd chunks) that Foxglove opens and ``fcg view`` replays.

Layout of one file (topics, schema names; every message JSON):

- ``/scene`` ``foxglove.SceneUpdate``: once, every drawn geom in its body's frame.
- ``/tf`` ``foxglove.FrameTransforms``: per step, every body's pose in ``world``.
- ``/fcg/episode`` ``fcg.Episode``: at each episode start, its index and free-form info.
- ``/fcg/qpos``, ``/fcg/action``, ``/fcg/observation`` ``fcg.Vector``: per step.
- ``/fcg/reward`` ``fcg.Reward``: per step, the total and every term by name.
- ``/fcg/status`` ``fcg.Status``: per step, success / terminated / truncated.
- ``/fcg/target_grasp`` ``fcg.TargetGrasp``: per step, the target in the world frame (explicit:
  hand pose + joints + the ghost hand's body poses; constraint: index-tip point + hand orientation).
- ``/fcg/sdf_points`` ``fcg.PointValues``: per step, the SDF query points and their signed distances.
- ``/fcg/hold_points`` ``fcg.Points``; ``/fcg/curriculum`` ``fcg.Stage``.
- ``/markers`` ``foxglove.SceneUpdate``: per step, those points as spheres for Foxglove's 3D panel.
- metadata record ``fcg.recording``: run id, checkpoint, dataset hash, object instance, seed,
  format version, control dt.

Per-step messages carry ``episode`` and ``step``; ``/tf`` is matched to its step by log time.
"""

from __future__ import annotations

import contextlib
import json
import math
import struct
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fcg.errors import RecordingError
from fcg.record import foxglove as fx
from fcg.record.scene import (
    SceneDescription,
    body_frame_names,
    scene_from_model,
    scene_from_update,
    scene_update,
)
from fcg.utils.atomic import atomic_open

FORMAT_VERSION = "1"
METADATA_NAME = "fcg.recording"
REQUIRED_METADATA = ("run_id", "checkpoint", "dataset_hash", "object_instance", "seed")
EPISODE_GAP_NS = 1_000_000_000  # one second of log time between episodes


class RecordingTruncatedWarning(UserWarning):
    """The file ended early (a crash while writing); the intact part was read."""


def _schema(title: str, props: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props}


_INT = {"type": "integer"}
_NUM_ARRAY = {"type": "array", "items": {"type": ["number", "null"]}}
_POINTS = {"type": "array", "items": _NUM_ARRAY}
_STEP = {"episode": _INT, "step": _INT}

SCHEMAS: dict[str, dict[str, Any]] = {
    fx.SCENE_UPDATE: fx.SCENE_UPDATE_SCHEMA,
    fx.FRAME_TRANSFORMS: fx.FRAME_TRANSFORMS_SCHEMA,
    "fcg.Episode": _schema("fcg.Episode", {"episode": _INT, "info": {"type": "object"}}),
    "fcg.Vector": _schema("fcg.Vector", {**_STEP, "values": _NUM_ARRAY}),
    "fcg.Reward": _schema(
        "fcg.Reward",
        {
            **_STEP,
            "total": {"type": ["number", "null"]},
            "terms": {"type": "object", "additionalProperties": {"type": ["number", "null"]}},
        },
    ),
    "fcg.Status": _schema(
        "fcg.Status",
        {
            **_STEP,
            "success": {"type": "boolean"},
            "terminated": {"type": "boolean"},
            "truncated": {"type": "boolean"},
        },
    ),
    "fcg.TargetGrasp": _schema(
        "fcg.TargetGrasp",
        {
            **_STEP,
            "kind": {"enum": ["explicit", "constraint"]},
            "hand_pos": _NUM_ARRAY,
            "hand_quat": _NUM_ARRAY,
            "joints": _NUM_ARRAY,
            "index_tip": _NUM_ARRAY,
            "ghost": {"type": ["object", "null"]},
        },
    ),
    "fcg.PointValues": _schema("fcg.PointValues", {**_STEP, "points": _POINTS, "values": _NUM_ARRAY}),
    "fcg.Points": _schema("fcg.Points", {**_STEP, "points": _POINTS}),
    "fcg.Stage": _schema("fcg.Stage", {**_STEP, "stage": _INT}),
}

TOPICS: dict[str, str] = {
    "/scene": fx.SCENE_UPDATE,
    "/tf": fx.FRAME_TRANSFORMS,
    "/fcg/episode": "fcg.Episode",
    "/fcg/qpos": "fcg.Vector",
    "/fcg/action": "fcg.Vector",
    "/fcg/observation": "fcg.Vector",
    "/fcg/reward": "fcg.Reward",
    "/fcg/status": "fcg.Status",
    "/fcg/target_grasp": "fcg.TargetGrasp",
    "/fcg/sdf_points": "fcg.PointValues",
    "/fcg/hold_points": "fcg.Points",
    "/fcg/curriculum": "fcg.Stage",
    "/markers": fx.SCENE_UPDATE,
}


def _floats(values: Any) -> list[Any]:
    """JSON has no NaN: non-finite numbers become null (read back as NaN)."""
    return [float(v) if math.isfinite(v) else None for v in np.asarray(values, dtype=np.float64).reshape(-1)]


def _points(values: Any) -> list[list[Any]]:
    arr = np.asarray(values, dtype=np.float64)
    return [_floats(p) for p in arr.reshape(-1, arr.shape[-1])]


def _num(v: Any) -> float:
    return np.nan if v is None else float(v)


def _array(values: Any) -> np.ndarray:
    return np.array(
        [[_num(v) for v in row] if isinstance(row, list) else _num(row) for row in values], dtype=np.float64
    )


class EpisodeWriter:
    """Write episodes of one model to ``path`` (MCAP, zstd). Nothing appears at ``path`` until :meth:`close`.

    ``metadata`` must name ``run_id``, ``checkpoint``, ``dataset_hash``, ``object_instance`` and ``seed``
    (empty strings are allowed where unknown); other string-able keys are kept too. Use as a context
    manager: an exception inside the block discards the file.
    """

    def __init__(
        self,
        path: str | Path,
        model: Any,
        metadata: Mapping[str, Any],
        *,
        control_dt: float = 1.0 / 30.0,
        hand_site: str = "hand",
        chunk_size: int = 1 << 20,
    ):
        from mcap.writer import CompressionType, Writer

        missing = [k for k in REQUIRED_METADATA if k not in metadata]
        if missing:
            raise RecordingError(f"{path}: recording metadata lacks {', '.join(missing)}")
        self.path = Path(path)
        self.model = model
        self.frames = body_frame_names(model)
        self.nbody = model.nbody
        self._dt_ns = int(round(control_dt * 1e9))
        self._stack = contextlib.ExitStack()
        self._file = self._stack.enter_context(atomic_open(self.path, "wb"))
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="fcg")
        self._channels: dict[str, int] = {}
        for topic, schema_name in TOPICS.items():
            sid = self._writer.register_schema(
                schema_name, "jsonschema", json.dumps(SCHEMAS[schema_name]).encode()
            )
            self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        meta = {k: str(v) for k, v in metadata.items()}
        meta.update(
            fcg_format=FORMAT_VERSION, control_dt=repr(float(control_dt)), frames=json.dumps(self.frames)
        )
        self._writer.add_metadata(METADATA_NAME, meta)
        self._write("/scene", 0, scene_update(scene_from_model(model)))
        self._hand_site = hand_site
        self._hand = None
        self._ghost_cache: tuple[tuple[float, ...], dict[str, Any]] | None = None
        self._episode = -1
        self._step = 0
        self._t0 = 0
        self._next_t0 = 0
        self._topics_in_episode: set[str] = set()
        self._closed = False

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def _write(self, topic: str, t_ns: int, message: dict[str, Any]) -> None:
        data = json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
        self._writer.add_message(self._channels[topic], log_time=t_ns, data=data, publish_time=t_ns)

    def begin_episode(self, info: Mapping[str, Any] | None = None) -> int:
        """Start a new episode (``add_step`` starts one when none is open); returns its index."""
        if self._episode >= 0 and self._step > 0:
            self.end_episode()
        self._episode += 1
        self._step = 0
        self._t0 = self._next_t0
        self._topics_in_episode = set()
        self._write("/fcg/episode", self._t0, {"episode": self._episode, "info": dict(info or {})})
        return self._episode

    def end_episode(self) -> None:
        self._next_t0 = self._t0 + self._step * self._dt_ns + EPISODE_GAP_NS
        self._step = 0

    def _ghost(self, target: Mapping[str, Any]) -> dict[str, Any] | None:
        """Body poses of the hand at an explicit target (cached: a target rarely changes within an episode)."""
        from fcg.record.hand import MjHand

        key = tuple(float(x) for x in [*target["hand_pos"], *target["hand_quat"], *target["joints"]])
        if self._ghost_cache and self._ghost_cache[0] == key:
            return self._ghost_cache[1]
        if self._hand is None:
            try:
                self._hand = MjHand(self.model, self._hand_site)
            except RecordingError:
                return None
        pose = self._hand.pose(target["hand_pos"], target["hand_quat"], target["joints"])
        ghost = {
            "frames": pose.body_names,
            "positions": _points(pose.body_pos),
            "quats": _points(pose.body_quat),
        }
        self._ghost_cache = (key, ghost)
        return ghost

    def _target_message(self, target: Mapping[str, Any]) -> dict[str, Any]:
        kind = target.get("kind")
        if kind == "explicit":
            msg = {
                "kind": kind,
                "hand_pos": _floats(target["hand_pos"]),
                "hand_quat": _floats(target["hand_quat"]),
                "joints": _floats(target["joints"]),
            }
            msg["ghost"] = self._ghost(msg)
            return msg
        if kind == "constraint":
            return {
                "kind": kind,
                "index_tip": _floats(target["index_tip"]),
                "hand_quat": _floats(target["hand_quat"]),
                "ghost": None,
            }
        raise ValueError(f"target kind must be 'explicit' or 'constraint', got {kind!r}")

    def add_step(
        self,
        *,
        body_pos: Any,
        body_quat: Any,
        qpos: Any,
        action: Any = None,
        observation: Any = None,
        rewards: Mapping[str, float] | None = None,
        reward_total: float | None = None,
        success: bool = False,
        terminated: bool = False,
        truncated: bool = False,
        target: Mapping[str, Any] | None = None,
        sdf_points: Any = None,
        sdf_distances: Any = None,
        hold_points: Any = None,
        stage: int | None = None,
    ) -> None:
        """One control step. ``body_pos``/``body_quat`` are MuJoCo's ``xpos``/``xquat`` (all bodies, world
        included); points are world-frame. Optional fields used in an episode's first step are required
        in all of its steps, so every step of an episode has the same fields."""
        if self._closed:
            raise RecordingError(f"{self.path}: add_step after close")
        if self._episode < 0 or self._step == 0 and self._topics_in_episode:
            self.begin_episode()
        body_pos = np.asarray(body_pos, dtype=np.float64)
        body_quat = np.asarray(body_quat, dtype=np.float64)
        if body_pos.shape != (self.nbody, 3) or body_quat.shape != (self.nbody, 4):
            raise ValueError(
                f"body_pos/body_quat must be [{self.nbody}, 3]/[{self.nbody}, 4], "
                f"got {body_pos.shape}/{body_quat.shape}"
            )
        t = self._t0 + self._step * self._dt_ns
        ids = {"episode": self._episode, "step": self._step}
        messages: dict[str, dict[str, Any]] = {
            "/tf": fx.frame_transforms(t, self.frames[1:], body_pos[1:], body_quat[1:]),
            "/fcg/qpos": {**ids, "values": _floats(qpos)},
            "/fcg/status": {
                **ids,
                "success": bool(success),
                "terminated": bool(terminated),
                "truncated": bool(truncated),
            },
        }
        if action is not None:
            messages["/fcg/action"] = {**ids, "values": _floats(action)}
        if observation is not None:
            messages["/fcg/observation"] = {**ids, "values": _floats(observation)}
        if rewards is not None or reward_total is not None:
            terms = {k: _floats([v])[0] for k, v in (rewards or {}).items()}
            total = (
                reward_total if reward_total is not None else sum(float(v) for v in (rewards or {}).values())
            )
            messages["/fcg/reward"] = {**ids, "total": _floats([total])[0], "terms": terms}
        if target is not None:
            messages["/fcg/target_grasp"] = {**ids, **self._target_message(target)}
        if sdf_points is not None:
            if sdf_distances is None:
                raise ValueError("sdf_points need sdf_distances")
            messages["/fcg/sdf_points"] = {
                **ids,
                "points": _points(sdf_points),
                "values": _floats(sdf_distances),
            }
        if hold_points is not None:
            messages["/fcg/hold_points"] = {**ids, "points": _points(hold_points)}
        if stage is not None:
            messages["/fcg/curriculum"] = {**ids, "stage": int(stage)}
        if self._step == 0:
            self._topics_in_episode = set(messages)
        elif set(messages) != self._topics_in_episode:
            raise ValueError(
                f"step {self._step} of episode {self._episode} has fields {sorted(messages)}, "
                f"the episode's first step had {sorted(self._topics_in_episode)}"
            )
        for topic, message in messages.items():
            self._write(topic, t, message)
        target_point = None
        if target is not None:
            target_point = target["index_tip"] if target["kind"] == "constraint" else target["hand_pos"]
        markers = _markers(t, sdf_points, sdf_distances, hold_points, target_point)
        if markers["entities"]:
            self._write("/markers", t, markers)
        self._step += 1

    def add_mj_step(self, data: Any, **fields: Any) -> None:
        """:meth:`add_step` with body poses and qpos taken from a ``MjData`` (or MJX ``Data``)."""
        self.add_step(
            body_pos=np.asarray(data.xpos),
            body_quat=np.asarray(data.xquat),
            qpos=np.asarray(data.qpos),
            **fields,
        )

    def close(self) -> None:
        """Finish the file (summary, index, footer) and move it into place."""
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._stack.close()

    def abort(self) -> None:
        """Discard everything written; ``path`` is left as it was."""
        if self._closed:
            return
        self._closed = True
        self._stack.__exit__(RecordingError, RecordingError("aborted"), None)


def _markers(
    t_ns: int, sdf_points: Any, sdf_distances: Any, hold_points: Any, target_point: Any
) -> dict[str, Any]:
    """The step's points as a ``foxglove.SceneUpdate``, so Foxglove's 3D panel shows them too
    (SDF points coloured by signed distance, hold points, the target point)."""
    entities = []
    if sdf_points is not None:
        rgb = fx.signed_distance_colors(np.asarray(sdf_distances, dtype=np.float64).reshape(-1)) / 255.0
        points = np.asarray(sdf_points, dtype=np.float64).reshape(-1, 3)
        entities.append(fx.point_markers(t_ns, "sdf_points", points, np.c_[rgb, np.ones(len(rgb))]))
    if hold_points is not None:
        points = np.asarray(hold_points, dtype=np.float64).reshape(-1, 3)
        entities.append(
            fx.point_markers(t_ns, "hold_points", points, np.tile(fx.HOLD_RGBA, (len(points), 1)))
        )
    if target_point is not None:
        points = np.asarray(target_point, dtype=np.float64).reshape(1, 3)
        entities.append(fx.point_markers(t_ns, "target", points, np.array([fx.TARGET_RGBA])))
    return {"deletions": [], "entities": entities}


@dataclass
class Episode:
    """One episode as arrays over its T steps; optional fields are None when the episode did not record them."""

    index: int
    info: dict[str, Any]
    time: np.ndarray  # [T] seconds since the episode's start
    frames: list[str]  # body frames of body_pos / body_quat (world excluded)
    body_pos: np.ndarray  # [T, B, 3]
    body_quat: np.ndarray  # [T, B, 4]
    qpos: np.ndarray  # [T, nq]
    success: np.ndarray  # [T] bool
    terminated: np.ndarray
    truncated: np.ndarray
    action: np.ndarray | None = None
    observation: np.ndarray | None = None
    reward_total: np.ndarray | None = None
    rewards: dict[str, np.ndarray] = field(default_factory=dict)
    targets: list[dict[str, Any]] | None = None
    sdf_points: np.ndarray | None = None  # [T, P, 3]
    sdf_distances: np.ndarray | None = None  # [T, P]
    hold_points: np.ndarray | None = None  # [T, H, 3]
    stage: np.ndarray | None = None  # [T] int

    @property
    def n_steps(self) -> int:
        return len(self.time)


@dataclass
class Recording:
    path: Path
    metadata: dict[str, str]
    scene: SceneDescription
    episodes: list[Episode]
    truncated: bool


def read_recording(path: str | Path) -> Recording:
    """Read every episode of ``path``. A truncated file yields its intact steps and a
    :class:`RecordingTruncatedWarning`; a file that is not an fcg MCAP raises :class:`RecordingError`."""
    import zstandard
    from mcap.exceptions import EndOfFile, InvalidMagic, McapError
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such recording")
    schemas: dict[int, str] = {}
    topics: dict[int, str] = {}
    metadata: dict[str, str] | None = None
    messages: list[tuple[str, int, dict[str, Any]]] = []
    complete = False
    try:
        with open(path, "rb") as stream:
            for record in StreamReader(stream, record_size_limit=1 << 30).records:
                if isinstance(record, Schema):
                    if record.name not in SCHEMAS:
                        raise RecordingError(f"{path}: unknown schema {record.name!r}")
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    expected = TOPICS.get(record.topic)
                    if (
                        expected is None
                        or schemas.get(record.schema_id) != expected
                        or record.message_encoding != "json"
                    ):
                        raise RecordingError(
                            f"{path}: unknown channel {record.topic!r} "
                            f"(schema {schemas.get(record.schema_id)!r}, {record.message_encoding})"
                        )
                    topics[record.id] = record.topic
                elif isinstance(record, Metadata) and record.name == METADATA_NAME:
                    metadata = dict(record.metadata)
                elif isinstance(record, Message):
                    topic = topics[record.channel_id]
                    if topic != "/markers":  # derived from the /fcg topics, for Foxglove only
                        messages.append((topic, record.log_time, json.loads(record.data)))
                elif isinstance(record, Footer):
                    complete = True
    except InvalidMagic as exc:
        if metadata is None:  # at the start: not an MCAP file; at the end: a cut-off trailing magic
            raise RecordingError(f"{path}: not an MCAP file (bad magic)") from exc
        complete = False
    except (EndOfFile, McapError, struct.error, zstandard.ZstdError, ValueError, KeyError) as exc:
        # the file ends mid-record or mid-chunk: keep what was read before (a crash while writing)
        if metadata is None:
            raise RecordingError(f"{path}: unreadable before its metadata ({exc})") from exc
        complete = False
    if metadata is None:
        raise RecordingError(f"{path}: not an fcg recording (no {METADATA_NAME!r} metadata)")
    frames = json.loads(metadata["frames"])
    scene_msgs = [m for topic, _, m in messages if topic == "/scene"]
    if not scene_msgs:
        raise RecordingError(f"{path}: no scene description")
    scene = scene_from_update(scene_msgs[0], frames)
    episodes, dropped = _assemble(messages, frames[1:])
    if not complete or dropped:
        warnings.warn(
            f"{path}: file is truncated; read {len(episodes)} episode(s), "
            f"{sum(e.n_steps for e in episodes)} intact step(s)",
            RecordingTruncatedWarning,
            stacklevel=2,
        )
    return Recording(path, metadata, scene, episodes, truncated=not complete)


def read_episodes(path: str | Path) -> list[Episode]:
    return read_recording(path).episodes


def _assemble(
    messages: list[tuple[str, int, dict[str, Any]]], frames: list[str]
) -> tuple[list[Episode], int]:
    """Group per-step messages into episodes; keep only the leading steps that have every field."""
    infos: dict[int, dict[str, Any]] = {}
    starts: dict[int, int] = {}
    steps: dict[int, dict[int, dict[str, Any]]] = {}
    tf_by_time: dict[int, dict[str, Any]] = {}
    time_of: dict[tuple[int, int], int] = {}
    for topic, t, msg in messages:
        if topic == "/fcg/episode":
            infos[msg["episode"]] = msg.get("info", {})
            starts[msg["episode"]] = t
        elif topic == "/tf":
            tf_by_time[t] = msg
        elif topic not in ("/scene", "/markers"):
            steps.setdefault(msg["episode"], {}).setdefault(msg["step"], {})[topic] = msg
            time_of[(msg["episode"], msg["step"])] = t
    episodes: list[Episode] = []
    dropped = 0
    for ep in sorted(infos):
        ep_steps = steps.get(ep, {})
        for s, fields in ep_steps.items():
            if time_of[(ep, s)] in tf_by_time:
                fields["/tf"] = tf_by_time[time_of[(ep, s)]]
        if 0 not in ep_steps or "/tf" not in ep_steps[0]:
            dropped += 1
            continue
        wanted = set(ep_steps[0])
        n = 0
        while n in ep_steps and set(ep_steps[n]) == wanted:
            n += 1
        dropped += len(ep_steps) - n
        rows = [ep_steps[s] for s in range(n)]
        episodes.append(
            _episode_arrays(ep, infos[ep], rows, frames, [time_of[(ep, s)] - starts[ep] for s in range(n)])
        )
    return episodes, dropped


def _episode_arrays(
    index: int, info: dict[str, Any], rows: list[dict[str, Any]], frames: list[str], times_ns: Sequence[int]
) -> Episode:
    def vec(topic: str) -> np.ndarray | None:
        return _array([r[topic]["values"] for r in rows]) if topic in rows[0] else None

    tf_pos, tf_quat = [], []
    for r in rows:
        by_name = {tr["child_frame_id"]: tr for tr in r["/tf"]["transforms"]}
        tf_pos.append([fx.vec3_from_dict(by_name[f]["translation"]) for f in frames])
        tf_quat.append([fx.quat_dict_to_wxyz(by_name[f]["rotation"]) for f in frames])
    status = [r["/fcg/status"] for r in rows]
    ep = Episode(
        index=index,
        info=info,
        time=np.asarray(times_ns, dtype=np.float64) / 1e9,
        frames=frames,
        body_pos=np.asarray(tf_pos, dtype=np.float64).reshape(len(rows), len(frames), 3),
        body_quat=np.asarray(tf_quat, dtype=np.float64).reshape(len(rows), len(frames), 4),
        qpos=vec("/fcg/qpos"),
        action=vec("/fcg/action"),
        observation=vec("/fcg/observation"),
        success=np.array([s["success"] for s in status]),
        terminated=np.array([s["terminated"] for s in status]),
        truncated=np.array([s["truncated"] for s in status]),
    )
    if "/fcg/reward" in rows[0]:
        ep.reward_total = _array([r["/fcg/reward"]["total"] for r in rows])
        ep.rewards = {
            k: _array([r["/fcg/reward"]["terms"][k] for r in rows]) for k in rows[0]["/fcg/reward"]["terms"]
        }
    if "/fcg/target_grasp" in rows[0]:
        ep.targets = [
            {k: v for k, v in r["/fcg/target_grasp"].items() if k not in ("episode", "step")} for r in rows
        ]
    if "/fcg/sdf_points" in rows[0]:
        ep.sdf_points = np.array([_array(r["/fcg/sdf_points"]["points"]) for r in rows])
        ep.sdf_distances = _array([r["/fcg/sdf_points"]["values"] for r in rows])
    if "/fcg/hold_points" in rows[0]:
        ep.hold_points = np.array([_array(r["/fcg/hold_points"]["points"]) for r in rows])
    if "/fcg/curriculum" in rows[0]:
        ep.stage = np.array([r["/fcg/curriculum"]["stage"] for r in rows], dtype=np.int64)
    return ep
