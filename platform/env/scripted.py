"""Scripted hand motions as pure JAX functions: the evaluation's close-and-lift test (explicit
representation, docs/env.md "Evaluation mode") and a reference controller that drives the hand
to an instance's target grasp (tests, baselines).

Both speak the env's action: 11 numbers in [-1, 1], hand position and Euler displacements scaled
by the velocity limits times the control period, then 5 finger displacements.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from fcg.env.math import pose_from_frame, quat_conj, quat_distance, quat_mul, quat_rotate, quat_to_rotvec

# Actuated finger DoF that close for the grasp test: every flexion joint. The thumb opposition
# (column 0, fcg.robot.hand.ACTUATED) only swings the thumb around the palm: it keeps the value the
# policy set, or the thumb would sweep away from the object it is meant to press against.
CLOSING_FINGERS = (False, True, True, True, True)


def pose_action(hand_pos, hand_quat, goal_pos, goal_quat, linear_step: float, angular_step: float, gain=1.0):
    """Position and rotation channels ``[..., 6]`` that move the hand towards the goal pose.

    ``linear_step`` / ``angular_step`` are the largest displacement one action unit gives
    (``v_max * dt``). The rotation error goes out as a rotation vector: for the small per-step
    angles the env's Euler channels equal it to first order, and the loop closes the rest.
    """
    a_pos = (goal_pos - hand_pos) / linear_step
    a_rot = quat_to_rotvec(quat_mul(goal_quat, quat_conj(hand_quat))) / angular_step
    return jnp.clip(gain * jnp.concatenate([a_pos, a_rot], axis=-1), -1.0, 1.0)


def closing_fingers(start, closed, count, close_steps: int):
    """Finger targets ``count + 1`` steps into the closing: a linear ramp from the pre-grasp
    targets ``start`` to the ``closed`` limit, reached at ``close_steps``; opposition stays."""
    frac = jnp.clip((count + 1) / close_steps, 0.0, 1.0)
    mask = jnp.asarray(CLOSING_FINGERS)
    return jnp.where(mask, start + frac * (closed - start), start)


def lift_goal(hold_pos, count, lift_steps: int, lift_height: float):
    """Hand position goal ``count + 1`` steps into the lift: straight up from the pre-grasp hand
    position, ``lift_height`` reached at ``lift_steps``."""
    frac = jnp.clip((count + 1) / lift_steps, 0.0, 1.0)
    return hold_pos + jnp.stack([jnp.zeros_like(frac), jnp.zeros_like(frac), lift_height * frac], axis=-1)


def grasp_held(index_error, clearance, lift_height: float, lift_fraction: float, index_tolerance: float):
    """Success of the close-and-lift test, the paper's "the object stays in the hand and the
    functional condition holds": the object's lowest point is at least ``lift_fraction *
    lift_height`` above the table (it rose with the hand, not left behind) and the index fingertip
    is within ``index_tolerance`` of the grasp's index target in the object frame (on the trigger,
    or through the mug's handle). The object may turn about the index in the hand; the hand's own
    pose is not judged."""
    return (clearance >= lift_fraction * lift_height) & (index_error < index_tolerance)


APPROACH_DISTANCE = 0.08  # m: the hand lines up this far behind the grasp, palm facing the object
CORRIDOR = 0.01  # m: off the approach line by less than this (and turned right), the hand moves in
AT_GRASP = 0.006  # m: this close to the grasp position the fingers close to the target joints


def approach_goal(hand_pos, hand_quat, grasp_pos, grasp_quat, rot_tol: float, back=None):
    """``(goal position, at_grasp)`` of the approach: the hand first lines up ``APPROACH_DISTANCE``
    behind the grasp along ``back`` (world unit vector; default minus the palm normal, hand +z,
    docs/robot.md; the env's per-instance start direction, ``Env.start_back``) with the grasp's
    orientation, then moves in along that line; ``at_grasp`` once within ``AT_GRASP`` of the grasp
    position. A straight line from anywhere would sweep the fingers through the object."""
    if back is None:
        back = quat_rotate(grasp_quat, jnp.array([0.0, 0.0, -1.0]))
    rel = hand_pos - grasp_pos
    along = jnp.sum(rel * back, axis=-1, keepdims=True)
    off_line = jnp.linalg.norm(rel - along * back, axis=-1, keepdims=True)
    turned = quat_distance(hand_quat, grasp_quat)[..., None] < rot_tol
    on_line = (off_line < CORRIDOR) & (along > -CORRIDOR) & turned
    goal = jnp.where(on_line, grasp_pos, grasp_pos + APPROACH_DISTANCE * back)
    at_grasp = on_line[..., 0] & (jnp.linalg.norm(rel, axis=-1) < AT_GRASP)
    return goal, at_grasp


HOLD_RADIUS = 0.02  # m: once the fingers close, the grasp counts as held while the hand stays this close
LIFT_STEP = 0.05  # m: while holding, the hand's goal is this far above where it is (v_max caps the speed)


def _hand_and_grasp(env, state):
    """Hand pose, each env's explicit target grasp ``[num_envs, 12]``, that grasp's pose in the
    world (it moves with the object) and the world direction its start backs away along."""
    d = state.data
    grasps = jnp.asarray(np.stack([i.grasp_explicit for i in env.instances]))[state.info["instance_id"]]
    hand_pos = d.site_xpos[:, env.hand_site]
    hand_quat = quat_mul(d.xquat[:, env.hand_body], jnp.asarray(env.mj_model.site_quat[env.hand_site]))
    obj_pos, obj_quat = d.xpos[:, env.object_body], d.xquat[:, env.object_body]
    grasp_pos, grasp_quat = pose_from_frame(obj_pos, obj_quat, grasps[:, :3], grasps[:, 3:7])
    back = quat_rotate(obj_quat, env.start_back[state.info["instance_id"]])  # the start's way in, world
    return hand_pos, hand_quat, grasps, grasp_pos, grasp_quat, back


def _action(env, state, hand_pos, hand_quat, goal_pos, goal_quat, finger_goal, gain):
    cfg = env.cfg
    dt = cfg.env.control_dt
    pose = pose_action(
        hand_pos,
        hand_quat,
        goal_pos,
        goal_quat,
        cfg.reward.v_hand_linear * dt,
        cfg.reward.v_hand_angular * dt,
        gain,
    )
    a_f = jnp.clip(gain * (finger_goal - state.info["finger_target"]) / (cfg.reward.v_finger * dt), -1.0, 1.0)
    return jnp.concatenate([pose, a_f], axis=-1)


def grasp_approach_action(env, state, gain: float = 0.5):
    """The reference controller: approach each env's explicit target grasp (:func:`approach_goal`),
    and close the fingers to the target joints there. It uses the instance's explicit grasp in
    either representation: the constraint target (index tip + hand orientation) is that grasp's.

    ``env`` is a :class:`fcg.env.env.Env`, ``state`` its batched state; returns ``[num_envs, 11]``.
    """
    hand_pos, hand_quat, grasps, grasp_pos, grasp_quat, back = _hand_and_grasp(env, state)
    goal, at_grasp = approach_goal(
        hand_pos, hand_quat, grasp_pos, grasp_quat, env.cfg.reward.threshold_rotation, back
    )
    start_fingers = env.start_fingers[state.info["instance_id"]]  # the open (or pre-shaped) hand
    finger_goal = jnp.where(at_grasp[:, None], grasps[:, 7:12], start_fingers)
    return _action(env, state, hand_pos, hand_quat, goal, grasp_quat, finger_goal, gain)


def grasp_lift_action(env, state, gain: float = 0.5):
    """The reference controller with lifting (constraint stages that require it): approach as
    :func:`grasp_approach_action`; at the grasp, bring the fingers to the grasp's joints, then
    close every flexion joint to its limit (the opposition keeps the grasp's value, as in the
    eval's close test); once closed, raise the hand while keeping the grasp's orientation.
    Stateless: the phase is read from the finger targets and the hand-to-grasp distance. Once the
    fingers have left the open position the hand stays engaged while within ``HOLD_RADIUS`` of the
    grasp (contact pushes it a few mm); further off, it opens and approaches again.
    Returns ``[num_envs, 11]``.
    """
    hand_pos, hand_quat, grasps, grasp_pos, grasp_quat, back = _hand_and_grasp(env, state)
    goal, at_grasp = approach_goal(
        hand_pos, hand_quat, grasp_pos, grasp_quat, env.cfg.reward.threshold_rotation, back
    )
    fingers = state.info["finger_target"]
    lo, hi = (jnp.asarray(env.hand_ctrl_range[:, k]) for k in (0, 1))
    start = env.start_fingers[state.info["instance_id"]]  # the open (or pre-shaped) hand
    mask = jnp.asarray(CLOSING_FINGERS)
    flexing = jnp.where(mask, fingers > start + 0.05 * (hi - lo), False).any(axis=-1)
    near = jnp.linalg.norm(hand_pos - grasp_pos, axis=-1) < HOLD_RADIUS
    engaged = at_grasp | (near & flexing)
    shaped = jnp.all(jnp.where(mask, fingers >= grasps[:, 7:12] - 1e-3, True), axis=-1)
    closed = jnp.all(jnp.where(mask, fingers >= hi - 0.02 * (hi - lo), True), axis=-1)
    lifting = engaged & closed
    up = jnp.array([0.0, 0.0, LIFT_STEP])
    goal = jnp.where(lifting[:, None], hand_pos + up, jnp.where(engaged[:, None], grasp_pos, goal))
    closing = jnp.where(mask, hi, grasps[:, 7:12])
    finger_goal = jnp.where(engaged[:, None], jnp.where(shaped[:, None], closing, grasps[:, 7:12]), start)
    return _action(env, state, hand_pos, hand_quat, goal, grasp_quat, finger_goal, gain)
