"""`sce-eval RUN_DIR` (closed-loop evaluation, metrics, analyses, plots) and `sce-report
RUN_DIR...` (the comparison table). Both only parse arguments and call the library."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from evaluate.analyses import AnalysisSettings, analyse_run
from evaluate.errors import EvaluateError
from evaluate.plots import plot_run
from evaluate.policy import DEFAULT_LOADER
from evaluate.report import report
from evaluate.run_dir import load_run
from evaluate.stage_eval import EvalSettings, evaluate_run
from evaluate.work_dir import publish, work_folder
from sim.errors import SimError

eval_app = typer.Typer(
    help="Evaluate every stage of a training run in closed loop: R matrix, FWT/NBT/AUC/Final SR "
    "(RUN_DIR/metrics.json), optional feature-drift and alpha analyses, PNG plots. Resumable.",
    no_args_is_help=True,
    add_completion=False,
)
report_app = typer.Typer(
    help="Compare evaluated runs in the paper's table format (mean ± std over seeds).",
    no_args_is_help=True,
    add_completion=False,
)


def _fail(program: str, error: Exception) -> None:
    typer.echo(f"{program}: error: {error}", err=True)
    raise typer.Exit(1)


@eval_app.command()
def evaluate_command(
    run_dir: Annotated[
        Path, typer.Argument(help="Run directory written by sce-train (stages.json, checkpoints/).")
    ],
    episodes: Annotated[
        int, typer.Option(help="Rollout episodes per task and stage (the paper uses 50).")
    ] = 20,
    final_episodes: Annotated[
        int | None,
        typer.Option(
            help="Episodes per task at the run's last stage instead (default: --episodes); "
            "they decide Final SR, so more there narrow its 95 % interval most."
        ),
    ] = None,
    workers: Annotated[
        int, typer.Option(help="Processes the episodes are spread over (1 = this process).")
    ] = 1,
    exec_steps: Annotated[
        int | None,
        typer.Option(help="Actions executed per predicted chunk before replanning (default H)."),
    ] = None,
    video: Annotated[
        bool, typer.Option(help="Write mp4 videos of the first episodes of each task.")
    ] = False,
    video_episodes: Annotated[
        int, typer.Option(help="With --video: how many episodes of each task are filmed.")
    ] = 3,
    drift: Annotated[
        bool,
        typer.Option(
            help="Also measure old-task feature drift and shared-anchor state gaps (Sec. 4.4); "
            "keeps every episode's simulator states for the anchors."
        ),
    ] = False,
    alpha: Annotated[
        bool, typer.Option(help="Also measure DETE's alpha at skill transitions (Fig. 5).")
    ] = False,
    alpha_episodes: Annotated[
        int,
        typer.Option(help="With --alpha: demos per task, the held-out ones first, then "
                     "training demos up to this count (more demos, more transitions, a "
                     "narrower band)."),
    ] = AnalysisSettings.alpha_episodes,
    device: Annotated[str, typer.Option(help="Device the policy runs on (cpu, cuda).")] = "cpu",
    threads: Annotated[
        int,
        typer.Option(help="torch threads per process while a policy runs (batch-1 inference "
                     "is fastest on 1; 0: torch's default in this process, an equal share of "
                     "the cores in each worker). Workers x threads are kept within the cores "
                     "the process may use."),
    ] = 1,
    policy_loader: Annotated[
        str,
        typer.Option(
            help="module:callable(run_dir, stage, device) that loads a stage's policy; "
            "evaluate.expert_policy:load_expert_policy rolls out the scripted experts instead."
        ),
    ] = DEFAULT_LOADER,
    restart: Annotated[
        bool, typer.Option(help="Discard stored episodes and evaluate every stage from scratch.")
    ] = False,
    plots: Annotated[bool, typer.Option(help="Write PNG plots into RUN_DIR/plots/.")] = True,
    work_dir: Annotated[
        Path | None,
        typer.Option(
            help="Store the episodes in WORK_DIR/<run name>-eval-<key>/ while evaluating and move "
            "them to RUN_DIR/eval when done, so a killed `dvc repro` (which deletes RUN_DIR/eval) "
            "continues from the episodes already run."
        ),
    ] = None,
) -> None:
    """Evaluate RUN_DIR: every finished stage on every task seen so far, then the metrics."""
    settings = EvalSettings(
        episodes=episodes,
        final_episodes=final_episodes,
        workers=workers,
        exec_steps=exec_steps,
        video_episodes=video_episodes if video else 0,
        save_states=drift,
        device=device,
        loader=policy_loader,
        threads=threads or None,
    )
    try:
        store = None
        if work_dir is not None:
            load_run(run_dir)  # a wrong RUN_DIR fails before anything is moved
            store = work_folder(work_dir, run_dir)
        document = evaluate_run(
            run_dir, settings, restart=restart, progress=typer.echo, store=store
        )
        if store is not None:
            publish(store, run_dir)
        if drift or alpha:
            analyse_run(
                load_run(run_dir),
                AnalysisSettings(
                    exec_steps=exec_steps, device=device, loader=policy_loader,
                    threads=threads or None, alpha_episodes=alpha_episodes,
                ),
                drift=drift,
                alpha=alpha,
                progress=typer.echo,
            )
        written = plot_run(run_dir) if plots else []
    except (EvaluateError, SimError) as error:
        _fail("sce-eval", error)
        return
    values = ", ".join(
        f"{name} {'–' if value is None else f'{100 * value:.1f}'}"
        for name, value in document["metrics"].items()
    )
    typer.echo(f"{run_dir}: {values} -> {run_dir / 'metrics.json'}")
    for path in written:
        typer.echo(f"plot {path}")


@report_app.command()
def report_command(
    run_dirs: Annotated[
        list[Path], typer.Argument(help="Evaluated run directories (each with metrics.json).")
    ],
    out: Annotated[
        Path | None, typer.Option(help="Also write the markdown table to this file.")
    ] = None,
    baseline: Annotated[
        str | None,
        typer.Option(help="A row's label (e.g. sce): the differences table then shows every "
                     "other row minus this one alone, the effect of what each run changes."),
    ] = None,
) -> None:
    """Print the comparison table of RUN_DIR... (one row per label: the run folder's name
    before `-s<seed>`, else its method; runs of one label are seeds)."""
    try:
        table = report(run_dirs, baseline)
    except EvaluateError as error:
        _fail("sce-report", error)
        return
    typer.echo(table, nl=False)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(table, encoding="utf-8")
