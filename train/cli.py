"""`sce-train`: learn the tasks of a shards folder stage by stage (continual learning).

`sce-train --shards S --method M --out RUN_DIR` trains a fresh run; `--resume` finishes an
interrupted one; `--continue RUN_DIR` trains the tasks appended to the shards since the run
ended; `--work-dir W` trains in a folder of W named by the inputs and moves the finished run to
`--out`, so that an interrupted run continues even after `--out` was deleted (DVC's stage). Under
`torchrun --nproc-per-node N` the same command trains data-parallel.

The trainer evaluates nothing itself (it never imports `evaluate/` or the simulator): a program
that adds `main` to a Typer app of its own can hand it an after-stage hook as the click context
object, which `evaluate.train_eval` (`sce-train-eval`) does to evaluate every stage in closed loop.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from contract.run_dir import RunDir
from train.config import METHODS, load_config, override
from train.errors import TrainError
from train.trainer import StageCallback, TrainRequest, train
from train.work_dir import fingerprint, publish, work_folder

app = typer.Typer(add_completion=False, help=__doc__, no_args_is_help=True)


def after_stage_hook(ctx: typer.Context) -> StageCallback | None:
    """The after-stage hook a wrapping app put into the context object (None for sce-train)."""
    hook = ctx.obj
    if hook is not None and not callable(hook):
        raise TrainError(f"the context object must be an after-stage hook, got {hook!r}")
    return hook


@app.command()
def main(
    ctx: typer.Context,
    shards: Annotated[Path, typer.Option(help="Shards folder written by sce-annotate.")],
    out: Annotated[
        Path | None,
        typer.Option(help="Run directory (config, checkpoints, logs, metrics)."),
    ] = None,
    method: Annotated[
        str | None, typer.Option(help=f"Continual-learning method: {', '.join(METHODS)}.")
    ] = None,
    config: Annotated[
        Path | None,
        typer.Option(help="YAML config (sections data/model/optim, see train/config.py)."),
    ] = None,
    config_section: Annotated[
        str | None,
        typer.Option(
            help="Read the config from this top-level key of --config (e.g. `train` "
            "in DVC's params.yaml)."
        ),
    ] = None,
    stages: Annotated[
        Path | None,
        typer.Option(
            help="YAML list of stages (task ids, or lists of them); default: one task "
            "per stage in the manifest's task order."
        ),
    ] = None,
    tasks: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated task ids, one stage each in this order (instead of --stages)."
        ),
    ] = None,
    steps_per_stage: Annotated[
        int | None, typer.Option(help="Optimiser updates per stage, the same for every method.")
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help="Seed of initialisation, replay choice and every batch.")
    ] = None,
    resume: Annotated[
        bool,
        typer.Option(
            help="Continue an interrupted run in --out from its last checkpoint "
            "(with the run's saved config.yaml; other settings are ignored)."
        ),
    ] = False,
    work_dir: Annotated[
        Path | None,
        typer.Option(
            help="Train in WORK_DIR/<out name>-<fingerprint of config, shards and stages> and "
            "move the finished run into --out; an interrupted invocation with the same inputs "
            "continues there. For pipelines that delete --out before rerunning (DVC)."
        ),
    ] = None,
    continue_run: Annotated[
        Path | None,
        typer.Option(
            "--continue",
            help="A finished run to extend with the shards' new tasks "
            "(starts from its last stage, replays its earlier tasks).",
        ),
    ] = None,
    pretrain_shards: Annotated[
        Path | None,
        typer.Option(
            help="Shards of tasks disjoint from the stream to pretrain the backbone on "
            "first (a stand-in for a pretrained VLA)."
        ),
    ] = None,
    pretrain_tasks: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated tasks to pretrain the backbone on first, from "
            "--pretrain-shards or else from --shards (which then hold a pretraining corpus "
            "beside the stream; the stream's tasks come from --tasks). Must not overlap the "
            "stream."
        ),
    ] = None,
    device: Annotated[
        str | None, typer.Option(help="auto (GPU when present), cpu or cuda.")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="Override one config field: section.field=value "
            "(e.g. optim.lr=1e-3, data.chunk=16); repeatable.",
        ),
    ] = None,
    quiet: Annotated[
        bool,
        typer.Option(
            help="No progress bars: a log line per stage every 30 s instead (step, loss, "
            "steps/s, ETA), readable in a log file (what DVC runs)."
        ),
    ] = False,
) -> None:
    """Train a stage-by-stage continual-learning run on skill-annotated shards."""
    try:
        resolved = load_config(config, config_section)
        flags = list(set_ or [])
        if method is not None:
            flags.append(f"method={method}")
        if seed is not None:
            flags.append(f"seed={seed}")
        if steps_per_stage is not None:
            flags.append(f"optim.steps_per_stage={steps_per_stage}")
        if device is not None:
            flags.append(f"device={device}")
        resolved = override(resolved, flags)
        target = continue_run or out
        if target is None:
            raise TrainError("give --out RUN_DIR (or --continue RUN_DIR)")
        if tasks is not None and stages is not None:
            raise TrainError("give --tasks or --stages, not both")
        if work_dir is not None and (resume or continue_run is not None):
            raise TrainError("--work-dir resumes by itself: give neither --resume nor --continue")
        if work_dir is not None and int(os.environ.get("WORLD_SIZE", "1")) > 1:
            raise TrainError("--work-dir is for single-process runs, not under torchrun")
        stage_tasks = [t.strip() for t in tasks.split(",") if t.strip()] if tasks else None
        pretrain = [t.strip() for t in (pretrain_tasks or "").split(",") if t.strip()] or None
        work = None
        if work_dir is not None:
            key = fingerprint(resolved, shards, stage_tasks, stages, pretrain_shards, pretrain)
            work, resume = work_folder(work_dir, target, key)
            if resume:
                typer.echo(f"sce-train: continuing the interrupted run in {work}", err=True)
        after = after_stage_hook(ctx)
        run = train(
            TrainRequest(
                shards=shards,
                out=work or target,
                config=resolved,
                stages_file=stages,
                stage_tasks=stage_tasks,
                resume=resume,
                continue_run=continue_run is not None,
                pretrain_shards=pretrain_shards,
                pretrain_tasks=pretrain,
                after_stage=after,
                progress=not quiet,
            )
        )
    except TrainError as err:
        typer.echo(f"sce-train: error: {err}", err=True)
        raise typer.Exit(1) from err
    except KeyboardInterrupt:
        again = "the same command" if work_dir is not None else "with --resume"
        typer.echo(f"sce-train: interrupted; rerun {again} to continue", err=True)
        sys.exit(130)
    if work is not None:
        publish(work, target)
        run = RunDir(target)
    if os.environ.get("RANK", "0") == "0":  # under torchrun, once
        typer.echo(f"run: {run.root}")


if __name__ == "__main__":
    app()
