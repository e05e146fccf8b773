"""The ``fcg`` command. Each package owns its commands; this file only mounts them.

Heavy imports (JAX, MuJoCo, trimesh) happen inside the commands, so ``fcg --help`` and
``fcg runs ls`` start in well under a second.
"""

from __future__ import annotations

import sys

import fcg
import typer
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
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    """Functional categorical grasping: datasets, MJX training, evaluation, replay."""


def _mount() -> None:
    from fcg.dataset_tools.cli import app as dataset_app
    from fcg.env.cli import app as bench_app
    from fcg.robot.cli import app as robot_app
    from fcg.runs.cli import app as runs_app
    from fcg.train.cli import register as register_train

    app.add_typer(runs_app, name="runs", help="List, inspect, compare and delete runs.")
    app.add_typer(dataset_app, name="dataset", help="Build, import, validate and inspect object datasets.")
    app.add_typer(robot_app, name="robot", help="Inspect the UR5e + SIH-like hand model.")
    register_train(app)
    app.add_typer(bench_app, name="bench", help="Measure speed: `fcg bench env`.")


_mount()


def main(argv: list[str] | None = None) -> None:
    """Entry point: user errors become one line on stderr and exit code 2, never a traceback."""
    try:
        app(args=argv, standalone_mode=False)
    except FcgError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        typer.echo("aborted", err=True)
        sys.exit(1)
    except Exception as exc:  # click usage errors arrive here in non-standalone mode
        import click

        if isinstance(exc, click.ClickException):
            exc.show()
            sys.exit(exc.exit_code)
        raise
