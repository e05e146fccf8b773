"""The exported PPO update (fcg.train.exported): a later process runs the traced update from disk."""

import jax
import jax.numpy as jnp
import numpy as np
from rich.console import Console

from fcg.config import load_config
from fcg.runs.registry import Registry
from fcg.train import exported, ppo
from fcg.train.devices import Placement, local_mesh
from fcg.train.trainer import make_env, train


def _learner(*sets):
    config = load_config("toy", ["ppo.num_envs=16", "ppo.rollout_steps=4", *sets])
    env = make_env(config, "train")
    placement = Placement(local_mesh(1), config.ppo.num_envs)
    state = placement.init_state(env, config.ppo, jax.random.PRNGKey(0))
    carry = placement.start_carry(env, jax.random.PRNGKey(1), 0)
    return config, env, state, carry


def _counting_update(env, config, traces: list):
    update = Placement(local_mesh(1), config.ppo.num_envs).jit_update(
        env, config.ppo, config.env.privileged_critic
    )

    def counted(state, carry, progress, shared):
        traces.append(1)  # runs only while JAX traces
        return update(state, carry, progress, shared)

    return jax.jit(counted)


def _two_updates(run, state, carry, shared):
    state, carry, first = run(state, carry, jnp.float32(0), shared)
    state, carry, second = run(state, carry, jnp.float32(0.5), shared)
    return jax.tree.leaves((state, carry, first, second))


def test_a_second_start_runs_the_exported_update_without_tracing_it(tmp_path):
    config, env, state, carry = _learner()
    example = (state, carry, env.shared_arrays())
    key = exported.update_key(config, None, example)
    plain = _two_updates(_counting_update(env, config, []), *example)

    traces, logs = [], []
    run = exported.warm_update(_counting_update(env, config, traces), example, tmp_path, key, logs.append)
    assert traces == [1] and (tmp_path / f"{key}.jaxexport").is_file() and "exported to" in logs[-1]
    first = _two_updates(run, *example)

    traces, logs = [], []
    run = exported.warm_update(_counting_update(env, config, traces), example, tmp_path, key, logs.append)
    loaded = _two_updates(run, *example)
    assert traces == [] and "not traced" in logs[-1]
    for a, b, c in zip(plain, first, loaded, strict=True):
        np.testing.assert_array_equal(b, c)  # the same program: bit for bit
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)  # against the plain jit


def test_an_unreadable_export_is_traced_again_and_replaced(tmp_path):
    config, env, state, carry = _learner()
    path = tmp_path / "k.jaxexport"
    path.write_bytes(b"half a file")
    example = (state, carry, env.shared_arrays())
    traces, logs = [], []
    run = exported.warm_update(_counting_update(env, config, traces), example, tmp_path, "k", logs.append)
    assert "cannot be read" in logs[0] and traces == [1] and path.stat().st_size > 1000
    _two_updates(run, *example)
    again = []
    exported.warm_update(_counting_update(env, config, again), example, tmp_path, "k", logs.append)
    assert again == [] and "not traced" in logs[-1]


def test_an_update_that_cannot_be_exported_stays_the_plain_jit(tmp_path):
    """A host callback has no serialized form: the update runs as jitted, and the log says so."""
    config, env, state, carry = _learner()
    update = ppo.make_update(env, config.ppo, config.env.privileged_critic)
    seen = []

    def with_callback(state, carry, progress, shared):
        jax.debug.callback(seen.append, progress)
        return update(state, carry, progress)

    jitted = jax.jit(with_callback)
    logs = []
    run = exported.warm_update(jitted, (state, carry, {}), tmp_path, "k", logs.append)
    assert run is jitted and "not exported" in logs[0] and not list(tmp_path.iterdir())
    run(state, carry, jnp.float32(0.25), {})
    jax.effects_barrier()
    assert seen == [0.25]


def test_the_key_follows_what_the_trace_depends_on():
    config, _, state, carry = _learner()
    example = (state, carry, {})
    key = exported.update_key(config, "abc", example)
    same = load_config("toy", ["ppo.num_envs=16", "ppo.rollout_steps=4", "logging.log_every_updates=1",
                               "dataset.root=/elsewhere", "ppo.total_env_steps=123456", "seed=7"])  # fmt: skip
    assert exported.update_key(same, "abc", example) == key
    assert exported.update_key(config, "abd", example) != key  # another dataset
    lr = load_config("toy", ["ppo.num_envs=16", "ppo.rollout_steps=4", "ppo.learning_rate=1e-3"])
    assert exported.update_key(lr, "abc", example) != key
    *_, wide_carry = _learner("ppo.num_envs=32")
    assert exported.update_key(config, "abc", (state, wide_carry, {})) != key  # other shapes
    grid = {"sdf": jnp.zeros((2, 4, 4, 4))}
    assert exported.update_key(config, "abc", (state, carry, grid)) != key


def test_a_resumed_run_loads_the_update_its_first_process_exported(tmp_path):
    config = load_config("toy", [f"logging.runs_root={tmp_path}", "logging.tensorboard=false",
                                 "ppo.num_envs=16", "ppo.rollout_steps=4"])  # fmt: skip
    run = Registry(tmp_path).create(config, name="warm")
    first, second = Console(record=True, width=300), Console(record=True, width=300)
    train(run, config, stop_after_updates=2, console=first, show_progress=False)
    result = train(run, config, resume=True, stop_after_updates=2, console=second, show_progress=False)
    assert "exported to" in first.export_text() and "not traced" in second.export_text()
    assert result.updates == 4


def test_the_first_reset_of_a_later_stage_is_the_same_program(monkeypatch):
    """The stage is an argument of the jitted reset: a resume after a curriculum advance finds the
    reset that the first process compiled in the persistent cache (a constant stage made another
    program, compiled again: 18 s of an H100 call)."""
    config = load_config("toy", ["ppo.num_envs=16", "ppo.rollout_steps=4"])
    env = make_env(config, "train")
    placement = Placement(local_mesh(1), config.ppo.num_envs)
    programs: list[str] = []
    jit = jax.jit

    def recording_jit(fn, **kwargs):
        jitted = jit(fn, **kwargs)

        def call(*args):
            programs.append(jitted.lower(*args).as_text())
            return jitted(*args)

        return call

    monkeypatch.setattr(jax, "jit", recording_jit)
    first = placement.start_carry(env, jax.random.PRNGKey(1), 0)
    later = placement.start_carry(env, jax.random.PRNGKey(1), 1)
    assert len(programs) == 2 and programs[0] == programs[1]
    assert int(first.env_state.info["stage"][0]) == 0 and int(later.env_state.info["stage"][0]) == 1
