"""``fcg.env.make_env``: the trainer's entry point builds the MJX env over a baked dataset split."""

import jax
import numpy as np
import pytest

from fcg.config import load_config
from fcg.errors import FcgError


@pytest.fixture(scope="module")
def config(smoke_dataset):
    return smoke_dataset


def test_make_env_builds_the_robot_env_over_the_split(config):
    from fcg.env import make_env

    env = make_env(config, num_envs=4)
    assert env.num_envs == 4 and env.action_size == 11
    assert env.obs_size == 57  # explicit representation (SPEC.md)
    assert sorted(i.category for i in env.instances) == ["drill", "mug", "spray_bottle"]
    assert env.episode_steps == config.env.episode_steps and env.mode == "train"
    # built on the host, then every array on the default device, uncommitted (as eager ops make
    # them), and MJX's static NumPy model fields left NumPy
    arrays = [x for v in vars(env).values() for x in jax.tree.leaves(v) if isinstance(x, jax.Array)]
    assert len(arrays) > 100 and env.model.geom_type.__class__ is np.ndarray
    assert all(x.devices() == {jax.devices()[0]} and not x.committed for x in arrays)


def test_make_env_eval_mode_uses_the_eval_split_and_step_limit(config):
    from fcg.env import make_env

    cfg = config.model_copy(deep=True)
    cfg.env.split, cfg.eval.split = "test", "train"  # the bake has no test instances
    env = make_env(cfg, num_envs=6, mode="eval")
    assert env.mode == "eval" and env.episode_steps == cfg.eval.episode_steps == 300
    assert env.initial_stage == env.num_stages - 1
    assert env.attempt_steps == 300 + cfg.eval.close_steps + cfg.eval.lift_steps  # the test may outlast it
    cfg.eval.split = "test"
    with pytest.raises(FcgError, match="no instances of split 'test'"):
        make_env(cfg, num_envs=6, mode="eval")


def test_make_env_refuses_what_it_cannot_do(config, tmp_path):
    from fcg.env import make_env

    with pytest.raises(FcgError, match="env mode 'replay'"):
        make_env(config, num_envs=4, mode="replay")
    missing = load_config("smoke", [f"dataset.root={tmp_path / 'nothing'}"])
    with pytest.raises(FcgError, match="no dataset there"):
        make_env(missing, num_envs=4)


def test_convex_fields_pad_by_repeating_entries():
    import numpy as np

    from fcg.env.batching import _pad_convex

    a = np.arange(2 * 3 * 3, dtype=float).reshape(2, 3, 3)  # 2 triangles
    b = np.arange(3 * 4 * 3, dtype=float).reshape(3, 4, 3)  # 3 quads (merged coplanar faces)
    pa, pb = _pad_convex([a, b])
    assert pa.shape == pb.shape == (3, 4, 3)
    np.testing.assert_array_equal(pb, b)
    np.testing.assert_array_equal(pa[:2, :3], a)
    np.testing.assert_array_equal(pa[:2, 3], a[:, 2])  # polygon padded with its last vertex
    np.testing.assert_array_equal(pa[2], pa[1])  # face padded with the last face
