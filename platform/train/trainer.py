"""The host loop around the jitted PPO update: curriculum, logging, progress, checkpoints, resume.

Everything heavy happens in ``ppo.make_update`` (one jitted call per update); this loop only
moves a few scalars per update to the host, feeds the curriculum scheduler, logs, draws the
progress display and writes checkpoints.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from fcg.config import CATEGORIES, Config
from fcg.dataset_tools.paths import dataset_hash, dataset_root
from fcg.errors import ConfigError, FcgError
from fcg.runs.metrics import truncate_metrics
from fcg.runs.registry import Run, device_description, now_iso
from fcg.train import exported, ppo
from fcg.train.checkpoint import check_fits, list_checkpoints, load_latest, optimiser_dropped, save_checkpoint
from fcg.train.curriculum import CurriculumScheduler
from fcg.train.devices import Placement, check_batch_divides, local_mesh
from fcg.utils.atomic import remove_temp_files


def env_factory(config: Config):
    """The constructor of the env ``config.env.kind`` names; FcgError if it is not available.

    The MJX env is ``fcg.env.make_env(config, num_envs=..., mode=...)``; ``mode='eval'`` asks for
    the evaluation protocol's behaviour (docs/training.md).
    """
    if config.env.kind == "toy":
        from fcg.train.toy import ToyReachEnv

        return lambda config, num_envs, mode: ToyReachEnv(config, num_envs, mode=mode)
    try:
        from fcg.env import make_env as make_mjx_env
    except ImportError:
        raise FcgError(
            "env.kind=mjx: the MJX env (fcg.env.make_env) is not in this checkout; "
            "train the trainer's test task with --preset toy or --set env.kind=toy"
        ) from None
    return make_mjx_env


def make_env(config: Config, mode: str = "train", num_envs: int | None = None):
    """The configured env batched over ``num_envs`` (default: ppo.num_envs or eval.num_envs)."""
    n = num_envs or (config.ppo.num_envs if mode == "train" else config.eval.num_envs)
    return env_factory(config)(config, num_envs=n, mode=mode)


def enable_compilation_cache(runs_root: str | Path) -> Path:
    """Persistent XLA cache: ``$FCG_HOME/jax-cache`` if FCG_HOME is set, else ``<runs_root>/.jax-cache``.

    A restarted or resumed process then loads its compiled update instead of compiling again.
    """
    home = os.environ.get("FCG_HOME")
    folder = Path(home) / "jax-cache" if home else Path(runs_root) / ".jax-cache"
    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    return folder


def warn_grip_palm(data_root: Path, palm: str, console: Console) -> None:
    """Warn when the dataset's grasps were checked with another palm collision shape than the run's:
    a grasp that holds with one palm may not with the other (docs/dataset.md, "Grip check")."""
    from fcg.dataset_tools.manifest import grip_palms

    palms = grip_palms(data_root)
    if palms and palms != {palm}:
        console.print(
            f"[yellow]warning: the grasps of {data_root} were checked with the {'/'.join(sorted(palms))} "
            f"palm, this run collides with the {palm} palm (re-bake with --set robot.palm_collision={palm})[/yellow]"
        )


def instance_names(env) -> list[str]:
    """Names of the env's instances: ``env.instance_names``, else ``env.instances[i].name``."""
    if hasattr(env, "instance_names"):
        return list(env.instance_names)
    instances = getattr(env, "instances", None)
    if instances is not None:
        return [getattr(inst, "name", f"instance_{i}") for i, inst in enumerate(instances)]
    return [f"instance_{i}" for i in range(env.num_instances)]


def instance_categories(env) -> tuple[list[str], np.ndarray]:
    """(category names, category index of every instance): ``env.categories`` (default
    ``fcg.config.CATEGORIES``) and ``env.instance_category`` (or ``env.category_of``)."""
    index = getattr(env, "instance_category", getattr(env, "category_of", None))
    if index is None:
        return ["all"], np.zeros(env.num_instances, int)
    return list(getattr(env, "categories", CATEGORIES)), np.asarray(index)


@dataclass
class _Window:
    """Sums over the updates since the last log line."""

    num_instances: int
    updates: int = 0
    episodes: np.ndarray = field(init=False)
    successes: np.ndarray = field(init=False)
    return_sum: float = 0.0
    length_sum: float = 0.0
    metric_sums: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.episodes = np.zeros(self.num_instances)
        self.successes = np.zeros(self.num_instances)

    def add(self, stats: dict[str, Any]) -> None:
        self.updates += 1
        self.episodes += stats["instance_episodes"]
        self.successes += stats["instance_successes"]
        self.return_sum += float(stats["episode_return_sum"])
        self.length_sum += float(stats["episode_length_sum"])
        for key, value in stats["metrics"].items():
            self.metric_sums[key] = self.metric_sums.get(key, 0.0) + float(value)


STAGE_CHECKPOINTS = "stage-checkpoints"  # <run>/stage-checkpoints/ckpt-*.npz: one per stage advance


def metric_name(key: str) -> str:
    """The logged name of an env metric: reward terms as ``reward/<term>`` (the env may name them
    ``reward/<term>`` or ``<term>`` with an ``r_`` prefix), everything else as ``env/<key>``."""
    if key.startswith("reward/"):
        return key
    return "reward/" + key if key.startswith("r_") else "env/" + key


def summarize(
    window: _Window, stats: dict[str, Any], env, scheduler: CurriculumScheduler
) -> dict[str, float]:
    """The metrics of one log line: success overall, per category and per instance (episodes that
    ended since the last line), curriculum, reward terms (``reward/<term>``: per-step mean of the
    env's scaled term), other env metrics (``env/<key>``), losses of the last update."""
    out: dict[str, float] = {}
    episodes, successes = window.episodes, window.successes
    total = episodes.sum()
    if total > 0:
        out["train/success"] = successes.sum() / total
        out["train/episode_return"] = window.return_sum / total
        out["train/episode_length"] = window.length_sum / total
    out["train/episodes"] = total
    categories, cat_index = instance_categories(env)
    for c, name in enumerate(categories):
        mask = cat_index == c
        if episodes[mask].sum() > 0:
            out[f"train/success/{name}"] = successes[mask].sum() / episodes[mask].sum()
    for i, name in enumerate(instance_names(env)):
        if episodes[i] > 0:
            out[f"train/success_instance/{name}"] = successes[i] / episodes[i]
    out["curriculum/stage"] = scheduler.stage
    window_rates = scheduler.window_success()
    if np.isfinite(window_rates).any():
        out["curriculum/min_instance_success"] = float(np.nanmin(window_rates))
    window_episodes, window_successes = scheduler.window_counts()
    if window_episodes.sum() > 0:  # pooled over every instance's recent episodes: steadier than train/success
        out["curriculum/window_success"] = float(window_successes.sum() / window_episodes.sum())
        out["curriculum/window_episodes"] = float(window_episodes.sum())  # how far to trust it
    for key, value in window.metric_sums.items():
        if key == "success":
            continue
        out[metric_name(key)] = value / window.updates
    for key, value in stats.items():
        if key.startswith("loss/"):
            out[key] = float(value)
    out["train/lr"] = float(stats["lr"])
    out["train/action_std"] = float(stats["action_std"])
    out["train/value_mean"] = float(stats["value_mean"])
    return out


class _Stopwatch:
    """Named laps of wall time, in seconds (``str``: ``env 5.2 s, state 2.0 s, ...``)."""

    def __init__(self):
        self.laps: dict[str, float] = {}
        self._last = time.monotonic()

    def lap(self, name: str) -> None:
        now = time.monotonic()
        self.laps[name] = round(now - self._last, 2)
        self._last = now

    def __str__(self) -> str:
        return ", ".join(f"{name} {seconds:.1f} s" for name, seconds in self.laps.items())


@dataclass
class TrainResult:
    env_steps: int
    updates: int
    total_updates: int
    stage: int
    wall_time: float
    checkpoint: Path | None
    last_metrics: dict[str, float]

    @property
    def complete(self) -> bool:
        return self.updates >= self.total_updates


def train(
    run: Run,
    config: Config,
    *,
    resume: bool = False,
    stop_after_updates: int | None = None,
    time_limit_s: float | None = None,
    console: Console | None = None,
    show_progress: bool = True,
    devices: int | None = None,
) -> TrainResult:
    """Train (or continue) ``run`` until ``ppo.total_env_steps``, a time limit or an update budget.

    ``stop_after_updates`` and ``time_limit_s`` end this process early with a checkpoint, so a run
    can be split over several processes; ``resume=True`` continues from the newest readable
    checkpoint. Ctrl-C / SIGTERM also writes a checkpoint before the exception propagates.
    ``devices``: how many local devices share the env batch (default: all; ``devices.py``); the
    result is the one-device result for the same global batch, and checkpoints hold gathered
    arrays, so a run may resume on another device count.
    """
    console = console or Console()
    cfg = config.ppo
    mesh = local_mesh(devices)
    try:
        check_batch_divides(cfg.num_envs, cfg.rollout_steps, cfg.num_minibatches, mesh.size)
    except ConfigError as exc:
        if devices is not None:
            raise
        raise ConfigError(f"{exc} (all local devices by default: choose a count with --devices)") from None
    xla_cache = enable_compilation_cache(run.path.parent)
    startup = _Stopwatch()  # where a process's time goes before the first update (GPU calls' figure)
    env = make_env(config, "train")
    startup.lap("env")
    data_root = dataset_root(config.dataset)
    data_hash = dataset_hash(data_root) if config.env.kind == "mjx" else None
    trained_on = run.meta().get("dataset_hash")
    if resume and trained_on and data_hash != trained_on:
        console.print(
            f"[yellow]warning: {data_root} has hash {data_hash}, the run trained on "
            f"{trained_on} until now: it continues on the changed dataset[/yellow]"
        )
    if config.env.kind == "mjx":
        warn_grip_palm(data_root, config.robot.palm_collision, console)
    run.update_meta(device=device_description(), devices=mesh.size, dataset_hash=data_hash)
    steps_per_update = cfg.num_envs * cfg.rollout_steps
    total_updates = math.ceil(cfg.total_env_steps / steps_per_update)
    seed_key = jax.random.PRNGKey(config.seed)
    k_init, k_env = jax.random.split(seed_key)
    placement = Placement(mesh, cfg.num_envs)
    state = placement.init_state(env, cfg, k_init)
    scheduler = CurriculumScheduler(config.curriculum, env.num_instances)
    update, wall_offset, checkpoint_path, warmup_left = 0, 0.0, None, 0
    if resume:
        remove_temp_files(run.checkpoints)  # a checkpoint write the kill cut short
    if resume and not list_checkpoints(run.checkpoints):  # killed before its first checkpoint
        console.print("[yellow]warning: no checkpoint yet: starting the run over[/yellow]")
        truncate_metrics(run.path, -1)
        resume = False
    if resume:
        state, meta, checkpoint_path = load_latest(
            run.checkpoints, state, warn=lambda msg: console.print(f"[yellow]warning: {msg}[/yellow]")
        )
        state = placement.put_state(state)
        check_fits(meta, checkpoint_path, steps_per_update, len(config.curriculum.stages), env.num_instances)
        scheduler.load_state_dict(meta["curriculum"])
        update, wall_offset = int(meta["update"]), float(meta["wall_time"])
        truncate_metrics(run.path, int(meta["env_steps"]))
        k_env = jax.random.fold_in(k_env, update)  # fresh episodes, not a replay of the first ones
        console.print(
            f"resumed from {checkpoint_path.name}: update {update}/{total_updates}, "
            f"{int(meta['env_steps']):,} env steps, stage {scheduler.stage}"
        )
        if optimiser_dropped(meta) and cfg.moment_warmup_updates:  # an export's (a fork of it)
            state = state._replace(opt_state=placement.put_state(ppo.make_optimizer(cfg).init(state.params)))
            warmup_left = cfg.moment_warmup_updates
            console.print(
                f"{checkpoint_path.name} holds no Adam moments: a fresh Adam estimates them over "
                f"{warmup_left} updates whose parameter changes are undone (ppo.moment_warmup_updates)"
            )
    startup.lap("state")  # the dataset hash, the network init and, resuming, the checkpoint
    carry = jax.block_until_ready(placement.start_carry(env, k_env, scheduler.stage))
    startup.lap("first reset")
    update_fn = placement.jit_update(env, cfg, config.env.privileged_critic)
    shared = placement.put_state(env.shared_arrays())

    def save(reason: str, folder: Path | None = None, keep: int | None = None) -> Path:
        meta = {
            "run_id": run.id, "update": update, "total_updates": total_updates,
            "env_steps": update * steps_per_update, "wall_time": wall_offset + time.monotonic() - t_start,
            "curriculum": scheduler.state_dict(), "seed": config.seed, "time": now_iso(), "reason": reason,
        }  # fmt: skip
        folder, keep = folder or run.checkpoints, keep or config.logging.keep_checkpoints
        return save_checkpoint(folder, jax.device_get(state), meta, keep)

    t_start = time.monotonic()  # the time limit and wall time count the trace and compile
    if not placement.sharded:  # a later process loads the traced update (exported.py)
        key = exported.update_key(config, data_hash, (state, carry, shared))
        update_fn = exported.warm_update(
            update_fn, (state, carry, shared), xla_cache / "exported", key, console.print
        )
    startup.lap("update trace or load")
    console.print(f"startup: {startup}")
    run.update_meta(startup_s=startup.laps)
    last_checkpoint_time = t_start
    window = _Window(env.num_instances)
    last_metrics: dict[str, float] = {}
    last_log_time, last_log_update = t_start, update
    updates_this_process = 0
    progress = Progress(
        TextColumn("[bold]train[/bold]"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
        TextColumn("{task.fields[info]}"), console=console, disable=not show_progress, transient=False,
    )  # fmt: skip
    with run.metrics_writer(tensorboard=config.logging.tensorboard) as writer, progress:
        task = progress.add_task("train", total=total_updates, completed=update, info="compiling...")
        try:
            while update < total_updates:
                before = state if warmup_left else None  # only the warm-up keeps the old state alive
                state, carry, stats = update_fn(state, carry, jnp.float32(update / total_updates), shared)
                if before is not None:  # keep the moments (and what the normalisers saw), not the steps
                    state, warmup_left = state._replace(params=before.params, lr=before.lr), warmup_left - 1
                stats = jax.device_get(stats)
                update += 1
                updates_this_process += 1
                if updates_this_process == 1:  # its compile or the compiled program's load, and one update
                    startup.lap("first update")
                    progress.console.print(f"first update: {startup.laps['first update']:.1f} s")
                    run.update_meta(startup_s=startup.laps)
                window.add(stats)
                env_steps = update * steps_per_update
                wall = wall_offset + time.monotonic() - t_start
                if scheduler.record(stats["instance_episodes"], stats["instance_successes"]):
                    behind = [instance_names(env)[i] for i in scheduler.advanced_without]
                    writer.log(
                        env_steps,
                        {"event": "curriculum_advance", "curriculum/stage": scheduler.stage,
                         "curriculum/stage_name": scheduler.stage_config.name,
                         "curriculum/advanced_without": behind},
                        wall,
                    )  # fmt: skip
                    progress.console.print(
                        f"curriculum: stage {scheduler.stage - 1} -> {scheduler.stage} "
                        f"({scheduler.stage_config.name}) at {env_steps:,} env steps"
                        + (
                            f", {len(behind)} instances below the threshold: {', '.join(behind)}"
                            if behind
                            else ""
                        )
                    )
                    carry = placement.put_carry(ppo.set_stage(carry, scheduler.stage))
                    # the policy that passed the stage, kept whatever logging.keep_checkpoints says
                    # (later stages can unlearn it: GPU run 5's reach skill after its lift stage)
                    kept = save("stage passed", run.path / STAGE_CHECKPOINTS, keep=scheduler.num_stages)
                    progress.console.print(f"kept {kept.relative_to(run.path)} (fcg eval / runs export it)")
                last = update == total_updates
                if updates_this_process == 1:  # the first update compiled: keep it out of steps/s
                    last_log_time, last_log_update = time.monotonic(), update
                if update % config.logging.log_every_updates == 0 or last:
                    now = time.monotonic()
                    metrics = summarize(window, stats, env, scheduler)
                    if update > last_log_update:
                        metrics["perf/steps_per_s"] = (
                            (update - last_log_update) * steps_per_update / (now - last_log_time)
                        )
                    writer.log(env_steps, metrics, wall)
                    last_metrics = metrics
                    window = _Window(env.num_instances)
                    last_log_time, last_log_update = now, update
                    categories = " ".join(
                        f"{k.split('/')[-1]} {100 * v:.0f}%"
                        for k, v in metrics.items()
                        if k.startswith("train/success/")
                    )
                    info = (
                        f"{env_steps:,} steps | {metrics.get('perf/steps_per_s', 0):,.0f} steps/s | "
                        f"stage {scheduler.stage} | success {100 * metrics.get('train/success', 0):.0f}% "
                        f"({categories})"
                    )
                    progress.update(task, completed=update, info=info)
                    # a log file (not a terminal): rich draws the bar only at the end
                    if show_progress and not console.is_terminal:
                        console.print(f"update {update}/{total_updates}: {info}")
                else:
                    progress.update(task, completed=update)
                out_of_budget = (
                    stop_after_updates is not None and updates_this_process >= stop_after_updates
                ) or (time_limit_s is not None and time.monotonic() - t_start >= time_limit_s)
                due = time.monotonic() - last_checkpoint_time >= 60 * config.logging.checkpoint_every_min
                if last or out_of_budget or due:
                    checkpoint_path = save("end" if last else "budget" if out_of_budget else "periodic")
                    last_checkpoint_time = time.monotonic()
                if out_of_budget:
                    break
        except KeyboardInterrupt:
            if update > 0:
                checkpoint_path = save("interrupted")
                progress.console.print(f"interrupted: checkpoint {checkpoint_path.name} written")
            raise
    return TrainResult(
        env_steps=update * steps_per_update, updates=update, total_updates=total_updates,
        stage=scheduler.stage, wall_time=wall_offset + time.monotonic() - t_start,
        checkpoint=checkpoint_path, last_metrics=last_metrics,
    )  # fmt: skip
