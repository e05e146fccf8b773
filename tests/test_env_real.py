"""Issue 5's "What it must show" on the real robot scene (UR5e + hand, fcg.robot.scene) over a
baked dataset (a drill, a mug, a spray bottle; conftest's ``smoke_dataset``), and the eval
mode's contract. Each module fixture compiles one env's reset and step once (minutes on the
loaded 2-core CPU): all slow."""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fcg.config import load_config
from fcg.env import make_env
from fcg.env.math import axis_angle_to_quat, quat_mul
from fcg.env.scripted import grasp_approach_action, grasp_lift_action
from fcg.env.starts import FINGERS

pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]  # compiles take 5-15 min under load
NUM_ENVS = 3  # one slot per instance in eval mode


def _compiled(config, mode="train", **overrides):
    cfg = config.model_copy(deep=True)
    cfg.env.noise.enabled = False  # the controller reads the true state; noise only blurs the check
    for dotted, value in overrides.items():
        section, key = dotted.split("__")
        setattr(getattr(cfg, section), key, value)
    env = make_env(cfg, NUM_ENVS, mode=mode)
    return env, jax.jit(env.reset), jax.jit(env.step)


def _grip_ok(env) -> np.ndarray:
    """Per instance of the env: did its grasp pass the bake's grip check (meta.json ``grip.ok``:
    held by eval's close-and-lift and reached, in CPU MuJoCo)?"""
    root = Path(env.cfg.dataset.root)
    return np.array([json.loads((root / i.category / i.name / "meta.json").read_text())["grip"]["ok"]
                     for i in env.instances])  # fmt: skip


def _run(env, step, state, policy, steps):
    """Step until every slot has ended one episode; per slot: first success, first pre-grasp, the
    step it ended on (-1 if it did not), the instance it played, and the final state."""
    ended = np.full(env.num_envs, -1)
    success = np.zeros(env.num_envs, bool)
    pregrasp = np.zeros(env.num_envs, bool)
    played = np.asarray(state.info["instance_id"])
    for t in range(steps):
        state = step(state, policy(state))
        assert not np.any(np.asarray(state.metrics["nan_reset"])), f"exploding state at step {t}"
        done = np.asarray(state.done) & (ended < 0)
        success |= done & (np.asarray(state.metrics["success"]) > 0)
        pregrasp |= (ended < 0) & (np.asarray(state.metrics.get("pregrasp", state.metrics["success"])) > 0)
        ended[done] = t
        if np.all(ended >= 0):
            break
    return success, pregrasp, ended, played, state


@pytest.fixture(scope="module")
def explicit(smoke_dataset):
    return _compiled(smoke_dataset)


def test_scripted_controller_reaches_explicit_grasp_of_stage_1(explicit):
    env, reset, step = explicit
    state = reset(jax.random.PRNGKey(0), 0)
    success, _, ended, played, state = _run(env, step, state, lambda s: grasp_approach_action(env, s), 200)
    assert success.all(), f"no r_T for instances {played[~success]} (ended at {ended})"
    # the episode ended on r_T: the slot was reset (step counter restarted) and paid r_T's scale
    assert np.all(ended < 199)


def test_random_policy_does_not_reach_it_in_200_steps(explicit):
    env, reset, step = explicit
    state = reset(jax.random.PRNGKey(1), 0)
    keys = iter(jax.random.split(jax.random.PRNGKey(2), 200))
    random = lambda s: jax.random.uniform(next(keys), (env.num_envs, 11), minval=-1.0, maxval=1.0)  # noqa: E731
    hits = 0.0
    for _ in range(200):
        state = step(state, random(state))
        hits += float(state.metrics["success"].sum())
    assert hits == 0.0


def test_1000_resets_cover_every_instance_and_the_20_40_40_split(explicit):
    env, reset, _ = explicit
    last = env.num_stages - 1
    ids, sides = [], []
    for k in range(-(-1000 // env.num_envs)):
        state = reset(jax.random.PRNGKey(100 + k), last)
        ids.append(np.asarray(state.info["instance_id"]))
        sides.append(np.asarray(state.info["init_side"]))
        # every env reports its own object: category observed = category of the instance it holds
        cats = np.asarray(env.category_of)[ids[-1]]
        assert np.array_equal(np.asarray(state.info["category"]), cats)
        assert np.array_equal(np.asarray(state.obs[:, 42:45]).argmax(-1), cats)
    ids, sides = np.concatenate(ids), np.concatenate(sides)
    assert len(ids) >= 1000 and set(ids.tolist()) == set(range(env.num_instances))
    for side, p in enumerate((0.2, 0.4, 0.4)):
        sigma = np.sqrt(p * (1 - p) / len(sides))
        assert abs(np.mean(sides == side) - p) < 4 * sigma, (side, np.mean(sides == side))


@pytest.fixture(scope="module")
def explicit_eval(smoke_dataset):
    return _compiled(smoke_dataset, "eval")


def test_eval_mode_fixed_slots_and_close_and_lift_test(explicit_eval):
    """Slot i holds instance i % n; the pre-grasp starts the env's test, which ignores the policy
    (random actions from then on), closes and lifts for exactly close_steps + lift_steps, raises
    the hand by ~lift_height and scores the attempt by grasp_held of its last step."""
    env, reset, step = explicit_eval
    e = env.cfg.eval
    n = env.num_envs
    state = reset(jax.random.PRNGKey(3), 0)  # stage 1 placement: the scripted approach is reliable there
    slots = np.arange(n) % env.num_instances
    assert np.array_equal(np.asarray(state.info["instance_id"]), slots)
    started, ended = np.full(n, -1), np.full(n, -1)
    hold_z, top_z = np.zeros(n), np.full(n, -np.inf)
    index_target = np.array([env.instances[i].grasp_constraint[:3] for i in slots])  # grasps.json
    succeeded, lifted, shift = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n)
    tip_site = env.tip_sites[FINGERS.index("index")]

    def index_tip_local(state):
        d = state.data
        rel = np.asarray(d.site_xpos[:, tip_site] - d.xpos[:, env.object_body])
        rot = np.asarray(d.xmat[:, env.object_body])  # object axes as columns
        return np.einsum("nji,nj->ni", rot, rel)

    keys = iter(jax.random.split(jax.random.PRNGKey(8), 400))
    for t in range(400):
        testing = (started >= 0) & (ended < 0)
        noise = jax.random.uniform(next(keys), (n, 11), minval=-1.0, maxval=1.0)
        state = step(state, jnp.where(testing[:, None], noise, grasp_approach_action(env, state)))
        m = {k: np.asarray(v) for k, v in state.metrics.items()}
        assert not m["nan_reset"].any()
        hand_z = np.asarray(state.data.site_xpos[:, env.hand_site, 2])
        new = (m["pregrasp"] > 0) & (started < 0)
        started[new], hold_z[new] = t, hand_z[new]
        done = np.asarray(state.done) & (ended < 0)
        tip = index_tip_local(state)
        live = (started >= 0) & (ended < 0) & ~done  # the data still holds this attempt (no auto-reset yet)
        np.testing.assert_allclose(
            m["index_error"][live], np.linalg.norm(tip - index_target, axis=1)[live], atol=1e-5
        )
        held = (m["lift_clearance"] >= e.lift_fraction * e.lift_height) & (
            m["index_error"] < e.index_tolerance
        )
        assert np.array_equal(m["success"][done] > 0, held[done] & (started[done] >= 0))
        succeeded[done] = m["success"][done] > 0
        lifted[done] = m["lift_clearance"][done] >= e.lift_fraction * e.lift_height
        shift[done] = m["index_error"][done]
        rising = testing & ~done
        top_z[rising] = np.maximum(top_z[rising], hand_z[rising])
        ended[done] = t
        if np.all(ended >= 0):
            break
    reached = started >= 0
    assert reached.sum() >= 2, f"pre-grasp reached by {reached.sum()} of {n} slots"
    assert np.all(ended[reached] - started[reached] == e.close_steps + e.lift_steps)
    assert np.all(top_z[reached] - hold_z[reached] > 0.8 * e.lift_height), top_z - hold_z
    assert np.array_equal(np.asarray(state.info["instance_id"]), slots)  # also after auto-resets
    # MJX agrees with the bake's CPU grip check that every grasp it passed holds the object through
    # the lift. Not asserted: the functional condition on top (index within 2 cm), where the two
    # physics differ by more than the tolerance's margin: the index of the test bake's
    # spray_bottle_000 slides 4.7 mm while closing on the table in CPU MuJoCo and 21 mm in MJX
    # (13.7 vs. 25.1 mm after the lift; docs/env.md "Evaluation mode")
    ok = _grip_ok(env)[slots]
    assert ok.any(), "no instance of the test dataset passed the grip check: nothing to compare"
    mug = np.array([env.instances[i].category == "mug" for i in slots])
    detail = {"lifted": lifted, "grip ok": ok, "index error": shift, "success": succeeded, "mug": mug}
    assert np.all(lifted[ok & ~mug]), detail
    if not np.all(lifted[ok & mug]):
        # measured in session 6: with the start turned out of the wrist singularity (yaw -15 deg)
        # the test bake's mug falls in MJX's lift (index shift 18 cm) while the CPU grip check at
        # the same start holds it; at the old radial start (r_MP ~ -1 per step) both held it
        pytest.xfail(f"MJX drops a mug the CPU grip check holds: {detail}")


def test_eval_mode_random_policy_has_no_pregrasp(explicit_eval):
    env, reset, step = explicit_eval
    state = reset(jax.random.PRNGKey(4))  # last stage: the paper's placements
    keys = iter(jax.random.split(jax.random.PRNGKey(5), 200))
    success, pregrasp, *_ = _run(
        env,
        step,
        state,
        lambda s: jax.random.uniform(next(keys), (env.num_envs, 11), minval=-1, maxval=1),
        200,
    )
    assert not pregrasp.any() and not success.any()


@pytest.fixture(scope="module")
def constraint(smoke_dataset):
    """The constraint representation with the paper's 3 stages (reach, lift, full), the reach
    stage ending an episode once the object is knocked over (``end_when_tipped``)."""
    stages = load_config("paper-constraint", ["curriculum.stages.0.end_when_tipped=true"]).curriculum.stages
    return _compiled(smoke_dataset, env__representation="constraint", curriculum__stages=stages)


def _first_episodes(env, reset, step, stage_name, policy):
    """One rollout at the curriculum stage ``stage_name`` from the first reset (keys 0, 1, ...)
    that puts every instance in exactly one slot (training draws instances at random; the env has
    one slot per instance). Per category: did r_T end the slot's first episode, the step it ended
    on (-1: not within 200), and (D_ip, D_hr) the first time the object was more than 15 cm up
    (None if it never was)."""
    stage = [s.name for s in env.cfg.curriculum.stages].index(stage_name)
    for k in range(200):
        state = reset(jax.random.PRNGKey(k), stage)
        played = np.asarray(state.info["instance_id"])
        if sorted(played.tolist()) == list(range(env.num_instances)):
            break
    else:
        raise AssertionError("no reset among 200 keys put every instance in one slot")
    ended, success = np.full(env.num_envs, -1), np.zeros(env.num_envs, bool)
    at_lift = [None] * env.num_envs
    for t in range(200):
        state = step(state, policy(state))
        m = {k: np.asarray(v) for k, v in state.metrics.items()}
        assert not m["nan_reset"].any(), f"exploding state at step {t}"
        live = ended < 0
        for i in np.flatnonzero(live & (m["lift_clearance"] > env.cfg.reward.lift_offset)):
            at_lift[i] = at_lift[i] or (round(float(m["dist/pos"][i]), 4), round(float(m["dist/rot"][i]), 3))
        done = np.asarray(state.done) & live
        success |= done & (m["success"] > 0)
        ended[done] = t
        if np.all(ended >= 0):
            break
    categories = [env.instances[i].category for i in played]
    assert len(set(categories)) == env.num_envs, f"one instance per category expected, got {categories}"
    return {c: (bool(success[i]), int(ended[i]), at_lift[i]) for i, c in enumerate(categories)}


@pytest.fixture(scope="module")
def constraint_lift(constraint):
    """Stage 2 ("lift": hand further away, lifting required), the scripted lift."""
    env, reset, step = constraint
    return _first_episodes(env, reset, step, "lift", lambda s: grasp_lift_action(env, s))


@pytest.fixture(scope="module")
def constraint_reach(constraint):
    """Stage 1 ("reach": no lifting required), the approach alone."""
    env, reset, step = constraint
    return _first_episodes(env, reset, step, "reach", lambda s: grasp_approach_action(env, s))


MUG_LIFT = pytest.mark.xfail(strict=True, reason=(
    "the smoke bake's mug is reached and its grasp passes the CPU grip check (lifted 86 mm, index "
    "16 mm) since the handle opening is kept free in the hulls, but the scripted lift (fingers "
    "closed to their limits) never raises it 15 cm in MJX; docs/env.md 'Scripted lift'"))  # fmt: skip


@pytest.mark.parametrize(
    "category",
    [
        "drill",
        pytest.param("spray_bottle", marks=pytest.mark.xfail(strict=True, reason=(
            "the grasp's squeeze turns the bottle in the hand once the table no longer carries it: at "
            "15 cm up D_hr 0.32-0.94 rad, index tip 15-42 mm off (r_T: 0.15 rad, 1 cm); 8 other closing "
            "and lifting schedules: >= 0.21 rad or dropped; docs/env.md 'Scripted lift'"))),
        pytest.param("mug", marks=MUG_LIFT),
    ],
)  # fmt: skip
def test_scripted_lift_reaches_constraint_target_of_the_lift_stage(constraint_lift, category):
    """Approach, close, lift (``grasp_lift_action``): r_T (index tip on its target, hand turned
    right, object 15 cm up) fires and ends the episode."""
    success, ended, at_lift = constraint_lift[category]
    assert success, f"{category}: no r_T (ended at step {ended}; D_ip, D_hr at 15 cm up: {at_lift})"


@pytest.mark.parametrize("category", ["drill", "spray_bottle", "mug"])
def test_scripted_approach_reaches_constraint_target_of_the_reach_stage(constraint_reach, category):
    """Without lifting in the success criterion the approach alone ends the episode on r_T."""
    success, ended, _ = constraint_reach[category]
    assert success, f"{category}: no r_T at the reach stage (ended at step {ended})"


def test_reach_stage_success_needs_the_object_standing(constraint):
    """The preset's reach stage counts the r_T condition as a success only on an object within
    its max_tilt of upright (GPU run 4 met it on knocked-over drills); the lift stage has no such
    rule, it needs the lift. Eager ``_rewards`` on hand-set quantities: the constraint met
    (D_ip 2 mm, D_hr 0.05 rad) at several tilts and clearances."""
    env, _, _ = constraint
    names = [s.name for s in env.cfg.curriculum.stages]
    reach, lift = names.index("reach"), names.index("lift")
    max_tilt = env.cfg.curriculum.stages[reach].max_tilt
    assert max_tilt is not None and env.cfg.curriculum.stages[lift].max_tilt is None

    def success(stage, tilt, clearance=0.0):
        f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        q = {"dpos": f(0.002), "dhr": f(0.05), "dhj": f(0.0), "dor": f(0.0), "hold_sdf": f(np.full(6, 0.05)),
             "clearance": f(clearance), "jac_det": f(0.04), "tilt": f(tilt)}  # fmt: skip
        prev = {k: q[k] for k in ("dpos", "dhr", "dhj", "dor", "hold_sdf")}
        _, contributions, reached = env._rewards(prev, q, {"stage": jnp.asarray(stage)})
        assert bool(reached) == (float(contributions["r_T"]) > 0)  # the reward pays what counts
        return bool(reached)

    assert success(reach, 0.0) and success(reach, 0.9 * max_tilt)
    assert not success(reach, 1.1 * max_tilt) and not success(reach, np.pi / 2)
    assert not success(lift, 0.0) and success(lift, np.pi / 2, clearance=0.2)


def test_a_knocked_over_object_ends_a_reach_episode_as_a_failure(constraint):
    """Every object laid on its side (30 cm up, clear of the table): one step at the reach stage
    (max_tilt, end_when_tipped) ends each episode as ``tipped``, neither a success nor a timeout;
    the same step at the lift stage (no upright rule) ends none."""
    env, reset, step = constraint
    names = [s.name for s in env.cfg.curriculum.stages]
    state = reset(jax.random.PRNGKey(0), names.index("reach"))
    a = env.object_qpos
    qpos = state.data.qpos
    side = axis_angle_to_quat(jnp.array([np.pi / 2, 0.0, 0.0]))
    qpos = qpos.at[:, a + 2].add(0.3).at[:, a + 3 : a + 7].set(quat_mul(side[None], qpos[:, a + 3 : a + 7]))
    lying = state.replace(data=state.data.replace(qpos=qpos, qvel=jnp.zeros_like(state.data.qvel)))
    action = jnp.zeros((env.num_envs, env.action_size))
    at_reach = step(lying, action)
    m = {k: np.asarray(v) for k, v in at_reach.metrics.items()}
    assert np.all(m["dist/tilt"] > 1.2), m["dist/tilt"]
    assert np.all(np.asarray(at_reach.done)) and np.all(m["tipped"] == 1), m["tipped"]
    assert not np.any(m["success"]) and not np.any(m["timeout"]) and not np.any(m["fell"])
    at_lift = step(env.set_stage(lying, names.index("lift")), action)
    assert not np.any(np.asarray(at_lift.done)) and not np.any(np.asarray(at_lift.metrics["tipped"]))


def test_constraint_lift_stage_needs_the_lift(constraint):
    """The same approach without lifting ends no lift-stage episode: r_T's lifting term is what
    the stages switch."""
    env, reset, step = constraint
    outcome = _first_episodes(env, reset, step, "lift", lambda s: grasp_approach_action(env, s))
    assert not any(success for success, *_ in outcome.values()), outcome


@pytest.mark.slow
def test_contact_cap_replay_on_scripted_grasps(smoke_dataset):
    """`fcg bench contacts`' rollouts: the scripted grasps touch the hulls with several phalanges;
    a pair cap of 10 (the hand's 10 phalanx capsules) drops none of them, a cap of 1 pair per hull
    and a cap of 1 contact point do."""
    from fcg.env.contacts import rollout_cap_losses

    cfg = smoke_dataset.model_copy(deep=True)
    cfg.env.noise.enabled = False
    cfg.env.max_geom_pairs = cfg.env.max_contact_points = -1
    env = make_env(cfg, NUM_ENVS, mode="eval")
    grasp = rollout_cap_losses(env, [(10, -1), (1, -1), (-1, 1)], approach_steps=150, random_steps=5)[
        "stage1_approach_close_lift"
    ]
    assert grasp["pregrasp_slots"] >= 2 and grasp["max_active"] > 3, grasp
    assert grasp["caps"]["10/-1"]["dropped_by_pairs"] == 0
    assert grasp["caps"]["1/-1"]["dropped_by_pairs"] > 0
    assert grasp["caps"]["-1/1"]["dropped_by_points"] > 0
