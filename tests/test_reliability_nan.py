"""Numerical faults in the MJX env: NaN/inf injected into some envs' states and actions.

The step must not crash, exactly the poisoned envs reset (``metrics['nan_reset']``), nothing
non-finite reaches the learner (obs, reward, metrics), and the batch keeps stepping cleanly.
Runs on the env's stand-in scene (tests/env_standin.py of the env branch); skipped where the env
is not in the checkout. Compiling the MJX step takes minutes on this CPU: slow.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("fcg.env.env")
env_standin = pytest.importorskip("env_standin")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from fcg.config import load_config  # noqa: E402
from fcg.env.env import Env  # noqa: E402

NUM_ENVS = 8


def _finite(tree) -> bool:
    return all(
        bool(jnp.all(jnp.isfinite(x)))
        for x in jax.tree_util.tree_leaves(tree)
        if jnp.issubdtype(x.dtype, jnp.floating)
    )


@pytest.mark.slow
def test_nan_and_inf_in_states_and_actions_reset_only_those_envs():
    instances = [
        env_standin.standin_instance("drill_a", "drill", 0, [0.06, 0.04, 0.03]),
        env_standin.standin_instance("mug_b", "mug", 1, [0.05, 0.05, 0.035]),
    ]
    env = Env(load_config("smoke"), instances, NUM_ENVS, scene_fn=env_standin.build_scene)
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    state = reset(jax.random.PRNGKey(0))
    d = state.data
    poisoned = d.replace(
        qvel=d.qvel.at[0].set(jnp.nan).at[1, 0].set(jnp.inf),  # env 0: NaN velocities, env 1: inf
        qpos=d.qpos.at[2, 0].set(jnp.nan),  # env 2: NaN position
    )
    actions = jnp.zeros((NUM_ENVS, env.action_size))
    actions = actions.at[3].set(jnp.nan)  # env 3: NaN action
    actions = actions.at[4, 0].set(jnp.inf)  # env 4: +inf is clipped to a legal full-speed action
    out = step(state.replace(data=poisoned), actions)
    nan_reset = np.asarray(out.metrics["nan_reset"])
    np.testing.assert_array_equal(nan_reset, [1, 1, 1, 1, 0, 0, 0, 0])
    assert np.all(np.asarray(out.done)[:4])
    assert _finite(out.obs) and _finite(out.privileged_obs) and _finite(out.reward) and _finite(out.metrics)
    assert _finite(out.data.qpos) and _finite(out.data.qvel)  # the reset envs start clean
    for _ in range(5):  # and the whole batch keeps going
        out = step(out, jnp.zeros((NUM_ENVS, env.action_size)))
        assert not np.any(np.asarray(out.metrics["nan_reset"]))
        assert _finite(out.obs) and _finite(out.reward)
