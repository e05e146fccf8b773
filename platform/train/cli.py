"""``fcg train`` and ``fcg sweep``: resolve the configuration, create (or resume) runs, train."""

from __future__ import annotations

import shlex
import socket

import typer
from rich.console import Console
from rich.syntax import Syntax

from fcg.config import Config, load_config, preset_names, to_yaml
from fcg.errors import ConfigError, RunError
from fcg.runs.registry import Registry, Run, is_stale

console = Console()

RootOption = typer.Option(None, "--root", envvar="FCG_RUNS", help="runs folder (default: logging.runs_root)")


def _tags(text: str | None) -> list[str]:
    return [t.strip() for t in (text or "").split(",") if t.strip()]


DevicesOption = typer.Option(
    None, "--devices", help="local devices sharing the env batch (default: all; ppo.num_envs must divide)"
)


def prepare_devices(config: Config, devices: int | None) -> None:
    """Check ``--devices`` against the batch before a run folder exists, and on a CPU ask JAX for
    that many host devices (docs/training.md, "Multi-device")."""
    from fcg.train.devices import check_batch_divides, request_host_devices

    if devices is not None:
        cfg = config.ppo
        check_batch_divides(cfg.num_envs, cfg.rollout_steps, cfg.num_minibatches, devices)
        request_host_devices(devices)


def run_training(
    run: Run, config: Config, resume: bool, time_limit_min: float | None, devices: int | None = None
) -> bool:
    """Train inside the run's lifecycle; True when the run reached its step budget."""
    from fcg.train.trainer import train

    with run.activate():
        result = train(
            run, config, resume=resume, console=console, devices=devices,
            time_limit_s=None if time_limit_min is None else 60 * time_limit_min,
        )  # fmt: skip
        run.update_meta(
            env_steps=result.env_steps, updates=result.updates, curriculum_stage=result.stage,
            train_wall_time=round(result.wall_time, 1),
        )  # fmt: skip
    success = result.last_metrics.get("train/success")
    summary = f"{result.env_steps:,} env steps, stage {result.stage}" + (
        f", success {100 * success:.1f} %" if success is not None else ""
    )
    if not result.complete:
        run.update_meta(status="interrupted", stop_reason="time limit")
        console.print(
            f"stopped at the time limit after {summary}; continue with: "
            f"fcg train --resume {shlex.quote(str(run.path))}"
        )
        return False
    console.print(f"finished {run.id}: {summary}; checkpoint {result.checkpoint}")
    return True


def register(app: typer.Typer) -> None:
    @app.command()
    def train(
        preset: str = typer.Option("smoke", "--preset", "-p", help=f"one of: {', '.join(preset_names())}"),
        overrides: list[str] = typer.Option(
            [], "--set", "-s", help="dotted override, e.g. ppo.num_envs=4096"
        ),
        config_file: str = typer.Option(None, "--config", help="YAML file layered over the preset"),
        dry_run: bool = typer.Option(False, "--dry-run", help="print the resolved config and exit"),
        seed: int = typer.Option(None, "--seed", help="shorthand for --set seed=N"),
        name: str = typer.Option(None, "--name", help="run name (default: the preset)"),
        tags: str = typer.Option(None, "--tags", help="comma-separated tags"),
        group: str = typer.Option(None, "--group", help="group of runs (seeds of one variant)"),
        resume: str = typer.Option(None, "--resume", help="continue this run (id, prefix, name or folder)"),
        fork: str = typer.Option(
            None,
            "--fork",
            help="a new run with this config, started from that run's newest checkpoint "
            "(or a checkpoint file): parameters, optimiser, normaliser, step count and curriculum stage",
        ),
        time_limit: float = typer.Option(
            None, "--time-limit", help="minutes; checkpoint and stop (resumable)"
        ),
        devices: int = DevicesOption,
        root: str = RootOption,
    ) -> None:
        """Train a policy with PPO (or continue one with --resume, on any number of devices)."""
        if resume is not None:
            if fork is not None:
                raise ConfigError("--resume continues a run, --fork starts a new one from it: choose one")
            if overrides or config_file or seed is not None or name or tags or group:
                raise ConfigError(
                    "--resume continues a run with its own config: drop --set/--config/--seed/--name/--tags/--group"
                )
            run = Registry(root or "runs").get(resume)
            meta = run.meta()
            if "exported_from" in meta:
                raise RunError(
                    f"{run.path}: an exported policy (optimiser state dropped); resume its source run "
                    f"{meta['exported_from'].get('run')} instead, or start a new run from it with --fork"
                )
            if (
                meta.get("status") == "running"
                and not is_stale(meta)
                and meta.get("host") == socket.gethostname()
            ):
                raise RunError(
                    f"{run.path}: still running (pid {meta.get('pid')}); a second trainer would corrupt it"
                )
            config = run.config()
            prepare_devices(config, devices)
            if dry_run:
                console.print(Syntax(to_yaml(config), "yaml", theme="ansi_dark", background_color="default"))
                return
            run.update_meta(
                resumes=[*run.meta().get("resumes", []), shlex.join(["fcg", "train", "--resume", resume])]
            )
            run_training(run, config, resume=True, time_limit_min=time_limit, devices=devices)
            return
        sets = list(overrides) + ([f"seed={seed}"] if seed is not None else [])
        config = load_config(preset, sets, config_file)
        prepare_devices(config, devices)
        from fcg.train.checkpoint import copy_checkpoint, fork_source

        if fork is not None:  # a source that does not fit is an error before a run folder exists
            fork_path, forked_from = fork_source(fork, root or config.logging.runs_root, config)
        if dry_run:
            console.print(Syntax(to_yaml(config), "yaml", theme="ansi_dark", background_color="default"))
            if fork is not None:
                console.print(f"would fork {fork_path} (env steps per update and stage fit this config)")
            return
        from fcg.train.trainer import env_factory

        env_factory(config)  # so is a missing env
        run = Registry(root or config.logging.runs_root).create(
            config, name=name, tags=_tags(tags), group=group
        )
        console.print(f"run {run.id} in {run.path}")
        if fork is not None:
            copy_checkpoint(fork_path, run.checkpoints)
            # the source's dataset hash: training warns if this config's dataset differs
            run.update_meta(forked_from=forked_from, dataset_hash=forked_from.get("dataset_hash"))
            note = f" (optimiser {forked_from['optimiser']})" if "optimiser" in forked_from else ""
            console.print(f"forked from {fork_path}{note}")
        run_training(run, config, resume=fork is not None, time_limit_min=time_limit, devices=devices)

    @app.command()
    def sweep(
        name: str = typer.Argument(..., help="curriculum | reward"),
        seeds: int = typer.Option(3, "--seeds", help="runs per variant (seeds 0..N-1 + --seed)"),
        preset: str = typer.Option("paper-explicit", "--preset", "-p"),
        overrides: list[str] = typer.Option([], "--set", "-s", help="applied to every variant"),
        seed: int = typer.Option(0, "--seed", help="first seed"),
        prefix: str = typer.Option(None, "--prefix", help="group prefix (default: the sweep name)"),
        time_limit: float = typer.Option(None, "--time-limit", help="minutes for this process (resumable)"),
        devices: int = DevicesOption,
        root: str = RootOption,
    ) -> None:
        """The paper's ablations, each variant a group of seeded runs, trained one after another.

        Re-running the same command skips finished runs and resumes interrupted ones, so a sweep
        can be spread over several processes.
        """
        import time

        from fcg.train.sweep import plan_sweep

        start = time.monotonic()
        plan = plan_sweep(name, preset, list(overrides), seeds, seed, prefix)
        from fcg.train.trainer import env_factory

        env_factory(load_config(preset, list(overrides)))
        prepare_devices(load_config(preset, list(overrides)), devices)
        runs_root = root or load_config(preset, list(overrides)).logging.runs_root
        registry = Registry(runs_root)
        for item in plan:
            existing = [
                r
                for r in registry.list()
                if r.meta().get("group") == item.group and r.meta().get("seed") == item.seed
            ]
            remaining = None if time_limit is None else time_limit - (time.monotonic() - start) / 60
            if remaining is not None and remaining <= 0.2:
                console.print("sweep: time limit reached; run the same command again to continue")
                return
            if existing and existing[-1].meta().get("status") == "finished":
                console.print(f"sweep: {item.group} seed {item.seed} finished already ({existing[-1].id})")
                continue
            if existing:
                from fcg.runs.metrics import truncate_metrics
                from fcg.train.checkpoint import list_checkpoints

                run = existing[-1]
                has_checkpoint = bool(list_checkpoints(run.checkpoints))
                if not has_checkpoint:
                    truncate_metrics(run.path, -1)  # starts over: drop what the lost attempt logged
                console.print(f"sweep: resuming {item.group} seed {item.seed} ({run.id})")
                done = run_training(
                    run, run.config(), resume=has_checkpoint, time_limit_min=remaining, devices=devices
                )
            else:
                config = load_config(preset, item.overrides)
                run = registry.create(config, name=item.run_name, tags=[f"sweep-{name}"], group=item.group)
                console.print(f"sweep: {item.group} seed {item.seed}: run {run.id}")
                done = run_training(run, config, resume=False, time_limit_min=remaining, devices=devices)
            if not done:
                console.print("sweep: time limit reached; run the same command again to continue")
                return
        groups = sorted({item.group for item in plan})
        console.print(
            "sweep complete; compare with: fcg runs compare " + " ".join(f"--group {g}" for g in groups)
        )
