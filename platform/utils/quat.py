"""The quaternion basics, written once for numpy and JAX arrays alike; quaternions ``(w, x, y, z)``
(MuJoCo's order), on the last axis, broadcasting over leading axes.

Each function works in the namespace of its inputs: JAX arrays (and tracers, inside ``jit``) give
JAX results, anything else numpy. The env calls them through ``fcg.env.math``; the recorder and the
viewer through ``fcg.record.poses``, in float64 numpy and without importing JAX.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np


def array_namespace(*arrays) -> ModuleType:
    """``jax.numpy`` if any argument is a JAX array or tracer, else ``numpy`` (JAX is not imported
    for numpy inputs)."""
    for a in arrays:
        if type(a).__module__.startswith(("jax", "jaxlib")):
            import jax.numpy as jnp

            return jnp
    return np


def quat_mul(a, b):
    """Hamilton product ``a * b`` (rotate by b first, then by a)."""
    xp = array_namespace(a, b)
    a, b = xp.asarray(a), xp.asarray(b)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return xp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q):
    """Conjugate; the inverse of a unit quaternion."""
    xp = array_namespace(q)
    q = xp.asarray(q)
    return q * xp.asarray([1.0, -1.0, -1.0, -1.0], dtype=q.dtype if q.dtype.kind == "f" else None)


def quat_normalize(q):
    """Unit quaternion (a zero quaternion stays zero instead of becoming NaN)."""
    xp = array_namespace(q)
    q = xp.asarray(q)
    return q / xp.maximum(xp.linalg.norm(q, axis=-1, keepdims=True), 1e-12)


def quat_rotate(q, v):
    """Rotate vectors ``v [..., 3]`` by unit quaternions ``q [..., 4]`` (v' = q v q^-1, Rodrigues
    form, no matrices)."""
    xp = array_namespace(q, v)
    q, v = xp.asarray(q), xp.asarray(v)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * xp.cross(u, v)
    return v + w * t + xp.cross(u, t)
