"""Observation noise of the paper: Gaussian, redrawn every step, clipped at 3 sigma.

Positions and distances get sigma = 3 mm per coordinate; quaternions are rotated by a random small
rotation whose rotation vector has sigma = 5 degrees per axis (so they stay unit quaternions).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from fcg.env.math import axis_angle_to_quat, quat_mul


def clipped_normal(rng: jax.Array, shape, sigma: float, clip_sigma: float) -> jnp.ndarray:
    return sigma * jnp.clip(jax.random.normal(rng, shape), -clip_sigma, clip_sigma)


def noisy_position(rng: jax.Array, x: jnp.ndarray, sigma: float, clip_sigma: float) -> jnp.ndarray:
    """Add clipped Gaussian noise to every entry (positions, distances)."""
    return x + clipped_normal(rng, x.shape, sigma, clip_sigma)


def noisy_quat(rng: jax.Array, q: jnp.ndarray, sigma_rad: float, clip_sigma: float) -> jnp.ndarray:
    """Rotate ``q [..., 4]`` by a random rotation with clipped Gaussian rotation vector (world frame)."""
    rotvec = clipped_normal(rng, q.shape[:-1] + (3,), sigma_rad, clip_sigma)
    return quat_mul(axis_angle_to_quat(rotvec), q)
