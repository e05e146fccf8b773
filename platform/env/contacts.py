"""Fidelity of MJX's contact caps: which penetrating contacts would ``env.max_geom_pairs`` and
``env.max_contact_points`` drop?

MJX culls in two places (``mujoco/mjx/_src/collision_driver.py``, 3.17): in each collision group
(one collision function, one pair of meshes, one condim) with more than ``max_geom_pairs`` pairs
it keeps the pairs nearest by bounding-sphere gap ``|x1 - x2| - r1 - r2`` (planes and height
fields are never culled), and then in each condim it keeps the ``max_contact_points`` contacts of
smallest distance. :func:`cap_losses` replays both culls on the contacts of an *uncapped* state,
so one uncapped rollout tells what any caps would have lost, without a run per setting.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

NO_PAIR_CULL = (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD)


@dataclasses.dataclass(frozen=True)
class SlotGroups:
    """Static facts of an uncapped model's contact slots (``d.contact.geom``, one row per slot)."""

    pair: np.ndarray  # (S,) index of the slot's geom pair among the model's pairs
    pair_geom: np.ndarray  # (P, 2) geom ids of each pair
    pair_group: np.ndarray  # (P,) collision group of each pair
    group_cullable: np.ndarray  # (G,) False for groups with a plane or height field
    slot_condim: np.ndarray  # (S,)


def slot_groups(m: mujoco.MjModel, slot_geom: np.ndarray) -> SlotGroups:
    """Group the slots as MJX does: by geom types, mesh ids and condim (priorities as in MuJoCo)."""
    slot_geom = np.asarray(slot_geom, int)
    pairs, slot_pair = np.unique(slot_geom, axis=0, return_inverse=True)
    keys = []  # (type 1, type 2, mesh 1, mesh 2, condim) per pair
    for g1, g2 in pairs:
        p1, p2 = m.geom_priority[g1], m.geom_priority[g2]
        condim = (
            m.geom_condim[g1]
            if p1 > p2
            else m.geom_condim[g2]
            if p2 > p1
            else max(m.geom_condim[g1], m.geom_condim[g2])
        )
        keys.append(
            (
                int(m.geom_type[g1]),
                int(m.geom_type[g2]),
                int(m.geom_dataid[g1]),
                int(m.geom_dataid[g2]),
                int(condim),
            )
        )
    unique_keys = sorted(set(keys))
    group = np.array([unique_keys.index(k) for k in keys])
    cullable = np.array([not ({k[0], k[1]} & {int(t) for t in NO_PAIR_CULL}) for k in unique_keys])
    slot_pair = slot_pair.reshape(-1)
    return SlotGroups(slot_pair, pairs, group, cullable, np.array([k[4] for k in keys])[slot_pair])


def cap_losses(
    groups: SlotGroups,
    dist: np.ndarray,
    margin: np.ndarray,
    geom_xpos: np.ndarray,
    geom_rbound: np.ndarray,
    max_geom_pairs: int,
    max_contact_points: int,
) -> dict[str, int]:
    """For one uncapped state: how many of its active contacts (``dist < margin``) the pair cull
    and then the point cull would drop. ``dist``, ``margin``: (S,) per slot; ``geom_xpos``: (ngeom,
    3); a cap of -1 keeps everything."""
    active = dist < margin
    kept_pair = np.ones(len(groups.pair_geom), bool)
    if max_geom_pairs > -1:
        g1, g2 = groups.pair_geom.T
        gap = np.linalg.norm(geom_xpos[g2] - geom_xpos[g1], axis=-1) - geom_rbound[g1] - geom_rbound[g2]
        for group in np.flatnonzero(groups.group_cullable):
            members = np.flatnonzero(groups.pair_group == group)
            if len(members) > max_geom_pairs:
                kept_pair[members] = False
                kept_pair[members[np.argsort(gap[members], kind="stable")[:max_geom_pairs]]] = True
    candidate = kept_pair[groups.pair]
    kept = candidate.copy()
    if max_contact_points > -1:
        for condim in np.unique(groups.slot_condim):
            slots = np.flatnonzero(candidate & (groups.slot_condim == condim))
            if len(slots) > max_contact_points:
                kept[slots] = False
                kept[slots[np.argsort(dist[slots], kind="stable")[:max_contact_points]]] = True
    return {
        "active": int(active.sum()),
        "dropped_by_pairs": int((active & ~candidate).sum()),
        "dropped_by_points": int((active & candidate & ~kept).sum()),
    }


def rollout_cap_losses(
    env, caps: list[tuple[int, int]], approach_steps: int, random_steps: int, seed: int = 0
) -> dict:
    """Replay ``caps`` (``(max_geom_pairs, max_contact_points)`` each) on the states of an
    *uncapped* eval-mode ``env``: (a) from the stage-1 start, the scripted approach to the grasp and
    the env's own close-and-lift test (the contact-richest states an episode has), (b) the last
    stage's placements under random actions (objects on their sides, hand against table and object).
    Returns, per trajectory set and per cap, the active contacts and what the caps would drop."""
    import jax
    import jax.numpy as jnp

    from fcg.env.scripted import grasp_approach_action

    if env.mode != "eval":
        raise ValueError("rollout_cap_losses needs an eval-mode env (its close-and-lift test)")
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    groups = None  # from the first stepped state: a reset's data has not run collision yet
    results = {}
    for label, stage, steps, scripted in (
        ("stage1_approach_close_lift", 0, approach_steps, True),
        ("last_stage_random", env.num_stages - 1, random_steps, False),
    ):
        state = reset(jax.random.PRNGKey(seed), stage)
        # MJX's broadphase radii: each env's own instance's (the hulls differ); eval slots keep theirs
        rbound = np.asarray(
            jax.vmap(env._model_of)(state.info["instance_id"], state.info["mass"]).geom_rbound
        )
        testing = jnp.zeros(env.num_envs, bool)
        keys = jax.random.split(jax.random.PRNGKey(seed + 1), steps)
        totals = {
            c: {"active": 0, "dropped_by_pairs": 0, "dropped_by_points": 0, "states_losing": 0} for c in caps
        }
        most_active, states = 0, 0
        for t in range(steps):
            noise = jax.random.uniform(keys[t], (env.num_envs, env.action_size), minval=-1.0, maxval=1.0)
            action = (
                jnp.where(testing[:, None], noise, grasp_approach_action(env, state)) if scripted else noise
            )
            state = step(state, action)
            testing = testing | (state.metrics["pregrasp"] > 0) if scripted else testing
            contact = state.data._impl.contact
            if groups is None:
                groups = slot_groups(env.mj_model, np.asarray(contact.geom)[0])
            dist, margin = np.asarray(contact.dist), np.asarray(contact.includemargin)
            xpos = np.asarray(state.data.geom_xpos)
            fresh = np.asarray(state.done)  # auto-reset: these hold a new episode's uncollided data
            for e in np.flatnonzero(~fresh):
                states += 1
                for c in caps:
                    loss = cap_losses(groups, dist[e], margin[e], xpos[e], rbound[e], *c)
                    for key, value in loss.items():
                        totals[c][key] += value
                    totals[c]["states_losing"] += (loss["dropped_by_pairs"] + loss["dropped_by_points"]) > 0
                most_active = max(most_active, loss["active"])  # the same for every cap
        results[label] = {
            "states": states,
            "slots": int(dist.shape[-1]),
            "max_active": most_active,
            "mean_active": totals[caps[0]]["active"] / states,
            "pregrasp_slots": int(np.asarray(testing).sum()),
            "caps": {f"{c[0]}/{c[1]}": totals[c] for c in caps},
        }
    return results
