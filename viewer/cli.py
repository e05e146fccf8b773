"""``fcg view`` (replay MCAP rollouts) and the annotate command.

``annotate`` belongs in the ``fcg dataset`` sub-app (another branch); until the lead mounts it
there with ``dataset_app.command("annotate")(annotate)``, ``platform/cli.py`` registers it as
``fcg annotate``.
"""

from __future__ import annotations

from pathlib import Path

import typer

HostOption = typer.Option("127.0.0.1", "--host", help="address to bind; 127.0.0.1 keeps it on this machine")
PortOption = typer.Option(8080, "--port", help="port (0 picks a free one)")


def view(
    target: str = typer.Argument(
        ..., metavar="FILE|RUN", help="an .mcap file, or a run (folder, id, prefix or name)"
    ),
    host: str = HostOption,
    port: int = PortOption,
    root: str = typer.Option(
        "runs", "--root", envvar="FCG_RUNS", help="runs folder, for a RUN given by id or name"
    ),
) -> None:
    """Replay recorded episodes in the browser (Viser)."""
    from fcg.viewer.replay import resolve_sources, serve

    serve(resolve_sources(target, root), host, port)


def annotate(
    dataset: Path = typer.Argument(..., help="dataset folder (<category>/<instance>/visual.obj, sdf.npz)"),
    instance: str = typer.Option(None, "--instance", help="category/instance or a unique instance name"),
    hand_xml: Path = typer.Option(
        None,
        "--hand-xml",
        help="MJCF of the hand (needs a `hand` site); default: the robot of fcg.robot.model",
    ),
    host: str = HostOption,
    port: int = PortOption,
) -> None:
    """Annotate functional grasps in the browser; saves <instance>/grasps.json."""
    from fcg.viewer.annotate import serve

    serve(dataset, instance, hand_xml, host, port)


def register(app: typer.Typer) -> None:
    app.command("view")(view)
    # TODO(lead): move to the `fcg dataset` sub-app as `fcg dataset annotate`.
    app.command("annotate")(annotate)
