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


@app.command("calibrate")
def calibrate(
    samples: int = typer.Option(200_000, min=1000, help="random joint configurations for J_max"),
    reach_samples: int = typer.Option(2000, min=10, help="random hand poses for the reachability check"),
) -> None:
    """Recompute J_max (15 % of the largest |det J|) and the workspace reachability of the default config."""
    from fcg.config import InitConfig, RobotConfig
    from fcg.robot import kinematics as K

    robot, init = RobotConfig(), InitConfig()
    jmax = K.calibrate_jmax(samples)
    typer.echo(f"J_max = {jmax:.4f} (stored: {K.J_MAX:.4f}) from {samples} configurations")
    reach = K.workspace_reachability(
        robot.base_pos, robot.table_height, init.workspace_min, init.workspace_max, samples=reach_samples
    )
    typer.echo(
        f"reachable hand poses over the workspace {init.workspace_min}..{init.workspace_max} with the base at "
        f"{robot.base_pos}: {reach:.1%} of {reach_samples}"
    )
