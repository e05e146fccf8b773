"""MCAP recorder/reader: round trip, Foxglove schema names and fields, truncation, bad files, atomicity."""

from __future__ import annotations

import json
import warnings

import mujoco
import numpy as np
import pytest
from _viewer_models import ARM_JOINT, hand_model, scene_model
from scipy.spatial.transform import Rotation

from fcg.errors import RecordingError
from fcg.record import EpisodeWriter, RecordingTruncatedWarning, read_episodes, read_recording
from fcg.record.hand import MjHand
from fcg.record.poses import compose, mat_to_quat, quat_conj, quat_mul, quat_rotate, relative
from fcg.record.scene import scene_from_model

META = {
    "run_id": "20261213-000000-000000-abcd",
    "checkpoint": "ckpt_100",
    "dataset_hash": "d41d8c",
    "object_instance": "mug/mug_000",
    "seed": 7,
}
TERMS = ("r_hp", "r_hr", "r_hj", "r_ip", "r_reach", "r_hold", "r_orient", "r_MP", "r_lift", "r_T")


def _simulate(model, steps: int, seed: int):
    """Real MuJoCo steps with random controls: the poses a recorder sees."""
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    out = []
    for k in range(steps):
        data.ctrl[:] = rng.uniform(0, 1.5, model.nu)
        data.qpos[model.joint(ARM_JOINT).qposadr[0]] = 0.02 * k
        mujoco.mj_step(model, data, nstep=4)
        out.append(
            dict(
                body_pos=data.xpos.copy(),
                body_quat=data.xquat.copy(),
                qpos=data.qpos.copy(),
                action=rng.uniform(-1, 1, 11),
                observation=rng.normal(size=23),
                rewards={t: float(rng.normal()) for t in TERMS},
                success=k == steps - 1,
                terminated=False,
                truncated=k == steps - 1,
                target={
                    "kind": "explicit",
                    "hand_pos": [0.6, 0.0, 0.2],
                    "hand_quat": [0, 1, 0, 0],
                    "joints": [0.2, 0.3, 0.4, 0.5, 0.6],
                }
                if seed % 2 == 0
                else {"kind": "constraint", "index_tip": [0.62, 0.01, 0.06], "hand_quat": [1, 0, 0, 0]},
                sdf_points=rng.normal(size=(10, 3)),
                sdf_distances=rng.normal(size=10) * 0.01,
                hold_points=rng.normal(size=(6, 3)),
                stage=k // 3,
            )
        )
    return out


def _write(path, model, episodes, **kw):
    with EpisodeWriter(path, model, META, **kw) as writer:
        for i, steps in enumerate(episodes):
            writer.begin_episode({"seed": i, "instance": "mug_000"})
            for step in steps:
                writer.add_step(**step)
    return path


def _assert_episode_equal(ep, steps):
    assert ep.n_steps == len(steps)
    np.testing.assert_array_equal(ep.body_pos, np.stack([s["body_pos"][1:] for s in steps]))
    np.testing.assert_array_equal(ep.body_quat, np.stack([s["body_quat"][1:] for s in steps]))
    np.testing.assert_array_equal(ep.qpos, np.stack([s["qpos"] for s in steps]))
    np.testing.assert_array_equal(ep.action, np.stack([s["action"] for s in steps]))
    np.testing.assert_array_equal(ep.observation, np.stack([s["observation"] for s in steps]))
    for term in TERMS:
        np.testing.assert_array_equal(ep.rewards[term], [s["rewards"][term] for s in steps])
    np.testing.assert_allclose(ep.reward_total, [sum(s["rewards"].values()) for s in steps])
    np.testing.assert_array_equal(ep.success, [s["success"] for s in steps])
    np.testing.assert_array_equal(ep.truncated, [s["truncated"] for s in steps])
    np.testing.assert_array_equal(ep.sdf_points, np.stack([s["sdf_points"] for s in steps]))
    np.testing.assert_array_equal(ep.sdf_distances, np.stack([s["sdf_distances"] for s in steps]))
    np.testing.assert_array_equal(ep.hold_points, np.stack([s["hold_points"] for s in steps]))
    np.testing.assert_array_equal(ep.stage, [s["stage"] for s in steps])
    assert [t["kind"] for t in ep.targets] == [s["target"]["kind"] for s in steps]
    np.testing.assert_allclose(np.diff(ep.time), 1 / 30, rtol=1e-6)


def test_round_trip_two_episodes(tmp_path):
    model = scene_model()
    episodes = [_simulate(model, 7, seed=0), _simulate(model, 5, seed=1)]
    path = _write(tmp_path / "ep.mcap", model, episodes)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rec = read_recording(path)
    assert not rec.truncated
    assert {k: rec.metadata[k] for k in META} == {k: str(v) for k, v in META.items()}
    assert [e.info["seed"] for e in rec.episodes] == [0, 1]
    for ep, steps in zip(rec.episodes, episodes, strict=True):
        _assert_episode_equal(ep, steps)
    assert rec.episodes[0].frames[:2] == ["base", "shoulder_link"] and "table" in rec.episodes[0].frames


def test_scene_description_matches_model(tmp_path):
    model = scene_model()
    path = _write(tmp_path / "ep.mcap", model, [_simulate(model, 2, seed=0)])

    def key(g):
        nv = 0 if g.vertices is None else len(g.vertices)
        return g.body, g.kind, tuple(np.round(g.pos, 5)), round(float(g.size.sum()), 5), nv

    decoded = {key(g): g for g in read_recording(path).scene.geoms}
    original = scene_from_model(model)
    assert len(decoded) == len(original.geoms)  # every drawn geom, each once
    assert not any(g.body == "object" and g.kind == "ellipsoid" and g.size[0] == 0.1 for g in original.geoms)
    assert sum(g.body == "object" for g in original.geoms) == 2  # the group-3 collision sphere is not drawn
    for g in original.geoms:
        d = decoded[key(g)]
        np.testing.assert_allclose(d.quat, g.quat, atol=1e-6)
        np.testing.assert_allclose(d.rgba, g.rgba, atol=1e-4)
        if g.kind == "mesh":
            np.testing.assert_allclose(d.vertices, g.vertices, atol=1e-6)
            np.testing.assert_array_equal(d.faces, g.faces)
    table_top = [g for g in decoded.values() if g.body == "table" and g.kind == "box"][0]
    np.testing.assert_allclose(table_top.size, [0.8, 1.0, 0.04])  # MuJoCo half-sizes become full extents
    assert {g.kind for g in decoded.values()} == {"box", "cylinder", "ellipsoid", "mesh"}


# Required fields per Foxglove's published JSON schemas (foxglove-sdk schemas/jsonschema).
_ENTITY_REQUIRED = [
    "timestamp",
    "frame_id",
    "id",
    "lifetime",
    "frame_locked",
    "metadata",
    "arrows",
    "cubes",
    "spheres",
    "cylinders",
    "lines",
    "triangles",
    "texts",
    "models",
]
_TRANSFORM_REQUIRED = ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]


def test_foxglove_schema_names_and_fields(tmp_path):
    from mcap.reader import make_reader

    model = scene_model()
    path = _write(tmp_path / "ep.mcap", model, [_simulate(model, 3, seed=0)])
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        by_topic = {c.topic: (summary.schemas[c.schema_id], c) for c in summary.channels.values()}
        assert summary.chunk_indexes and all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        messages = {}
        for _, channel, message in reader.iter_messages():
            messages.setdefault(channel.topic, json.loads(message.data))
    topics = (
        ("/scene", "foxglove.SceneUpdate"),
        ("/tf", "foxglove.FrameTransforms"),
        ("/markers", "foxglove.SceneUpdate"),
    )
    for topic, name in topics:
        schema, channel = by_topic[topic]
        assert schema.name == name and schema.encoding == "jsonschema" and channel.message_encoding == "json"
        assert json.loads(schema.data)["title"] == name
    for entity in messages["/scene"]["entities"] + messages["/markers"]["entities"]:
        assert sorted(entity) == sorted(_ENTITY_REQUIRED)
        for cube in entity["cubes"]:
            assert sorted(cube) == ["color", "pose", "size"] and sorted(cube["pose"]["orientation"]) == list(
                "wxyz"
            )
        for tri in entity["triangles"]:
            assert sorted(tri) == ["color", "colors", "indices", "points", "pose"]
    markers = {e["id"]: e for e in messages["/markers"]["entities"]}
    assert sorted(markers) == ["hold_points", "sdf_points", "target"]
    assert len(markers["sdf_points"]["spheres"]) == 10 and len(markers["hold_points"]["spheres"]) == 6
    assert all(e["frame_id"] == "world" for e in markers.values())
    transforms = messages["/tf"]["transforms"]
    assert all(
        sorted(t) == sorted(_TRANSFORM_REQUIRED) and t["parent_frame_id"] == "world" for t in transforms
    )
    frames_with_geoms = {e["frame_id"] for e in messages["/scene"]["entities"]} - {"world"}
    assert frames_with_geoms <= {t["child_frame_id"] for t in transforms}


def test_truncated_file_yields_intact_part(tmp_path):
    model = scene_model()
    episodes = [_simulate(model, 6, seed=s) for s in (0, 1, 2)]
    path = _write(tmp_path / "ep.mcap", model, episodes, chunk_size=8 * 1024)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    with pytest.warns(RecordingTruncatedWarning, match="cut.mcap"):
        rec = read_recording(cut)
    assert rec.truncated and 1 <= len(rec.episodes) <= 3
    for ep in rec.episodes[:-1]:
        _assert_episode_equal(ep, episodes[ep.index])
    last = rec.episodes[-1]
    assert last.n_steps >= 1
    _assert_episode_equal(last, episodes[last.index][: last.n_steps])
    assert sum(e.n_steps for e in rec.episodes) < 18


def test_wrong_magic_and_unknown_schema(tmp_path):
    from mcap.writer import Writer

    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all" * 10)
    with pytest.raises(RecordingError, match="bad.mcap.*magic"):
        read_episodes(bad)
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("acme.Odometry", "jsonschema", b"{}")
        cid = w.register_channel("/odom", "json", sid)
        w.add_message(cid, log_time=0, data=b"{}", publish_time=0)
        w.finish()
    with pytest.raises(RecordingError, match="foreign.mcap.*acme.Odometry"):
        read_episodes(foreign)
    with pytest.raises(RecordingError, match="missing.mcap"):
        read_episodes(tmp_path / "missing.mcap")


def test_writer_is_atomic_and_validates(tmp_path):
    model = scene_model()
    path = tmp_path / "ep.mcap"
    steps = _simulate(model, 2, seed=0)
    with pytest.raises(RuntimeError), EpisodeWriter(path, model, META) as writer:
        writer.add_step(**steps[0])
        assert not path.exists()
        raise RuntimeError("crash mid-episode")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RecordingError, match="seed"):
        EpisodeWriter(path, model, {k: v for k, v in META.items() if k != "seed"})
    with EpisodeWriter(path, model, META) as writer:
        writer.add_step(**steps[0])
        with pytest.raises(ValueError, match="first step"):
            writer.add_step(**{k: v for k, v in steps[1].items() if k != "hold_points"})
    assert [p.name for p in tmp_path.iterdir()] == ["ep.mcap"]


def test_ghost_hand_at_explicit_target(tmp_path):
    model = scene_model()
    steps = _simulate(model, 2, seed=0)
    target = steps[0]["target"]
    ep = read_episodes(_write(tmp_path / "ep.mcap", model, [steps]))[0]
    ghost = ep.targets[0]["ghost"]
    assert ghost["frames"][0] == "palm" and len(ghost["frames"]) == 11  # palm + 10 phalanges
    # the `hand` site, carried by the ghost palm, lands on the target pose
    site = model.site("hand")
    site_pos, site_quat = compose(np.asarray(ghost["positions"][0]), np.asarray(ghost["quats"][0]),
                                  model.site_pos[site.id], model.site_quat[site.id])  # fmt: skip
    np.testing.assert_allclose(site_pos, target["hand_pos"], atol=1e-9)
    np.testing.assert_allclose(np.abs(quat_mul(quat_conj(site_quat), target["hand_quat"])[0]), 1.0, atol=1e-9)
    pose = MjHand(model).pose(target["hand_pos"], target["hand_quat"], target["joints"])
    np.testing.assert_allclose(ghost["positions"], pose.body_pos, atol=1e-12)


def test_hand_fk_matches_robot_kinematics_and_places_by_site():
    """MjHand on the robot's MjModel (MuJoCo FK + equality couplings) against fcg.robot.hand's numpy kinematics."""
    from fcg.robot import hand as robot_hand

    hand = MjHand(hand_model())
    assert hand.joint_names == list(robot_hand.ACTUATED_LEADER_JOINT)
    np.testing.assert_allclose(hand.joint_range, robot_hand.ACTUATED_RANGE)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(robot_hand.ACTUATED_RANGE[:, 0], robot_hand.ACTUATED_RANGE[:, 1])
        pose = hand.pose([0, 0, 0], [1, 0, 0, 0], q)
        reference = robot_hand.finger_points(q)
        for i, name in enumerate(robot_hand.DIGIT_NAMES):
            np.testing.assert_allclose(pose.sites[f"tip_{name}"], reference["tip"][i], atol=1e-6)
            np.testing.assert_allclose(pose.sites[f"mid_{name}"], reference["mid"][i], atol=1e-6)
    q = Rotation.from_euler("zyx", [0.3, -0.2, 0.5]).as_quat(scalar_first=True)
    joints = [0.2, 0.4, 1.0, 0.3, 0.8]
    local = hand.pose([0, 0, 0], [1, 0, 0, 0], joints)
    moved = hand.pose([0.1, 0.2, 0.3], q, joints)
    expected = np.array([0.1, 0.2, 0.3]) + Rotation.from_quat(q, scalar_first=True).apply(
        local.sites["tip_ring"]
    )
    np.testing.assert_allclose(moved.sites["tip_ring"], expected, atol=1e-9)
    with pytest.raises(RecordingError, match="expected 5"):
        hand.pose([0, 0, 0], [1, 0, 0, 0], [0, 0])


def test_pose_helpers_match_scipy():
    rng = np.random.default_rng(3)
    qa, qb = Rotation.random(2, random_state=4).as_quat(scalar_first=True)
    v = rng.normal(size=3)
    ra, rb = Rotation.from_quat(qa, scalar_first=True), Rotation.from_quat(qb, scalar_first=True)
    np.testing.assert_allclose(quat_rotate(qa, v), ra.apply(v))
    np.testing.assert_allclose(np.abs(quat_mul(qa, qb)), np.abs((ra * rb).as_quat(scalar_first=True)))
    pa, pb = rng.normal(size=3), rng.normal(size=3)
    p, q = compose(pa, qa, pb, qb)
    back_p, back_q = relative(pa, qa, p, q)
    np.testing.assert_allclose(back_p, pb)
    np.testing.assert_allclose(np.abs(back_q), np.abs(qb))
    np.testing.assert_allclose(np.abs(mat_to_quat(ra.as_matrix().reshape(9))), np.abs(qa))


def test_cut_in_the_trailing_magic_is_a_truncation(tmp_path):
    model = scene_model()
    steps = _simulate(model, 3, seed=0)
    path = _write(tmp_path / "ep.mcap", model, [steps])
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:-4])
    with pytest.warns(RecordingTruncatedWarning):
        rec = read_recording(cut)
    _assert_episode_equal(rec.episodes[0], steps)


def test_capsule_mesh_is_a_closed_capsule():
    import trimesh

    from fcg.record.scene import capsule_mesh

    verts, faces = capsule_mesh(0.01, 0.03)
    mesh = trimesh.Trimesh(verts, faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0  # outward normals
    axis_point = np.clip(verts[:, 2], -0.03, 0.03)
    dist = np.linalg.norm(verts - np.c_[np.zeros((len(verts), 2)), axis_point], axis=1)
    np.testing.assert_allclose(dist, 0.01, atol=1e-12)  # every vertex on the capsule surface
    exact = np.pi * 0.01**2 * 0.06 + 4 / 3 * np.pi * 0.01**3
    assert 0.9 * exact < mesh.volume < exact


def test_filmstrip_renders_frames_of_one_episode(tmp_path, capsys):
    """``fcg view FILE --png OUT``: the recording's own scene, rendered offscreen at evenly spread
    steps (first and last included), tiles side by side; the poses move, so the tiles differ."""
    from PIL import Image

    from fcg.cli import main
    from fcg.robot.render import RenderError
    from fcg.viewer.filmstrip import frame_steps, render_filmstrip

    assert frame_steps(6, 3) == [0, 2, 5] and frame_steps(2, 6) == [0, 1] and frame_steps(1, 4) == [0]
    model = scene_model()
    path = _write(tmp_path / "ep.mcap", model, [_simulate(model, 6, seed=0), _simulate(model, 4, seed=2)])
    try:
        out = render_filmstrip(path, tmp_path / "strip.png", episode=1, frames=3, width=160, height=120)
    except RenderError as exc:
        pytest.skip(f"no offscreen GL here: {exc}")
    strip = np.asarray(Image.open(out).convert("RGB"))
    assert strip.shape == (120, 480, 3)
    first, last = strip[20:, :160].astype(int), strip[20:, 320:].astype(int)  # below the step label
    assert np.abs(first - last).mean() > 0.5  # the arm moved between step 1 and step 4
    assert strip.std() > 10  # a scene was drawn, not a blank tile
    with pytest.raises(RecordingError, match="no episode 2"):
        render_filmstrip(path, tmp_path / "bad.png", episode=2)
    assert not (tmp_path / "bad.png").exists()
    with pytest.raises(SystemExit) as info:
        main(["view", str(path), "--png", str(tmp_path / "cli.png"), "--frames", "2"])
    assert info.value.code in (0, None)
    assert Image.open(tmp_path / "cli.png").size == (800, 300)
