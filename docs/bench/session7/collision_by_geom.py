"""Usage: python collision_by_geom.py DATASET STATES.npz (from grasp_states.py). mjx.collision cost per collision group type: the env's model (first instance), 256 copies of a
grasp state, with one class of geoms switched off at a time."""

import copy
import sys
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from fcg.config import load_config
from fcg.env.env import Env, load_split

z = np.load(sys.argv[2])  # grasp_states.py's -states.npz
cfg = load_config("paper-explicit", ["env.max_geom_pairs=12", "env.max_contact_points=48"])
inst = load_split(sys.argv[1], "all", cfg.dataset.categories)
env = Env(cfg, [i for i in inst if i.name == str(z["names"][0])], 1)
base = env.mj_model
names = [mujoco.mj_id2name(base, mujoco.mjtObj.mjOBJ_GEOM, i) or "" for i in range(base.ngeom)]
T = base.geom_type


def variant(off):
    m = copy.deepcopy(base)
    for g in off:
        m.geom_contype[g] = 0
        m.geom_conaffinity[g] = 0
    return m


caps = [i for i in range(base.ngeom) if T[i] == 3 and base.geom_contype[i]]
palm = [names.index("palm")]
table = [names.index("table")]
B = 256
for label, off in (
    ("all", []),
    ("no palm", palm),
    ("no capsules", caps),
    ("no table", table),
    ("capsules only (no palm, no table)", palm + table),
):
    m = variant(off)
    mx = mjx.put_model(m)
    d = mjx.make_data(m).replace(qpos=jnp.asarray(z["qpos"][0], jnp.float32))
    d = jax.jit(mjx.kinematics)(mx, d)
    d = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (B, *x.shape)), d)
    fn = jax.jit(jax.vmap(mjx.collision, in_axes=(None, 0)))
    out = jax.block_until_ready(fn(mx, d))
    ts = []
    for _rep in range(3):
        t0 = time.perf_counter()
        for _ in range(5):
            out = fn(mx, d)
        jax.block_until_ready(out)
        ts.append((time.perf_counter() - t0) / 5 * 1e3)
    print(
        f"{label:36s} slots {out._impl.contact.dist.shape[-1]:4d}  ms per call (256 envs) {min(ts):7.1f}",
        flush=True,
    )
