"""UR5e kinematics (JAX) against a float64 numpy DH chain and MuJoCo; Jacobian, manipulability, IK."""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fcg.config import RobotConfig
from fcg.robot import kinematics as K
from fcg.robot import model as M

BASE = np.array(RobotConfig().base_pos)


def numpy_dh_hand(q: np.ndarray, base_pos=BASE) -> tuple[np.ndarray, np.ndarray]:
    """Independent float64 reference: base yaw, the six DH transforms, flange -> hand."""
    c, s = math.cos(M.BASE_YAW), math.sin(M.BASE_YAW)
    t = np.eye(4)
    t[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    t[:3, 3] = base_pos
    for qi, d, a, alpha in zip(q, M.DH_D, M.DH_A, M.DH_ALPHA, strict=True):
        rz = np.eye(4)
        rz[:2, :2] = [[math.cos(qi), -math.sin(qi)], [math.sin(qi), math.cos(qi)]]
        tz = np.eye(4)
        tz[2, 3] = d
        tx = np.eye(4)
        tx[0, 3] = a
        rx = np.eye(4)
        rx[1:3, 1:3] = [[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]]
        t = t @ rz @ tz @ tx @ rx
    rot = t[:3, :3] @ M.FLANGE_TO_HAND_ROT
    return t[:3, 3] + t[:3, :3] @ M.FLANGE_TO_HAND_POS, rot


def random_q(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-math.pi, math.pi, (n, 6))


def test_fk_equals_float64_dh_chain():
    qs = random_q(200, 0)
    with jax.enable_x64(True):
        pos, rot = jax.vmap(lambda q: K.hand_pose(q, BASE))(jnp.asarray(qs, dtype=jnp.float64))
        pos, rot = np.asarray(pos), np.asarray(rot)
    for i, q in enumerate(qs):
        ref_pos, ref_rot = numpy_dh_hand(q)
        assert np.abs(pos[i] - ref_pos).max() < 1e-6
        assert np.abs(rot[i] - ref_rot).max() < 1e-6
    # float32 (the env's precision) stays within 2 micrometres
    pos32, _ = jax.vmap(lambda q: K.hand_pose(q, BASE))(jnp.asarray(qs, dtype=jnp.float32))
    assert np.abs(np.asarray(pos32) - pos).max() < 2e-6


def test_fk_equals_mujoco_sites():
    model = M.robot_spec(RobotConfig()).compile()
    data = mujoco.MjData(model)
    hand_id = model.site("hand").id
    flange_id = model.site("flange").id
    for q in random_q(50, 1):
        data.qpos[:6] = q
        mujoco.mj_kinematics(model, data)
        ref_pos, ref_rot = numpy_dh_hand(q)
        np.testing.assert_allclose(data.site_xpos[hand_id], ref_pos, atol=1e-9)
        np.testing.assert_allclose(data.site_xmat[hand_id].reshape(3, 3), ref_rot, atol=1e-9)
        frames = np.asarray(K.joint_frames(jnp.asarray(q), BASE))
        np.testing.assert_allclose(data.site_xpos[flange_id], frames[-1][:3, 3], atol=2e-6)


def test_jacobian_matches_mujoco():
    model = M.robot_spec(RobotConfig()).compile()
    data = mujoco.MjData(model)
    hand_id = model.site("hand").id
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for q in random_q(20, 2):
        data.qpos[:6] = q
        mujoco.mj_forward(model, data)
        mujoco.mj_jacSite(model, data, jacp, jacr, hand_id)
        jac = np.asarray(K.jacobian(jnp.asarray(q), BASE))
        np.testing.assert_allclose(jac[:3], jacp[:, :6], atol=2e-6)
        np.testing.assert_allclose(jac[3:], jacr[:, :6], atol=2e-6)


def test_manipulability_vanishes_at_singularities():
    q = np.array([0.3, -1.2, 1.4, -0.8, 1.1, 0.2])
    assert float(K.manipulability(jnp.asarray(q))) > 0.01
    for joint, value in ((4, 0.0), (2, 0.0)):  # wrist singularity q5 = 0, elbow straight q3 = 0
        qs = q.copy()
        qs[joint] = value
        assert float(K.manipulability(jnp.asarray(qs))) < 1e-6
    near = q.copy()
    near[4] = 0.01
    assert float(K.manipulability(jnp.asarray(near))) < float(K.manipulability(jnp.asarray(q)))


def test_jmax_constant_matches_calibration():
    assert K.calibrate_jmax(samples=20_000, seed=1) == pytest.approx(K.J_MAX, rel=0.05)


def test_neutral_pose_is_as_documented():
    pos, rot = K.hand_pose(jnp.asarray(M.NEUTRAL_ARM_Q), BASE)
    np.testing.assert_allclose(np.asarray(pos), BASE + M.NEUTRAL_HAND_OFFSET, atol=1e-3)
    np.testing.assert_allclose(np.asarray(rot), np.diag([1.0, -1.0, -1.0]), atol=1e-3)  # palm down
    assert float(K.manipulability(jnp.asarray(M.NEUTRAL_ARM_Q))) > K.J_MAX


def test_rotation_log_inverts_axis_angle():
    rng = np.random.default_rng(3)
    for angle in (0.0, 1e-4, 0.5, 2.0, math.pi - 1e-3):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        rot = Rotation.from_rotvec(axis * angle).as_matrix()
        np.testing.assert_allclose(np.asarray(K.rotation_log(jnp.asarray(rot))), axis * angle, atol=2e-3)


def _ik_errors(q_start, q_target, iterations):
    targets = jax.vmap(lambda q: K.hand_pose(q, BASE))(jnp.asarray(q_target))
    solve = jax.jit(jax.vmap(lambda q0, p, r: K.solve_ik(q0, p, r, iterations, 0.02, BASE)))
    q = solve(jnp.asarray(q_start), *targets)
    pos, rot = jax.vmap(lambda q: K.hand_pose(q, BASE))(q)
    pos_err = np.linalg.norm(np.asarray(pos - targets[0]), axis=-1)
    rot_err = np.asarray(jax.vmap(K.rotation_angle)(rot, targets[1]))
    return pos_err, rot_err, np.asarray(q)


def test_ik_converges_on_1000_reachable_targets():
    """Targets = FK of random joints (away from singularities); start 0.3 rad away per joint.

    20 iterations miss a few targets: each miss lies near a singularity (|det J| < J_MAX, where
    r_MP steers the policy away) and only needs more iterations (all converge in 40)."""
    rng = np.random.default_rng(4)
    q_target = rng.uniform(-math.pi, math.pi, (1000, 6))
    q_target[:, 2] = rng.uniform(0.3, 2.8, 1000) * rng.choice([-1, 1], 1000)  # elbow bent
    q_target[:, 4] = rng.uniform(0.3, 2.8, 1000) * rng.choice([-1, 1], 1000)  # wrist not singular
    q_start = q_target + rng.uniform(-0.3, 0.3, q_target.shape)
    manipulability = np.asarray(jax.vmap(K.manipulability)(jnp.asarray(q_target)))
    q = q_start
    for iterations in (20, 40):  # the second pass continues the first for 20 more iterations
        pos_err, rot_err, q = _ik_errors(q, q_target, iterations=20)
        ok = (pos_err < 1e-3) & (rot_err < 0.01)
        print(f"IK {iterations} iterations from 0.3 rad away: success {ok.mean():.1%}, worst position error "
              f"{pos_err.max() * 1000:.3f} mm, worst rotation error {rot_err.max():.4f} rad; misses at "
              f"|det J| {[round(float(m), 4) for m in manipulability[~ok]]} (J_MAX {K.J_MAX})")  # fmt: skip
        assert (q >= M.ARM_RANGE[:, 0] - 1e-6).all() and (q <= M.ARM_RANGE[:, 1] + 1e-6).all()
        if iterations == 20:
            assert ok.mean() >= 0.99 and np.all(manipulability[~ok] < K.J_MAX)
    assert ok.all()


def test_ik_tracks_small_control_step_displacements():
    """The env's case: one control step from the current joints to a reachable nearby pose
    (FK of joints moved up to 0.04 rad each: up to a few cm and 0.1 rad), in configurations with
    |det J| >= J_MAX (where r_MP keeps the policy). Accuracy after 1, 2, 3 iterations."""
    rng = np.random.default_rng(5)
    q_now = rng.uniform(-math.pi, math.pi, (3000, 6))
    q_now[:, 2] = rng.uniform(0.3, 2.8, 3000)
    q_now[:, 4] = rng.uniform(0.3, 2.8, 3000)
    q_now = q_now[np.asarray(jax.vmap(K.manipulability)(jnp.asarray(q_now))) >= K.J_MAX][:1000]
    q_target = q_now + rng.uniform(-0.04, 0.04, q_now.shape)
    pos_now, _ = jax.vmap(lambda q: K.hand_pose(q, BASE))(jnp.asarray(q_now))
    tgt_pos, tgt_rot = jax.vmap(lambda q: K.hand_pose(q, BASE))(jnp.asarray(q_target))
    step = np.linalg.norm(np.asarray(tgt_pos - pos_now), axis=-1)
    worst = {}
    for iterations in (1, 2, 3):
        solve = jax.jit(jax.vmap(lambda q0, p, r, n=iterations: K.solve_ik(q0, p, r, n, 0.02, BASE)))
        q = solve(jnp.asarray(q_now), tgt_pos, tgt_rot)
        p, r = jax.vmap(lambda q: K.hand_pose(q, BASE))(q)
        pe = np.linalg.norm(np.asarray(p - tgt_pos), axis=-1)
        re = np.asarray(jax.vmap(K.rotation_angle)(r, tgt_rot))
        worst[iterations] = (pe.max(), re.max())
        print(f"IK {iterations} it, {len(q_now)} control steps (median {np.median(step) * 100:.1f} cm, max "
              f"{step.max() * 100:.1f} cm): median {np.median(pe) * 1000:.3f} mm, worst {pe.max() * 1000:.3f} mm, "
              f"worst {re.max():.5f} rad")  # fmt: skip
    assert worst[3][0] < 1e-3 and worst[3][1] < 0.01
    assert worst[1][0] > worst[3][0]
