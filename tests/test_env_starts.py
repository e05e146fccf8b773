"""The scene's arm chain (one source for the env, the host IK and the dataset checks) and the
closed-form UR5e IK the env uses when the scene's arm is the UR5e."""

import mujoco
import numpy as np
import pytest

from fcg.config import load_config
from fcg.env import starts
from fcg.env.starts import arm_chain, is_ur5e_arm
from fcg.errors import FcgError
from fcg.robot import kinematics
from fcg.robot.model import NEUTRAL_ARM_Q
from fcg.robot.scene import build_scene
from fcg.utils.quat import quat_mul


@pytest.fixture(scope="module")
def scene():
    cfg = load_config("smoke").robot
    hulls = np.random.default_rng(0).normal(size=(4, 16, 3)) * 0.03
    return build_scene(hulls, cfg).compile(), cfg


def test_arm_chain_of_the_robot_scene(scene):
    m, _ = scene
    chain = arm_chain(m)
    assert len(chain.arm_qpos) == 6 and len(chain.hand_act) == 5 and len(chain.tip_sites) == 5
    assert set(chain.arm_act) | set(chain.hand_act) == set(range(m.nu))
    np.testing.assert_array_equal(chain.open_fingers, m.actuator_ctrlrange[chain.hand_act, 0])
    np.testing.assert_array_equal(m.jnt_qposadr[m.actuator_trnid[chain.arm_act, 0]], chain.arm_qpos)


def test_arm_chain_names_what_a_scene_lacks():
    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint/><geom size='.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(FcgError, match="no site named 'hand'"):
        arm_chain(m)


def test_closed_form_is_recognised_and_a_wrong_base_is_not(scene):
    m, cfg = scene
    chain = arm_chain(m)
    assert is_ur5e_arm(m, chain, cfg.base_pos)
    assert not is_ur5e_arm(m, chain, np.asarray(cfg.base_pos) + [0.0, 0.0, 0.01])


def test_closed_form_ik_step_equals_mujocos_jacobian_step(scene):
    """One damped least-squares step from the closed form and from MuJoCo's site Jacobian agree
    (the env's two IK paths are the same method)."""
    m, cfg = scene
    chain = arm_chain(m)
    d = mujoco.MjData(m)
    q0 = np.asarray(NEUTRAL_ARM_Q) + 0.1
    d.qpos[chain.arm_qpos] = q0
    mujoco.mj_forward(m, d)
    pos, rot = d.site_xpos[chain.hand_site].copy(), d.site_xmat[chain.hand_site].reshape(3, 3)
    target_pos = pos + [0.01, -0.005, 0.008]
    angle = 0.02
    turn = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    target_rot = turn @ rot
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, chain.hand_site)
    jac = np.vstack([jacp[:, chain.arm_dof], jacr[:, chain.arm_dof]])
    err = np.concatenate([target_pos - pos, [0.0, 0.0, angle]])
    damping = cfg.ik_damping
    expected = q0 + jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(6), err)
    got = kinematics.solve_ik(q0, target_pos, target_rot, 1, damping, np.asarray(cfg.base_pos))
    np.testing.assert_allclose(np.asarray(got), expected, atol=2e-5)


def _nominal(m, cfg, hand_quat_in_object):
    """The nominal start of one box-like object whose target hand sits 0.1 m above its origin
    with the given orientation (object frame)."""
    verts = np.array([[x, y, z] for x in (-0.03, 0.03) for y in (-0.03, 0.03) for z in (0.0, 0.15)])
    target = (np.array([0.0, 0.0, 0.1]), np.asarray(hand_quat_in_object, float))
    return starts.nominal_starts(m, arm_chain(m), NEUTRAL_ARM_Q, np.asarray(cfg.base_pos), cfg.table_height,
                                 0.002, [verts], [target], 0.05)  # fmt: skip


def _neutral_hand_quat(m):
    d = mujoco.MjData(m)
    d.qpos[arm_chain(m).arm_qpos] = NEUTRAL_ARM_Q
    mujoco.mj_kinematics(m, d)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, d.site_xmat[arm_chain(m).hand_site])
    return quat


def _solved(start, neutral_det):
    return (start.residual_pos[0] < starts.IK_TOL_POS and start.residual_rot[0] < starts.IK_TOL_ROT
            and start.manipulability[0] >= starts.MANIPULABILITY_FRACTION * neutral_det)  # fmt: skip


def test_nominal_start_keeps_the_radial_yaw_where_the_arm_is_well_conditioned(scene):
    """The neutral hand's own orientation (fingers along the radial direction): yaw offset 0."""
    m, cfg = scene
    start = _nominal(m, cfg, _neutral_hand_quat(m))
    assert start.yaw_offset[0] == 0.0
    assert _solved(start, starts.manipulability(m, arm_chain(m), NEUTRAL_ARM_Q))


def test_nominal_start_turns_the_object_out_of_the_wrist_singularity(scene, monkeypatch):
    """Fingers across the radial direction (a side grasp of a pistol grip): at the radial yaw the
    flange axis is parallel to the UR5e's shoulder and elbow axes, |det J| ~ 0 (r_MP ~ -1 every
    step); the start turns the object (and the hand with it) until the arm keeps half the
    neutral arm's |det J|."""
    m, cfg = scene
    chain = arm_chain(m)
    quarter = np.array([np.cos(np.pi / 4), 0.0, 0.0, -np.sin(np.pi / 4)])  # -90 deg about z
    across = quat_mul(quarter, _neutral_hand_quat(m))  # wrist 2 (q5) near pi at the radial yaw
    neutral = starts.manipulability(m, chain, NEUTRAL_ARM_Q)
    start = _nominal(m, cfg, across)
    assert start.yaw_offset[0] != 0.0 and _solved(start, neutral)
    np.testing.assert_allclose(
        starts.manipulability(m, chain, start.arm_q[0]), start.manipulability[0], rtol=1e-3
    )
    monkeypatch.setattr(starts, "YAW_OFFSETS", np.zeros(1))  # what the radial yaw alone gives
    radial = _nominal(m, cfg, across)
    assert radial.manipulability[0] < 0.2 * neutral
