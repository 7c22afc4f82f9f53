"""`sce-sim`: list the task suite, measure the experts, record demo sets."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, NoReturn

import typer

from sim.errors import SimError
from sim.expert_eval import ExpertResult, evaluate_expert
from sim.libero.suites import INIT_STATES_PER_TASK
from sim.tasks import TASKS, parse_task_list

app = typer.Typer(
    help="Simulated manipulation tasks (robosuite) and the scripted-expert demo recorder.",
    no_args_is_help=True,
    add_completion=False,
)


def _fail(error: Exception) -> NoReturn:
    typer.echo(f"sce-sim: error: {error}", err=True)
    raise typer.Exit(1)


def _publish(work: Path, out: Path) -> None:
    """Move a finished recording from its work folder to `out`, or fail in one line."""
    from sim.work_dir import publish

    try:
        publish(work, out)
    except SimError as error:
        _fail(error)


RenderOption = Annotated[
    str, typer.Option(help="Render settings: cheap (no shadows/reflections/AA) or default.")
]


def _check_render(render: str) -> None:
    if render not in ("cheap", "default"):
        raise SimError(f"--render must be cheap or default, got {render!r}")


@app.command("tasks")
def tasks_command() -> None:
    """List the tasks: id, robosuite environment, horizon (steps at 20 Hz), instruction."""
    for spec in TASKS.values():
        typer.echo(f"{spec.id:22s} {spec.env_name:18s} {spec.horizon:4d}  {spec.instruction}")


@app.command("libero-tasks")
def libero_tasks_command(
    suite: Annotated[str, typer.Option(help="libero-goal, libero-long, or 'all'.")] = "all",
) -> None:
    """List the LIBERO tasks (benchmark order): id, horizon (steps at 20 Hz), instruction."""
    from sim.libero.suites import SUITES, suite_tasks

    try:
        specs = [s for name in SUITES for s in SUITES[name]] if suite == "all" else None
        specs = specs or list(suite_tasks(suite))
    except SimError as error:
        _fail(error)
    for spec in specs:
        typer.echo(f"{spec.id:50s} {spec.horizon:4d}  {spec.instruction}")


@app.command("libero-coverage")
def libero_coverage_command(
    suite: Annotated[str, typer.Option(help="libero-goal or libero-long.")] = "libero-goal",
    states: Annotated[
        int,
        typer.Option(help="Each expert runs from fixed initial states 0..N-1 (LIBERO has 50)."),
    ] = INIT_STATES_PER_TASK,
    out: Annotated[
        Path | None, typer.Option(help="Also write the markdown table to this file.")
    ] = None,
) -> None:
    """Measure the scripted experts over a LIBERO suite: success and mean length per task over
    the fixed initial states, or why a task has no expert; prints a markdown table."""
    if not 1 <= states <= INIT_STATES_PER_TASK:
        _fail(SimError(f"--states must be 1..{INIT_STATES_PER_TASK} (LIBERO's fixed states), "
                       f"got {states}"))
    from sim.libero.coverage import CoverageRow, markdown, suite_coverage

    def report(row: CoverageRow) -> None:
        typer.echo(f"{row.task}: {row.expert or 'none'} {row.successes}/{row.episodes}")

    try:
        table = markdown(suite_coverage(suite, states, report))
    except SimError as error:
        _fail(error)
    typer.echo(table)
    if out is not None:
        try:
            out.write_text(table, encoding="utf-8")
        except OSError as error:
            _fail(SimError(f"{out}: cannot write the table ({error.strerror})"))


@app.command("libero-setup")
def libero_setup_command() -> None:
    """Link the LIBERO asset packages into libero and write its config (no prompt, no download)."""
    from sim.libero import setup_libero

    try:
        assets, config = setup_libero()
    except SimError as error:
        _fail(error)
    typer.echo(f"libero assets: {assets}")
    typer.echo(f"libero config: {config}")


@app.command("record")
def record_command(
    tasks: Annotated[
        str,
        typer.Option(
            help="Comma-separated task ids (see `sce-sim tasks`), or 'all'; or LIBERO ids / a "
            "LIBERO suite (`sce-sim libero-tasks`), recorded as `sce-sim libero-record` does."
        ),
    ] = "lift,stack",
    demos_per_task: Annotated[
        int, typer.Option(help="Successful demos to keep per task; failed attempts are skipped.")
    ] = 3,
    fmt: Annotated[
        str,
        typer.Option(
            "--format",
            help="Output format: hdf5 (LIBERO layout), mcap (ROS 2 CDR), rosbag1, rosbag2.",
        ),
    ] = "hdf5",
    out: Annotated[Path, typer.Option(help="Output folder; a rerun into it resumes.")] = Path(
        "data/demos"
    ),
    seed: Annotated[
        int,
        typer.Option(
            help="Base seed: the same seed gives the same demos (LIBERO: the fixed initial "
            "states decide them, the seed is not used)."
        ),
    ] = 0,
    cameras: Annotated[
        str,
        typer.Option(help="Comma-separated cameras: agentview, eye_in_hand; '' for none."),
    ] = "agentview,eye_in_hand",
    image_size: Annotated[int, typer.Option(help="Square image side in pixels.")] = 84,
    image_encoding: Annotated[
        str,
        typer.Option(
            help="Images in mcap/bags: raw (sensor_msgs/Image) or png/jpeg (CompressedImage)."
        ),
    ] = "raw",
    camera_stride: Annotated[
        int,
        typer.Option(
            help="mcap/bags publish the cameras every N-th control step (state at 20 Hz), "
            "so the recording is multi-rate; 1 publishes every step."
        ),
    ] = 2,
    rosbag2_storage: Annotated[
        str, typer.Option(help="Storage plugin for rosbag2: sqlite3 or mcap.")
    ] = "sqlite3",
    render: RenderOption = "cheap",
    first_state: Annotated[
        int | None,
        typer.Option(
            help="LIBERO tasks only: first fixed initial state (0-49) to record from. Default: "
            "50 - demos per task, the last states, so that evaluation episodes (state 0 up) "
            "never start where a demo did."
        ),
    ] = None,
    state: Annotated[
        str,
        typer.Option(
            help="What the demos observe besides the cameras: robot (eef pose, gripper, "
            "joints) or robot+objects (also the task objects' poses, written as obs/object; "
            "hdf5 only)."
        ),
    ] = "robot",
    work_dir: Annotated[
        Path | None,
        typer.Option(
            help="Record in WORK_DIR/<out name>-<hash of the settings>/ and move the finished "
            "recording to --out: a killed run continues there even when --out was deleted "
            "(as DVC deletes a stage's outputs before it reruns the stage)."
        ),
    ] = None,
) -> None:
    """Record successful scripted-expert demos, one file (or bag folder) per demo.

    LIBERO tasks are recorded in LIBERO's own layout, one HDF5 file per task (`libero-record`).
    """
    from sim.recording import RecordConfig, record_demos
    from sim.task_env import is_libero_task
    from sim.work_dir import work_folder
    from sim.writers import WriterOptions

    target = out
    if work_dir is not None:
        settings = {
            "tasks": tasks, "demos_per_task": demos_per_task, "format": fmt, "seed": seed,
            "cameras": cameras, "image_size": image_size, "image_encoding": image_encoding,
            "camera_stride": camera_stride, "rosbag2_storage": rosbag2_storage,
            "render": render, "first_state": first_state, "state": state,
        }
        out = work_folder(work_dir, target, settings)

    parts = [part.strip() for part in tasks.split(",") if part.strip()]
    libero = [is_libero_task(part) for part in parts]
    if parts and all(libero):
        if fmt != "hdf5":
            _fail(SimError(f"LIBERO tasks record as LIBERO's HDF5 layout only, not --format {fmt}"))
        if state != "robot":
            _fail(SimError("LIBERO tasks record the robot state only (--state robot)"))
        if first_state is None:
            first_state = max(INIT_STATES_PER_TASK - demos_per_task, 0)
        libero_record_command(
            tasks=tasks,
            demos_per_task=demos_per_task,
            first_state=first_state,
            out=out,
            cameras=cameras,
            image_size=image_size,
            render=render,
        )
        if work_dir is not None:
            _publish(out, target)
            typer.echo(f"moved the recording to {target}")
        return
    try:
        if any(libero):
            raise SimError(f"--tasks mixes LIBERO and robosuite tasks ({tasks}); record them apart")
        if first_state is not None:
            raise SimError("--first-state applies to LIBERO tasks only")
        _check_render(render)
        config = RecordConfig(
            tasks=tuple(spec.id for spec in parse_task_list(tasks)),
            demos_per_task=demos_per_task,
            fmt=fmt,
            out=out,
            seed=seed,
            cameras=tuple(c.strip() for c in cameras.split(",") if c.strip()),
            image_size=image_size,
            render=render,  # type: ignore[arg-type]
            writer=WriterOptions(
                image_encoding=image_encoding,  # type: ignore[arg-type]
                camera_stride=camera_stride,
                rosbag2_storage=rosbag2_storage,  # type: ignore[arg-type]
            ),
            state=state,
        )
        index = record_demos(config)
    except SimError as error:
        _fail(error)
    if work_dir is not None:
        _publish(out, target)
    typer.echo(f"recorded {len(index['demos'])} demos into {target}")


@app.command("libero-record")
def libero_record_command(
    tasks: Annotated[
        str,
        typer.Option(
            help="Comma-separated LIBERO task ids or <suite>:<index> (`sce-sim libero-tasks`), "
            "or a suite name (libero-goal) for all its tasks that have a scripted expert."
        ),
    ] = "libero-goal",
    demos_per_task: Annotated[
        int,
        typer.Option(
            help="Demos per task (1-50), one per fixed initial state; states where the expert "
            "fails are skipped and listed in recording.json."
        ),
    ] = 50,
    first_state: Annotated[
        int, typer.Option(help="First fixed initial state (0-49) to try; later ones follow.")
    ] = 0,
    out: Annotated[
        Path,
        typer.Option(
            help="Output folder: <out>/<libero suite>/<task>_demo.hdf5 as in LIBERO's datasets; "
            "a rerun keeps the files recorded with the same settings."
        ),
    ] = Path("data/libero"),
    cameras: Annotated[
        str,
        typer.Option(help="Comma-separated cameras: agentview, eye_in_hand; '' for none."),
    ] = "agentview,eye_in_hand",
    image_size: Annotated[
        int, typer.Option(help="Square image side in pixels (LIBERO's datasets: 128).")
    ] = 128,
    render: RenderOption = "cheap",
) -> None:
    """Record scripted-expert LIBERO demos in LIBERO's HDF5 layout, one file per task."""
    from sim.libero.recording import LiberoRecordConfig, parse_libero_tasks, record_libero

    try:
        _check_render(render)
        config = LiberoRecordConfig(
            tasks=parse_libero_tasks(tasks),
            out=out,
            demos_per_task=demos_per_task,
            first_state=first_state,
            cameras=tuple(c.strip() for c in cameras.split(",") if c.strip()),
            image_size=image_size,
            render=render,  # type: ignore[arg-type]
        )
        index = record_libero(config, progress=typer.echo)
    except SimError as error:
        _fail(error)
    demos = sum(entry["demos"] for entry in index["tasks"].values())
    typer.echo(f"{demos} demos of {len(index['tasks'])} tasks in {out}")


def _markdown(results: list[ExpertResult], episodes: int, seed: int) -> str:
    lines = [
        f"Scripted-expert success over {episodes} seeded episodes per task (base seed {seed}), "
        "measured with `sce-sim experts`.",
        "",
        "| task | success | mean length (steps at 20 Hz) |",
        "| --- | --- | --- |",
    ]
    for r in results:
        lines.append(
            f"| {r.task} | {r.successes}/{r.episodes} ({100 * r.success_rate:.0f} %) "
            f"| {r.mean_length:.1f} |"
        )
    return "\n".join(lines) + "\n"


@app.command("experts")
def experts_command(
    tasks: Annotated[str, typer.Option(help="Comma-separated task ids, or 'all'.")] = "all",
    episodes: Annotated[int, typer.Option(help="Seeded episodes per task.")] = 50,
    seed: Annotated[int, typer.Option(help="Base seed of the episodes.")] = 0,
    markdown: Annotated[
        Path | None, typer.Option(help="Also write the table as markdown to this file.")
    ] = None,
) -> None:
    """Measure each scripted expert (state only, no cameras): success rate and mean length."""
    try:
        specs = parse_task_list(tasks)
    except SimError as error:
        _fail(error)
    results = []
    for spec in specs:
        result = evaluate_expert(spec, list(TASKS).index(spec.id), episodes, seed)
        results.append(result)
        typer.echo(
            f"{spec.id:22s} {result.successes:3d}/{result.episodes} "
            f"mean length {result.mean_length:.1f}"
        )
    table = _markdown(results, episodes, seed)
    if markdown is not None:
        markdown.write_text(table, encoding="utf-8")
    if any(r.success_rate < 0.9 for r in results):
        typer.echo("sce-sim: some experts are below 90 % success", err=True)
        sys.exit(1)


if __name__ == "__main__":
    app()
