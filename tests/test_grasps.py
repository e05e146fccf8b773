"""Grasp schema (validation, files) and automatic grasps from the generators' functional parts."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fcg.dataset_tools.generators import CATEGORIES, generate
from fcg.dataset_tools.grasps import (
    TABLE_MARGIN,
    TRIGGER_SEAT_STEP,
    TRIGGER_SLIDE_LIMIT,
    ConstraintGrasp,
    ExplicitGrasp,
    Grasps,
    _both,
    _slides,
    _Surface,
    _unit,
    explicit_candidates,
    functional_axis,
    functional_frame,
    grasps_table_clearance,
    hand_table_clearance,
    hook_candidates,
    hook_frame,
    index_target,
    load_grasps,
    parse_grasps,
    quat_from_frame,
    save_grasps,
    wrap_candidates,
)
from fcg.errors import DatasetError
from fcg.robot import hand

GOOD = {
    "explicit": {
        "hand_pos": [0.0, 0.05, 0.02],
        "hand_quat": [1.0, 0.0, 0.0, 0.0],
        "joints": [0.5, 0.3, 1.0, 1.1, 1.2],
    },
    "constraint": {"index_tip": [0.03, 0.0, 0.02], "hand_quat": [0.0, 0.0, 0.0, 2.0]},
}
BOUNDS = ([-0.1, -0.04, -0.12], [0.1, 0.04, 0.12])


def with_change(kind: str, field: str, value) -> dict:
    data = json.loads(json.dumps(GOOD))
    if value is KeyError:
        del data[kind][field]
    else:
        data[kind][field] = value
    return data


def test_roundtrip_and_quaternion_normalisation(tmp_path):
    path = tmp_path / "grasps.json"
    save_grasps(path, parse_grasps(GOOD, "test", BOUNDS), BOUNDS)
    loaded = load_grasps(path, BOUNDS)
    assert loaded.constraint.hand_quat == (0.0, 0.0, 0.0, 1.0)
    assert loaded.explicit.joints == (0.5, 0.3, 1.0, 1.1, 1.2)
    assert json.loads(path.read_text()) == loaded.to_dict()
    # Sign convention: -q is the same rotation; stored with w >= 0.
    flipped = parse_grasps(with_change("explicit", "hand_quat", [-2.0, 0.0, 0.0, 0.0]))
    assert flipped.explicit.hand_quat == (1.0, 0.0, 0.0, 0.0)


def test_one_representation_alone_is_valid():
    only = parse_grasps({"constraint": GOOD["constraint"]})
    assert only.explicit is None and only.constraint is not None
    assert Grasps(constraint=only.constraint).to_dict() == {
        "constraint": {"index_tip": [0.03, 0.0, 0.02], "hand_quat": [0.0, 0.0, 0.0, 1.0]}
    }


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (with_change("explicit", "joints", KeyError), "explicit: missing field(s) joints"),
        (with_change("explicit", "hand_pos", [0.0, 0.1]), "explicit.hand_pos: expected 3 numbers, got 2"),
        (
            with_change("constraint", "index_tip", [0.0, float("nan"), 0.0]),
            "constraint.index_tip: non-finite",
        ),
        (with_change("explicit", "hand_pos", [0.0, float("inf"), 0.0]), "explicit.hand_pos: non-finite"),
        (with_change("constraint", "hand_quat", [0.0, 0.0, 1e-9, 0.0]), "constraint.hand_quat: quaternion"),
        (
            with_change("explicit", "joints", [0.5, 0.3, 1.6, 1.1, 1.2]),
            "joint 2 (index) = 1.6000 rad outside",
        ),
        (with_change("explicit", "joints", [-0.1, 0.3, 1.0, 1.1, 1.2]), "joint 0 (thumb_opposition)"),
        (with_change("explicit", "joints", [0.5, "a", 1.0, 1.1, 1.2]), "every entry must be a number"),
        (with_change("explicit", "joints", [0.5, True, 1.0, 1.1, 1.2]), "every entry must be a number"),
        (with_change("explicit", "hand_pos", "0 0 0"), "expected a list of 3 numbers, got str"),
        (
            with_change("constraint", "index_tip", [0.3, 0.0, 0.0]),
            "constraint.index_tip: [0.3, 0.0, 0.0] lies 0.200 m",
        ),
        (with_change("explicit", "hand_pos", [0.0, 0.0, 0.5]), "lies 0.380 m outside"),
        (with_change("explicit", "extra", 1), "explicit: unknown field(s) ['extra']"),
        ({**GOOD, "explict": {}}, "unknown key(s) ['explict']"),
        ({}, "no grasp"),
        ([1, 2], "expected an object"),
        ({"constraint": [0, 0, 0]}, "constraint: expected an object"),
    ],
)
def test_bad_grasps_raise_naming_source_and_field(data, message):
    with pytest.raises(DatasetError) as err:
        parse_grasps(data, "objs/mug_003/grasps.json", BOUNDS)
    assert str(err.value).startswith("objs/mug_003/grasps.json: ")
    assert message in str(err.value)


def test_bounds_check_tolerance_is_a_hand_length_for_the_palm():
    inside_tolerance = with_change("explicit", "hand_pos", [0.0, 0.0, 0.12 + hand.HAND_LENGTH - 0.01])
    parse_grasps(inside_tolerance, "t", BOUNDS)
    parse_grasps(with_change("explicit", "hand_pos", [0.0, 0.0, 5.0]), "t")  # no bounds: no distance check


def test_bad_files(tmp_path):
    missing = tmp_path / "none.json"
    with pytest.raises(DatasetError, match=f"{missing}: cannot read grasps"):
        load_grasps(missing)
    garbage = tmp_path / "garbage.json"
    garbage.write_bytes(b"\x00\xffnot json")
    with pytest.raises(DatasetError, match=f"{garbage}: not valid JSON"):
        load_grasps(garbage)
    truncated = tmp_path / "truncated.json"
    truncated.write_text('{"constraint": {"index_tip": [0, 0')
    with pytest.raises(DatasetError, match=f"{truncated}: not valid JSON"):
        load_grasps(truncated)


def test_save_refuses_invalid_grasps_and_keeps_the_old_file(tmp_path):
    path = tmp_path / "grasps.json"
    save_grasps(path, parse_grasps(GOOD))
    before = path.read_bytes()
    bad = Grasps(
        explicit=ExplicitGrasp(hand_pos=(0.0, 0.0, 0.0), hand_quat=(0.0, 0.0, 0.0, 0.0), joints=(0.0,) * 5)
    )
    with pytest.raises(DatasetError, match=f"{path}: explicit.hand_quat"):
        save_grasps(path, bad)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grasps.json"]  # no temporary left behind


def test_quat_from_frame_matches_hand_computed_rotation():
    # 90 degrees about z: x -> y, y -> -x.
    frame = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(
        quat_from_frame(frame), [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]
    )


@pytest.fixture(scope="module")
def auto():
    """Automatic wrap grasps of two default instances per category (with the solver's report):
    the grip's power grasp, a mug's hand round its handle's outer bar (its hook grasps, which the
    bake tries first, are tested below)."""
    out = {}
    for category in CATEGORIES:
        for index in (0, 11):
            obj = generate(category, index)
            explicit, report = wrap_candidates(obj)[0]
            out[obj.instance_id] = (obj, _both(obj, explicit, report), explicit, report)
    return out


def test_functional_frames_are_rotations_with_the_right_semantics():
    for category in CATEGORIES:
        obj = generate(category, 1)
        frame = functional_frame(obj)
        np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame) == pytest.approx(1.0)
        np.testing.assert_allclose(-frame[:, 1], obj.parts["grip_axis"])  # thumb side up the grip
        assert frame[:, 2][0] > 0.9  # palm behind the grip / handle bar, facing +x
        assert frame[:, 0][1] < -0.9  # fingers wrap round the grip's -y side


def test_auto_grasps_are_valid_and_consistent(auto):
    for iid, (obj, grasps, explicit, report) in auto.items():
        c, e = grasps.constraint, grasps.explicit
        assert e.joints == explicit.joints and e.hand_pos == explicit.hand_pos
        np.testing.assert_allclose(e.hand_quat, explicit.hand_quat, atol=1e-12)
        for q in (c.hand_quat, e.hand_quat):
            assert np.all(np.isfinite(q)) and np.linalg.norm(q) == pytest.approx(1.0)
        assert c.hand_quat == e.hand_quat
        # Constraint target: one finger radius off the trigger face, or in the handle's opening on
        # the bar's axis through its centre (slid along it to lift the hand off the table).
        if obj.category == "mug":  # slid along the bar and across the opening, in the handle's plane
            offset = np.subtract(c.index_tip, obj.parts["handle_opening_center"])
            assert offset @ functional_axis(obj) == pytest.approx(report["slide"], abs=1e-12)
            across = offset - report["slide"] * functional_axis(obj)
            assert abs(across @ np.asarray(obj.parts["handle_axis"])) < 1e-12, (iid, report)
            assert abs(report["slide"]) < 0.03 and np.linalg.norm(across) < 0.03, (iid, report)
        else:  # the trigger's centre or its face further down (_trigger_targets)
            assert -TRIGGER_SLIDE_LIMIT - 1e-9 <= report["slide"] <= 0.0, (iid, report)
            along = np.subtract(c.index_tip, index_target(obj)) @ functional_axis(obj)
            assert along == pytest.approx(report["slide"], abs=0.0015), (iid, report)
            dist = float(mesh_distance(obj, c.index_tip))
            assert dist == pytest.approx(hand.INDEX.radius, abs=TRIGGER_SEAT_STEP + 2e-4), iid
        # Explicit: the hand's kinematics put the index fingertip exactly on that target.
        rot = Rotation.from_quat(e.hand_quat, scalar_first=True).as_matrix()
        tip = rot @ hand.finger_points(np.array(e.joints))["tip"][1] + np.array(e.hand_pos)
        np.testing.assert_allclose(tip, c.index_tip, atol=1e-6)
        assert report["index_tip_error"] < 1e-6
        np.testing.assert_allclose(c.index_tip, report["index_target"])
        if obj.category != "mug" and report["slide"] == 0.0:
            np.testing.assert_allclose(c.index_tip, index_target(obj))


def test_auto_explicit_grasps_hold_the_object(auto):
    for iid, (obj, _, explicit, report) in auto.items():
        assert 0.0 <= report["palm_gap"] <= 0.006, (iid, report)  # palm against the grip / handle
        assert report["min_clearance"] > -0.003, (iid, report)  # no digit deeper than 3 mm
        assert report["contacts"]["middle"] and report["contacts"]["ring_little"], (iid, report)
        if obj.category == "drill":
            assert report["contacts"]["thumb"], (iid, report)
        lo, hi = hand.ACTUATED_RANGE[:, 0], hand.ACTUATED_RANGE[:, 1]
        assert np.all(np.array(explicit.joints) >= lo) and np.all(np.array(explicit.joints) <= hi)
        rot = Rotation.from_quat(explicit.hand_quat, scalar_first=True).as_matrix()
        assert min(explicit.joints[2:]) > 0.6, (iid, explicit.joints)  # fingers wrap the grip
        # thumb side stays up the grip: roll about it, a mug's pitch of at most 30 deg
        assert rot[:, 1] @ obj.parts["grip_axis"] < -math.cos(math.radians(30.0)) + 1e-9
        if obj.category == "mug":
            assert explicit.joints[2] > 1.2, (iid, explicit.joints)  # index curled through the opening


def test_constraint_grasp_schema_dataclass_is_what_parse_returns():
    grasps = parse_grasps(GOOD)
    assert isinstance(grasps.constraint, ConstraintGrasp) and isinstance(grasps.explicit, ExplicitGrasp)


@pytest.mark.slow
def test_auto_grasps_for_the_whole_default_dataset():
    for category in CATEGORIES:
        for index in range(13):
            obj = generate(category, index)
            _, report = wrap_candidates(obj)[0]
            assert 0.0 <= report["palm_gap"] <= (0.04 if category == "mug" else 0.006), (
                obj.instance_id,
                report,
            )
            assert report["min_clearance"] > -0.003, (obj.instance_id, report)
            assert sum(report["contacts"].values()) >= 2, (obj.instance_id, report)
            keys = ("table_clearance", "constraint_table_clearance", "approach_table_clearance")
            assert min(report[k] for k in keys) >= TABLE_MARGIN, (obj.instance_id, report)


def mesh_distance(obj, points) -> np.ndarray:
    from fcg.dataset_tools.grasps import _Surface

    return _Surface(obj.mesh.vertices, obj.mesh.faces)(np.asarray(points, dtype=np.float64))


def _box_surface(lo, hi):
    import trimesh

    from fcg.dataset_tools.grasps import _Surface

    box = trimesh.creation.box(bounds=np.array([lo, hi], dtype=np.float64))
    return _Surface(box.vertices, box.faces)


def test_trigger_targets_slide_down_a_flat_face_until_it_ends():
    """A box trigger whose face is the plane x = 1 cm, from z = -1 cm to +1 cm, pressed along -x."""
    from fcg.dataset_tools.grasps import _trigger_targets

    surface = _box_surface([-0.01, -0.01, -0.01], [0.01, 0.01, 0.01])
    r, up, out = hand.INDEX.radius, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    slides, targets = _trigger_targets(np.array([0.01 + r, 0.0, 0.006]), up, out, surface)
    np.testing.assert_allclose(slides, [0.0, -0.004, -0.008, -0.012])  # the slide limit, face to -1 cm
    np.testing.assert_allclose(targets[:, 2], 0.006 + slides, atol=1e-12)
    np.testing.assert_allclose(targets[:, 0], 0.01 + r, atol=TRIGGER_SEAT_STEP)  # one radius off the face
    # Starting 4 mm above the face's end: 4 mm down still touches it (finger centre 2 mm beyond
    # its edge, the pad on the edge); 6 mm beyond, the face is gone.
    slides, _ = _trigger_targets(np.array([0.01 + r, 0.0, -0.004]), up, out, surface)
    np.testing.assert_allclose(slides, [0.0, -0.004, -0.008])


def test_trigger_targets_follow_a_slanted_face():
    """A face slanted 10 deg (its bottom forward): the seats move forward tan(10 deg) per metre down."""
    import trimesh

    from fcg.dataset_tools.grasps import _Surface, _trigger_targets

    box = trimesh.creation.box(extents=(0.02, 0.02, 0.06))
    box.apply_transform(trimesh.transformations.rotation_matrix(np.radians(-10.0), [0.0, 1.0, 0.0]))
    surface = _Surface(box.vertices, box.faces)
    normal = np.array([np.cos(np.radians(10.0)), 0.0, np.sin(np.radians(10.0))])  # the face's outward normal
    r, up = hand.INDEX.radius, np.array([0.0, 0.0, 1.0])
    slides, targets = _trigger_targets((0.01 + r) * normal, up, normal, surface)
    assert len(slides) == 4
    np.testing.assert_allclose(surface(targets), r, atol=TRIGGER_SEAT_STEP)
    forward = (targets[:, 0] - targets[0, 0]) / -slides.clip(max=-1e-9)
    np.testing.assert_allclose(forward[1:], np.tan(np.radians(10.0)), atol=0.07)


@pytest.mark.parametrize("category", ["drill", "spray_bottle"])
def test_trigger_tool_candidates_start_with_enclosing_grasps(category):
    """The drill's and the spray bottle's grip section fits the hand: their first candidates put
    the palm on the grip's back (roll within ENCLOSING_ROLL_DEG) with middle, ring+little and
    thumb in contact, the power grasp the close-and-lift test holds (docs/dataset.md)."""
    from fcg.dataset_tools.grasps import ENCLOSING_ROLL_DEG

    for index in (0, 5, 9):
        obj = generate(category, index)
        first = explicit_candidates(obj)[0][1]
        assert abs(first["roll_deg"]) <= ENCLOSING_ROLL_DEG + 1e-9, (obj.instance_id, first)
        assert all(first["contacts"].values()), (obj.instance_id, first)


def test_first_contact_picks_the_first_touching_value():
    from fcg.dataset_tools.grasps import CONTACT_TOLERANCE, _first_contact

    grid = np.array([0.0, 0.5, 1.0, 1.5])
    clear = np.array([[0.02, 0.01, CONTACT_TOLERANCE, -0.01], [0.03, 0.02, 0.01, 0.005]])
    values, touched = _first_contact(clear, grid)
    np.testing.assert_array_equal(values, [1.0, 1.5])  # 2nd never touches: fully closed
    np.testing.assert_array_equal(touched, [True, False])


def test_palm_gap_and_digit_clearance_against_an_analytic_sphere():
    """Hand frame = object frame shifted: a sphere of radius R centred 5 cm in front of the palm."""
    import trimesh

    from fcg.dataset_tools.grasps import _PALM_GRID, _capsule_clearance, _palm_gap, _Surface

    radius, centre = 0.03, np.array([0.0, 0.0, 0.05])
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=radius)
    sphere.apply_translation(centre)
    surface = _Surface(sphere.vertices, sphere.faces)
    frame, pos = np.eye(3), np.zeros(3)
    # Gap = min over the palm grid of (distance to the centre - R); the grid's nearest points lie
    # 7.1 mm / 8.5 mm off the palm centre, so it is 21.2 mm rather than 20 mm.
    expected_gap = np.min(np.linalg.norm(_PALM_GRID - centre, axis=1)) - radius
    assert expected_gap == pytest.approx(0.02122, abs=1e-5)
    assert _palm_gap(surface, frame, pos) == pytest.approx(expected_gap, abs=2e-4)
    # Turning the hand over puts the palm box's back face (3 cm behind the palm) into the sphere.
    flipped = np.diag([1.0, -1.0, -1.0])
    expected_flipped = np.min(np.linalg.norm(_PALM_GRID @ flipped.T - centre, axis=1)) - radius
    assert expected_flipped < 0
    assert _palm_gap(surface, flipped, pos) == pytest.approx(expected_flipped, abs=2e-4)
    back = np.array([0.0, 0.0, -0.1])
    expected_back = np.min(np.linalg.norm(_PALM_GRID + back - centre, axis=1)) - radius
    assert _palm_gap(surface, frame, back) == pytest.approx(expected_back, abs=2e-4)
    # Straight fingers (joints 0): reference from the capsule sample points directly.
    joints = np.zeros(5)
    start, end, caps_r = hand.phalanx_capsules(joints)
    samples = np.linspace(0, 1, 6)
    pts = start[:, None] + samples[None, :, None] * (end - start)[:, None]  # [10, 6, 3]
    expected = (np.linalg.norm(pts - centre, axis=-1) - radius - caps_r[:, None]).reshape(5, -1).min(axis=1)
    got = _capsule_clearance(surface, frame, pos, joints, range(5))
    np.testing.assert_allclose(got, expected, atol=2e-4)


# --------------------------------------------------------------------------- the table


def test_hand_table_clearance_against_hand_computed_points():
    open_hand = hand.ACTUATED_RANGE[:, 0]
    # Hand frame = object frame: palm normal up, the palm box's back face (3 cm) is lowest.
    assert hand_table_clearance(np.eye(3), np.array([0.0, 0.0, 0.05]), open_hand, 0.01) == pytest.approx(0.01)
    # Hand y up (90 deg about x): the open thumb, in the palm plane 70 deg from x towards -y, is
    # lowest: base y -3 cm, straight links 5.0 + 5.2 cm to the tip surface.
    frame = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    thumb_low = -0.030 - math.sin(math.radians(70.0)) * (0.050 + 0.052 - 0.0105) - 0.0105
    assert hand_table_clearance(frame, np.zeros(3), open_hand, -0.2) == pytest.approx(0.2 + thumb_low)
    # Batched: one pose per row.
    frames = np.stack([np.eye(3), frame])
    np.testing.assert_allclose(
        hand_table_clearance(frames, np.zeros((2, 3)), open_hand, 0.0), [-0.03, thumb_low], atol=1e-12
    )


def test_grasps_table_clearance_places_the_constraint_hand_by_its_open_index_tip():
    tip = hand.finger_points(hand.ACTUATED_RANGE[:, 0])["tip"][1]
    # Identity orientation, index tip 5 cm up: the hand origin is tip_z below it, its back face 3 cm lower.
    grasps = parse_grasps({"constraint": {"index_tip": [0.0, 0.0, 0.05], "hand_quat": [1, 0, 0, 0]}})
    clear = grasps_table_clearance(grasps, 0.0)
    at_target = 0.05 - tip[2] - 0.03
    assert clear == {
        "constraint": pytest.approx(at_target),
        "constraint_approach": pytest.approx(at_target - 0.05),
    }


def test_approach_distance_is_the_curriculums_first_stage_offset():
    from fcg.config import load_config
    from fcg.dataset_tools.grasps import APPROACH_DISTANCE

    assert APPROACH_DISTANCE == load_config("paper-explicit").env.init.near_offset


def test_auto_grasps_clear_the_table_with_the_object_upright(auto):
    """Mugs' handles are low: the hand must slide/pitch so that palm and digits stay above the
    table, at the target and on the open hand's approach to it."""
    for iid, (obj, grasps, _, report) in auto.items():
        table_z = obj.mesh.bounds[0][2]
        clear = grasps_table_clearance(grasps, table_z)
        assert min(clear.values()) >= TABLE_MARGIN - 1e-9, (iid, clear)
        assert clear["explicit"] == pytest.approx(report["table_clearance"])
        assert clear["constraint"] == pytest.approx(report["constraint_table_clearance"])
        approach = min(clear["explicit_approach"], clear["constraint_approach"])
        assert approach == pytest.approx(report["approach_table_clearance"])


def test_mug_without_pitch_fails_its_bake_naming_the_instance(monkeypatch):
    """mug_002's opening is too low for a flat palm: without the pitch no wrap pose clears the table."""
    import fcg.dataset_tools.grasps as G

    obj = generate("mug", 2)
    monkeypatch.setitem(G.PITCH_LIMIT_DEG, "mug", 0.0)
    with pytest.raises(DatasetError, match=r"mug_002: no functional hand pose .* above the table"):
        wrap_candidates(obj)


def test_validate_reports_a_target_hand_in_the_table(tmp_path):
    from fcg.dataset_tools.manifest import _grasps_in_table

    meta = {"bbox_min": [-0.05, -0.05, 0.0], "bbox_max": [0.05, 0.05, 0.1]}  # no collision.npz: the mesh's

    def explicit(z: float, quat) -> Grasps:
        return parse_grasps({"explicit": {"hand_pos": [0, 0, z], "hand_quat": quat, "joints": [0] * 5}})

    # Palm facing down (180 deg about x), open hand: the open thumb (z -10 mm, radius 10.5 mm) is
    # lowest, 0.5 mm below the palm surface; the approach backs off upwards.
    down = [0.0, 1.0, 0.0, 0.0]
    reasons = _grasps_in_table(tmp_path, meta, explicit(-0.01, down))
    assert len(reasons) == 2, reasons
    assert "the explicit target hand reaches 10.5 mm into the table" in reasons[0]
    assert "approach to the explicit target reaches 10.5 mm" in reasons[1]
    assert _grasps_in_table(tmp_path, meta, explicit(0.01, down)) == []
    # Palm facing up: the target clears the table (back face 3 mm above it) but the approach from
    # 5 cm below does not.
    (reason,) = _grasps_in_table(tmp_path, meta, explicit(0.033, [1, 0, 0, 0]))
    assert "the stage-1 start hand's 5 cm approach to the explicit target reaches 47.0 mm" in reason


def test_grasps_table_clearance_follows_the_stage1_starts_way_with_the_hulls():
    """A palm tilted 30 deg up (its normal's way back dips 2.5 cm) with a block behind it: with the
    collision hulls the approach judged is the start's own, the grasp's hand backing out along its
    fingers at the grasp's height; without them, the open hand's along the palm normal."""
    from fcg.dataset_tools.grasps import start_approach

    z = np.array([math.cos(math.pi / 6), 0.0, math.sin(math.pi / 6)])
    x = np.array([0.0, 1.0, 0.0])
    frame = np.column_stack([x, np.cross(z, x), z])
    joints = [0.0, 0.0, 0.15, 0.15, float(hand.ACTUATED_RANGE[4, 1])]
    pos = np.array([0.0, 0.0, 0.12])
    grasps = parse_grasps({"explicit": {"hand_pos": pos.tolist(), "hand_quat": list(quat_from_frame(frame)),
                                        "joints": joints}})  # fmt: skip
    block = _cube([-0.12, 0.0, 0.09], 0.05)[None]  # where the palm's ways back lead
    table_z = float(hand_table_clearance(frame, pos, np.array(joints), 0.0)) - 0.01  # the hand 1 cm above
    start = start_approach(block, pos, grasps.explicit.hand_quat, 0.0, 0.05, joints)
    np.testing.assert_allclose(start.back, -x, atol=1e-12)  # out along the fingers
    with_hulls = grasps_table_clearance(grasps, table_z, block)["explicit_approach"]
    assert with_hulls == pytest.approx(0.01, abs=1e-9)  # horizontal: the grasp's own height
    without = grasps_table_clearance(grasps, table_z)["explicit_approach"]
    assert without < 0.0  # the open hand backing down along the tilted normal


def test_mug_target_hands_clear_the_table_with_the_real_robot(auto, tmp_path):
    """The env's IK to the target hand pose with the object upright, then MuJoCo's contacts: the
    hand geoms stay off the table (one convex hull of the whole mug stands in for its hulls)."""
    from fcg.config import load_config
    from fcg.dataset_tools.bake import export_obj
    from fcg.dataset_tools.collision import save_collision
    from fcg.dataset_tools.grasp_reach import check_instance
    from fcg.utils.atomic import write_bytes

    obj, grasps, _, _ = auto["mug_011"]
    write_bytes(tmp_path / "visual.obj", export_obj(obj.mesh))
    save_collision(tmp_path / "collision.npz", np.asarray(obj.mesh.convex_hull.vertices)[None])
    save_grasps(tmp_path / "grasps.json", grasps)
    result = check_instance(tmp_path, load_config().robot)
    assert set(result) == {"explicit", "explicit_approach", "constraint", "constraint_approach"}
    for kind, r in result.items():
        assert r["hand_table"] == 0.0 and r["arm_table"] == 0.0, (kind, r)  # no contact with the table
        assert r["hand_low"] >= TABLE_MARGIN - 1e-4, (kind, r)
        assert r["hand_low"] == pytest.approx(r["hand_low_analytic"], abs=1e-4), (kind, r)
        assert r["ik_pos"] < 1e-3, (kind, r)
    assert result["explicit"]["mesh_palm"] >= 0.0 and result["explicit"]["mesh_digits"] > -0.003


@pytest.mark.slow
def test_default_drill_grasp_holds_functionally():
    """Instance 0's bake grasp, tried in physics (eval's close-and-lift at the heavy mass): the
    drill rises and the index stays on the trigger (grip.HoldResult.holds, eval's criterion)."""
    from fcg.config import Config
    from fcg.dataset_tools.collision import batchable_hulls
    from fcg.dataset_tools.decompose import decompose
    from fcg.dataset_tools.grasps import checked_grasps

    cfg = Config()
    obj = generate("drill", 0, 0)
    raw = decompose(obj.mesh, cfg.dataset.coacd)
    hulls = batchable_hulls(
        raw, cfg.dataset.collision.hulls_per_object, cfg.dataset.collision.vertices_per_hull
    )
    _, report = checked_grasps(obj, hulls, cfg)
    assert report["hold"]["holds"], report


def _cube(centre, half):
    return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half + centre


def test_start_approach_keeps_the_open_hand_when_it_is_clear():
    from fcg.dataset_tools.grasps import start_approach

    far = _cube([0.0, 0.0, 0.3], 0.02)[None]  # 30 cm beyond the palm: nothing near the start
    a = start_approach(far, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], target_opposition=1.0, distance=0.05)
    np.testing.assert_array_equal(a.joints, hand.ACTUATED_RANGE[:, 0])
    np.testing.assert_allclose(a.back, [0.0, 0.0, -1.0])  # minus the palm normal
    assert a.thumb_clearance > 0.1 and a.start_clearance > 0.1


def test_start_approach_pre_shapes_a_thumb_that_would_start_inside_the_object():
    """A block where the open thumb lies at the start (hand frame = object frame, start 5 cm behind
    along -z): the open thumb points 70 deg from x towards -y, its middle at about (-0.023,
    -0.077, -0.01) in the hand; opposed (swung to the palm side) it is 4+ cm away from there."""
    from fcg.dataset_tools.grasps import CONTACT_TOLERANCE, START_CLEARANCE, start_approach

    block = _cube([-0.023, -0.077, -0.06], 0.006)[None]
    a = start_approach(block, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], target_opposition=1.5, distance=0.05)
    assert a.joints[0] > 0.5, a  # opposed
    np.testing.assert_array_equal(a.joints[2:], hand.ACTUATED_RANGE[2:, 0])  # the fingers stay open
    assert a.thumb_clearance >= CONTACT_TOLERANCE and a.start_clearance >= START_CLEARANCE, a
    # the open hand there really starts inside the block
    from fcg.dataset_tools.grasps import _capsule_clearance, _HullSurface

    start = np.array([0.0, 0.0, -0.05])
    assert _capsule_clearance(_HullSurface(block), np.eye(3), start, hand.ACTUATED_RANGE[:, 0], [0])[0] < 0


def test_mug_index_targets_scan_the_opening_along_and_across_the_bar():
    """CoACD's hulls of a C handle leave only a wedge of its opening free, off the centre line on
    some mugs: the index targets cover the opening in both directions of the handle's plane."""
    obj = generate("mug", 6, seed=0)  # the default dataset's widest opening (62 mm)
    surface = _Surface(obj.mesh.vertices, obj.mesh.faces)
    slides, targets = _slides(obj, surface)
    centre, axis = np.asarray(obj.parts["handle_opening_center"]), functional_axis(obj)
    offsets = targets - centre
    np.testing.assert_allclose(offsets @ axis, slides, atol=1e-12)
    across = offsets - slides[:, None] * axis
    towards_body = across @ _unit(np.cross(obj.parts["handle_axis"], axis))
    assert towards_body.min() < -0.009 and towards_body.max() > 0.009  # both sides of the centre line
    assert slides.min() < -0.009 and slides.max() > 0.009
    assert np.allclose(across[:, 1], 0.0)  # in the handle's plane
    assert surface(targets).min() > 0.003  # all inside the opening, clear of the handle and the wall
    assert len(np.unique(np.round(targets, 9), axis=0)) == len(targets)


def test_eval_index_target_is_the_constraint_point_or_the_explicit_grasps_fingertip(auto):
    """Eval's functional condition measures the index fingertip against this point: the constraint
    grasp's target where the instance has one, else the explicit grasp's fingertip (the same
    point for the automatic grasps, whose kinematics put the tip on the target)."""
    from fcg.env.env import Env, Instance

    for iid, (obj, grasps, _, _) in auto.items():
        e, c = grasps.explicit, grasps.constraint
        explicit = np.concatenate([e.hand_pos, e.hand_quat, e.joints])
        inst = Instance(
            iid, obj.category, np.zeros((1, 1, 3)), np.zeros((2, 2, 2)), np.zeros(3), 0.01, explicit, None
        )
        np.testing.assert_allclose(Env._index_target(inst), c.index_tip, atol=1e-6, err_msg=iid)
        moved = np.concatenate([np.add(c.index_tip, 0.01), c.hand_quat])
        np.testing.assert_allclose(Env._index_target(replace(inst, grasp_constraint=moved)), moved[:3])


def test_hook_frame_threads_the_fingers_through_the_opening_thumb_side_up():
    obj = generate("mug", 4)
    frame = hook_frame(obj)
    np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
    assert np.linalg.det(frame) == pytest.approx(1.0)
    np.testing.assert_allclose(frame[:, 0], obj.parts["handle_axis"])  # fingers along the hole
    assert frame[:, 2][0] < -0.9  # palm normal from the body (+x) towards the outer bar (-x)
    assert frame[:, 1] @ _unit(obj.parts["grip_axis"]) < -0.99  # thumb side up the grip


def test_hook_candidates_put_the_index_under_the_top_arm_beyond_the_handle():
    """Every hook grasp of a default mug (against its mesh): the index tip on its target, just
    under the top arm and past the handle's far face (generator's tube half width along y), the
    middle flexed with the index, ring and little closed, nothing deeper than 3 mm, the hand above
    the table, the least turned first."""
    obj = generate("mug", 4)
    surface = _Surface(obj.mesh.vertices, obj.mesh.faces)
    hooks = hook_candidates(obj, surface, surface, float(obj.mesh.bounds[0][2]))
    assert len(hooks) >= 3
    centre, g = np.asarray(obj.parts["handle_opening_center"]), _unit(obj.parts["grip_axis"])
    top_inside = obj.params["hole_height_z"] / 2 - hand.INDEX.radius
    turned = []
    for grasp, report in hooks:
        assert report["kind"] == "hook" and report["index_tip_error"] < 1e-6
        target = np.asarray(report["index_target"])
        up = (target - centre) @ g
        assert top_inside - 0.015 < up <= top_inside, report  # under the top arm
        assert target[1] > obj.params["tube_half_width"] + 0.009, report  # tip beyond the far face
        q = np.asarray(grasp.joints)
        assert q[2] == q[3] and q[2] <= 0.45 and q[4] == hand.ACTUATED_RANGE[4, 1], q
        assert report["min_clearance"] > -0.003 and report["palm_gap"] >= -0.003, report
        assert report["table_clearance"] >= TABLE_MARGIN, report
        turned.append(abs(report["roll_deg"]) + abs(report["pitch_deg"]))
    assert turned == sorted(turned)


def test_mug_candidates_are_hooks_then_wraps_and_tools_have_no_hooks():
    kinds = [r["kind"] for _, r in explicit_candidates(generate("mug", 4))]
    assert kinds[0] == "hook" and "wrap" in kinds
    assert kinds == sorted(kinds)  # "hook" < "wrap": every hook first
    assert {r["kind"] for _, r in explicit_candidates(generate("drill", 0))} == {"wrap"}


def test_start_approach_backs_a_hook_out_along_its_fingers():
    """A block right behind the palm (where backing along the palm normal would put the hand) and
    nothing along the fingers: given the grasp's joints, the start is the hand shaped so, 5 cm
    back along minus its finger axis; without them, the clearer of the palm's ways."""
    from fcg.dataset_tools.grasps import START_CLEARANCE, start_approach

    block = _cube([0.0, 0.0, -0.09], 0.03)[None]  # under the palm (hand frame = object frame)
    joints = np.array([0.0, 0.0, 0.15, 0.15, hand.ACTUATED_RANGE[4, 1]])
    a = start_approach(block, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], 0.0, 0.05, joints)
    np.testing.assert_allclose(a.back, [-1.0, 0.0, 0.0])
    np.testing.assert_array_equal(a.joints, joints)
    assert a.start_clearance >= START_CLEARANCE, a
    b = start_approach(block, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], 0.0, 0.05)
    np.testing.assert_allclose(b.back, [0.0, 0.0, -1.0])  # no joints: the palm normal's way
    assert b.start_clearance < START_CLEARANCE
