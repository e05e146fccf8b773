"""The annotation app driven server-side, its grasps.json I/O and the SDF lookup."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from fcg.errors import DatasetError
from fcg.robot import hand as robot_hand
from fcg.viewer.annotate import AnnotateApp, list_instances, resolve_instance
from fcg.viewer.sdf import SdfGrid

HALF = np.array([0.04, 0.04, 0.05])  # the test object: a 8 x 8 x 10 cm box centred at the origin


def box_sdf(points: np.ndarray) -> np.ndarray:
    """Exact signed distance to the box (negative inside)."""
    q = np.abs(points) - HALF
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(axis=-1), 0)


def make_dataset(root, instances=("mug/mug_000", "drill/drill_000"), voxel=0.005):
    for key in instances:
        folder = root / key
        folder.mkdir(parents=True)
        trimesh.creation.box(extents=2 * HALF).export(folder / "visual.obj")
        axis = np.arange(-0.25, 0.25 + 1e-9, voxel)
        grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1)
        np.savez(
            folder / "sdf.npz",
            sdf=box_sdf(grid).astype(np.float32),
            origin=np.full(3, axis[0]),
            voxel_size=np.float32(voxel),
        )
    return root


@pytest.fixture
def app(tmp_path):
    app = AnnotateApp(make_dataset(tmp_path / "ds"), instance="mug_000", port=0)
    yield app
    app.stop()


def test_instances_are_listed_and_cannot_escape(tmp_path):
    root = make_dataset(tmp_path / "ds")
    outside = make_dataset(tmp_path / "elsewhere", instances=("cat/evil",))
    (root / "cat").mkdir()
    (root / "cat" / "evil").symlink_to(outside / "cat" / "evil")
    instances = list_instances(root)
    assert sorted(instances) == ["drill/drill_000", "mug/mug_000"]
    assert resolve_instance(instances, "drill_000") == "drill/drill_000"
    for bad in ("../elsewhere/cat/evil", "cat/evil", "mug/../drill"):
        with pytest.raises(DatasetError, match="not in the dataset"):
            resolve_instance(instances, bad)
    with pytest.raises(DatasetError, match="no instances"):
        list_instances(tmp_path / "elsewhere" / "cat")


def test_default_pose_feedback_matches_geometry(app):
    assert app.instance_key == "mug/mug_000" and not app.grasps_path.exists()
    assert app.state().hand_quat == (0.0, 1.0, 0.0, 0.0)  # palm down above the object
    tip = app.feedback["tips"]["tip_index"]
    # palm down (180 deg about x) flips the hand frame's y and z; the hand sits 8 cm above the top
    local = robot_hand.finger_points(np.zeros(5))["tip"][robot_hand.DIGIT_NAMES.index("index")]
    np.testing.assert_allclose(tip, local * [1, -1, -1] + [0, 0, HALF[2] + 0.08], atol=1e-6)
    assert app.feedback["distances"]["tip_index"] == pytest.approx(box_sdf(np.asarray(tip)), abs=0.002)
    assert app.feedback["penetrating_points"] == 0 and "No penetration" in app.warning_md.content
    assert "tip_index" in app.feedback_md.content and "mm" in app.feedback_md.content


def test_gizmo_into_object_warns_of_penetration_and_undo_restores(app):
    before = app.state()
    app.on_hand_gizmo("start")
    app.hand_gizmo.position = (0.0, 0.0, 0.02)  # palm surface 3 cm inside the box top
    app.on_hand_gizmo("update")
    app.on_hand_gizmo("end")
    assert app.feedback["penetrating_points"] > 0 and app.feedback["deepest"] > 0.02
    assert "Penetration" in app.warning_md.content
    app.joint_sliders[2].value = 1.2  # index flexion
    assert app.state().joints[2] == pytest.approx(1.2)
    assert app.undo() and app.state().joints[2] == 0.0 and app.state().hand_pos == (0.0, 0.0, 0.02)
    assert app.undo() and app.state() == before
    assert not app.undo()


def test_slider_moves_index_tip_and_snap_target(app):
    tip0 = np.array(app.feedback["tips"]["tip_index"])
    app.joint_sliders[2].value = 1.5
    tip1 = np.array(app.feedback["tips"]["tip_index"])
    assert tip1[2] < tip0[2] - 0.03  # palm down: flexing curls the index towards -z, to the object
    assert app.feedback["index_to_target"] > 0.01
    app.snap_target_to_tip()
    np.testing.assert_allclose(app.target_gizmo.position, tip1, atol=1e-6)
    assert app.feedback["index_to_target"] == pytest.approx(0.0, abs=1e-6)


def test_save_writes_validated_grasps_and_reload_restores(app, tmp_path):
    app.hand_gizmo.position = (0.01, -0.02, 0.15)
    app.joint_sliders[0].value = 0.5
    app.target_gizmo.position = (0.03, 0.0, 0.05)
    app.on_target_gizmo("end")
    saved = app.save()
    assert saved is not None and "Saved" in app.status_md.content
    on_disk = json.loads(app.grasps_path.read_text())
    assert on_disk == saved
    assert on_disk["explicit"]["hand_pos"] == [0.01, -0.02, 0.15]
    assert on_disk["explicit"]["joints"][0] == pytest.approx(0.5)
    assert on_disk["constraint"] == {"index_tip": [0.03, 0.0, 0.05], "hand_quat": [0.0, 1.0, 0.0, 0.0]}
    assert sorted(p.name for p in app.grasps_path.parent.iterdir()) == [
        "grasps.json",
        "sdf.npz",
        "visual.obj",
    ]
    # far away: refused, the saved file stays as it was
    app.hand_gizmo.position = (3.0, 0.0, 0.0)
    assert app.save() is None and "Not saved" in app.status_md.content
    assert json.loads(app.grasps_path.read_text()) == saved
    # switching instances and back reloads the file
    app.instance_picker.value = "drill/drill_000"
    assert app.instance_key == "drill/drill_000" and app.state().hand_pos[:2] == (0.0, 0.0)
    app.instance_picker.value = "mug/mug_000"
    assert app.state().hand_pos == (0.01, -0.02, 0.15) and app.state().index_tip == (0.03, 0.0, 0.05)


def test_sdf_grid_trilinear_and_outside(tmp_path):
    axis = np.arange(5) * 0.01
    gx, gy, gz = np.meshgrid(axis, axis, axis, indexing="ij")
    np.savez(
        tmp_path / "sdf.npz",
        sdf=(gx + 2 * gy - gz - 0.01).astype(np.float32),
        origin=np.zeros(3),
        voxel_size=0.01,
    )
    grid = SdfGrid.load(tmp_path / "sdf.npz")
    pts = np.array([[0.013, 0.021, 0.037], [0.0, 0.0, 0.0], [0.04, 0.04, 0.04]])
    np.testing.assert_allclose(
        grid(pts), pts[:, 0] + 2 * pts[:, 1] - pts[:, 2] - 0.01, atol=1e-6
    )  # linear: exact
    far = grid(np.array([[0.1, 0.02, 0.02]]))[0]  # 6 cm beyond the x = 0.04 face
    assert far == pytest.approx(0.04 + 0.04 - 0.02 - 0.01 + 0.06, abs=1e-6)
    np.savez(tmp_path / "bad.npz", sdf=np.zeros((4, 4)), origin=np.zeros(3), voxel_size=0.01)
    with pytest.raises(DatasetError, match="bad.npz"):
        SdfGrid.load(tmp_path / "bad.npz")
