"""``fcg view`` (replay MCAP rollouts) and ``fcg dataset annotate`` (mounted by platform/cli.py)."""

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
    png: Path = typer.Option(
        None, "--png", help="write a strip of frames of one episode to this PNG instead of serving"
    ),
    episode: int = typer.Option(0, "--episode", help="with --png: the episode (0 = the first)"),
    frames: int = typer.Option(6, "--frames", help="with --png: frames in the strip"),
) -> None:
    """Replay recorded episodes in the browser (Viser), or render one as a PNG strip (--png)."""
    from fcg.viewer.replay import resolve_sources, serve

    sources = resolve_sources(target, root)
    if png is None:
        serve(sources, host, port)
        return
    from fcg.errors import RecordingError
    from fcg.viewer.filmstrip import render_filmstrip

    if len(sources) > 1:
        names = ", ".join(p.name for p in sources)
        raise RecordingError(f"{target}: {len(sources)} recordings ({names}); give --png one .mcap file")
    print(render_filmstrip(sources[0], png, episode, frames))


def annotate(
    dataset: str = typer.Argument(
        ..., help="dataset name or folder (<category>/<instance>/visual.obj, sdf.npz)"
    ),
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
    from fcg.dataset_tools.paths import resolve_dataset
    from fcg.viewer.annotate import serve

    serve(resolve_dataset(dataset), instance, hand_xml, host, port)


def register(app: typer.Typer) -> None:
    app.command("view")(view)
