"""``fcg bench env``: control steps per second of the full env step and its compile time."""

from __future__ import annotations

import importlib
import platform as stdlib_platform
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from fcg.errors import FcgError

app = typer.Typer(no_args_is_help=True, help="Measure the speed of the env and other parts.")
console = Console()


def load_scene_fn(spec: str):
    """``'package.module:function'`` -> the scene builder ``f(hulls, robot_cfg) -> MjSpec``."""
    module, _, name = spec.partition(":")
    try:
        return getattr(importlib.import_module(module), name or "build_scene")
    except (ImportError, AttributeError) as exc:
        raise FcgError(f"--scene {spec}: cannot load the scene builder ({exc})") from None


def bench_env(env, steps: int, seed: int = 0) -> dict:
    """Time the jitted reset and step (compile = first call) and ``steps`` further steps with
    random actions in [-1, 1]. Returns the figures as a dict."""
    import jax

    reset, step = jax.jit(env.reset), jax.jit(env.step)
    t0 = time.perf_counter()
    state = jax.block_until_ready(reset(jax.random.PRNGKey(seed)))
    t_reset = time.perf_counter() - t0
    key = jax.random.PRNGKey(seed + 1)
    actions = jax.random.uniform(key, (steps + 1, env.num_envs, env.action_size), minval=-1.0, maxval=1.0)
    t0 = time.perf_counter()
    state = jax.block_until_ready(step(state, actions[0]))
    t_compile = time.perf_counter() - t0
    nan_resets = state.metrics["nan_reset"].sum()
    t0 = time.perf_counter()
    for i in range(steps):
        state = step(state, actions[i + 1])
        nan_resets = nan_resets + state.metrics["nan_reset"].sum()
    jax.block_until_ready(state)
    elapsed = time.perf_counter() - t0
    return {
        "num_envs": env.num_envs,
        "steps": steps,
        "instances": env.num_instances,
        "representation": env.representation,
        "substeps": env.cfg.env.substeps,
        "arm_ik": "ur5e closed form" if getattr(env, "analytic_arm", False) else "mjx jacobian",
        "reset_compile_s": t_reset,
        "step_compile_s": t_compile,
        "step_s": elapsed / steps,
        "control_steps_per_s": env.num_envs * steps / elapsed,
        "nan_resets": float(nan_resets),  # env resets for NaN or exploding states, all timed steps
        "contact_slots": int(state.data._impl.contact.dist.shape[-1]),
        "constraint_rows": int(state.data._impl.efc_J.shape[-2]),
        "peak_device_memory_gb": _peak_memory_gb(),
        "device": str(jax.devices()[0].device_kind),
        "jax": jax.__version__,
        "host": stdlib_platform.node(),
    }


def _peak_memory_gb() -> float | None:
    """Peak memory of the first device so far (None where the backend does not report it)."""
    import jax

    stats = jax.devices()[0].memory_stats() or {}
    peak = stats.get("peak_bytes_in_use")
    return None if peak is None else peak / 1e9


def print_table(result: dict) -> None:
    table = Table(title="fcg bench env")
    table.add_column("figure")
    table.add_column("value", justify="right")
    for key, value in result.items():
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    console.print(table)


@app.command("env")
def env_command(
    envs: int = typer.Option(64, "--envs", "-n", help="parallel envs"),
    steps: int = typer.Option(50, "--steps", "-t", help="timed control steps after compiling"),
    preset: str = typer.Option("smoke", "--preset", "-p"),
    overrides: list[str] = typer.Option([], "--set", "-s", help="dotted config override"),
    dataset: str = typer.Option(None, "--dataset", help="dataset folder; default from the config"),
    scene: str = typer.Option("fcg.robot.scene:build_scene", "--scene", help="scene builder module:function"),
    out: str = typer.Option(None, "--out", help="JSON output; default runs/bench/env-<time>.json"),
) -> None:
    """Control steps per second of the full step (physics, IK, obs, reward) and compile time."""
    from fcg.config import load_config
    from fcg.env.env import Env, load_split
    from fcg.train.trainer import enable_compilation_cache
    from fcg.utils.atomic import write_json

    cfg = load_config(preset, overrides)
    cache = enable_compilation_cache(cfg.logging.runs_root)  # a re-run loads the compiled step
    root = dataset or cfg.dataset.root
    if root is None:
        raise FcgError("no dataset: pass --dataset or set dataset.root")
    instances = load_split(root, cfg.env.split, cfg.dataset.categories)
    with console.status(f"building {len(instances)} instance models"):
        env = Env(cfg, instances, envs, scene_fn=load_scene_fn(scene))
    with console.status("compiling and timing (compiling the MJX step takes minutes on a CPU)"):
        result = bench_env(env, steps)
    result["dataset"] = str(root)
    result["overrides"] = list(overrides)
    result["compilation_cache"] = str(cache)
    print_table(result)
    path = Path(out or Path(cfg.logging.runs_root) / "bench" / f"env-{time.strftime('%Y%m%d-%H%M%S')}.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, result)
    console.print(f"saved {path}")
