"""The ``fcg`` command. Each package owns its commands; this file only mounts them.

Heavy imports (JAX, MuJoCo, trimesh) happen inside the commands, so ``fcg --help`` and
``fcg runs ls`` start in well under a second.
"""

from __future__ import annotations

import sys

import typer

import fcg
from fcg.errors import FcgError

app = typer.Typer(
    name="fcg",
    help="Functional categorical grasping: datasets, MJX training, evaluation, replay.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"fcg {fcg.__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version."
    ),
) -> None:
    """Functional categorical grasping: datasets, MJX training, evaluation, replay."""


def _mount() -> None:
    from fcg.dataset_tools.cli import app as dataset_app
    from fcg.env.cli import app as bench_app
    from fcg.evaluate.cli import register as register_eval
    from fcg.robot.cli import app as robot_app
    from fcg.runs.cli import app as runs_app
    from fcg.train.cli import register as register_train
    from fcg.viewer.cli import annotate
    from fcg.viewer.cli import register as register_viewer

    app.add_typer(runs_app, name="runs", help="List, inspect, compare and delete runs.")
    app.add_typer(dataset_app, name="dataset", help="Build, import, validate and inspect object datasets.")
    app.add_typer(robot_app, name="robot", help="Inspect the UR5e + SIH-like hand model.")
    register_train(app)
    register_eval(app)
    dataset_app.command("annotate")(annotate)  # the viewer owns the app; users find it with the datasets
    register_viewer(app)
    app.add_typer(
        bench_app,
        name="bench",
        help="Measure speed and contact fidelity: `fcg bench env`, `fcg bench contacts`.",
    )


_mount()


def main(argv: list[str] | None = None) -> None:
    """Entry point: user errors become one line on stderr and exit code 2, never a traceback.

    Typer's standalone mode handles usage errors, ``--help`` and Ctrl-C itself; only our own
    errors need catching here (no click import: typer 0.29 vendors click, the GPU image's 0.27
    does not). Storage faults (disk full, read-only folder, no permission) are the user's
    environment, not a bug: one line naming the file too.
    """
    from fcg.utils.atomic import STORAGE_ERRNOS

    try:
        app(args=argv)
    except FcgError as exc:
        typer.echo("error: " + " ".join(str(exc).split()), err=True)  # always one line
        sys.exit(exc.exit_code)
    except OSError as exc:
        if exc.errno not in STORAGE_ERRNOS:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        typer.echo(f"error: {where}{exc.strerror}", err=True)
        sys.exit(FcgError.exit_code)
