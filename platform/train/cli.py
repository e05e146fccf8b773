"""``fcg train``: resolve the configuration, create a run, train (PPO lands with issue 6)."""

from __future__ import annotations

import typer
from rich.console import Console
from rich.syntax import Syntax

from fcg.config import load_config, preset_names, to_yaml

console = Console()


def register(app: typer.Typer) -> None:
    @app.command()
    def train(
        preset: str = typer.Option("smoke", "--preset", "-p", help=f"one of: {', '.join(preset_names())}"),
        overrides: list[str] = typer.Option([], "--set", "-s", help="dotted override, e.g. ppo.num_envs=4096"),
        config_file: str = typer.Option(None, "--config", help="YAML file layered over the preset"),
        dry_run: bool = typer.Option(False, "--dry-run", help="print the resolved config and exit"),
        seed: int = typer.Option(None, "--seed", help="shorthand for --set seed=N"),
    ) -> None:
        """Train a policy with PPO."""
        sets = list(overrides) + ([f"seed={seed}"] if seed is not None else [])
        config = load_config(preset, sets, config_file)
        if dry_run:
            console.print(Syntax(to_yaml(config), "yaml", theme="ansi_dark", background_color="default"))
            return
        from fcg.errors import FcgError

        raise FcgError("the trainer is not built yet in this checkout: use --dry-run")
