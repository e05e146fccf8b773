"""Does a target grasp hold, and can the hand reach it? Both judged in CPU MuJoCo, in the env's scene.

The scene is the env's (``fcg.robot.scene.build_scene`` with the instance's collision hulls and
``fcg.env.env``'s physics options), the object upright on the table at the curriculum's nominal
start (``fcg.env.starts.nominal_starts``), the hand driven exactly as the env drives it: every
control step a pose action (``fcg.env.scripted.pose_action``) becomes a hand pose target, the
env's damped least-squares IK (``robot.ik_iterations`` iterations from the current arm, clipped
to the joint ranges) turns it into arm targets, ``env.substeps`` physics steps follow.

- :func:`hold_test` is eval mode's close-and-lift test (``fcg.env.env.Env._grasp_test_action``):
  the hand at the target grasp with its target joints, the flexion joints ramped to their closed
  limit over ``eval.close_steps`` (opposition kept, ``fcg.env.scripted.closing_fingers``), then
  the hand lifted ``eval.lift_height`` straight up over ``eval.lift_steps``; held iff
  ``fcg.env.scripted.grasp_held`` (object risen, the index fingertip within ``eval.index_tolerance``
  of the grasp's index target, object frame; placed exactly, the tip starts there). The object
  weighs the heavy end of its category's mass distribution.
- :func:`reach_test` runs the reference controller (``fcg.env.scripted.approach_goal``, the logic
  of ``grasp_approach_action``) from the stage-1 start, the env's
  (``fcg.dataset_tools.grasps.start_approach``: the open or thumb-pre-shaped hand ``env.init.near_offset``
  behind the target along the palm normal or its horizontal part) until the r_T condition holds; reached iff it holds within
  ``env.episode_steps`` with the object moved less than ``REACH_PUSH_LIMIT``.
- :func:`reach_hold_test` is what eval sees: the reach, then the close-and-lift from where the
  approach stopped (the fingers still up to T_j short of the grasp's joints). A grasp passes the
  check (``GripReport.ok``) when it holds placed, is reached and holds after the reach (session
  10: with the hand placed alone, 32 of the 39 default grasps held, after the reach 27).

Besides eval's verdict the hold test reports how far the hand slipped against the target in the
object frame (``slip_pos``, ``slip_rot``: diagnostics, not judged) and ``constraint_holds`` (risen,
index tip within r_T's 1 cm and the hand within 0.15 rad: the constraint representation's success
with the explicit grasp's hand, which both the constraint target and the scripted constraint
controller use).

``python -m fcg.dataset_tools.grip DATASET`` runs them on every instance of a baked dataset.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from fcg.config import Config
from fcg.robot import hand
from fcg.utils.quat import quat_conj, quat_mul, quat_rotate

REACH_PUSH_LIMIT = 0.01  # m: the approach may move the object less than this
SETTLE_STEPS = 3  # control steps the hand holds the pre-grasp before closing (the object settles)


@dataclasses.dataclass(frozen=True)
class HoldResult:
    """Outcome of one close-and-lift test (lengths m, angles rad)."""

    holds: bool  # grasp_held after the lift: risen, index tip within eval.index_tolerance
    lifted: float  # object's lowest point above the table after the lift
    slip_pos: float  # hand position error vs. the target grasp, object frame, after the lift
    slip_rot: float  # hand rotation error vs. the target grasp after the lift
    index_error: float  # index fingertip after the lift vs. its goal (the grasp's index target), object frame
    settle_push: float  # horizontal object displacement while the hand holds the pre-grasp before closing
    mass: float  # kg
    constraint_holds: bool  # constraint r_T's tolerances after the lift: index tip < 1 cm, < 0.15 rad


@dataclasses.dataclass(frozen=True)
class ReachResult:
    reached: bool  # r_T within the step limit with the object moved < REACH_PUSH_LIMIT
    steps: int  # control steps to r_T (the step limit when not reached)
    push: float  # largest horizontal object displacement during the approach (not the 2 mm drop), m
    dpos: float  # closest hand position error, m
    dhr: float  # hand rotation error at that step, rad
    dhj: float  # mean joint error at that step, rad


# What the grip check reads from its config (GripScene, hold_test, reach_test, heavy_mass): the
# bake keys each instance's grasps on these values and records the palm shape with them. ``robot``
# is taken whole (build_scene reads most of it). The MJX contact caps that _apply_physics_options
# also writes (env.max_geom_pairs, env.max_contact_points) are custom numerics CPU MuJoCo ignores.
GRIP_FIELDS = (
    "robot",
    "env.mass", "env.control_dt", "env.substeps", "env.solver_iterations", "env.ls_iterations",
    "env.init.near_offset", "env.episode_steps",
    "reward.v_hand_linear", "reward.v_hand_angular", "reward.v_finger",
    "reward.threshold_position", "reward.threshold_rotation", "reward.threshold_joints",
    "eval.close_steps", "eval.lift_steps", "eval.lift_height", "eval.lift_fraction", "eval.index_tolerance",
)  # fmt: skip
CPU_IGNORED_FIELDS = ("env.max_geom_pairs", "env.max_contact_points")


def grip_config(run: Config | None = None) -> Config:
    """The config the bake's grip check runs with: the run's robot (palm collision shape, gains, arm)
    in the paper's env, reward and eval settings. A preset's other choices (the smoke preset's
    100-step episodes, the contact caps) are CPU or GPU conveniences, not another task, so they do
    not change which grasp a dataset gets."""
    return Config() if run is None else Config(robot=run.robot)


def grip_settings(config: Config) -> dict:
    """``GRIP_FIELDS`` of ``config`` as plain JSON values, by dotted path (part of the bake keys)."""
    settings = {}
    for path in GRIP_FIELDS:
        value = config
        for name in path.split("."):
            value = getattr(value, name)
        settings[path] = value.model_dump(mode="json") if hasattr(value, "model_dump") else value
    return settings


def heavy_mass(category: str, config: Config) -> float:
    """The heavy end of the category's mass distribution: mean + clip_sigma * std (SPEC.md)."""
    mass = config.env.mass
    return float(mass.mean[category] + mass.clip_sigma * mass.std[category])


def _quat_distance(a: np.ndarray, b: np.ndarray) -> float:
    """phi(q, q') = 2 acos(|(q q'^-1)_w|) (SPEC.md)."""
    return float(2.0 * np.arccos(min(1.0, abs(float(quat_mul(a, quat_conj(b))[0])))))


class GripScene:
    """One instance's env scene in CPU MuJoCo, driven as the env drives it."""

    def __init__(self, hulls: np.ndarray, mass: float, config: Config):
        from fcg.env.env import _apply_physics_options
        from fcg.env.starts import arm_chain
        from fcg.robot.scene import build_scene

        self.cfg = config
        spec = build_scene(np.asarray(hulls, float), config.robot, object_mass=mass)
        _apply_physics_options(spec, config)
        self.m = spec.compile()
        self.d = mujoco.MjData(self.m)
        self._scratch = mujoco.MjData(self.m)
        self.chain = arm_chain(self.m)
        self.hulls = np.asarray(hulls, float)
        self.vertices = self.hulls.reshape(-1, 3)
        free = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
        self.obj_qpos = int(self.m.jnt_qposadr[free])
        self.obj_body = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, "object")
        self.arm_act, self.hand_act = self.chain.arm_act, self.chain.hand_act
        self.hand_range = self.m.actuator_ctrlrange[self.hand_act]
        self.tip_index = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_SITE, "tip_index")
        self.joint_qpos = np.array([self.m.jnt_qposadr[mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_JOINT, n)]
                                    for n in hand.JOINT_NAMES])  # fmt: skip

    # ------------------------------------------------------------ state

    def place(
        self, target_pos, target_quat, offset: float, joints, target_joints=None, back=None
    ) -> tuple[float, float]:
        """Object upright at the nominal start, the hand ``offset`` behind the target grasp
        (object frame ``target_pos``, ``target_quat``; joints ``target_joints``, default
        ``joints``) along ``back`` (object frame; default minus its palm normal), fingers at
        ``joints`` (5 actuated), everything at rest. Returns the IK residual (m, rad)."""
        from fcg.env.env import DROP_CLEARANCE
        from fcg.env.starts import nominal_starts
        from fcg.robot.model import NEUTRAL_ARM_Q

        r = self.cfg.robot
        start = nominal_starts(
            self.m, self.chain, np.asarray(NEUTRAL_ARM_Q), np.asarray(r.base_pos), r.table_height,
            DROP_CLEARANCE, [self.vertices], [(np.asarray(target_pos), np.asarray(target_quat))], offset,
            None if back is None else [np.asarray(back, float)],
        )  # fmt: skip
        d = self.d
        mujoco.mj_resetData(self.m, d)
        d.qpos[self.chain.arm_qpos] = start.arm_q[0]
        d.qpos[self.joint_qpos] = hand.expand_joints(joints)
        d.qpos[self.obj_qpos : self.obj_qpos + 3] = start.obj_pos[0]
        d.qpos[self.obj_qpos + 3 : self.obj_qpos + 7] = start.obj_quat[0]
        d.ctrl[self.arm_act] = start.arm_q[0]
        d.ctrl[self.hand_act] = joints
        mujoco.mj_forward(self.m, d)
        self.target_pos, self.target_quat = np.asarray(target_pos, float), np.asarray(target_quat, float)
        self.target_joints = np.asarray(joints if target_joints is None else target_joints, float)
        return float(start.residual_pos[0]), float(start.residual_rot[0])

    def hand_pose(self, d: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
        d = self.d if d is None else d
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[self.chain.hand_site])
        return d.site_xpos[self.chain.hand_site].copy(), quat

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.d.xpos[self.obj_body].copy(), self.d.xquat[self.obj_body].copy()

    def errors(self) -> tuple[float, float, float]:
        """(D_hp, D_hr, D_hj) of the explicit target: the env's ``_quantities``."""
        pos, quat = self.hand_pose()
        o_pos, o_quat = self.object_pose()
        local_pos = quat_rotate(quat_conj(o_quat), pos - o_pos)
        local_quat = quat_mul(quat_conj(o_quat), quat)
        return (float(np.linalg.norm(local_pos - self.target_pos)), _quat_distance(local_quat, self.target_quat),
                float(np.mean(np.abs(self.d.qpos[self.chain.hand_qpos] - self.target_joints))))  # fmt: skip

    def index_tip_local(self) -> np.ndarray:
        o_pos, o_quat = self.object_pose()
        return quat_rotate(quat_conj(o_quat), self.d.site_xpos[self.tip_index] - o_pos)

    def clearance(self) -> float:
        """The object's lowest collision vertex above the table (the env's ``clearance``)."""
        o_pos, o_quat = self.object_pose()
        z = o_pos[2] + quat_rotate(o_quat[None], self.vertices)[:, 2]
        return float(z.min() - self.cfg.robot.table_height)

    # ------------------------------------------------------------ control

    def _ik(self, target_pos: np.ndarray, target_quat: np.ndarray) -> np.ndarray:
        """The env's ``_ik`` in its MuJoCo-Jacobian form: DLS from the current arm,
        ``robot.ik_iterations`` updates, clipped. For this UR5e scene the env runs the same step in
        closed form (``fcg.robot.kinematics.solve_ik``, equal per step: tests/test_env_starts.py),
        which also caps each iteration's joint step at 0.5 rad; no cap here (the grip test's
        per-step targets are small)."""
        m, s, c = self.m, self._scratch, self.chain
        s.qpos[:] = self.d.qpos
        q = s.qpos[c.arm_qpos].copy()
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        damping = self.cfg.robot.ik_damping
        for _ in range(self.cfg.robot.ik_iterations):
            s.qpos[c.arm_qpos] = q
            mujoco.mj_kinematics(m, s)
            mujoco.mj_comPos(m, s)
            pos, quat = self.hand_pose(s)
            rot = quat_mul(target_quat, quat_conj(quat))
            rot = rot if rot[0] >= 0 else -rot
            angle = 2.0 * np.arctan2(np.linalg.norm(rot[1:]), rot[0])
            rotvec = rot[1:] * (angle / max(np.linalg.norm(rot[1:]), 1e-12))
            err = np.concatenate([target_pos - pos, rotvec])
            mujoco.mj_jacSite(m, s, jacp, jacr, c.hand_site)
            jac = np.vstack([jacp[:, c.arm_dof], jacr[:, c.arm_dof]])
            q = q + jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(6), err)
        return np.clip(q, c.arm_range[:, 0], c.arm_range[:, 1])

    def step(self, pose_action: np.ndarray, fingers: np.ndarray) -> None:
        """One control step: the 6 pose channels of an action in [-1, 1] and finger targets."""
        from fcg.env.math import euler_to_quat

        r, dt = self.cfg.reward, self.cfg.env.control_dt
        a = np.clip(np.asarray(pose_action, float), -1.0, 1.0)
        pos, quat = self.hand_pose()
        target_pos = pos + a[:3] * r.v_hand_linear * dt
        target_quat = quat_mul(np.asarray(euler_to_quat(a[3:6] * r.v_hand_angular * dt), float), quat)
        target_quat /= np.linalg.norm(target_quat)
        self.d.ctrl[self.arm_act] = self._ik(target_pos, target_quat)
        self.d.ctrl[self.hand_act] = np.clip(fingers, self.hand_range[:, 0], self.hand_range[:, 1])
        mujoco.mj_step(self.m, self.d, self.cfg.env.substeps)
        mujoco.mj_forward(self.m, self.d)

    def pose_action_to(self, goal_pos: np.ndarray, goal_quat: np.ndarray, gain: float = 1.0) -> np.ndarray:
        from fcg.env.scripted import pose_action

        r, dt = self.cfg.reward, self.cfg.env.control_dt
        pos, quat = self.hand_pose()
        return np.asarray(pose_action(pos, quat, goal_pos, goal_quat, r.v_hand_linear * dt,
                                      r.v_hand_angular * dt, gain), float)  # fmt: skip

    def bad(self) -> bool:
        return not (np.all(np.isfinite(self.d.qpos)) and np.all(np.abs(self.d.qvel) < 1e3))


def hold_test(scene: GripScene, hand_pos, hand_quat, joints, mass: float) -> HoldResult:
    """Eval mode's close-and-lift test at the target grasp (module docstring), the hand placed
    there and settled first."""
    joints = np.asarray(joints, float)
    scene.place(hand_pos, hand_quat, 0.0, joints)
    start_obj = scene.object_pose()[0]
    hold_pos, hold_quat = scene.hand_pose()
    for _ in range(SETTLE_STEPS):
        scene.step(scene.pose_action_to(hold_pos, hold_quat), joints)
    settle_push = float(np.linalg.norm((scene.object_pose()[0] - start_obj)[:2]))
    # placed exactly at the grasp, the index tip is on the grasp's index target (eval's reference)
    return close_and_lift(scene, joints, mass, scene.index_tip_local(), settle_push)


def close_and_lift(scene: GripScene, joints, mass: float, index_goal, settle_push: float = 0.0) -> HoldResult:
    """Eval mode's test from the scene's current state (the pre-grasp): close the flexion joints
    from ``joints`` over ``eval.close_steps`` with the hand held where it is, lift, judge the index
    fingertip against ``index_goal`` (object frame)."""
    from fcg.env.scripted import closing_fingers, grasp_held, lift_goal

    e = scene.cfg.eval
    joints = np.asarray(joints, float)
    hold_pos, hold_quat = scene.hand_pose()
    closed = scene.hand_range[:, 1]
    fingers = joints
    for count in range(e.close_steps):
        fingers = np.asarray(closing_fingers(joints, closed, count, e.close_steps), float)
        scene.step(scene.pose_action_to(hold_pos, hold_quat), fingers)
    for count in range(e.lift_steps):
        goal = np.asarray(lift_goal(hold_pos, count, e.lift_steps, e.lift_height), float)
        scene.step(scene.pose_action_to(goal, hold_quat), fingers)
        if scene.bad():
            break
    if scene.bad():
        return HoldResult(
            False, float("nan"), float("nan"), float("nan"), float("nan"), settle_push, mass, False
        )
    dpos, dhr, _ = scene.errors()
    lifted = scene.clearance()
    index_error = float(np.linalg.norm(scene.index_tip_local() - index_goal))
    held = bool(grasp_held(index_error, lifted, e.lift_height, e.lift_fraction, e.index_tolerance))
    r = scene.cfg.reward
    risen = lifted >= e.lift_fraction * e.lift_height
    constraint = risen and index_error < r.threshold_position and dhr < r.threshold_rotation
    return HoldResult(held, lifted, dpos, dhr, index_error, settle_push, mass, bool(constraint))


def reach_test(scene: GripScene, hand_pos, hand_quat, joints) -> ReachResult:
    """The reference controller from the stage-1 start to the target grasp (module docstring)."""
    from fcg.dataset_tools.grasps import start_approach
    from fcg.env.scripted import approach_goal

    r, dt = scene.cfg.reward, scene.cfg.env.control_dt
    joints = np.asarray(joints, float)
    offset = scene.cfg.env.init.near_offset
    start = start_approach(scene.hulls, hand_pos, hand_quat, float(joints[0]), offset, joints)  # the env's
    scene.place(hand_pos, hand_quat, offset, start.joints, joints, start.back)
    start_obj = scene.object_pose()[0]
    fingers = start.joints
    push, best = 0.0, (np.inf, np.inf, np.inf)
    for step in range(1, scene.cfg.env.episode_steps + 1):
        pos, quat = scene.hand_pose()
        o_pos, o_quat = scene.object_pose()
        grasp_pos = o_pos + quat_rotate(o_quat, scene.target_pos)
        grasp_quat = quat_mul(o_quat, scene.target_quat)
        back = quat_rotate(o_quat, start.back)
        goal, at_grasp = approach_goal(pos, quat, grasp_pos, grasp_quat, r.threshold_rotation, back)
        finger_goal = joints if bool(at_grasp) else start.joints
        # grasp_approach_action's finger channel (gain 0.5), integrated as the env does
        step_f = np.clip(0.5 * (finger_goal - fingers) / (r.v_finger * dt), -1.0, 1.0) * r.v_finger * dt
        fingers = np.clip(fingers + step_f, scene.hand_range[:, 0], scene.hand_range[:, 1])
        scene.step(scene.pose_action_to(np.asarray(goal, float), grasp_quat, gain=0.5), fingers)
        if scene.bad():
            break
        push = max(push, float(np.linalg.norm((scene.object_pose()[0] - start_obj)[:2])))
        err = scene.errors()
        if err[0] < best[0]:
            best = err
        if err[0] < r.threshold_position and err[1] < r.threshold_rotation and err[2] < r.threshold_joints:
            return ReachResult(push < REACH_PUSH_LIMIT, step, push, *err)
    return ReachResult(False, scene.cfg.env.episode_steps, push, *best)


def reach_hold_test(
    scene: GripScene, hand_pos, hand_quat, joints, mass: float
) -> tuple[ReachResult, HoldResult | None]:
    """:func:`reach_test`, then eval's close-and-lift from where the approach stopped (None if it
    was not reached), as eval runs it: the pre-grasp fires with the fingers still up to T_j short
    of the grasp's joints, and the index fingertip is judged against the grasp's index target."""
    reach = reach_test(scene, hand_pos, hand_quat, joints)
    if not reach.reached:
        return reach, None
    target = hand.index_tip(hand_pos, hand_quat, joints)
    return reach, close_and_lift(scene, scene.d.ctrl[scene.hand_act].copy(), mass, target)


@dataclasses.dataclass(frozen=True)
class GripReport:
    hold: HoldResult  # the hand placed at the grasp
    reach: ReachResult
    reach_hold: HoldResult | None = None  # close-and-lift after the reach (None: not reached)

    @property
    def held_after_reach(self) -> bool:
        return self.reach_hold is not None and self.reach_hold.holds

    @property
    def ok(self) -> bool:
        return self.hold.holds and self.reach.reached and self.held_after_reach

    def to_dict(self) -> dict:
        after = None if self.reach_hold is None else dataclasses.asdict(self.reach_hold)
        return {"ok": self.ok, "hold": dataclasses.asdict(self.hold), "reach": dataclasses.asdict(self.reach),
                "reach_hold": after}  # fmt: skip


def check_grasp(hulls: np.ndarray, category: str, hand_pos, hand_quat, joints,
                config: Config | None = None) -> GripReport:  # fmt: skip
    """Hold (at the category's heavy mass) and reach tests of one explicit grasp (object frame)."""
    config = Config() if config is None else config
    mass = heavy_mass(category, config)
    scene = GripScene(hulls, mass, config)
    return GripReport(hold_test(scene, hand_pos, hand_quat, joints, mass),
                      *reach_hold_test(scene, hand_pos, hand_quat, joints, mass))  # fmt: skip


MAX_GRIP_TRIALS = 36  # candidates the close-and-lift test tries per instance (best-ranked first): a
# mug's 12 hook grasps and 24 wrap grasps (two default mugs passed with their 13th and 16th wrap)


def _score(report: GripReport, config: Config) -> tuple:
    """Ranking of tried grasps: every test passed, then reached (a target the policy cannot reach
    keeps its instance at 0 % in stage 1, and the curriculum waits for every instance), then
    held when placed, then held after the reach, then risen, then the smaller index displacement
    (:class:`HoldResult`)."""
    h = report.hold
    risen = bool(h.lifted >= config.eval.lift_fraction * config.eval.lift_height)
    shift = -h.index_error if np.isfinite(h.index_error) else -np.inf
    return (report.ok, report.reach.reached, h.holds, report.held_after_reach, risen, shift)


MJX_CANDIDATES = (
    3  # passing candidates kept per instance for the bake's MJX check (fcg.dataset_tools.mjx_check)
)


def select_grasp(candidates: Sequence, hulls: np.ndarray, category: str, config: Config | None = None,
                 max_trials: int = MAX_GRIP_TRIALS, keep: int = 1) -> tuple[list[int], dict]:  # fmt: skip
    """Indices of the first ``keep`` of ``candidates`` (ExplicitGrasp-like, best-ranked first)
    that hold (:func:`hold_test`), are reached and hold after that reach
    (:func:`reach_hold_test`), trying at most ``max_trials``; if none does, ``[best]`` by
    :func:`_score` (a reached one first: the reach test runs on the tried ones that did not hold,
    best first, until one is reached). Returns ``(indices, report)``: the report is the first
    index's ``ok``, ``hold``, ``reach``, ``reach_hold``, with ``tried`` and ``held`` (how many of
    the tried held when placed) and ``passed`` (each kept index's after-reach index error, m)."""
    config = Config() if config is None else config
    mass = heavy_mass(category, config)
    scene = GripScene(hulls, mass, config)
    results: dict[int, GripReport] = {}
    unreached = (ReachResult(False, 0, float("nan"), float("nan"), float("nan"), float("nan")), None)
    passed = []
    for i, g in enumerate(candidates[:max_trials]):
        hold = hold_test(scene, g.hand_pos, g.hand_quat, g.joints, mass)
        reach = reach_hold_test(scene, g.hand_pos, g.hand_quat, g.joints, mass) if hold.holds else unreached
        results[i] = GripReport(hold, *reach)
        if results[i].ok:
            passed.append(i)
            if len(passed) == keep:
                break
    if not passed:  # the held ones' reach is known; try the others'
        for i in sorted(results, key=lambda i: _score(results[i], config), reverse=True):
            if not results[i].hold.holds:
                g = candidates[i]
                results[i] = GripReport(
                    results[i].hold, *reach_hold_test(scene, g.hand_pos, g.hand_quat, g.joints, mass)
                )
                if results[i].reach.reached:
                    break
    kept = passed or [max(results, key=lambda i: _score(results[i], config))]
    return kept, {**results[kept[0]].to_dict(), "tried": len(results),
                  "held": sum(r.hold.holds for r in results.values()),
                  "passed": [results[i].reach_hold.index_error for i in passed]}  # fmt: skip


def check_instance(folder: Path, config: Config | None = None) -> GripReport:
    """:func:`check_grasp` of a baked instance's explicit grasp (collision.npz, grasps.json)."""
    from fcg.dataset_tools.collision import load_collision
    from fcg.dataset_tools.grasps import load_grasps
    from fcg.dataset_tools.manifest import read_meta
    from fcg.errors import DatasetError

    grasps = load_grasps(folder / "grasps.json")
    if grasps.explicit is None:
        raise DatasetError(f"{folder / 'grasps.json'}: no explicit grasp to test")
    e = grasps.explicit
    category = read_meta(folder)["category"]
    return check_grasp(load_collision(folder / "collision.npz"), category, e.hand_pos, e.hand_quat, e.joints,
                       config)  # fmt: skip


def _main(argv: Sequence[str] | None = None) -> int:
    """``python -m fcg.dataset_tools.grip DATASET``: hold and reach test of every instance."""
    import argparse

    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    from fcg.dataset_tools.manifest import instance_dirs

    parser = argparse.ArgumentParser(description=_main.__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--only", nargs="*", default=None, help="instance ids to test")
    args = parser.parse_args(argv)
    folders = [f for f in instance_dirs(args.dataset) if args.only is None or f.name in args.only]
    console = Console()
    reports = {}
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("close-and-lift, reach, close-and-lift after it", total=len(folders))
        for folder in folders:
            reports[folder] = check_instance(folder)
            progress.advance(task)
    table = Table(title=f"grip check: {args.dataset}")
    for col in ("instance", "holds", "lifted mm", "index mm", "slip mm", "slip deg", "constr.", "settle mm",
                "reach", "steps", "push mm", "after reach", "ok"):  # fmt: skip
        table.add_column(col, justify="right")
    per_category: dict[str, list[GripReport]] = {}
    for folder, rep in reports.items():
        h, r = rep.hold, rep.reach
        per_category.setdefault(folder.parent.name, []).append(rep)
        table.add_row(folder.name, "yes" if h.holds else "NO", f"{h.lifted * 1000:.0f}", f"{h.index_error * 1000:.0f}",
                      f"{h.slip_pos * 1000:.1f}", f"{np.degrees(h.slip_rot):.1f}",
                      "yes" if h.constraint_holds else "no",
                      f"{h.settle_push * 1000:.1f}", "yes" if r.reached else "NO",
                      str(r.steps), f"{r.push * 1000:.1f}", "holds" if rep.held_after_reach else "NO",
                      "ok" if rep.ok else "FAIL")  # fmt: skip
    console.print(table)
    for category, reps in per_category.items():
        n = len(reps)
        console.print(f"{category}: holds {sum(r.hold.holds for r in reps)}/{n}, "
                      f"constraint {sum(r.hold.constraint_holds for r in reps)}/{n}, "
                      f"reach {sum(r.reach.reached for r in reps)}/{n}, "
                      f"holds after the reach {sum(r.held_after_reach for r in reps)}/{n}, all {sum(r.ok for r in reps)}/{n}")  # fmt: skip
    return 0 if all(r.ok for r in reports.values()) else 1


if __name__ == "__main__":
    raise SystemExit(_main())
