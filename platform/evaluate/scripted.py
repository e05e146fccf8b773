"""The protocol played by the reference controller: what a perfect policy would score.

The eval-mode env (one attempt per slot; explicit: eval's close-and-lift test once the pre-grasp
fires) is driven from a curriculum stage's start by the reference controller of
``fcg.env.scripted`` until every slot's attempt has ended. The bake's MJX grip check (``fcg.dataset_tools.mjx_check``) picks grasps with
it, and ``docs/analysis/physics_fidelity.py`` judges physics settings by it.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from fcg.env.scripted import grasp_approach_action, grasp_lift_action
from fcg.errors import FcgError

CHUNK_STEPS = 25  # control steps per compiled call: the loop stops within this of the last attempt's end


def scripted_attempts(
    env, max_steps: int = 400, stage: int = 0
) -> Callable[[jax.Array], dict[str, np.ndarray]]:
    """A function ``rng -> results`` (compiled once, reused across keys) that plays one attempt
    per slot of the eval-mode ``env`` from curriculum ``stage``'s start with the reference
    controller (explicit: :func:`grasp_approach_action`, eval's test closes and lifts;
    constraint: :func:`grasp_lift_action`, success is r_T, lifted where the stage requires it),
    the observation noise as ``env``'s config sets it (off for a ceiling: the controller reads the
    true state).

    Results, one entry per slot: ``finished`` (the attempt ended within ``max_steps``),
    ``pregrasp`` (it reached the pre-grasp), ``held`` (eval's success: lifted with the index
    fingertip within tolerance of the grasp's target), ``lift_clearance`` and ``index_error`` (m,
    at the attempt's end; explicit only, else 0), ``nan_resets``, and ``steps`` (control steps played, the same for all)."""
    if env.mode != "eval":
        raise FcgError("scripted_attempts needs an eval-mode env (the close-and-lift test)")

    controller = grasp_approach_action if env.representation == "explicit" else grasp_lift_action

    def body(carry, _):
        state, finished, held, pregrasp, nan, clearance, error = carry
        state = env.step(state, controller(env, state))  # explicit: the env's test overrides it
        m = state.metrics
        ends_now = state.done & ~finished
        held = jnp.where(ends_now, m["success"] > 0.5, held)
        clearance = jnp.where(ends_now, m["lift_clearance"], clearance)
        error = jnp.where(ends_now, m.get("index_error", error), error)  # explicit only
        pregrasp = pregrasp | ((m["pregrasp"] > 0.5) & ~finished)
        nan = nan + m["nan_reset"].astype(jnp.int32)
        return (state, finished | state.done, held, pregrasp, nan, clearance, error), None

    @jax.jit
    def start(rng):
        state = env.reset(rng, stage)
        no, zero = jnp.zeros(env.num_envs, bool), jnp.zeros(env.num_envs)
        return state, no, no, no, jnp.zeros(env.num_envs, jnp.int32), zero, zero

    @jax.jit
    def advance(carry):
        return jax.lax.scan(body, carry, None, length=CHUNK_STEPS)[0]

    def play(rng: jax.Array) -> dict[str, np.ndarray]:
        carry, steps = start(rng), 0
        while steps < max_steps and not bool(np.all(np.asarray(carry[1]))):
            carry, steps = advance(carry), steps + CHUNK_STEPS
        finished, held, pregrasp, nan, clearance, error = (np.asarray(x) for x in carry[1:])
        return {"finished": finished, "pregrasp": pregrasp, "held": held & finished, "nan_resets": nan,
                "lift_clearance": clearance, "index_error": error,
                "steps": np.full(env.num_envs, steps)}  # fmt: skip

    return play
