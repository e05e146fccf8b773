"""``fcg eval RUN|CHECKPOINT [--split train|test|all] [--attempts N]``."""

from __future__ import annotations

from typing import Literal

import typer
from rich.console import Console
from rich.markdown import Markdown
from rich.progress import Progress

console = Console()


def register(app: typer.Typer) -> None:
    @app.command("eval")
    def eval_command(
        target: str = typer.Argument(..., help="run (id, prefix, name, folder) or checkpoint file"),
        split: str = typer.Option("all", "--split", help="train | test | all"),
        attempts: int = typer.Option(None, "--attempts", help="attempts per object (default: eval.attempts)"),
        seed: int = typer.Option(0, "--seed"),
        root: str = typer.Option("runs", "--root", envvar="FCG_RUNS", help="runs folder"),
        dataset: str = typer.Option(
            None, "--dataset", help="evaluate on this baked dataset (folder or name)"
        ),
        num_envs: int = typer.Option(
            None, "--num-envs", help="parallel envs (default: the run's eval.num_envs; fewer on a CPU)"
        ),
        stage: int = typer.Option(
            None,
            "--stage",
            help="start from this curriculum stage's placements (default: the last = the "
            "paper's protocol; 0: the nominal start); written to eval/results-<stage name>.*",
        ),
        overrides: list[str] = typer.Option(
            [],
            "--set",
            "-s",
            help="evaluate under another setting than the run's, KEY=VALUE (repeatable; e.g. "
            "env.substeps=4); recorded, and written to eval/results[-<stage>]-<key>-<value>.*",
        ),
    ) -> None:
        """Evaluate a checkpoint with the paper's protocol; writes <run>/eval/results.{json,md}."""
        from fcg.dataset_tools.paths import resolve_dataset
        from fcg.errors import ConfigError
        from fcg.evaluate.evaluate import eval_suffix, evaluate_run, resolve_target
        from fcg.evaluate.table import markdown

        valid: tuple[Literal["train", "test", "all"], ...] = ("train", "test", "all")
        if split not in valid:
            raise ConfigError(f"--split {split!r}: use one of {', '.join(valid)}")
        if attempts is not None and attempts < 1:
            raise ConfigError(f"--attempts must be >= 1, got {attempts}")
        if num_envs is not None and num_envs < 1:
            raise ConfigError(f"--num-envs must be >= 1, got {num_envs}")
        run, checkpoint = resolve_target(target, root)
        console.print(f"evaluating {run.id} / {checkpoint.name}")
        with Progress(console=console) as progress:
            tasks: dict[str, int] = {}

            def report(name: str, done: int, total: int) -> None:
                if name not in tasks:
                    tasks[name] = progress.add_task(f"eval {name}", total=total)
                progress.update(tasks[name], completed=done)
                if not console.is_terminal:  # a log file (a GPU call): rich draws the bar only at the end
                    console.print(f"eval {name}: {done}/{total} batches of attempts done")

            folder = None if dataset is None else resolve_dataset(dataset)
            results = evaluate_run(
                run,
                checkpoint,
                split,
                attempts,
                seed,
                progress=report,
                dataset=folder,
                num_envs=num_envs,
                stage=stage,
                overrides=overrides,
            )
        console.print(Markdown(markdown(results)))
        stem = "results" + eval_suffix(results)
        console.print(f"wrote {run.eval_dir / stem}.json and {stem}.md")
