"""The CPU LAPACK deadlock guard of ``import fcg`` (platform/__init__.py, docs/performance.md).

jaxlib 0.10's batched LAPACK kernels split a batch over XLA's intra-op pool and block a pool
thread until the pieces finish; several such kernels at once on a 2-thread pool deadlock. Without
the guard the program below froze in 9 of 17 runs on the 2-core CPU (13 Dec 2026).
"""

from __future__ import annotations

import os
import subprocess
import sys
from importlib.metadata import version

import pytest

pytestmark = pytest.mark.skipif(not version("jaxlib").startswith("0.10."), reason="guard is for jaxlib 0.10")

# Four independent batched Choleskys in one jitted call, each big enough to be split (batch x
# n^3/3 FLOPs over the kernel's 2e5 threshold): 300 calls.
PROGRAM = """
import os
import fcg  # noqa: F401
import jax, jax.numpy as jnp
a = jax.random.normal(jax.random.PRNGKey(0), (4, 256, 24, 24))
spd = a @ jnp.swapaxes(a, -1, -2) + 24 * jnp.eye(24)
f = jax.jit(lambda m: sum(jax.scipy.linalg.cho_factor(m[i] * (1 + 0.01 * i))[0].sum() for i in range(4)))
for i in range(300):
    f(spd + i * 1e-3).block_until_ready()
names = [open(f"/proc/self/task/{t}/comm").read().strip() for t in os.listdir("/proc/self/task")]
print(os.environ["NPROC"], names.count("tf_XLAEigen"))
"""


def test_concurrent_batched_choleskys_finish_on_a_one_thread_pool():
    env = {k: v for k, v in os.environ.items() if k != "NPROC"}
    for _ in range(3):
        out = subprocess.run(
            [sys.executable, "-c", PROGRAM], capture_output=True, text=True, timeout=90, env=env
        )
        assert out.returncode == 0, out.stderr[-2000:]
        assert out.stdout.split()[-2:] == ["1", "1"], out.stdout  # NPROC=1 and one intra-op pool thread
