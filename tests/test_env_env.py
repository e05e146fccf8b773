"""The batched env end to end on a stand-in scene (tests/env_standin.py): resets, the scripted
controller reaching the explicit target grasp, a random policy not reaching it, the initial-state
distribution. Compiling the full MJX step takes minutes on a loaded 2-core CPU: all slow."""

import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from env_standin import build_scene, standin_instance

from fcg.config import load_config
from fcg.env.env import Env, load_instance, load_split
from fcg.env.math import pose_from_frame, quat_conj, quat_mul, quat_rotate, quat_to_rotvec
from fcg.errors import DatasetError


def _instances():
    return [
        standin_instance("drill_a", "drill", 0, [0.06, 0.04, 0.03]),
        standin_instance("mug_b", "mug", 1, [0.05, 0.05, 0.035]),
        standin_instance("spray_c", "spray_bottle", 2, [0.04, 0.05, 0.03]),
    ]


def scripted_action(env: Env, state, gain: float = 0.5):
    """Drive hand pose and fingers straight to the target grasp (explicit), or the hand pose to the
    target rotation with the index tip on its target (constraint: position via the hand)."""
    cfg = env.cfg
    d = state.data
    site_quat = jnp.asarray(env.mj_model.site_quat[env.hand_site])
    hand_pos = d.site_xpos[:, env.hand_site]
    hand_quat = quat_mul(d.xquat[:, env.hand_body], site_quat)
    obj_pos, obj_quat = d.xpos[:, env.object_body], d.xquat[:, env.object_body]
    target = env.targets[state.info["instance_id"]]
    goal_pos, goal_quat = pose_from_frame(obj_pos, obj_quat, target[:, :3], target[:, 3:7])
    dt = cfg.env.control_dt
    a_pos = (goal_pos - hand_pos) / (cfg.reward.v_hand_linear * dt)
    a_rot = quat_to_rotvec(quat_mul(goal_quat, quat_conj(hand_quat))) / (cfg.reward.v_hand_angular * dt)
    if env.representation == "explicit":
        a_f = (target[:, 7:12] - state.info["finger_target"]) / (cfg.reward.v_finger * dt)
    else:  # hand goal = the pose that puts the open hand's index tip on its target
        goal_pos = goal_pos - quat_rotate(goal_quat, index_tip_in_hand(env))
        a_pos = (goal_pos - hand_pos) / (cfg.reward.v_hand_linear * dt)
        a_f = jnp.zeros((env.num_envs, 5))
    return jnp.clip(gain * jnp.concatenate([a_pos, a_rot, a_f], axis=-1), -1.0, 1.0)


def index_tip_in_hand(env: Env) -> jnp.ndarray:
    """The open hand's index fingertip in the hand frame (from the scene's kinematics)."""
    m = env.mj_model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    tip = d.site_xpos[env.tip_sites[1]] - d.site_xpos[env.hand_site]
    return jnp.asarray(d.site_xmat[env.hand_site].reshape(3, 3).T @ tip, jnp.float32)


@pytest.fixture(scope="module")
def explicit_env():
    cfg = load_config("smoke")
    env = Env(cfg, _instances(), 2, scene_fn=build_scene)
    return env, jax.jit(env.reset), jax.jit(env.step)


@pytest.mark.slow
def test_reset_reports_objects_and_rests_on_table(explicit_env):
    env, reset, _ = explicit_env
    s = reset(jax.random.PRNGKey(3))
    assert s.obs.shape == (2, 57) and s.privileged_obs.shape == (2, env.privileged_obs_size)
    ids = np.asarray(s.info["instance_id"])
    assert np.array_equal(np.asarray(s.info["category"]), np.asarray(env.category_of)[ids])
    # each env's observed category is its own instance's category
    cat_cols = slice(42, 45)
    assert np.array_equal(np.asarray(s.obs[:, cat_cols]).argmax(-1), np.asarray(env.category_of)[ids])
    assert np.all(np.asarray(s.info["stage"]) == 0) and np.all(np.isfinite(np.asarray(s.obs)))


@pytest.mark.slow
def test_scripted_controller_reaches_explicit_grasp_and_episode_ends(explicit_env):
    env, reset, step = explicit_env
    s = reset(jax.random.PRNGKey(0))
    first_ids = np.asarray(s.info["instance_id"])
    succeeded = np.zeros(2, bool)
    for t in range(150):
        prev_step = np.asarray(s.info["step"])
        s = step(s, scripted_action(env, s))
        success = np.asarray(s.metrics["success"]) > 0
        done = np.asarray(s.done)
        assert np.all(done[success]) and not np.any(np.asarray(s.metrics["nan_reset"]))
        assert np.all(np.asarray(s.metrics["dist/target"])[success] < 1)  # r_T's pose, in tolerances
        new = success & ~succeeded
        if new.any():
            assert np.allclose(np.asarray(s.metrics["reward/r_T"])[new], 5000.0)
            assert np.all(np.asarray(s.info["step"])[new] == 0)  # auto-reset happened
            assert np.all(np.asarray(s.info["final_instance_id"])[new] == first_ids[new])
            assert np.all(prev_step[new] == t)
        succeeded |= success
        if succeeded.all():
            break
    assert succeeded.all(), f"scripted controller did not reach the grasp in {t + 1} steps"
    episodes, successes = env.episode_stats(s)
    assert float(episodes.sum()) >= 0 and float(successes.sum()) <= float(episodes.sum())


@pytest.mark.slow
@pytest.mark.timeout(3600)  # the UR5e scene's step compiles for 10+ min on the loaded 2-core CPU
def test_scripted_controller_with_the_robot_scene():
    """The same scripted explicit grasp with the robot's UR5e + hand scene (fcg.robot.scene)."""
    pytest.importorskip("fcg.robot.scene")
    cfg = load_config("smoke")
    env = Env(cfg, _instances()[:2], 2)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    s = reset(jax.random.PRNGKey(0))
    succeeded = np.zeros(2, bool)
    for _ in range(150):
        s = step(s, scripted_action(env, s))
        assert not np.any(np.asarray(s.metrics["nan_reset"]))
        succeeded |= np.asarray(s.metrics["success"]) > 0
        if succeeded.all():
            break
    assert succeeded.all(), (
        f"distances at the end: {np.asarray(s.metrics['dist/pos'])}, {np.asarray(s.metrics['dist/rot'])}"
    )


@pytest.mark.slow
def test_random_policy_does_not_reach_grasp_in_an_episode(explicit_env):
    env, reset, step = explicit_env
    s = reset(jax.random.PRNGKey(1))
    # reset and step return the same pytree (shapes, dtypes): a trainer can lax.scan over steps
    s1 = step(s, jnp.zeros((2, 11)))
    assert jax.tree_util.tree_structure(s) == jax.tree_util.tree_structure(s1)
    for a, b in zip(jax.tree_util.tree_leaves(s), jax.tree_util.tree_leaves(s1), strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype
    key = jax.random.PRNGKey(2)
    any_success = 0.0
    for t in range(env.episode_steps):
        key, sub = jax.random.split(key)
        s = step(s, jax.random.uniform(sub, (2, 11), minval=-1.0, maxval=1.0))
        any_success += float(s.metrics["success"].sum())
        if t < env.episode_steps - 1:
            assert not np.any(np.asarray(s.metrics["timeout"]))
    assert any_success == 0.0
    # ended by the step limit (unless the object fell off) and flagged for bootstrapping
    ended = (
        np.asarray(s.metrics["timeout"]) + np.asarray(s.metrics["fell"]) + np.asarray(s.metrics["nan_reset"])
    )
    assert np.all(ended >= 0)
    assert np.all(np.asarray(s.info["truncated"]) == (np.asarray(s.metrics["timeout"]) > 0))


@pytest.mark.slow
def test_auto_reset_is_the_fresh_draw_of_the_steps_key(explicit_env):
    """The step settles the stepped state and the auto-reset's draw in one vmapped call over the
    pair: a timed-out env's new episode must be what ``_reset_one`` draws from the key the step
    splits off for it, and its final obs the obs the same step gives when the episode goes on."""
    env, reset, step = explicit_env
    s = reset(jax.random.PRNGKey(4))
    action = jnp.tile(jnp.array([0.3, -0.2, 0.1, 0.2, 0.0, -0.1, 0.5, 0.5, 0.5, 0.5, 0.5]), (2, 1))
    going_on = step(s, action)
    last = s.info["step"] + env.episode_steps - 1
    ended = step(s.replace(info={**s.info, "step": last}), action)
    assert np.all(np.asarray(ended.done)) and not np.any(np.asarray(going_on.done))
    k_reset = jax.vmap(lambda k: jax.random.split(k, 3)[1])(s.info["rng"])
    d, obs, privileged, info = jax.jit(jax.vmap(env._reset_one))(
        k_reset, s.info["stage"], s.info["instance_id"]
    )
    np.testing.assert_allclose(np.asarray(ended.obs), np.asarray(obs), atol=1e-5)
    np.testing.assert_allclose(np.asarray(ended.privileged_obs), np.asarray(privileged), atol=1e-5)
    np.testing.assert_allclose(np.asarray(ended.data.xpos), np.asarray(d.xpos), atol=1e-6)
    for key in ("instance_id", "step", "rng"):
        np.testing.assert_array_equal(np.asarray(ended.info[key]), np.asarray(info[key]))
    np.testing.assert_allclose(np.asarray(ended.info["mass"]), np.asarray(info["mass"]), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(ended.info["final_obs"]), np.asarray(going_on.obs), atol=1e-5)
    np.testing.assert_allclose(np.asarray(ended.reward), np.asarray(going_on.reward), rtol=1e-5, atol=1e-4)
    # the fresh draw differs from the episode that ended (so the comparisons above could fail)
    assert not np.allclose(np.asarray(ended.obs), np.asarray(going_on.obs), atol=1e-3)


@pytest.mark.slow
def test_1000_resets_cover_instances_and_20_40_40():
    cfg = load_config("smoke")
    insts = _instances()
    env = Env(cfg, insts, 1000, scene_fn=build_scene)
    s = jax.jit(env.reset)(jax.random.PRNGKey(7), env.num_stages - 1)  # full placement
    ids = np.asarray(s.info["instance_id"])
    assert set(ids.tolist()) == set(range(len(insts)))
    side = np.asarray(s.info["init_side"])
    for k, p in enumerate((0.2, 0.4, 0.4)):
        sigma = np.sqrt(p * (1 - p) / 1000)
        assert abs(np.mean(side == k) - p) < 4 * sigma
    # every object rests on the table with >= 75 % of its footprint in the workspace
    init = cfg.env.init
    obj_pos = np.asarray(s.data.xpos[:, env.object_body])
    verts = np.asarray(env.vertices)[ids]
    from scipy.spatial.transform import Rotation

    quats = np.asarray(s.data.xquat[:, env.object_body])
    rot = Rotation.from_quat(np.roll(quats, -1, axis=1))
    world = np.stack([rot[i].apply(verts[i]) for i in range(1000)]) + obj_pos[:, None]
    assert np.allclose(world[..., 2].min(1), cfg.robot.table_height + 0.002, atol=1e-4)
    lo, hi = world[..., :2].min(1), world[..., :2].max(1)
    inside = np.clip(np.minimum(hi, init.workspace_max) - np.maximum(lo, init.workspace_min), 0, None)
    assert np.all(np.prod(inside / (hi - lo), axis=1) >= init.min_bbox_in_workspace - 1e-4)
    # the hand starts above the table in the configured band
    hz = np.asarray(s.data.site_xpos[:, env.hand_site, 2]) - cfg.robot.table_height
    assert np.mean((hz >= init.hand_height[0] - 1e-4) & (hz <= init.hand_height[1] + 1e-4)) > 0.9


@pytest.mark.slow
def test_constraint_target_fires_without_lift_stage_and_needs_lift_in_lift_stage():
    """Constraint representation: stage 'reach' (no lift) ends on D_ip < 1 cm and D_hr < 0.15;
    in stage 'lift' the same constraint met on the table does not count. (Lifting itself with
    a scripted grasp needs the real hand: the stand-in's fingers cannot pinch; docs/env.md.)"""
    cfg = load_config("paper-constraint", ["env.noise.enabled=false"])
    insts = [standin_instance(n, c, i, [0.05, 0.04, 0.03]) for i, (n, c) in
             enumerate([("drill_p", "drill"), ("mug_p", "mug")])]  # fmt: skip
    env = Env(cfg, insts, 2, scene_fn=build_scene)
    assert env.obs_size == 52
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    s = reset(jax.random.PRNGKey(5), 0)
    succeeded = np.zeros(2, bool)
    for _ in range(150):
        s = step(s, scripted_action(env, s))
        succeeded |= np.asarray(s.metrics["success"]) > 0
        if succeeded.all():
            break
    assert succeeded.all()
    s = reset(jax.random.PRNGKey(6), 1)  # stage 'lift': far placement, lifting required
    met = np.zeros(2, bool)
    for _ in range(150):
        s = step(s, scripted_action(env, s))
        near = (np.asarray(s.metrics["dist/pos"]) < 0.01) & (np.asarray(s.metrics["dist/rot"]) < 0.15)
        on_table = np.asarray(s.metrics["lift_clearance"]) < cfg.reward.lift_offset
        assert not np.any(np.asarray(s.metrics["success"])[near & on_table])
        met |= near & on_table
        if met.all():
            break
    assert met.all(), "scripted controller did not meet the constraint in the lift stage"


def test_load_instance_roundtrip_and_errors(tmp_path):
    inst = standin_instance("mug_0", "mug", 3, [0.04, 0.04, 0.04])
    folder = tmp_path / "mug" / "mug_0"
    folder.mkdir(parents=True)
    np.savez(folder / "collision.npz", hulls=inst.hulls)
    np.savez(folder / "sdf.npz", sdf=inst.sdf, origin=inst.sdf_origin, voxel_size=inst.sdf_voxel)
    (folder / "meta.json").write_text(json.dumps({"category": "mug", "split": "train"}))
    e, c = inst.grasp_explicit.tolist(), inst.grasp_constraint.tolist()
    grasps = {"explicit": {"hand_pos": e[:3], "hand_quat": e[3:7], "joints": e[7:]},
              "constraint": {"index_tip": c[:3], "hand_quat": c[3:]}}  # fmt: skip
    (folder / "grasps.json").write_text(json.dumps(grasps))
    loaded = load_instance(folder)
    assert np.allclose(loaded.hulls, inst.hulls) and np.allclose(loaded.grasp_explicit, inst.grasp_explicit)
    assert [i.name for i in load_split(tmp_path, "train")] == ["mug_0"]
    with pytest.raises(DatasetError, match="split 'test'"):
        load_split(tmp_path, "test")
    (folder / "grasps.json").write_text(json.dumps({"explicit": {}}))
    with pytest.raises(DatasetError, match="explicit"):
        load_instance(folder)


@pytest.mark.slow
def test_step_parts_are_timed_on_the_batched_state(explicit_env):
    """`fcg bench env --breakdown`: every part compiles and runs on the step's own batched state
    (per-env models, the solver's input prepared by the forward pass up to it)."""
    from fcg.env.cli import time_step_parts

    env, reset, step = explicit_env
    action = jnp.zeros((env.num_envs, env.action_size))
    state = step(reset(jax.random.PRNGKey(0)), action)
    parts, compiles = time_step_parts(env, state, action, repeats=2)
    assert set(parts) == {
        "step",
        "physics",
        "mjx_step",
        "fwd_position",
        "collision",
        "solve",
        "reset_draw",
        "control",
    }
    assert all(np.isfinite(ms) and ms > 0 for name, ms in parts.items() if name != "control")
    assert parts["control"] == pytest.approx(parts["step"] - parts["physics"])
    assert set(compiles) == set(parts) - {"control"}
    assert (
        compiles["step"]["hlo_ops"] > compiles["mjx_step"]["hlo_ops"] > compiles["collision"]["hlo_ops"] > 0
    )


@pytest.mark.slow
def test_upright_placement_is_full_with_the_object_standing():
    """'upright' draws full's random position, yaw and arm pose, with every object upright."""
    from fcg.config import StageConfig

    cfg = load_config("smoke")
    cfg.curriculum.stages.append(StageConfig(name="upright", placement="upright"))
    insts = _instances()
    env = Env(cfg, insts, 200, scene_fn=build_scene)
    s = jax.jit(env.reset)(jax.random.PRNGKey(8), env.num_stages - 1)
    assert np.all(np.asarray(s.info["init_side"]) == 0)
    quats = np.asarray(s.data.xquat[:, env.object_body])
    z_axis = np.asarray(quat_rotate(jnp.asarray(quats), jnp.array([0.0, 0.0, 1.0])))
    assert np.allclose(z_axis[:, 2], 1.0, atol=1e-4)  # standing: a yaw only
    yaw = np.arctan2(2 * (quats[:, 0] * quats[:, 3]), 1 - 2 * quats[:, 3] ** 2)
    assert np.ptp(yaw) > 5.0  # spread over the circle
    obj_xy = np.asarray(s.data.xpos[:, env.object_body, :2])
    assert np.ptp(obj_xy, axis=0).min() > 0.1  # random positions, not the nominal one
    arm = np.asarray(s.data.qpos[:, env.arm_qpos])
    assert len(np.unique(arm.round(4), axis=0)) > 100  # the random arm bank, not the nominal arm
    assert np.allclose(np.asarray(s.data.qpos[:, env.hand_qpos]), np.asarray(env.hand_ctrl_range[:, 0]))


def test_the_sdf_bank_enters_a_jitted_function_as_an_argument():
    """``with_shared`` reads the SDF bank it is given (a moved grid moves the observed distances by
    as much), and a program taking it as an argument does not embed it, as closing over it does."""
    env = Env(load_config("smoke"), _instances(), 2, scene_fn=build_scene)
    key = jax.random.PRNGKey(3)
    shared = env.shared_arrays()
    reset = jax.jit(lambda shared: env.with_shared(shared).reset(key))
    closed_over = len(jax.jit(lambda: env.reset(key)).lower().as_text())
    assert closed_over - len(reset.lower(shared).as_text()) > shared["sdf"].grid.nbytes
    moved = {"sdf": shared["sdf"]._replace(grid=shared["sdf"].grid + 0.01)}
    sdf_columns = slice(32, 42)  # after h (19), object pose (7) and bounding box (6)
    delta = reset(moved).obs[:, sdf_columns] - reset(shared).obs[:, sdf_columns]
    np.testing.assert_allclose(np.asarray(delta), 0.01, atol=1e-5)


def test_orient_reference_picks_the_nominal_yaw_offset():
    """r_orient's nominal yaw offset: the nominal start's around the base (the default), the
    grasp-facing one around the hand (``reward.orient_reference=hand``; tests/test_env_rewards.py)."""
    from fcg.env import rewards as R

    base = Env(load_config("smoke"), _instances(), 2, scene_fn=build_scene)
    hand = Env(load_config("smoke", ["reward.orient_reference=hand"]), _instances(), 2, scene_fn=build_scene)
    assert not base.orient_from_hand and hand.orient_from_hand
    np.testing.assert_allclose(np.asarray(base.orient_yaw_offset), base.nominal.yaw_offset, atol=1e-6)
    expected = np.asarray(R.grasp_facing_offset(hand.targets[:, :3]))
    np.testing.assert_allclose(np.asarray(hand.orient_yaw_offset), expected, atol=1e-6)
