"""``fcg dataset``: bake, import, validate, ls, show."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from fcg.config import Config, DatasetConfig, load_config, preset_names
from fcg.errors import DatasetError

app = typer.Typer(no_args_is_help=True, help="Build, import, check and inspect object datasets.")
console = Console()
err_console = Console(stderr=True)


PRESET = typer.Option(
    "paper-explicit",
    "--preset",
    "-p",
    help=f"one of: {', '.join(preset_names())} (paper presets: the default dataset)",
)
SETS = typer.Option([], "--set", "-s", help="dotted override, e.g. dataset.sdf.resolution=48")
NAME = typer.Option(None, "--name", "--dataset", help="dataset name (folder under $FCG_HOME/datasets)")


def _resolve_run(
    preset: str, overrides: list[str], name: str | None, categories: list[str] | None = None
) -> Config:
    """Preset + ``--set`` overrides (+ the --name / --categories shorthands of the dataset section)."""
    sets = list(overrides)
    if name:
        sets.append(f"dataset.name={name}")
    if categories:
        sets.append(f"dataset.categories=[{','.join(categories)}]")
    return load_config(preset, sets)


def _resolve(
    preset: str, overrides: list[str], name: str | None, categories: list[str] | None = None
) -> DatasetConfig:
    """The dataset section of :func:`_resolve_run`."""
    return _resolve_run(preset, overrides, name, categories).dataset


@app.command()
def bake(
    preset: str = PRESET,
    overrides: list[str] = SETS,
    name: str = NAME,
    categories: list[str] = typer.Option(None, "--categories", "-c", help="only these categories"),
) -> None:
    """Generate and bake the dataset (a no-op for instances that are up to date). The grasps are
    checked with the preset's robot (--set robot.palm_collision=capsules: a dataset for that palm)."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from fcg.dataset_tools.bake import bake_dataset
    from fcg.dataset_tools.paths import dataset_root

    run = _resolve_run(preset, overrides, name, categories)
    config = run.dataset
    console.print(f"dataset [bold]{config.name}[/] at {dataset_root(config)}")
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console) as bar:
        task = bar.add_task("baking", total=None)

        def report(what: str, done: int, total: int) -> None:
            mjx = what.startswith("MJX")  # the MJX grip check's seeds, after the instances
            step = what if mjx else f"baking {what}".strip()
            bar.update(task, completed=done, total=total, description=step)
            if not console.is_terminal:  # a log file: rich draws the bar only at the end
                console.print(f"{step} {done}/{total}" if mjx else
                              f"baked {done}/{total}" + (f": {what}" if what else ""))  # fmt: skip

        summary = bake_dataset(config, report, run)
    console.print(
        f"baked {len(summary['baked'])}, up to date {len(summary['skipped'])}, "
        f"imported re-baked {len(summary['rebaked_imported'])}, failed {len(summary['failed'])} in {summary['seconds']:.1f} s"
    )
    mjx = summary["mjx"]
    if mjx["held"]:
        kept = {name: max(held) for name, held in mjx["held"].items()}
        never = sorted(name for name, k in kept.items() if k == 0)
        how = "up to date" if mjx["skipped"] else f"{mjx['slots']} grasps, {mjx['seconds']:.0f} s"
        console.print(
            f"MJX grip check ({how}): the kept grasps held {sum(kept.values())} of "
            f"{config.mjx_seeds * len(kept)} scripted attempts; changed: {', '.join(mjx['changed']) or 'none'}"
            + (f"; never held: {', '.join(never)}" if never else "")
        )
    if summary["grip_failed"]:
        err_console.print(
            f"[yellow]warning:[/] no automatic grasp of {', '.join(summary['grip_failed'])} holds the object "
            "and is reached in the grip test (meta.json 'grip'; python -m fcg.dataset_tools.grip shows why)"
        )
    if summary["failed"]:
        raise DatasetError("; ".join(f"{k}: {v}" for k, v in summary["failed"].items()))


@app.command("import")
def import_(
    paths: list[Path] = typer.Argument(..., help="mesh files: OBJ, STL, PLY, GLB"),
    category: str = typer.Option(..., "--category", help="drill, spray_bottle or mug"),
    up: str = typer.Option("z", "--up", help="source axis that is up: x, y, z, -x, -y, -z"),
    forward: str = typer.Option(
        "x", "--forward", help="source axis pointing to the tool tip (mug: handle to body)"
    ),
    scale: str = typer.Option("auto", "--scale", help="auto (detect units), 1, 0.001, ..."),
    split: str = typer.Option("test", "--split", help="train or test"),
    instance_id: str = typer.Option(None, "--id", help="instance id (one file only)"),
    preset: str = PRESET,
    overrides: list[str] = SETS,
    name: str = NAME,
) -> None:
    """Import real meshes into a dataset (source files are only read)."""
    from fcg.dataset_tools.bake import import_files

    if instance_id and len(paths) != 1:
        raise DatasetError("--id needs exactly one file")
    config = _resolve(preset, overrides, name)
    results = import_files(
        paths, category, config, up, forward, scale, split, [instance_id] if instance_id else None
    )
    for meta in results:
        for warning in meta["warnings"]:
            err_console.print(f"[yellow]warning:[/] {warning}")
        rep, col = meta["import"], meta["collision"]
        console.print(
            f"{meta['id']}: {rep['faces_read']} faces read in {rep['pieces_before_merge']} pieces -> {rep['faces']} faces, "
            f"{rep['pieces']} piece(s), {rep['fragments_dropped']} fragments dropped, watertight {rep['watertight']}; "
            f"hull IoU {col['volume_iou']:.3f}, volume {meta['mass']['volume'] * 1e6:.0f} cm^3 ({meta['mass']['method']})"
        )


@app.command()
def validate(
    name: str = typer.Argument("builtin", help="dataset name or folder"),
    strict: bool = typer.Option(False, "--strict", help="warnings (grasps failing the grip test) are errors"),
) -> None:
    """Check every instance has what training needs and every artifact matches its hash."""
    from fcg.dataset_tools.manifest import validate as run_validate

    root = _root_of(name)
    manifest, found = run_validate(root)
    total = len(manifest["instances"])
    for warning in [p for p in found if p.warning and not strict]:
        err_console.print(f"[yellow]warning[/] {warning.instance}: {warning.reason}")
    problems = [p for p in found if strict or not p.warning]
    bad = sorted({p.instance for p in problems})
    for problem in problems:
        console.print(f"[red]bad[/] {problem.instance}: {problem.reason}")
    console.print(
        f"{root}: {total - len([b for b in bad if b in manifest['instances']])} of {total} instances ok"
    )
    if problems:  # exit code 2 through the CLI's error path (typer.Exit is swallowed by fcg.cli.main)
        shown = "; ".join(f"{p.instance}: {p.reason}" for p in problems[:3])
        more = f" (+{len(problems) - 3} more above)" if len(problems) > 3 else ""
        raise DatasetError(f"{root}: {len(bad)} bad instance(s): {shown}{more}")


@app.command("ls")
def ls(name: str = typer.Argument(None, help="dataset name or folder; all datasets when omitted")) -> None:
    """List datasets, or the instances of one."""
    from fcg.dataset_tools.manifest import load_manifest
    from fcg.dataset_tools.paths import fcg_home

    if name is None:
        table = Table()
        for column in ("dataset", "instances", "categories", "path"):
            table.add_column(column, no_wrap=column != "path")
        for manifest_path in sorted((fcg_home() / "datasets").glob("*/manifest.json")):
            manifest = load_manifest(manifest_path.parent)
            table.add_row(
                manifest["name"],
                str(len(manifest["instances"])),
                ", ".join(manifest["categories"]),
                str(manifest_path.parent),
            )
        console.print(table)
        return
    root = _root_of(name)
    manifest = load_manifest(root)
    table = Table()
    for column in ("instance", "category", "split", "source", "IoU", "surf mm", "cm^3", "grasps"):
        table.add_column(column, no_wrap=True)
    from fcg.dataset_tools.manifest import read_meta

    for instance, entry in manifest["instances"].items():
        meta = read_meta(root / entry["path"])
        col = meta["collision"]
        table.add_row(
            instance, entry["category"], entry["split"], entry["source"], f"{col['volume_iou']:.3f}",
            f"{1000 * col['mesh_to_hulls_mean_m']:.1f}", f"{meta['mass']['volume'] * 1e6:.0f}",
            "yes" if "grasps.json" in entry["artifacts"] else "no",
        )  # fmt: skip
    console.print(table)


@app.command()
def show(
    instance: str = typer.Argument(..., help="instance id, e.g. drill_003"),
    name: str = typer.Option("builtin", "--name", "--dataset", help="dataset name or folder"),
    out: Path = typer.Option(None, "--out", "-o", help="PNG path; default <instance>.png here"),
) -> None:
    """Write a PNG contact sheet: mesh, hulls, SDF slices, annotated targets."""
    from fcg.dataset_tools.manifest import load_manifest
    from fcg.dataset_tools.show import contact_sheet

    root = _root_of(name)
    manifest = load_manifest(root)
    if instance not in manifest["instances"]:
        raise DatasetError(f"{root}: no instance '{instance}' (fcg dataset ls {name} lists them)")
    path = contact_sheet(root / manifest["instances"][instance]["path"], out or Path(f"{instance}.png"))
    console.print(f"wrote {path}")


def _root_of(name: str) -> Path:
    from fcg.dataset_tools.paths import resolve_dataset

    return resolve_dataset(name)
