"""The scripted motions' pure pieces (fcg.env.scripted) against hand-computed values."""

import math

import jax.numpy as jnp
import numpy as np

from fcg.env.math import axis_angle_to_quat
from fcg.env.scripted import approach_goal, closing_fingers, grasp_held, lift_goal, pose_action

ID = jnp.array([1.0, 0.0, 0.0, 0.0])


def test_pose_action_scales_by_the_step_and_clips():
    a = pose_action(jnp.zeros(3), ID, jnp.array([0.01, -0.5, 0.0]), ID, 0.02, 0.1)
    np.testing.assert_allclose(a, [0.5, -1.0, 0.0, 0, 0, 0], atol=1e-6)
    turned = axis_angle_to_quat(jnp.array([0.0, 0.0, 0.05]))  # 0.05 rad about z
    a = pose_action(jnp.zeros(3), ID, jnp.zeros(3), turned, 0.02, 0.1, gain=0.5)
    np.testing.assert_allclose(a, [0, 0, 0, 0, 0, 0.25], atol=1e-6)


def test_closing_fingers_ramp_to_the_limit_and_keep_the_opposition():
    start = jnp.array([0.5, 0.2, 1.0, 1.0, 1.0])
    closed = jnp.array([1.57, 1.1, 1.5, 1.5, 1.5])
    np.testing.assert_allclose(
        closing_fingers(start, closed, 0, 4), [0.5, 0.425, 1.125, 1.125, 1.125], atol=1e-6
    )
    np.testing.assert_allclose(closing_fingers(start, closed, 3, 4), [0.5, 1.1, 1.5, 1.5, 1.5], atol=1e-6)
    np.testing.assert_allclose(closing_fingers(start, closed, 10, 4), [0.5, 1.1, 1.5, 1.5, 1.5], atol=1e-6)


def test_lift_goal_rises_linearly_then_holds():
    hold = jnp.array([0.4, 0.1, 0.2])
    np.testing.assert_allclose(lift_goal(hold, 0, 3, 0.15), [0.4, 0.1, 0.25], atol=1e-6)
    np.testing.assert_allclose(lift_goal(hold, 2, 3, 0.15), [0.4, 0.1, 0.35], atol=1e-6)
    np.testing.assert_allclose(lift_goal(hold, 7, 3, 0.15), [0.4, 0.1, 0.35], atol=1e-6)


def test_grasp_held_needs_lift_and_the_index_kept():
    args = (0.15, 0.5, 0.02)  # lift height, lift fraction, index tolerance
    assert bool(grasp_held(0.01, 0.08, *args))
    assert bool(grasp_held(0.019, 0.14, *args))
    assert not bool(grasp_held(0.01, 0.07, *args))  # left behind: below half the lift
    assert not bool(grasp_held(0.021, 0.14, *args))  # the index slid off the trigger


def test_approach_lines_up_behind_the_palm_then_moves_in():
    # grasp at the origin, palm normal (hand +z) along world +x: the line-up point is 8 cm at -x
    down_x = axis_angle_to_quat(jnp.array([0.0, math.pi / 2, 0.0]))  # hand z -> world +x
    goal, at = approach_goal(jnp.array([0.0, 0.2, 0.0]), down_x, jnp.zeros(3), down_x, 0.15)
    np.testing.assert_allclose(goal, [-0.08, 0.0, 0.0], atol=1e-6)
    assert not bool(at)
    goal, at = approach_goal(jnp.array([-0.05, 0.003, 0.0]), down_x, jnp.zeros(3), down_x, 0.15)
    np.testing.assert_allclose(goal, [0.0, 0.0, 0.0], atol=1e-6)  # on the line: move in
    assert not bool(at)
    _, at = approach_goal(jnp.array([-0.004, 0.0, 0.0]), down_x, jnp.zeros(3), down_x, 0.15)
    assert bool(at)
    goal, _ = approach_goal(jnp.array([-0.05, 0.0, 0.0]), ID, jnp.zeros(3), down_x, 0.15)
    np.testing.assert_allclose(goal, [-0.08, 0.0, 0.0], atol=1e-6)  # not turned yet: line up first
