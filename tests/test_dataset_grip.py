"""The grip check (fcg.dataset_tools.grip): its pieces on a box object in the real robot scene
(CPU MuJoCo), and the default generator's grasps (slow)."""

import math

import numpy as np
import pytest

from fcg.config import Config
from fcg.dataset_tools import grip
from fcg.dataset_tools.manifest import _grip_problem
from fcg.utils.quat import quat_conj, quat_mul, quat_rotate

HALF = np.array([0.03, 0.03, 0.05])  # box 6 x 6 x 10 cm, object frame centred
BOX = np.array([[[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]]) * HALF
PALM_DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # hand z (palm normal) = -z, hand x = +x (object frame)
OPEN = np.zeros(5)


@pytest.fixture(scope="module")
def scene():
    return grip.GripScene(BOX, 0.3, Config())


def test_heavy_mass_is_mean_plus_clip_sigma_std():
    cfg = Config()
    assert grip.heavy_mass("drill", cfg) == pytest.approx(1.4 + 3 * 0.2)
    assert grip.heavy_mass("mug", cfg) == pytest.approx(0.3 + 3 * 0.07)


@pytest.mark.parametrize("angle", [0.0, math.pi / 2, math.pi])
def test_quat_distance_is_the_rotation_angle(angle):
    q = np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])
    assert grip._quat_distance(q, np.array([1.0, 0, 0, 0])) == pytest.approx(angle, abs=1e-6)


def test_place_puts_the_hand_on_the_target_in_the_object_frame(scene):
    target = np.array([0.0, 0.0, 0.2])
    res_pos, res_rot = scene.place(target, PALM_DOWN, 0.0, OPEN)
    assert res_pos < 1e-3 and res_rot < 0.02
    dpos, dhr, dhj = scene.errors()
    assert dpos < 1e-3 and dhr < 0.02 and dhj < 1e-9
    assert scene.clearance() == pytest.approx(0.002, abs=1e-4)  # the env's DROP_CLEARANCE


def test_one_control_step_moves_the_hand_by_the_pose_action(scene):
    """A full +x action moves the hand v_max * dt (1 m/s / 30 Hz = 33 mm) minus the PD lag."""
    scene.place(np.array([0.0, 0.0, 0.25]), PALM_DOWN, 0.0, OPEN)
    start, quat = scene.hand_pose()
    for _ in range(5):
        scene.step(np.array([1.0, 0, 0, 0, 0, 0]), OPEN)
    moved, turned = scene.hand_pose()
    assert 0.08 < moved[0] - start[0] < 0.17
    assert abs(moved[1] - start[1]) < 0.005 and abs(moved[2] - start[2]) < 0.005
    assert grip._quat_distance(turned, quat) < 0.05


def test_hovering_hand_does_not_hold(scene):
    """Hand 15 cm above the box top: closing and lifting leave the object on the table."""
    result = grip.hold_test(scene, np.array([0.0, 0.0, 0.2]), PALM_DOWN, OPEN, 0.3)
    assert not result.holds
    assert abs(result.lifted) < 0.003  # still on the table (it dropped its 2 mm start clearance)
    assert result.slip_pos == pytest.approx(0.15, abs=0.01)  # the hand went up without it


def test_free_approach_is_reached_without_pushing(scene):
    result = grip.reach_test(scene, np.array([0.0, 0.0, 0.2]), PALM_DOWN, OPEN)
    assert result.reached and result.steps < 40
    assert result.push < 1e-3


def test_target_inside_the_object_is_not_reached(scene):
    """Palm at the box centre: the approach pushes the box away (or never gets there)."""
    result = grip.reach_test(scene, np.array([0.0, 0.0, 0.0]), PALM_DOWN, OPEN)
    assert not result.reached
    assert result.push > grip.REACH_PUSH_LIMIT or result.dpos > 0.01


def test_select_grasp_keeps_the_best_failing_candidate_and_says_so():
    class G:
        def __init__(self, z):
            self.hand_pos, self.hand_quat, self.joints = (0.0, 0.0, z), tuple(PALM_DOWN), tuple(OPEN)

    kept, report = grip.select_grasp([G(0.2), G(0.25)], BOX, "mug", Config(), max_trials=2, keep=2)
    assert not report["ok"] and report["tried"] == 2 and report["held"] == 0
    assert len(kept) == 1 and kept[0] in (0, 1) and report["reach"]["reached"]  # its approach is still tested
    assert report["passed"] == []


def test_grip_problem_names_both_failures():
    report = {"ok": False, "tried": 8,
              "hold": {"holds": False, "lifted": 0.0, "slip_pos": 0.15, "slip_rot": 0.1, "mass": 2.0},
              "reach": {"reached": False, "push": 0.16, "dpos": 0.03}}  # fmt: skip
    text = _grip_problem(report)
    assert "2.00 kg" in text and "pushed 160 mm" in text and "best of 8" in text


def test_grip_problem_names_a_grasp_that_holds_only_when_placed():
    report = {"ok": False, "tried": 24, "hold": {"holds": True}, "reach": {"reached": True},
              "reach_hold": {"holds": False, "lifted": 0.14, "index_error": 0.027}}  # fmt: skip
    text = _grip_problem(report)
    assert "not after the scripted reach" in text and "27 mm from its target" in text


def test_reach_hold_test_closes_where_the_approach_stopped(scene):
    """A free approach to a hand pose hovering over the box is reached; the close-and-lift then
    runs from there and, holding nothing, fails; an unreachable target gets no hold test."""
    reach, after = grip.reach_hold_test(scene, np.array([0.0, 0.0, 0.2]), PALM_DOWN, OPEN, 0.3)
    assert reach.reached and after is not None
    assert not after.holds and abs(after.lifted) < 0.003
    report = grip.GripReport(
        grip.hold_test(scene, np.array([0.0, 0.0, 0.2]), PALM_DOWN, OPEN, 0.3), reach, after
    )
    assert not report.ok and report.to_dict()["reach_hold"]["holds"] is False
    reach, after = grip.reach_hold_test(scene, np.array([0.0, 0.0, 0.0]), PALM_DOWN, OPEN, 0.3)
    assert not reach.reached and after is None


def test_object_frame_errors_follow_the_object(scene):
    """Moving the object (not the hand) changes D_hp by the same amount."""
    scene.place(np.array([0.0, 0.0, 0.2]), PALM_DOWN, 0.0, OPEN)
    scene.d.qpos[scene.obj_qpos] += 0.03
    import mujoco

    mujoco.mj_forward(scene.m, scene.d)
    assert scene.errors()[0] == pytest.approx(0.03, abs=1e-3)
    o_pos, o_quat = scene.object_pose()
    local = quat_rotate(quat_conj(o_quat), scene.d.site_xpos[scene.chain.hand_site] - o_pos)
    assert np.linalg.norm(local - [0.0, 0.0, 0.2]) == pytest.approx(0.03, abs=1e-3)
    assert quat_mul(o_quat, quat_conj(o_quat))[0] == pytest.approx(1.0)


@pytest.mark.slow
@pytest.mark.parametrize("category", ["drill", "spray_bottle", "mug"])
def test_default_generator_grasp_holds_and_is_reached(category, tmp_path):
    """Instance 0 as the bake makes it: the stored mesh, CoACD, the hulls with its keep-out points."""
    from fcg.dataset_tools.bake import export_obj, keep_out_points, read_visual
    from fcg.dataset_tools.collision import batchable_hulls
    from fcg.dataset_tools.decompose import decompose
    from fcg.dataset_tools.generators import generate
    from fcg.dataset_tools.grasps import checked_grasps

    cfg = Config()
    obj = generate(category, 0, 0)
    (tmp_path / "visual.obj").write_bytes(export_obj(obj.mesh))
    mesh = read_visual(tmp_path / "visual.obj")
    raw = decompose(mesh, cfg.dataset.coacd)
    hulls = batchable_hulls(
        raw, cfg.dataset.collision.hulls_per_object, cfg.dataset.collision.vertices_per_hull,
        keep_out_points(obj.parts), mesh,
    )  # fmt: skip
    _, report = checked_grasps(obj, hulls, cfg)
    assert report["ok"], report


def test_hull_surface_is_the_signed_distance_to_the_union():
    from fcg.dataset_tools.grasps import _HullSurface

    cube = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * 0.5
    surface = _HullSurface(np.stack([cube, cube + [2.0, 0.0, 0.0]]))
    points = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [0, 0, 1.5], [4.0, 0, 0]])
    np.testing.assert_allclose(surface(points), [-0.5, 0.5, -0.5, 1.0, 1.5], atol=1e-9)


def test_score_prefers_reached_then_held_then_risen_then_the_smaller_index_shift():
    cfg = Config()

    def rep(holds, reached, lifted, index_error):
        hold = grip.HoldResult(holds, lifted, 0.0, 0.0, index_error, 0.0, 1.0, False)
        return grip.GripReport(hold, grip.ReachResult(reached, 10, 0.0, 0.0, 0.0, 0.0))

    ranked = sorted([rep(False, True, 0.0, 0.01), rep(False, False, 0.1, 0.05), rep(True, False, 0.1, 0.01),
                     rep(False, True, 0.0, 0.001), rep(False, True, 0.1, 0.05), rep(True, True, 0.1, 0.01)],
                    key=lambda r: grip._score(r, cfg), reverse=True)  # fmt: skip
    assert [(r.hold.holds, r.reach.reached, r.hold.lifted, r.hold.index_error) for r in ranked] == [
        (True, True, 0.1, 0.01), (False, True, 0.1, 0.05), (False, True, 0.0, 0.001), (False, True, 0.0, 0.01),
        (True, False, 0.1, 0.01), (False, False, 0.1, 0.05)
    ]  # fmt: skip


class _Reads:
    """A config stand-in that records the dotted path of every field read through it (a section is
    wrapped in turn; ``robot`` is handed out whole, as GRIP_FIELDS keys it whole)."""

    def __init__(self, value, path: str, log: set):
        self._value, self._path, self._log = value, path, log

    def __getattr__(self, name):
        from pydantic import BaseModel

        value, path = getattr(self._value, name), f"{self._path}{name}"
        if path == "robot" or not isinstance(value, BaseModel):
            self._log.add(path)
            return value
        return _Reads(value, path + ".", self._log)


def test_grip_fields_cover_every_config_read_of_the_grip_check():
    """The bake keys grasps on GRIP_FIELDS: a field the check reads but the key misses would leave
    stale grasps after a config change. Both tests run once on the box, through a recording config."""
    log: set = set()
    cfg = _Reads(Config(), "", log)
    scene = grip.GripScene(BOX, grip.heavy_mass("mug", cfg), cfg)
    grip.hold_test(scene, np.array([0.0, 0.0, 0.2]), PALM_DOWN, OPEN, 0.3)
    grip.reach_test(scene, np.array([0.0, 0.0, 0.2]), PALM_DOWN, OPEN)
    grip._score(grip.GripReport(grip.hold_test(scene, (0, 0, 0.2), PALM_DOWN, OPEN, 0.3),
                                grip.reach_test(scene, (0, 0, 0.2), PALM_DOWN, OPEN)), cfg)  # fmt: skip
    covered = (*grip.GRIP_FIELDS, *grip.CPU_IGNORED_FIELDS)
    assert {p for p in log if not any(p == f or p.startswith(f + ".") for f in covered)} == set()
    assert {"robot", "env.substeps", "eval.close_steps", "reward.threshold_joints"} <= log


def test_grip_config_takes_the_run_robot_and_the_paper_settings():
    run = Config().model_copy(update={
        "robot": Config().robot.model_copy(update={"palm_collision": "capsules"}),
        "env": Config().env.model_copy(update={"episode_steps": 100, "max_contact_points": 24}),
    })  # fmt: skip
    settings = grip.grip_settings(grip.grip_config(run))
    assert settings["robot"]["palm_collision"] == "capsules"
    assert settings["env.episode_steps"] == Config().env.episode_steps != 100
    assert settings == grip.grip_settings(grip.grip_config(run.model_copy(update={"seed": 7})))
    assert settings != grip.grip_settings(grip.grip_config(None))
