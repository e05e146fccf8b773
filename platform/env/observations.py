"""The paper's observation s = [h, o, g] (SPEC.md): 57 numbers (explicit) or 52 (constraint).

Noise model (paper: 3 mm on positions and distances, 5 degrees on rotations, redrawn every step,
clipped at 3 sigma, none on the category and the target): the sensed quantities are the world
hand pose, the world object pose, the actuated joint angles (5 degrees: they are rotations) and the
10 SDF distances. Everything derived from them (hand pose in the object frame, bounding-box
corners) is computed from the noisy values, as a real perception pipeline would. Quaternions are
given with w >= 0 (q and -q are one rotation).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from fcg.env.math import point_from_frame, pose_in_frame, quat_canonical
from fcg.env.noise import noisy_position, noisy_quat


class ObsInputs(NamedTuple):
    """Noise-free quantities one env's observation is made of (world frame unless named)."""

    hand_pos: jnp.ndarray  # [3]
    hand_quat: jnp.ndarray  # [4]
    hand_joints: jnp.ndarray  # [5] actuated joints, docs/architecture.md order
    obj_pos: jnp.ndarray  # [3]
    obj_quat: jnp.ndarray  # [4]
    bbox_min: jnp.ndarray  # [3] object frame
    bbox_max: jnp.ndarray  # [3] object frame
    point_sdf: jnp.ndarray  # [10] signed distances: 5 fingertips then 5 finger middles
    category: jnp.ndarray  # [C] one-hot
    target: jnp.ndarray  # [12] explicit (g_p^O, g_r^O, g_j) or [7] constraint (g_ifp^O, g_r^O)


def layout(representation: str, num_categories: int = 3) -> list[tuple[str, int]]:
    """(name, size) of every block, in observation order."""
    target = (
        [("target_hand_pos_obj", 3), ("target_hand_quat_obj", 4), ("target_joints", 5)]
        if representation == "explicit"
        else [("target_index_tip_obj", 3), ("target_hand_quat_obj", 4)]
    )
    return [
        ("hand_pos", 3),
        ("hand_quat", 4),
        ("hand_joints", 5),
        ("hand_pos_obj", 3),
        ("hand_quat_obj", 4),
        ("obj_pos", 3),
        ("obj_quat", 4),
        ("bbox_corner_min", 3),
        ("bbox_corner_max", 3),
        ("point_sdf", 10),
        ("category", num_categories),
        *target,
    ]


def obs_size(representation: str, num_categories: int = 3) -> int:
    return sum(size for _, size in layout(representation, num_categories))


# the critic's inputs beyond the clean obs (Env._observe): object velocity (6), mass, clearance
PRIVILEGED_EXTRA = 8


def privileged_obs_size(representation: str, num_categories: int = 3) -> int:
    """Size of the critic's (asymmetric) observation: the noise-free obs and ``PRIVILEGED_EXTRA``."""
    return obs_size(representation, num_categories) + PRIVILEGED_EXTRA


def assemble(x: ObsInputs) -> jnp.ndarray:
    """Concatenate in :func:`layout` order (no noise)."""
    hand_pos_obj, hand_quat_obj = pose_in_frame(x.obj_pos, x.obj_quat, x.hand_pos, x.hand_quat)
    corner_min = point_from_frame(x.obj_pos, x.obj_quat, x.bbox_min)
    corner_max = point_from_frame(x.obj_pos, x.obj_quat, x.bbox_max)
    return jnp.concatenate(
        [
            x.hand_pos,
            quat_canonical(x.hand_quat),
            x.hand_joints,
            hand_pos_obj,
            quat_canonical(hand_quat_obj),
            x.obj_pos,
            quat_canonical(x.obj_quat),
            corner_min,
            corner_max,
            x.point_sdf,
            x.category,
            x.target,
        ]
    )


def add_noise(
    rng: jax.Array, x: ObsInputs, position_sigma: float, rotation_sigma_deg: float, clip_sigma: float
):
    """The sensed quantities with the paper's noise; category and target untouched."""
    keys = jax.random.split(rng, 6)
    rot = math.radians(rotation_sigma_deg)
    return x._replace(
        hand_pos=noisy_position(keys[0], x.hand_pos, position_sigma, clip_sigma),
        hand_quat=noisy_quat(keys[1], x.hand_quat, rot, clip_sigma),
        hand_joints=noisy_position(keys[2], x.hand_joints, rot, clip_sigma),
        obj_pos=noisy_position(keys[3], x.obj_pos, position_sigma, clip_sigma),
        obj_quat=noisy_quat(keys[4], x.obj_quat, rot, clip_sigma),
        point_sdf=noisy_position(keys[5], x.point_sdf, position_sigma, clip_sigma),
    )


def observe(rng: jax.Array, x: ObsInputs, noise) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(policy_obs, clean_obs)``; ``noise`` is a :class:`fcg.config.NoiseConfig`."""
    clean = assemble(x)
    if not noise.enabled:
        return clean, clean
    noisy = assemble(add_noise(rng, x, noise.position_sigma, noise.rotation_sigma_deg, noise.clip_sigma))
    return noisy, clean
