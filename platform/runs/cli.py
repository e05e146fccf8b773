"""``fcg runs ls | show | compare | rm``."""

from __future__ import annotations

import math
from datetime import datetime
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from fcg.errors import ConfigError, RunError
from fcg.runs.registry import Registry, Run, is_stale

app = typer.Typer(no_args_is_help=True)
console = Console()

RootOption = typer.Option("runs", "--root", envvar="FCG_RUNS", help="runs folder")


def _duration(meta: dict) -> str:
    """Start to end of the run; for an export, its source's training wall-clock (the export itself
    took no time)."""
    seconds = (meta.get("exported_from") or {}).get("train_wall_time")
    if not isinstance(seconds, (int, float)):
        try:
            start = datetime.fromisoformat(meta["start_time"])
            end = datetime.fromisoformat(meta["end_time"]) if meta.get("end_time") else None
        except (KeyError, TypeError, ValueError):
            return "-"
        if end is None:
            return "-"
        seconds = (end - start).total_seconds()
    seconds = int(seconds)
    return f"{seconds // 3600}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


# A pooled window of fewer episodes is not a success rate worth calling a run's best (a stage's
# first window can be 1 of 1). For runs logged before the count was (session 14), the episodes
# logged since the stage began bound it.
MIN_WINDOW_EPISODES = 50


def _summary(run: Run) -> dict:
    """Last step, and the best success in the last curriculum stage the run reached (``stage``,
    counted from 0; None for runs without a curriculum record): the best of
    ``curriculum/window_success`` (each instance's last ``window_episodes`` episodes, pooled), or of
    ``train/success`` for runs logged before it existed (a log line's own episodes: noisy where few
    ended, e.g. 1 of 1 between two synchronised time-outs). An earlier, easier stage's success says
    nothing about the task the run trains now, so it is not the run's best. ``unchecked``: the best
    is a later stage's window logged without its episode count (before session 14), which may
    hold the episodes that began in the stage before (they leave the statistics since session 15,
    docs/training.md "Metrics")."""
    steps, stage, best = None, None, {"curriculum/window_success": None, "train/success": None}
    unchecked, since_stage = False, 0.0
    for record in run.metrics():
        steps = record.get("step", steps)
        new_stage = record.get("curriculum/stage")
        if isinstance(new_stage, (int, float)) and (stage is None or new_stage > stage):
            stage, best, unchecked, since_stage = int(new_stage), dict.fromkeys(best), False, 0.0
        since_stage += record.get("train/episodes", 0.0)
        # without its count, a window holds at most the episodes logged since its stage began
        bound = since_stage if "train/episodes" in record else MIN_WINDOW_EPISODES
        if record.get("curriculum/window_episodes", bound) < MIN_WINDOW_EPISODES:
            record = {k: v for k, v in record.items() if k != "curriculum/window_success"}
        for key, value in best.items():
            new = record.get(key)
            if isinstance(new, (int, float)) and not math.isnan(new) and (value is None or new > value):
                best[key] = new
                if key == "curriculum/window_success":
                    unchecked = bool(stage) and "curriculum/window_episodes" not in record
    pooled, per_line = best.values()
    return {
        "steps": steps, "best_success": pooled if pooled is not None else per_line, "stage": stage,
        "unchecked": unchecked and pooled is not None,
    }  # fmt: skip


def _best_cell(run: Run, best: float | None, stage: int | None, unchecked: bool = False) -> str:
    """'12.3 % (full)': the best success and the name of the stage it was reached in (its index,
    as ``fcg train`` prints it, where the run's config cannot be read); ' *' marks an unchecked
    window (:func:`_summary`)."""
    if best is None:
        return "-"
    mark = " *" if unchecked else ""
    if stage is None:
        return f"{100 * best:.1f} %{mark}"
    try:
        label = run.config().curriculum.stages[stage].name
    except (RunError, ConfigError, IndexError):
        label = f"stage {stage}"
    return f"{100 * best:.1f} % ({label}){mark}"


@app.command("ls")
def ls(root: str = RootOption, group: str = typer.Option(None, help="only runs of this group")) -> None:
    """Table of runs: id, name, tags, status, steps, best success (in the last stage reached), duration."""
    registry = Registry(root)
    table = Table(title=f"runs in {registry.root}")
    for col in ("id", "name", "group", "tags", "status", "steps", "best success", "duration"):
        table.add_column(col, overflow="fold")
    marked = False
    for run in registry.list():
        try:
            meta = run.meta()
        except RunError as exc:
            table.add_row(run.id, "-", "-", "-", f"[red]broken: {exc}[/red]", "-", "-", "-")
            continue
        if group and meta.get("group") != group:
            continue
        summary = _summary(run)
        marked = marked or summary["unchecked"]
        status = meta.get("status", "?")
        if is_stale(meta):
            status = "stale (process gone)"
        best = summary["best_success"]
        table.add_row(
            run.id, str(meta.get("name")), str(meta.get("group") or ""), ",".join(meta.get("tags", [])),
            status, "-" if summary["steps"] is None else f"{summary['steps']:,}",
            _best_cell(run, best, summary["stage"], summary["unchecked"]), _duration(meta),
        )  # fmt: skip
    if marked:
        table.caption = (
            "* a window logged without its episode count (before session 14): after a curriculum advance "
            "it may hold the previous stage's episodes (docs/training.md, Metrics)"
        )
    console.print(table)


@app.command()
def show(run_id: str, root: str = RootOption) -> None:
    """Config diff against its preset, last metrics, artifacts."""
    from fcg.config import diff_configs, load_config

    run = Registry(root).get(run_id)
    meta = run.meta()
    console.rule(f"run {run.id}")
    for key in (
        "name",
        "group",
        "tags",
        "status",
        "preset",
        "seed",
        "start_time",
        "end_time",
        "device",
        "command_line",
    ):
        console.print(f"[bold]{key}[/bold]: {meta.get(key)}")
    code = meta.get("code", {})
    console.print(f"[bold]code[/bold]: {code.get('commit')} {'(dirty)' if code.get('dirty') else ''}")
    config = run.config()
    try:
        base = load_config(config.preset)
        diffs = diff_configs(base, config)
    except Exception as exc:  # the preset may have changed or vanished since
        diffs, base = [], None
        console.print(f"[yellow]cannot diff against preset {config.preset}: {exc}[/yellow]")
    if base is not None:
        table = Table(title=f"config changed from preset '{config.preset}'")
        for col in ("key", "preset", "run"):
            table.add_column(col)
        for key, a, b in diffs:
            table.add_row(key, repr(a), repr(b))
        console.print(table if diffs else f"config equals preset '{config.preset}'")
    records = run.metrics()
    if records:
        last = records[-1]
        table = Table(title=f"last metrics (step {last.get('step'):,})")
        table.add_column("metric")
        table.add_column("value", justify="right")
        for key, value in sorted(last.items()):
            if key not in ("step", "time"):
                table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
        console.print(table)
    error = run.path / "error.txt"
    if error.exists():
        console.print("[red]error.txt:[/red]")
        console.print(error.read_text()[-2000:])
    console.print("[bold]artifacts[/bold]:")
    for sub in ("checkpoints", "stage-checkpoints", "eval", "rollouts"):
        files = sorted(p.name for p in (run.path / sub).glob("*")) if (run.path / sub).is_dir() else []
        console.print(f"  {sub}/: {', '.join(files) if files else '(empty)'}")


@app.command()
def compare(
    run_ids: list[str] = typer.Argument(None, help="runs to compare (ids, prefixes or names)"),
    metric: list[str] = typer.Option(["train/success"], "--metric", "-m", help="metric key(s) to plot"),
    group: list[str] = typer.Option([], "--group", "-g", help="add every run of this group"),
    out: str = typer.Option(None, "--out", "-o", help="PNG path (default runs/compare-<time>.png)"),
    smooth: int = typer.Option(
        1, "--smooth", min=1, help="draw each run's trailing mean over N logged rows (raw rows faint)"
    ),
    root: str = RootOption,
) -> None:
    """PNG of metrics against steps and wall-clock (groups: mean with 95 % band) + final values."""
    from fcg.runs.compare import final_values, plot_comparison

    registry = Registry(root)
    runs = [registry.get(r) for r in (run_ids or [])]
    for g in group:
        members = [r for r in registry.list() if r.meta().get("group") == g]
        if not members:
            raise RunError(f"no runs in group '{g}' under {registry.root}")
        runs += [r for r in members if r.path not in {x.path for x in runs}]
    if not runs:
        raise RunError("nothing to compare: name runs or --group")
    out_path = Path(out) if out else registry.root / f"compare-{datetime.now():%Y%m%d-%H%M%S}.png"
    plot_comparison(runs, list(metric), out_path, smooth=smooth)
    table = Table(title="final values")
    cols = ["id", "name", "group", "step", *metric]
    for col in cols:
        table.add_column(col)
    for row in final_values(runs, list(metric)):
        table.add_row(*[f"{row[c]:.4g}" if isinstance(row[c], float) else str(row[c]) for c in cols])
    console.print(table)
    console.print(f"wrote {out_path}")


@app.command()
def rm(
    run_ids: list[str],
    yes: bool = typer.Option(False, "--yes", "-y", help="do not ask"),
    root: str = RootOption,
) -> None:
    """Delete runs (asks unless --yes)."""
    registry = Registry(root)
    runs = [registry.get(r) for r in run_ids]
    for run in runs:
        if not yes and not typer.confirm(f"delete {run.path}?", default=False):
            console.print(f"kept {run.id}")
            continue
        registry.remove(run)
        console.print(f"deleted {run.id}")


@app.command()
def export(
    run_id: str,
    name: str = typer.Option(..., "--name", help="name of the exported run (e.g. best-explicit)"),
    checkpoint: str = typer.Option(None, "--checkpoint", help="checkpoint file (default: the newest)"),
    dataset: str = typer.Option(
        None, "--dataset", help="baked dataset the run trained on (default: its config's)"
    ),
    to: str = typer.Option(None, "--to", help="runs folder to export into (default: --root)"),
    root: str = RootOption,
) -> None:
    """A run's policy as a small new run (optimiser state dropped, compressed) to commit or copy."""
    from fcg.runs.export import export_policy

    run = Registry(root).get(run_id)
    exported = export_policy(
        run,
        Registry(to or root),
        name,
        Path(checkpoint) if checkpoint else None,
        Path(dataset) if dataset else None,
    )
    size = sum(p.stat().st_size for p in exported.path.rglob("*") if p.is_file())
    console.print(f"exported {run.id} as {exported.id} ({name}) in {exported.path}, {size / 1e6:.1f} MB")
