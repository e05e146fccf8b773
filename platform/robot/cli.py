"""``fcg robot ...``: look at the robot model."""

from __future__ import annotations

from pathlib import Path

import typer

app = typer.Typer(no_args_is_help=True, help="Inspect the UR5e + SIH-like hand model.")


@app.command("show")
def show(
    out: Path = typer.Option(Path("robot.png"), "--out", help="PNG file to write."),
    width: int = typer.Option(960, min=64, max=4096),
    height: int = typer.Option(720, min=64, max=4096),
) -> None:
    """Render the robot at its neutral pose over the table (MuJoCo offscreen, else matplotlib)."""
    from fcg.robot.render import render_neutral_png

    backend = render_neutral_png(out, width, height)
    typer.echo(f"wrote {out} ({backend})")
