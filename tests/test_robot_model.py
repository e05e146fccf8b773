"""The MjSpec robot and scene: structure, sites vs the hand's numpy kinematics, couplings under load,
arm tracking at 30 Hz, collision filtering, MJX."""

import itertools
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from fcg.config import RobotConfig
from fcg.robot import hand
from fcg.robot import model as M
from fcg.robot import scene as S


@pytest.fixture(scope="module")
def robot():
    model = M.robot_spec(RobotConfig()).compile()
    return model, mujoco.MjData(model)


def random_hulls(k: int, v: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(k, v, 3)) * 0.03 + rng.normal(size=(k, 1, 3)) * 0.03


def test_structure(robot):
    model, _ = robot
    assert [model.joint(i).name for i in range(model.njnt)] == list(M.ARM_JOINTS + hand.JOINT_NAMES)
    assert [model.actuator(i).name for i in range(model.nu)] == list(M.ARM_JOINTS + hand.ACTUATED)
    assert model.neq == 6
    for name in ("hand", "flange", *M.POINT_SITES):
        assert model.site(name).id >= 0
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert model.opt.timestep == pytest.approx(1 / 120)
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    np.testing.assert_allclose(model.jnt_range[:6], M.ARM_RANGE)  # radians, not degrees


def test_sites_equal_numpy_hand_kinematics(robot):
    model, data = robot
    rng = np.random.default_rng(0)
    lo, hi = hand.ACTUATED_RANGE.T
    ids = M.site_ids(model)
    hand_id = model.site("hand").id
    for _ in range(10):
        q5 = lo + (hi - lo) * rng.random(5)
        data.qpos[:6] = rng.uniform(-3, 3, 6)
        data.qpos[6:17] = hand.expand_joints(q5)
        mujoco.mj_kinematics(model, data)
        rot, origin = data.site_xmat[hand_id].reshape(3, 3), data.site_xpos[hand_id]
        local = (data.site_xpos[ids] - origin) @ rot
        pts = hand.finger_points(q5)
        np.testing.assert_allclose(local[:5], pts["tip"], atol=1e-9)
        np.testing.assert_allclose(local[5:], pts["mid"], atol=1e-9)


def test_hold_points_jax_equals_numpy():
    rng = np.random.default_rng(1)
    tips, mids = rng.normal(size=(4, 5, 3)), rng.normal(size=(4, 5, 3))
    got = jax.jit(M.hold_points)(jnp.asarray(tips), jnp.asarray(mids))
    np.testing.assert_allclose(np.asarray(got), hand.hold_points(tips, mids), atol=1e-6)


LOAD_STEPS = 240  # 2 s at dt 1/120


def _load(step):
    """0.2 N m on every follower joint, alternating sign every 30 steps (opposing, then helping
    flexion)."""
    return -0.2 if step % 60 < 30 else 0.2


def _loaded_hand_start(model, data) -> list[int]:
    """Neutral arm, actuators holding mid-range targets; the follower joints' dof addresses."""
    mujoco.mj_resetData(model, data)
    data.qpos[:6] = M.NEUTRAL_ARM_Q
    data.ctrl[:6] = M.NEUTRAL_ARM_Q
    data.ctrl[6:] = hand.ACTUATED_RANGE.mean(axis=1)
    return [int(model.joint(f).dofadr[0]) for f, _, _ in hand.COUPLINGS]


def _coupling_errors(model, qpos) -> dict[str, float]:
    """|q_follower - ratio * q_leader| of every coupling."""
    qpos = np.asarray(qpos)
    at = lambda name: qpos[model.joint(name).qposadr[0]]  # noqa: E731
    return {f: abs(at(f) - ratio * at(leader)) for f, leader, ratio in hand.COUPLINGS}


def test_couplings_keep_their_ratios_under_load(robot):
    """External torques on the follower joints while the actuators hold mid-range targets (CPU
    MuJoCo): every follower stays within 0.02 rad of ratio * leader."""
    model, data = robot
    followers = _loaded_hand_start(model, data)
    for step in range(LOAD_STEPS):
        data.qfrc_applied[:] = 0
        data.qfrc_applied[followers] = _load(step)
        mujoco.mj_step(model, data)
    errors = _coupling_errors(model, data.qpos)
    print(f"coupling errors under load, CPU MuJoCo: max {max(errors.values()):.4f} rad")
    assert max(errors.values()) < 0.02, errors


@pytest.mark.slow
def test_couplings_keep_their_ratios_under_load_in_mjx(robot):
    """The same load in MJX (what the env steps): the equality constraints hold there too, and the
    hand ends where CPU MuJoCo puts it."""
    from mujoco import mjx

    model, data = robot
    followers = jnp.asarray(_loaded_hand_start(model, data))
    mjx_model = mjx.put_model(model)

    def loaded_step(step, d):
        torque = jnp.where(step % 60 < 30, _load(0), _load(30))
        return mjx.step(mjx_model, d.replace(qfrc_applied=jnp.zeros(model.nv).at[followers].set(torque)))

    run = jax.jit(lambda d: jax.lax.fori_loop(0, LOAD_STEPS, loaded_step, d))
    start = time.perf_counter()
    qpos = np.asarray(run(mjx.put_data(model, data)).qpos)
    errors = _coupling_errors(model, qpos)
    print(f"coupling errors under load, MJX: max {max(errors.values()):.4f} rad "
          f"({time.perf_counter() - start:.0f} s incl. compile)")  # fmt: skip
    assert np.all(np.isfinite(qpos)) and max(errors.values()) < 0.02, errors
    for step in range(LOAD_STEPS):  # CPU reference from the same start
        data.qfrc_applied[:] = 0
        data.qfrc_applied[np.asarray(followers)] = _load(step)
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(qpos[6:], data.qpos[6:], atol=0.01)


def test_arm_tracks_30hz_targets_without_oscillation(robot):
    """A 30 Hz stream of joint targets moving 0.5 rad/s, then held: the lag stays small and the
    arm settles without overshooting the final target by more than 5 mrad."""
    model, data = robot
    mujoco.mj_resetData(model, data)
    data.qpos[:6] = M.NEUTRAL_ARM_Q
    substeps = round((1 / 30) / model.opt.timestep)
    lag, overshoot = [], []
    target = M.NEUTRAL_ARM_Q.copy()
    for step in range(60):
        if step < 30:
            target = target + 0.5 / 30
        data.ctrl[:6] = target
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        err = target - data.qpos[:6]
        (lag if step < 30 else overshoot).append(err)
    lag, overshoot = np.abs(np.array(lag)), -np.array(overshoot)  # overshoot > 0: past the target
    print(f"arm tracking at 30 Hz: lag while moving {lag[5:].max():.4f} rad, overshoot {overshoot.max():.4f} rad, "
          f"final error {np.abs(overshoot[-1]).max():.5f} rad")  # fmt: skip
    assert lag[5:].max() < 0.015
    assert overshoot.max() < 0.005
    assert np.abs(overshoot[-1]).max() < 0.002


def _group(model, geom_id):
    return {M.TABLE_BIT: "table", M.OBJECT_BIT: "object", M.HAND_BIT: "hand", M.ARM_BIT: "arm", 0: "visual"}[
        int(model.geom_contype[geom_id])
    ]


@pytest.mark.parametrize("arm_collides", [False, True])
def test_collision_filter_allows_only_the_intended_pairs(arm_collides):
    model = S.build_scene(random_hulls(2, 12), RobotConfig(), arm_collides_with_object=arm_collides).compile()
    pairs = set()
    for g1, g2 in itertools.combinations(range(model.ngeom), 2):
        if model.geom_bodyid[g1] == model.geom_bodyid[g2]:
            continue
        if (model.geom_contype[g1] & model.geom_conaffinity[g2]) or (
            model.geom_contype[g2] & model.geom_conaffinity[g1]
        ):
            pairs.add(frozenset((_group(model, g1), _group(model, g2))))
    expected = {frozenset(p) for p in (("hand", "object"), ("object", "table"), ("hand", "table"))}
    if arm_collides:
        expected.add(frozenset(("arm", "object")))
    assert pairs == expected
    assert [model.geom(f"object_hull_{k}").type for k in range(2)] == [mujoco.mjtGeom.mjGEOM_MESH] * 2


def _world_vertices(model, data, geom_name):
    g = model.geom(geom_name).id
    mesh = model.geom_dataid[g]
    verts = model.mesh_vert[model.mesh_vertadr[mesh] : model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
    return data.geom_xpos[g] + verts @ data.geom_xmat[g].reshape(3, 3).T


def test_object_rests_on_table_in_cpu_mujoco():
    cfg = RobotConfig()
    model = S.build_scene(random_hulls(2, 12), cfg, object_mass=0.7).compile()
    data = mujoco.MjData(model)
    assert model.body("object").mass == pytest.approx(0.7)
    data.qpos[:6] = data.ctrl[:6] = M.NEUTRAL_ARM_Q
    for _ in range(240):
        mujoco.mj_step(model, data)
    adr = model.joint("object_free").qposadr[0]
    lowest = min(_world_vertices(model, data, f"object_hull_{k}")[:, 2].min() for k in range(2))
    assert abs(lowest - cfg.table_height) < 0.005
    assert np.abs(data.qvel[adr : adr + 6]).max() < 0.05


def test_bad_hulls_name_the_problem():
    with pytest.raises(S.SceneError, match="hulls"):
        S.build_scene(np.zeros((2, 3)), RobotConfig())
    with pytest.raises(S.SceneError, match=r"hulls\[0\]: degenerate"):
        S.build_scene(np.zeros((1, 8, 3)), RobotConfig())


@pytest.mark.slow
def test_mjx_step_runs_and_matches_cpu():
    """The scene goes through mjx.put_model and mjx.step (JAX backend): an object dropped from
    2 cm comes to rest where CPU MuJoCo puts it (height within 1 mm after 0.5 s), and the arm holds
    the same pose.

    Not compared: the impact. For this sharp 8-vertex hull MJX kept one penetrating object-table
    contact where CPU MuJoCo kept two or three, and the object sank up to 2.6 cm into the table for
    about 0.2 s (CPU: at most 4.4 mm) before settling at the same pose (docs/robot.md)."""
    from mujoco import mjx

    model = S.build_scene(random_hulls(1, 8), RobotConfig()).compile()
    data = mujoco.MjData(model)
    data.qpos[:6] = data.ctrl[:6] = M.NEUTRAL_ARM_Q
    data.qpos[model.joint("object_free").qposadr[0] + 2] += 0.02  # dropped from 2 cm
    mjx_model = mjx.put_model(model)
    steps = 60
    run = jax.jit(lambda d: jax.lax.fori_loop(0, steps, lambda _, x: mjx.step(mjx_model, x), d))
    start = time.perf_counter()
    qpos = np.asarray(run(mjx.put_data(model, data)).qpos)
    print(f"mjx: {steps} steps incl. compile {time.perf_counter() - start:.0f} s")
    for _ in range(steps):
        mujoco.mj_step(model, data)
    adr = model.joint("object_free").qposadr[0]
    assert np.all(np.isfinite(qpos))
    assert qpos[adr + 2] == pytest.approx(data.qpos[adr + 2], abs=1e-3)
    np.testing.assert_allclose(qpos[:6], data.qpos[:6], atol=1e-3)


def test_palm_slab_collides_instead_of_the_box_with_the_same_body():
    """robot.palm_collision=capsules: the box keeps mass and inertia (so the dynamics of a free
    hand are unchanged) and stops colliding; 5 capsules collide with the object and the table."""
    models = {
        palm: S.build_scene(random_hulls(2, 12), RobotConfig(palm_collision=palm)).compile()
        for palm in ("box", "capsules")
    }
    box, slab = models["box"], models["capsules"]
    body = mujoco.mj_name2id(box, mujoco.mjtObj.mjOBJ_BODY, "palm")
    np.testing.assert_allclose(slab.body_mass[body], box.body_mass[body])
    np.testing.assert_allclose(slab.body_inertia[body], box.body_inertia[body])
    palm_box = mujoco.mj_name2id(slab, mujoco.mjtObj.mjOBJ_GEOM, "palm")
    assert slab.geom_contype[palm_box] == 0 and slab.geom_conaffinity[palm_box] == 0
    colliding = [g for g in range(slab.ngeom) if slab.geom_bodyid[g] == body and slab.geom_contype[g]]
    assert len(colliding) == hand.PALM_SLAB_CAPSULES
    assert all(slab.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE for g in colliding)
    box_palm = mujoco.mj_name2id(box, mujoco.mjtObj.mjOBJ_GEOM, "palm")
    assert slab.geom_contype[colliding[0]] == box.geom_contype[box_palm]
    assert slab.geom_conaffinity[colliding[0]] == box.geom_conaffinity[box_palm]
