"""The paper's evaluation protocol (SPEC.md): N attempts per object, rotations as in training.

Each env slot plays exactly one attempt: its first episode from ``env.reset`` at the last
curriculum stage (the full training distribution of rotations and placements), with the
deterministic policy (the Gaussian's mean), for at most ``eval.episode_steps`` steps (paper:
300). What counts as success is the env's to supply in ``mode='eval'``, in ``metrics['success']``
of the step that ends the attempt:

- explicit representation: once the pre-grasp (r_T condition) is reached, the env runs its
  close-and-lift test (``eval.close_steps``, ``eval.lift_steps``, ``eval.lift_height``) and
  reports whether the object stayed in the hand with the functional condition held; it may also
  report ``metrics['pregrasp']`` (the pre-grasp alone), which is counted separately;
- constraint representation: the r_T condition (constraint met and object lifted);
- the toy env: the target reached.

Contract with the env in eval mode: slot ``i`` holds instance ``i % num_instances`` (checked),
so every object gets the same number of attempts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from fcg.errors import FcgError


@dataclass
class Attempts:
    """Per-attempt outcomes: instance index, success, pre-grasp reached, steps used, the start
    pose class (the env's ``info['init_side']``: an index into its ``START_SIDES``; -1 without),
    and the closest approach: the smallest ``metrics['dist/pos']`` of the attempt (m; explicit:
    D_hp, constraint: D_ip) and ``metrics['dist/rot']`` at that step (rad; NaN where the env has
    none), and the smallest ``metrics['dist/target']`` (:func:`fcg.env.rewards.target_gap`: how
    many tolerances from r_T's pose the attempt came, all conditions at once; NaN where the env has
    none), so that an attempt that fails says how near it came."""

    instance: np.ndarray
    success: np.ndarray
    pregrasp: np.ndarray
    steps: np.ndarray
    start: np.ndarray
    closest_pos: np.ndarray
    closest_rot: np.ndarray
    closest_gap: np.ndarray
    trace: dict[str, np.ndarray] | None = None  # first batch, first slots: see make_batch_runner

    def counts(self, num_instances: int) -> tuple[np.ndarray, np.ndarray]:
        """(attempts, successes) per instance."""
        n = np.bincount(self.instance, minlength=num_instances)
        s = np.bincount(self.instance, weights=self.success.astype(float), minlength=num_instances)
        return n, s.round().astype(int)


def make_batch_runner(
    env,
    act: Callable[[jax.Array, jax.Array], jax.Array],
    stage: int,
    steps: int,
    record: tuple[int, ...] = (),
):
    """A jitted ``rng -> (instance, success, pregrasp, steps, start, closest_pos, closest_rot,
    closest_gap, trace)`` that plays one attempt per slot (:class:`Attempts` says what each holds); ``act(obs, key)`` gives the actions (the key is for baselines that act at random).

    ``record`` (slot indices; envs with ``trace_frame``) also returns the per-step ``trace`` of those
    slots, each array ``[steps, len(record), ...]``: ``env.trace_frame(state, slots)`` of the
    state the action was taken in, the ``action``, and the ``reward``, ``success`` and ``done`` it
    earned (after ``done`` a slot has been reset: cut each slot at its ``steps``). Else ``None``.
    """

    slots = jnp.asarray(record, jnp.int32)

    def run(rng, shared):
        bound = env.with_shared(shared)  # the SDF bank an argument, not a constant (Env.shared_arrays)
        k_reset, k_act = jax.random.split(rng)
        state = bound.reset(k_reset, stage)
        n = state.reward.shape[0]
        instance = state.info["instance_id"]
        start = state.info.get("init_side", jnp.full(n, -1, jnp.int32))
        no = jnp.zeros(n, bool)
        has_gap = "dist/target" in state.metrics
        # a reset's metrics are zeros (MJX env), so the minima start at +inf
        near = (jnp.full(n, jnp.inf), jnp.full(n, jnp.nan), jnp.full(n, jnp.inf if has_gap else jnp.nan))
        init = (state, no, no, no, jnp.zeros(n, jnp.int32), near)

        def body(carry, key):
            state, finished, success, pregrasp, used, (near_pos, near_rot, near_gap) = carry
            action = act(state.obs, key)
            frame = bound.trace_frame(state, slots) if record else None
            state = bound.step(state, action)
            ends_now = state.done & ~finished
            success = jnp.where(ends_now, state.metrics["success"] > 0.5, success)
            reached = state.metrics.get("pregrasp", state.metrics["success"]) > 0.5
            pregrasp = pregrasp | (reached & ~finished)
            used = jnp.where(finished, used, used + 1)
            # the step's metrics are the attempt's own up to the step that ends it (then a reset's);
            # a NaN step's distances are zeroed (MJX env), not near
            measured = ~finished & ~(state.metrics.get("nan_reset", jnp.zeros(n)) > 0.5)
            nearer = measured & (state.metrics["dist/pos"] < near_pos)
            near_pos = jnp.where(nearer, state.metrics["dist/pos"], near_pos)
            near_rot = jnp.where(nearer, state.metrics.get("dist/rot", near_rot), near_rot)
            if has_gap:
                near_gap = jnp.where(measured, jnp.minimum(state.metrics["dist/target"], near_gap), near_gap)
            if record:
                outcome = {
                    "success": state.metrics["success"], "done": state.done,
                    "truncated": state.info["truncated"], "reward": state.reward,
                }  # fmt: skip
                frame = {**frame, "action": action[slots], **{k: v[slots] for k, v in outcome.items()}}
            return (
                state,
                finished | state.done,
                success,
                pregrasp,
                used,
                (near_pos, near_rot, near_gap),
            ), frame

        (state, finished, success, pregrasp, used, near), trace = jax.lax.scan(
            body, init, jax.random.split(k_act, steps)
        )
        return instance, success & finished, pregrasp, used, start, *near, trace

    jitted, shared = jax.jit(run), env.shared_arrays()
    return lambda rng: jitted(rng, shared)


def run_attempts(
    env,
    act: Callable[[jax.Array, jax.Array], jax.Array],
    rng: jax.Array,
    attempts: int,
    stage: int,
    steps: int,
    progress: Callable[[int, int], None] | None = None,
    record: int = 0,
) -> Attempts:
    """``attempts`` attempts for every instance of ``env`` (batches of ``env.num_envs`` slots);
    ``record`` attempts of the first batch are traced (:func:`make_batch_runner`, ``Attempts.trace``),
    of instances spread evenly over the env's list (one per category where there are three)."""
    num_instances = env.num_instances
    if env.num_envs % num_instances:
        raise FcgError(f"eval env has {env.num_envs} slots, not a multiple of its {num_instances} instances")
    per_batch = env.num_envs // num_instances
    batches = math.ceil(attempts / per_batch)
    record = min(record, num_instances) if hasattr(env, "trace_frame") else 0
    slots = (
        tuple(int(i) for i in np.unique(np.linspace(0, num_instances - 1, record).round())) if record else ()
    )
    runner = make_batch_runner(env, act, stage, steps, slots)
    parts, trace = [], None
    if progress is not None:
        progress(0, batches)
    for b in range(batches):
        *outcome, batch_trace = jax.device_get(runner(jax.random.fold_in(rng, b)))
        instance, used = outcome[0], outcome[3]
        if b == 0 and record:
            trace = {k: np.asarray(v) for k, v in batch_trace.items()}
            trace["instance"], trace["steps"] = (
                np.asarray(instance)[list(slots)],
                np.asarray(used)[list(slots)],
            )
        expected = np.arange(env.num_envs) % num_instances
        if not np.array_equal(np.asarray(instance), expected):
            raise FcgError(
                "eval env broke the protocol's contract: slot i must hold instance i % num_instances"
            )
        keep = np.arange(env.num_envs) // num_instances < attempts - b * per_batch  # no surplus attempts
        parts.append([np.asarray(x)[keep] for x in outcome])
        if progress is not None:
            progress(b + 1, batches)
    instance, success, pregrasp, used, start, near_pos, near_rot, near_gap = (
        np.concatenate([p[i] for p in parts]) for i in range(8)
    )
    return Attempts(
        instance.astype(int),
        success.astype(bool),
        pregrasp.astype(bool),
        used.astype(int),
        start.astype(int),
        near_pos.astype(float),
        near_rot.astype(float),
        near_gap.astype(float),
        trace,
    )
