"""Every env its own object in one compiled MJX model: stacked per-instance models settle like the
separate models, and the per-episode mass behaves like a model compiled with that mass."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from env_standin import random_hulls
from mujoco import mjx

from fcg.env.batching import instance_model, stack_models, with_object_mass
from fcg.errors import DatasetError


def _object_scene(hulls, density=1000.0):
    spec = mujoco.MjSpec()
    spec.option.timestep = 1 / 120
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    body = spec.worldbody.add_body(name="object", pos=[0, 0, 0.15])
    body.add_freejoint(name="object_free")
    for k, h in enumerate(hulls):
        spec.add_mesh(name=f"m{k}", uservert=np.asarray(h, np.float64).ravel().tolist())
        body.add_geom(
            name=f"object_hull_{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"m{k}", density=density
        )
    return spec.compile()


def _settle(model, data, steps=120):
    def body(d, _):
        return mjx.step(model, d), None

    return jax.lax.scan(body, data, None, length=steps)[0]


@pytest.fixture(scope="module")
def two_objects():
    flat = random_hulls(0, 2, 16, [0.06, 0.06, 0.02])  # low, wide
    tall = random_hulls(1, 2, 16, [0.05, 0.05, 0.05])  # round, taller
    return [_object_scene(flat), _object_scene(tall)]


def test_stack_finds_the_varying_fields(two_objects):
    _, axes, varying = stack_models(two_objects)
    assert "._impl.mesh_convex[0].vert" in varying and ".geom_size" in varying and ".body_mass" in varying
    assert axes.geom_size == 0 and axes.geom_friction is None


@pytest.mark.slow
def test_two_shapes_in_one_batch_settle_at_their_own_heights(two_objects):
    stacked, axes, _ = stack_models(two_objects)
    ref = []
    for m in two_objects:
        mx = mjx.put_model(m)
        ref.append(float(_settle(mx, mjx.make_data(mx)).qpos[2]))
    assert abs(ref[0] - ref[1]) > 0.01  # the shapes differ enough to tell apart

    ids = jnp.array([0, 1, 1, 0])
    data0 = mjx.make_data(mjx.put_model(two_objects[0]))

    def run(i):
        return _settle(instance_model(stacked, axes, i), data0).qpos[2]

    heights = np.asarray(jax.jit(jax.vmap(run))(ids))
    assert heights == pytest.approx([ref[0], ref[1], ref[1], ref[0]], abs=1e-4)


@pytest.mark.slow
def test_object_mass_matches_a_model_compiled_with_that_mass(two_objects):
    hulls = random_hulls(2, 2, 16, [0.04, 0.04, 0.04])
    light, heavy = _object_scene(hulls, 500.0), _object_scene(hulls, 3000.0)
    mx = mjx.put_model(light)
    body = mujoco.mj_name2id(light, mujoco.mjtObj.mjOBJ_BODY, "object")
    scaled = with_object_mass(mx, body, 0, jnp.float32(heavy.body_mass[body]))
    assert np.allclose(np.asarray(scaled.body_inertia[body]), heavy.body_inertia[body], rtol=1e-5)
    assert np.allclose(np.asarray(scaled.dof_M0), heavy.dof_M0, rtol=1e-4)
    assert np.allclose(np.asarray(scaled.body_invweight0[body]), heavy.body_invweight0[body], rtol=1e-4)

    # push sideways on a settled object: same response as the heavy model
    def pushed(model):
        d = _settle(model, mjx.make_data(model), 120)
        d = d.replace(xfrc_applied=d.xfrc_applied.at[body, 0].set(30.0))
        return np.asarray(_settle(model, d, 30).qpos[:3])

    assert pushed(scaled) == pytest.approx(pushed(mjx.put_model(heavy)), abs=2e-3)


def test_shape_mismatch_is_a_named_error():
    a = _object_scene(random_hulls(0, 2, 16, [0.05] * 3))
    b = _object_scene(random_hulls(0, 2, 20, [0.05] * 3))
    with pytest.raises(DatasetError, match="mug_7"):
        stack_models([a, b], ["drill_0", "mug_7"])
