"""Evaluate a run's checkpoint with the paper's protocol and write its results."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from fcg.config import Config, load_config, preset_names, with_overrides
from fcg.dataset_tools.paths import dataset_hash, dataset_root
from fcg.errors import ConfigError, RunError
from fcg.evaluate.protocol import run_attempts
from fcg.evaluate.rollouts import write_rollouts
from fcg.evaluate.table import closest_results, split_results, start_results, write_results
from fcg.runs.registry import Registry, Run
from fcg.train import ppo
from fcg.train.checkpoint import list_checkpoints, load_checkpoint
from fcg.train.trainer import enable_compilation_cache, instance_categories, instance_names, make_env


def resolve_target(target: str, root: str | Path) -> tuple[Run, Path]:
    """A run (id, prefix, name, folder) -> its newest checkpoint; a checkpoint file -> its run."""
    path = Path(target)
    if path.is_file():
        run_dir = path.resolve().parent.parent
        if not (run_dir / "meta.json").exists():
            raise RunError(f"{path}: not inside a run's checkpoints/ folder")
        return Run(run_dir), path
    run = Registry(root).get(target)
    checkpoints = list_checkpoints(run.checkpoints)
    if not checkpoints:
        raise RunError(f"{run.checkpoints}: the run has no checkpoint to evaluate")
    return run, checkpoints[-1]


def check_dataset(run: Run, config: Config) -> None:
    """An exported policy names the dataset it was trained on: refuse to evaluate it on another
    one found by default (an explicit ``fcg eval --dataset`` is the way to test it elsewhere)."""
    expected = run.meta().get("dataset_hash")
    if not expected:
        return
    root = dataset_root(config.dataset)
    found = dataset_hash(root)
    if found != expected:
        state = f"has hash {found}" if found else "is not baked"
        raise RunError(
            f"{root}: {state}, the policy {run.path} was trained on dataset {expected}; bake it with "
            f"{_bake_command(config)} (same code version), or evaluate on another dataset on purpose "
            "with --dataset FOLDER"
        )


def _bake_command(config: Config) -> str:
    """The command that bakes the dataset ``config`` names: the first preset whose dataset has that
    name (the run's own preset may be another one's PPO over it)."""
    name = config.dataset.name
    for preset in dict.fromkeys([config.preset, *preset_names()]):
        try:
            if preset and load_config(preset).dataset.name == name:
                return f"`fcg dataset bake --preset {preset}`"
        except ConfigError:
            continue
    return f"`fcg dataset bake --name {name}` (the settings the policy's config.yaml records)"


def eval_env(config: Config, split: str):
    """The eval-mode env of ``split`` ('all': train and test objects in one env, one compile),
    with a whole number of slots per instance."""
    cfg = config.model_copy(deep=True)
    cfg.env.split = cfg.eval.split = split  # the toy env reads env.split, the MJX env eval.split
    env = make_env(cfg, "eval")
    if env.num_envs % env.num_instances:
        per = max(1, round(env.num_envs / env.num_instances))
        env = make_env(cfg, "eval", num_envs=per * env.num_instances)
    return env


def eval_suffix(results: dict[str, Any]) -> str:
    """What the files of an eval off the protocol or off the run's config carry, so that the
    protocol's own are kept: '-<stage name>' for another stage's starts, then '-<key>-<value>' for
    each ``--set`` override (``results-nominal-env.substeps-4.md``, ``eval-nominal-..._*.mcap``);
    '' for the protocol under the run's config."""
    stage = results["stage"]
    parts = [] if stage["protocol"] else [stage["name"]]
    parts += [re.sub(r"[^A-Za-z0-9._-]+", "-", text) for text in results.get("overrides", ())]
    return "".join(f"-{part}" for part in parts)


def deterministic_policy(
    config: Config, state: ppo.TrainState
) -> Callable[[jax.Array, jax.Array], jax.Array]:
    """The Gaussian policy's mean, clipped to the action range (the key is unused)."""
    policy = ppo.make_policy(config.ppo)
    return lambda obs, key: jnp.clip(policy.actor_mean(state.params, state.obs_stats, obs), -1.0, 1.0)


def load_policy_state(config: Config, env, checkpoint: Path) -> tuple[ppo.TrainState, dict[str, Any]]:
    template = jax.eval_shape(
        lambda: ppo.init_train_state(
            jax.random.PRNGKey(0), env.obs_size, env.privileged_obs_size, env.action_size, config.ppo
        )
    )
    state, meta = load_checkpoint(checkpoint, template)
    return jax.tree.map(jnp.asarray, state), meta


def evaluate_run(
    run: Run,
    checkpoint: Path,
    split: str = "all",
    attempts: int | None = None,
    seed: int = 0,
    progress: Callable[[str, int, int], None] | None = None,
    dataset: Path | None = None,
    num_envs: int | None = None,
    stage: int | None = None,
    overrides: list[str] | tuple[str, ...] = (),
) -> dict[str, Any]:
    """Run the protocol on the train and/or test objects; write ``eval/results.{json,md}``.

    ``dataset`` evaluates on another baked dataset than the run's (its own train/test split);
    the results name both datasets' hashes. ``num_envs`` replaces the run's ``eval.num_envs``
    (a policy trained on a GPU evaluated on a CPU); it does not change what is measured.
    ``stage`` starts the attempts from that curriculum stage's placements instead of the last
    stage's (the paper's protocol), e.g. 0 for a policy that has only learned the nominal start;
    its results go to ``eval/results-<stage name>.{json,md}`` so the protocol's table is kept.
    ``overrides`` (``--set k=v``) evaluate under other settings than the run's (e.g. the physics
    of ``env.substeps=4`` for a policy trained at 2); the results record them and their files'
    names carry them (``eval_suffix``)."""
    config = run.config() if not overrides else with_overrides(run.config(), overrides)
    if num_envs is not None:
        config.eval.num_envs = num_envs
    if dataset is None:
        check_dataset(run, config)
    else:
        config.dataset.root = str(dataset)
    enable_compilation_cache(run.path.parent)
    attempts = attempts or config.eval.attempts
    splits = ["train", "test"] if split == "all" else [split]
    stages = config.curriculum.stages
    last = len(stages) - 1  # full difficulty: rotations sampled as in training (the protocol)
    stage = last if stage is None else stage
    if not 0 <= stage <= last:
        raise ConfigError(f"--stage {stage}: the run's curriculum has stages 0..{last}")
    results: dict[str, Any] = {
        "run": run.id, "checkpoint": checkpoint.name, "representation": config.env.representation,
        "attempts_per_object": attempts, "episode_steps": config.eval.episode_steps, "confidence": 0.95,
        "interval_methods": {"table": "wald (normal approximation)", "also": "wilson score"}, "splits": {},
        "stage": {"index": stage, "name": stages[stage].name, "protocol": stage == last},
    }  # fmt: skip
    if overrides:
        results["overrides"] = list(overrides)
    root = dataset_root(config.dataset)
    data_hash = dataset_hash(root) if config.env.kind == "mjx" else ""  # the toy env has no dataset
    if config.env.kind == "mjx":
        results["dataset"] = {
            "root": str(root),
            "hash": data_hash,
            "trained_on": run.meta().get("dataset_hash"),
        }
    env = eval_env(config, split)
    state, meta = load_policy_state(config, env, checkpoint)
    results["env_steps"] = int(meta["env_steps"])
    outcome = run_attempts(
        env,
        deterministic_policy(config, state),
        jax.random.PRNGKey(seed),
        attempts,
        stage,
        getattr(env, "attempt_steps", env.episode_steps),  # explicit MJX: the test may run past it
        progress=None if progress is None else (lambda b, n: progress(split, b, n)),
        record=config.eval.record_rollouts if hasattr(env, "recording_model") else 0,
    )
    if outcome.trace is not None:
        meta = {"run_id": run.id, "checkpoint": checkpoint.name, "seed": seed, "dataset_hash": data_hash,
                "stage": stages[stage].name}  # fmt: skip
        paths = write_rollouts(env, outcome.trace, run.rollouts, meta, "eval" + eval_suffix(results))
        results["rollouts"] = [str(p.relative_to(run.path)) for p in paths]
    n, s = outcome.counts(env.num_instances)
    reached = np.bincount(outcome.instance, weights=outcome.pregrasp, minlength=env.num_instances)
    names, (categories, cat_index) = instance_names(env), instance_categories(env)
    sides = getattr(env, "start_sides", ()) if stages[stage].placement == "full" else ()
    for name in splits:  # an env of one split holds only that split's objects
        members = (
            np.flatnonzero(np.asarray(env.instance_splits) == name)
            if split == "all"
            else np.arange(len(names))
        )
        results["splits"][name] = split_results(
            n[members], s[members], int(reached[members].sum()), [names[i] for i in members],
            np.asarray(cat_index)[members], categories,
        )  # fmt: skip
        mine = np.isin(outcome.instance, members)
        results["splits"][name]["closest"] = closest_results(
            outcome.closest_pos[mine], outcome.closest_rot[mine], outcome.closest_gap[mine],
            np.asarray(cat_index)[outcome.instance[mine]], categories,
        )  # fmt: skip
        if sides:
            results["splits"][name]["by_start"] = start_results(
                outcome.success[mine], outcome.pregrasp[mine], outcome.start[mine], sides
            )
    write_results(run.eval_dir, results, "results" + eval_suffix(results))
    return results
