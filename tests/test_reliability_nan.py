"""Numerical faults in the MJX env: NaN/inf injected into some envs' states and actions.

The step must not crash, exactly the poisoned envs reset (``metrics['nan_reset']``), nothing
non-finite reaches the learner (obs, reward, metrics), the other envs of the batch step exactly as
without the fault, and a PPO run on the real env (UR5e + hand scene, a baked smoke dataset) with
faults injected at random env steps logs their count as ``env/nan_reset``, finishes, and keeps
its losses and weights finite. Compiling the env step and the PPO update takes minutes on this
CPU: slow.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fcg.config import load_config
from fcg.runs.registry import Registry
from fcg.train import ppo, trainer
from fcg.train.checkpoint import load_checkpoint

NUM_ENVS = 8

# fault codes of FaultyEnv's plan (0: none)
QVEL_NAN, QVEL_INF, QPOS_NAN, OBJECT_INF, ACTION_NAN, FINGER_ACTION_NAN = range(1, 7)


class FaultyEnv:
    """The env with faults injected before chosen steps: ``plan[t, i]`` is the fault code for env
    ``i`` at the ``t``-th step since ``reset`` (0 none), applied to the state or the action the
    env receives. Everything else is the wrapped env's (attributes delegate)."""

    def __init__(self, env, plan: np.ndarray):
        self.env = env
        self.plan = jnp.asarray(plan, jnp.int32)

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, rng, stage=None):
        state = self.env.reset(rng, stage)
        return state.replace(info={**state.info, "fault_clock": jnp.zeros(self.env.num_envs, jnp.int32)})

    def step(self, state, action):
        clock = state.info["fault_clock"]
        inside = clock < self.plan.shape[0]
        code = jnp.where(
            inside, self.plan[jnp.minimum(clock, self.plan.shape[0] - 1), jnp.arange(len(clock))], 0
        )
        hit = lambda c: (code == c)[:, None]  # noqa: E731
        d = state.data
        qvel = jnp.where(hit(QVEL_NAN), jnp.nan, d.qvel)
        qvel = qvel.at[:, 0].set(jnp.where(code == QVEL_INF, jnp.inf, qvel[:, 0]))
        qpos = d.qpos.at[:, 0].set(jnp.where(code == QPOS_NAN, jnp.nan, d.qpos[:, 0]))
        obj = self.env.object_qpos
        qpos = qpos.at[:, obj].set(jnp.where(code == OBJECT_INF, -jnp.inf, qpos[:, obj]))
        action = jnp.where(hit(ACTION_NAN), jnp.nan, action)
        action = action.at[:, 6].set(jnp.where(code == FINGER_ACTION_NAN, jnp.nan, action[:, 6]))
        info = {k: v for k, v in state.info.items() if k != "fault_clock"}
        out = self.env.step(state.replace(data=d.replace(qpos=qpos, qvel=qvel), info=info), action)
        return out.replace(info={**out.info, "fault_clock": clock + 1})


def _finite(tree) -> bool:
    return all(
        bool(jnp.all(jnp.isfinite(x)))
        for x in jax.tree_util.tree_leaves(tree)
        if jnp.issubdtype(x.dtype, jnp.floating)
    )


@pytest.fixture(scope="module")
def real_env(smoke_dataset):
    from fcg.env import make_env

    return make_env(smoke_dataset, num_envs=NUM_ENVS)


@pytest.mark.slow
def test_nan_and_inf_in_states_and_actions_reset_only_those_envs(real_env):
    """One step of the real env: envs 0-5 get one fault each, 6-7 none (an +inf action on env 6 is
    a legal full-speed action after clipping). Only 0-5 reset; 6-7 step exactly as without faults."""
    plan = np.zeros((1, NUM_ENVS), int)
    plan[0, :6] = [QVEL_NAN, QVEL_INF, QPOS_NAN, OBJECT_INF, ACTION_NAN, FINGER_ACTION_NAN]
    env = FaultyEnv(real_env, plan)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    state = reset(jax.random.PRNGKey(0))
    actions = jnp.zeros((NUM_ENVS, env.action_size)).at[6, 0].set(jnp.inf).at[7, 1].set(-jnp.inf)
    out = step(state, actions)
    np.testing.assert_array_equal(np.asarray(out.metrics["nan_reset"]), [1, 1, 1, 1, 1, 1, 0, 0])
    assert np.all(np.asarray(out.done)[:6]) and np.all(np.asarray(out.info["step"])[:6] == 0)
    assert _finite(out.obs) and _finite(out.privileged_obs) and _finite(out.reward) and _finite(out.metrics)
    assert (
        _finite(out.data.qpos) and _finite(out.data.qvel) and _finite(out.info)
    )  # the reset envs start clean
    # the healthy envs: the same next state as a batch without any fault (+-inf clipped to +-1)
    clean = step(state.replace(info={**state.info, "fault_clock": jnp.ones(NUM_ENVS, jnp.int32)}),
                 jnp.clip(actions, -1.0, 1.0))  # fmt: skip
    np.testing.assert_array_equal(np.asarray(out.data.qpos)[6:], np.asarray(clean.data.qpos)[6:])
    np.testing.assert_array_equal(np.asarray(out.obs)[6:], np.asarray(clean.obs)[6:])
    assert not np.any(np.asarray(clean.metrics["nan_reset"]))
    for _ in range(5):  # and the whole batch keeps going
        out = step(out, jnp.zeros((NUM_ENVS, env.action_size)))
        assert not np.any(np.asarray(out.metrics["nan_reset"]))
        assert _finite(out.obs) and _finite(out.reward) and _finite(out.data.qpos)


@pytest.mark.slow
def test_ppo_on_the_real_env_survives_injected_faults(real_env, smoke_dataset, tmp_path, monkeypatch):
    """PPO (4 envs x 8 steps x 6 updates) with one of the six faults in ~10 % of the env steps:
    every logged ``env/nan_reset`` times the env steps of its window is the number injected in that
    window, every loss is finite, the run reaches its last update and its weights are finite."""
    num_envs, rollout, updates, every = 4, 8, 6, 2
    sets = {
        "ppo.num_envs": num_envs, "ppo.rollout_steps": rollout, "ppo.num_minibatches": 2,
        "ppo.update_epochs": 2, "ppo.total_env_steps": num_envs * rollout * updates,
        "logging.log_every_updates": every, "logging.tensorboard": "false",
        "dataset.root": smoke_dataset.dataset.root,
    }  # fmt: skip
    config = load_config("smoke", [f"{k}={v}" for k, v in sets.items()])
    rng = np.random.default_rng(0)
    steps = rollout * updates
    plan = np.where(rng.random((steps, num_envs)) < 0.1, rng.integers(1, 7, (steps, num_envs)), 0)
    plan[0, 0] = QVEL_NAN  # at least one fault in the first window
    real_factory = trainer.env_factory
    monkeypatch.setattr(
        trainer, "env_factory",
        lambda cfg: lambda config, num_envs, mode: FaultyEnv(real_factory(cfg)(config, num_envs, mode), plan),
    )  # fmt: skip
    run = Registry(tmp_path).create(config, name="faults")
    result = trainer.train(run, config, show_progress=False)
    assert result.complete and result.updates == updates
    records = [r for r in run.metrics() if "event" not in r]
    assert [r["step"] for r in records] == [num_envs * rollout * u for u in range(every, updates + 1, every)]
    per_window = plan.reshape(updates // every, every * rollout, num_envs)
    for record, window in zip(records, per_window, strict=True):
        injected = int(np.count_nonzero(window))
        logged = record["env/nan_reset"] * window.size
        assert logged == pytest.approx(injected, abs=1e-3), (record["step"], logged, injected)
        losses = {k: v for k, v in record.items() if k.startswith("loss/")}
        assert losses and all(math.isfinite(v) for v in losses.values()), losses
        assert all(math.isfinite(v) for v in record.values() if isinstance(v, float)), record
    print(f"faults injected per window: {[int(np.count_nonzero(w)) for w in per_window]} of {window.size}")
    template = jax.eval_shape(
        lambda: ppo.init_train_state(
            jax.random.PRNGKey(0), real_env.obs_size, real_env.privileged_obs_size, real_env.action_size,
            config.ppo,
        )
    )  # fmt: skip
    state, meta = load_checkpoint(result.checkpoint, template)
    assert meta["update"] == updates and _finite(state)
