"""``fcg bench env``: control steps per second of the full env step and its compile time."""

from __future__ import annotations

import functools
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


def _shared_step(state, action, shared, env):
    """The env step with the env's shared arrays an argument, as the trainer compiles it
    (``Env.shared_arrays``): what the benches jit and time."""
    return env.with_shared(shared).step(state, action)


def bench_env(env, steps: int, seed: int = 0, breakdown: bool = False) -> dict:
    """Time the jitted reset and step (compile = first call) and ``steps`` further steps with
    random actions in [-1, 1]; with ``breakdown`` also the parts of the step
    (:func:`time_step_parts`) on the state the timed steps reached. Returns the figures as a dict."""
    import jax

    shared = env.shared_arrays()  # arguments, as the trainer passes them (Env.shared_arrays)
    reset = jax.jit(lambda key, shared: env.with_shared(shared).reset(key))
    step = jax.jit(functools.partial(_shared_step, env=env))
    t0 = time.perf_counter()
    state = jax.block_until_ready(reset(jax.random.PRNGKey(seed), shared))
    t_reset = time.perf_counter() - t0
    key = jax.random.PRNGKey(seed + 1)
    actions = jax.random.uniform(key, (steps + 1, env.num_envs, env.action_size), minval=-1.0, maxval=1.0)
    t0 = time.perf_counter()
    state = jax.block_until_ready(step(state, actions[0], shared))
    t_compile = time.perf_counter() - t0
    nan_resets = state.metrics["nan_reset"].sum()
    t0 = time.perf_counter()
    for i in range(steps):
        state = step(state, actions[i + 1], shared)
        nan_resets = nan_resets + state.metrics["nan_reset"].sum()
    jax.block_until_ready(state)
    elapsed = time.perf_counter() - t0
    result = {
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
    if breakdown:
        result["breakdown_ms"], result["breakdown_compile"] = time_step_parts(
            env, state, actions[0], repeats=max(steps // 3, 3)
        )
        # the step was compiled above (its lowering is cached in memory): its figure is that first call's
        result["breakdown_compile"]["step"].update(trace_s=0.0, compile_s=t_compile)
    return result


def time_step_parts(env, state, action, repeats: int) -> tuple[dict[str, float], dict[str, dict]]:
    """Milliseconds per call, for the whole batch, of the control step and of its parts, each
    jitted alone on the same batched state: where the step's time goes (issue 7: profile, then
    cut); and per part its trace and compile seconds and optimized HLO size (the compile target). The parts overlap (``physics`` holds the substeps' ``mjx.step`` calls, ``mjx_step``
    holds ``collision`` and ``solve``); ``control`` = step - physics is the IK, observation,
    reward, termination and auto-reset together, ``reset_draw`` the auto-reset alone."""
    import jax
    from mujoco import mjx

    info = {k: v for k, v in state.info.items() if not k.startswith("final_")}
    models = jax.vmap(env._model_of)(info["instance_id"], info["mass"])
    substeps = env.cfg.env.substeps

    def before_solve(m, d):  # mjx.forward up to the constraint solver
        d = mjx.fwd_position(m, d)
        return mjx.fwd_acceleration(m, mjx.fwd_actuation(m, mjx.fwd_velocity(m, d)))

    per_env = {
        "physics": lambda m, d: jax.lax.fori_loop(0, substeps, lambda _, x: mjx.step(m, x), d),
        "mjx_step": mjx.step,
        "fwd_position": mjx.fwd_position,
        "collision": mjx.collision,
        "solve": mjx.solve,
    }
    solver_input = jax.jit(jax.vmap(before_solve))(models, state.data)
    parts = {
        "step": (jax.jit(functools.partial(_shared_step, env=env)), (state, action, env.shared_arrays()))
    }
    for name, fn in per_env.items():
        data = solver_input if name == "solve" else state.data
        parts[name] = (jax.jit(jax.vmap(fn)), (models, data))
    reset_draw = jax.vmap(env._reset_one)
    parts["reset_draw"] = (
        jax.jit(reset_draw),
        (
            jax.vmap(jax.random.fold_in, (None, 0))(jax.random.PRNGKey(7), jax.numpy.arange(env.num_envs)),
            info["stage"],
            info["instance_id"],
        ),
    )
    times, compiles = {}, {}
    for name, (fn, args) in parts.items():
        t0 = time.perf_counter()
        lowered = fn.lower(*args)
        t1 = time.perf_counter()
        compiled = lowered.compile()  # a persistent-cache hit loads it instead
        t2 = time.perf_counter()
        compiles[name] = {"trace_s": t1 - t0, "compile_s": t2 - t1, "hlo_ops": hlo_ops(compiled.as_text())}
        jax.block_until_ready(compiled(*args))
        t0 = time.perf_counter()
        for _ in range(repeats):
            out = compiled(*args)
        jax.block_until_ready(out)
        times[name] = 1e3 * (time.perf_counter() - t0) / repeats
    times["control"] = times["step"] - times["physics"]
    return times, compiles


def hlo_ops(text: str) -> int:
    """Instructions in an optimized HLO module's text (``name = type op(...)`` lines): the size of
    what the backend compiles, which its compile time grows with."""
    return sum(
        1 for line in text.splitlines() if " = " in line and not line.lstrip().startswith(("HloModule", "//"))
    )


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
        if key == "breakdown_ms":
            for part, ms in value.items():
                table.add_row(f"{part} (ms per batched call)", f"{ms:.4g}")
        elif key == "breakdown_compile":
            for part, c in value.items():
                table.add_row(f"{part} (trace / compile s, HLO ops)",
                              f"{c['trace_s']:.1f} / {c['compile_s']:.1f}, {c['hlo_ops']}")  # fmt: skip
        else:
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
    breakdown: bool = typer.Option(
        False, "--breakdown", help="also time the step's parts (physics, collision, solver, reset)"
    ),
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
        result = bench_env(env, steps, breakdown=breakdown)
    result["dataset"] = str(root)
    result["overrides"] = list(overrides)
    result["compilation_cache"] = str(cache)
    print_table(result)
    path = Path(out or Path(cfg.logging.runs_root) / "bench" / f"env-{time.strftime('%Y%m%d-%H%M%S')}.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, result)
    console.print(f"saved {path}")


def parse_caps(text: str) -> list[tuple[int, int]]:
    """``'12/48,12/32'`` -> ``[(12, 48), (12, 32)]`` (max_geom_pairs / max_contact_points; -1 = none)."""
    caps = []
    for item in text.split(","):
        pairs, _, points = item.strip().partition("/")
        try:
            cap = (int(pairs), int(points))
        except ValueError:
            raise FcgError(
                f"--caps {text}: '{item}' is not PAIRS/POINTS (two integers, -1 for no cap)"
            ) from None
        if min(cap) < -1:
            raise FcgError(f"--caps {text}: '{item}': a cap is -1 (none) or >= 0")
        caps.append(cap)
    return caps


@app.command("contacts")
def contacts_command(
    caps: str = typer.Option("12/48,12/32,12/24,8/48", "--caps", help="caps to replay, PAIRS/POINTS,..."),
    preset: str = typer.Option("smoke", "--preset", "-p"),
    overrides: list[str] = typer.Option([], "--set", "-s", help="dotted config override"),
    dataset: str = typer.Option(None, "--dataset", help="dataset folder; default from the config"),
    approach_steps: int = typer.Option(
        400, "--approach-steps", help="steps of the approach + close-and-lift set"
    ),
    random_steps: int = typer.Option(150, "--random-steps", help="steps of the random-action set"),
    out: str = typer.Option(None, "--out", help="JSON output; default runs/bench/contacts-<time>.json"),
) -> None:
    """What contact caps would drop: uncapped rollouts, every penetrating contact checked against
    MJX's two culls replayed for each of --caps (fcg.env.contacts)."""
    from fcg.config import load_config
    from fcg.env import make_env
    from fcg.env.contacts import rollout_cap_losses
    from fcg.train.trainer import enable_compilation_cache
    from fcg.utils.atomic import write_json

    cap_list = parse_caps(caps)
    sets = [*overrides, "env.max_geom_pairs=-1", "env.max_contact_points=-1", "env.noise.enabled=false"]
    if dataset:
        sets.append(f"dataset.root={dataset}")
    cfg = load_config(preset, sets)
    enable_compilation_cache(cfg.logging.runs_root)
    if cfg.dataset.root is None:
        raise FcgError("no dataset: pass --dataset or set dataset.root")
    with console.status("building the uncapped eval-mode env (one slot per instance)"):
        from fcg.env.env import load_split

        n = len(load_split(cfg.dataset.root, cfg.eval.split, cfg.dataset.categories))
        env = make_env(cfg, n, mode="eval")
    with console.status("compiling and rolling out (the MJX step compiles for minutes on a CPU)"):
        result = rollout_cap_losses(env, cap_list, approach_steps, random_steps)
    table = Table(title=f"fcg bench contacts: {n} instances, {env.representation}")
    for column in (
        "states",
        "caps",
        "active contacts (max / mean)",
        "dropped by pairs",
        "dropped by points",
        "states losing any",
    ):
        table.add_column(column, justify="right")
    for label, row in result.items():
        for cap, loss in row["caps"].items():
            table.add_row(
                label, cap, f"{row['max_active']} / {row['mean_active']:.1f}",
                f"{loss['dropped_by_pairs']} of {loss['active']}", f"{loss['dropped_by_points']}",
                f"{100 * loss['states_losing'] / row['states']:.2f} % of {row['states']}",
            )  # fmt: skip
    console.print(table)
    result.update(
        dataset=str(cfg.dataset.root), overrides=list(overrides), slots_uncapped=result[label]["slots"]
    )
    path = Path(
        out or Path(cfg.logging.runs_root) / "bench" / f"contacts-{time.strftime('%Y%m%d-%H%M%S')}.json"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, result)
    console.print(f"saved {path}")
