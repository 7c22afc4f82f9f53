"""`sce-train-eval`: train a run and evaluate each stage in closed loop as soon as it is saved.

    sce-train-eval [--eval-episodes N] [--eval-workers W] train --shards S --method M --out RUN

The recipe that wires the two packages together: `train` is `sce-train` itself (every flag,
`sce-train-eval train --help`); the options before it become the trainer's after-stage hook,
`evaluate.stage_eval.AfterStage`, handed over as the click context object. It evaluates the stage
just saved on every task seen so far and refreshes RUN_DIR/metrics.json (the earlier stages'
episodes are reused), exactly what `sce-eval RUN` then finds stored. `evaluate/` depends on
`train/` here, never the reverse: the trainer stays free of the simulator.
"""

from __future__ import annotations

from typing import Annotated

import typer

from evaluate.errors import EvaluateError
from evaluate.stage_eval import stage_callback
from sim.errors import SimError
from train import cli as train_cli

PROGRAM = "sce-train-eval"

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Train with sce-train and evaluate every stage in closed loop as soon as it is saved: "
    "sce-train-eval [--eval-episodes N] [--eval-workers W] train --shards S --method M --out RUN "
    "(`train` takes every sce-train flag; RUN/metrics.json is refreshed after each stage).",
)


@app.callback()
def evaluation(
    ctx: typer.Context,
    eval_episodes: Annotated[
        int, typer.Option(help="Closed-loop episodes per seen task after every stage.")
    ] = 20,
    eval_workers: Annotated[
        int, typer.Option(help="Processes the episodes are spread over (1 = this process).")
    ] = 1,
    eval_exec_steps: Annotated[
        int | None,
        typer.Option(help="Actions executed per predicted chunk before replanning (default H)."),
    ] = None,
    eval_device: Annotated[
        str, typer.Option(help="Device the evaluated policy runs on (cpu, cuda).")
    ] = "cpu",
) -> None:
    """How every stage of the `train` command that follows is evaluated."""
    try:
        ctx.obj = stage_callback(eval_episodes, eval_workers, eval_exec_steps, eval_device)
    except EvaluateError as error:
        typer.echo(f"{PROGRAM}: error: {error}", err=True)
        raise typer.Exit(1) from error


app.command(
    "train",
    help="sce-train (the same flags), evaluating every stage in closed loop once it is saved.",
)(train_cli.main)


def main() -> None:
    """The console script: the app, with an evaluation error as one line instead of a trace."""
    try:
        app(prog_name=PROGRAM)
    except (EvaluateError, SimError) as error:
        typer.echo(f"{PROGRAM}: error: {error}", err=True)
        raise SystemExit(1) from error


if __name__ == "__main__":
    main()
