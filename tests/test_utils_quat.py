"""``fcg.utils.quat``: one implementation for numpy (recorder, viewer) and JAX (env)."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

from fcg.utils import quat as Q


def _random_quats(n, seed):
    return Rotation.random(n, random_state=seed).as_quat(scalar_first=True)


def test_numpy_in_numpy_float64_out_equal_to_scipy():
    a, b = _random_quats(50, 0), _random_quats(50, 1)
    v = np.random.default_rng(2).normal(size=(50, 3))
    ab = Q.quat_mul(a, b)
    assert type(ab) is np.ndarray and ab.dtype == np.float64
    ref = (Rotation.from_quat(a, scalar_first=True) * Rotation.from_quat(b, scalar_first=True)).as_quat(
        scalar_first=True
    )
    np.testing.assert_allclose(ab * np.sign(ab[:, :1]), ref * np.sign(ref[:, :1]), atol=1e-12)
    np.testing.assert_allclose(
        Q.quat_rotate(a, v), Rotation.from_quat(a, scalar_first=True).apply(v), atol=1e-12
    )
    np.testing.assert_allclose(Q.quat_mul(a, Q.quat_conj(a)), np.tile([1.0, 0, 0, 0], (50, 1)), atol=1e-12)
    np.testing.assert_allclose(Q.quat_normalize(3.0 * a), a, atol=1e-12)
    assert np.all(Q.quat_normalize(np.zeros(4)) == 0)  # no NaN from a zero quaternion


def test_jax_in_jax_out_inside_jit_and_equal_to_numpy():
    a, b = _random_quats(8, 3), _random_quats(8, 4)
    got = jax.jit(lambda x, y: Q.quat_rotate(Q.quat_mul(x, Q.quat_conj(y)), jnp.ones(3)))(a, b)
    assert isinstance(got, jax.Array) and isinstance(Q.quat_mul(jnp.ones(4), [1.0, 0, 0, 0]), jax.Array)
    want = Q.quat_rotate(Q.quat_mul(a, Q.quat_conj(b)), np.ones(3))
    np.testing.assert_allclose(np.asarray(got), want, atol=1e-5)


def test_the_numpy_side_does_not_import_jax():
    code = "import sys, fcg.record.poses as p; p.compose([0, 0, 0], [1, 0, 0, 0], [1, 2, 3], [1, 0, 0, 0]); "
    code += "assert 'jax' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
