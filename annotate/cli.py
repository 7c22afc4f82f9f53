"""`sce-annotate`: recorded demos -> skill-annotated Parquet shards and a versioned skill base.

`sce-annotate DEMOS --out SHARDS` runs the annotation (the `run` subcommand); `inspect`, `check`
and `skills` look at recordings and skill bases; `export` writes shards as a LeRobot dataset.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Any

import typer
from tqdm import tqdm
from typer.core import TyperGroup

from annotate.errors import AnnotateError
from annotate.inputs import Skipped, iter_demos
from annotate.pipeline import RunSummary
from annotate.readers import get_reader
from annotate.readers.base import Inspection, Reader, ReadOptions
from annotate.readers.detect import FORMATS, detect, iter_inputs
from annotate.readers.topic_map import load_topic_map
from contract import atomic
from skillbase import SkillBaseError


class _DefaultToRun(TyperGroup):
    """`sce-annotate DEMOS --out SHARDS` means `sce-annotate run DEMOS --out SHARDS`."""

    # ctx is Any: its class is click's Context or, in newer typer, typer's vendored copy of it
    # (typer._click), so no one import names it for every typer this project allows.
    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and args[0] not in ("--help", "-h"):
            args = ["run", *args]
        return super().parse_args(ctx, args)


app = typer.Typer(
    cls=_DefaultToRun,
    help="Turn recorded manipulation demos (HDF5, MCAP, ROS 1/2 bags, LeRobot) into "
    "skill-annotated Parquet shards with a versioned JSON skill base. "
    "`sce-annotate DEMOS --out SHARDS [OPTIONS]` runs the annotation (see `run --help`); "
    "`inspect` shows what a recording holds, `check` reads every episode, `skills` lists or "
    "diffs a skill base, `export` writes shards as a LeRobot dataset.",
    no_args_is_help=True,
    add_completion=False,
)

FormatOption = Annotated[
    str | None,
    typer.Option("--format", help=f"Force the input format ({', '.join(FORMATS)}); "
                 "default: detect by folder markers, magic bytes and suffix."),
]
TopicMapOption = Annotated[
    Path | None,
    typer.Option(help="YAML topic map: which topic/field is each camera, the end-effector "
                 "pose, joints, gripper, action, instruction (default: autodetect)."),
]
TypestoreOption = Annotated[
    str | None,
    typer.Option(help="rosbags type store for bags without message definitions, "
                 "e.g. ros2_humble, ros1_noetic."),
]
SyncRateOption = Annotated[
    float | None,
    typer.Option(help="Resample onto this rate (Hz) instead of the reference camera."),
]
StalenessOption = Annotated[
    float,
    typer.Option(help="As-of window (s): a frame whose stream is older is dropped."),
]
SalvageOption = Annotated[
    bool, typer.Option(help="Read the complete chunks of truncated MCAP files.")
]
FilterKeyOption = Annotated[
    str | None, typer.Option(help="robomimic HDF5: read only the demos of mask/<KEY>.")
]
DeriveActionsOption = Annotated[
    bool, typer.Option(help="Bags and MCAP without an action stream: derive each frame's "
                       "action from the next end-effector pose (OSC_POSE deltas: 0.05 m, "
                       "0.5 rad per unit) and the gripper opening (-1 open, +1 close); the "
                       "manifest marks such episodes \"action\": \"derived\".")
]


def _fail(error: Exception) -> None:
    typer.echo(f"sce-annotate: error: {error}", err=True)
    raise typer.Exit(1)


def _options(
    topic_map: Path | None,
    typestore: str | None,
    sync_rate: float | None,
    staleness: float,
    salvage: bool,
    filter_key: str | None,
    derive_actions: bool = False,
) -> ReadOptions:
    load_topic_map(topic_map)  # fail early, in one line, on a bad topic map
    if sync_rate is not None and sync_rate <= 0:
        raise AnnotateError(f"--sync-rate must be positive, got {sync_rate}")
    if staleness <= 0:
        raise AnnotateError(f"--staleness must be positive, got {staleness}")
    return ReadOptions(
        topic_map=topic_map,
        sync_rate=sync_rate,
        staleness=staleness,
        typestore=typestore,
        salvage=salvage,
        filter_key=filter_key,
        derive_actions=derive_actions,
    )


def format_inspection(report: Inspection) -> str:
    """The table `inspect` prints."""
    lines = [f"{report.path}  format={report.format}  episodes={report.episodes}"]
    header = f"  {'topic':40s} {'type':34s} {'count':>7s} {'rate Hz':>8s} {'span s':>8s}  role"
    lines.append(header)
    for s in report.streams:
        span = max(0.0, s.end - s.start)
        lines.append(
            f"  {s.topic:40s} {s.type:34s} {s.count:7d} {s.rate_hz:8.2f} {span:8.2f}  "
            f"{s.role or '-'}"
        )
    lines.append(f"  missing: {', '.join(report.missing) if report.missing else 'nothing'}")
    lines += [f"  note: {note}" for note in report.notes]
    return "\n".join(lines)


@app.command("inspect")
def inspect_command(
    paths: Annotated[list[Path], typer.Argument(help="Recordings (files, bag folders, "
                                                  "datasets, or folders of them).")],
    fmt: FormatOption = None,
    topic_map: TopicMapOption = None,
    typestore: TypestoreOption = None,
    salvage: SalvageOption = False,
) -> None:
    """Print each input's streams (topic, type, count, rate, time span), the role each maps
    to, and which required roles are missing."""
    try:
        options = _options(topic_map, typestore, None, 0.15, salvage, None)
        for root in paths:
            for path in iter_inputs(root):
                reader = get_reader(fmt or detect(path))
                report = reader.inspect(path, options)
                typer.echo(format_inspection(report))
                if not report.missing:
                    typer.echo(f"  {_first_episode_gripper(reader, path, options)}")
    except AnnotateError as error:
        _fail(error)


def _first_episode_gripper(reader: Reader, path: Path, options: ReadOptions) -> str:
    """Which signal times the first episode's gripper boundaries, or why it cannot be said."""
    from annotate.segment import describe_gripper

    try:
        demo = next(iter(reader.episodes(path, options)), None)
    except AnnotateError as error:
        return f"first episode: not read ({error})"
    return "first episode: " + (describe_gripper(demo) if demo else "no episodes")


@app.command("check")
def check_command(
    demos: Annotated[Path, typer.Argument(help="A recording or a folder of recordings.")],
    fmt: FormatOption = None,
    topic_map: TopicMapOption = None,
    typestore: TypestoreOption = None,
    sync_rate: SyncRateOption = None,
    staleness: StalenessOption = 0.15,
    salvage: SalvageOption = False,
    filter_key: FilterKeyOption = None,
    derive_actions: DeriveActionsOption = False,
    skip_bad: Annotated[
        bool, typer.Option(help="Record unreadable inputs with their reason and go on.")
    ] = False,
    report: Annotated[
        Path | None,
        typer.Option(help="Write a JSON report (episodes read, inputs skipped and why)."),
    ] = None,
) -> None:
    """Read every episode into a canonical demo and validate it (nothing is written except
    the optional report)."""
    skipped: list[Skipped] = []
    episodes: list[dict[str, object]] = []
    try:
        options = _options(
            topic_map, typestore, sync_rate, staleness, salvage, filter_key, derive_actions
        )
        stream = iter_demos(demos, options, fmt, skip_bad, on_skip=skipped.append)
        for demo in tqdm(stream, desc="check", unit="episode"):
            episodes.append(
                {
                    "episode_id": demo.episode_id,
                    "task": demo.task,
                    "source": demo.source.path,
                    "key": demo.source.key,
                    "frames": demo.length,
                    "cameras": sorted(demo.images),
                    "dropped": demo.sync.dropped,
                }
            )
    except AnnotateError as error:
        _fail(error)
    frames = sum(int(e["frames"]) for e in episodes)  # type: ignore[call-overload]
    typer.echo(f"read {len(episodes)} episodes, {frames} frames; skipped {len(skipped)} inputs")
    for item in skipped:
        typer.echo(f"skipped: {item.reason}")
    if report is not None:
        payload = {"episodes": episodes, "skipped": [asdict(s) for s in skipped]}
        atomic.write_text(report, json.dumps(payload, indent=1) + "\n")


def format_summary(summary: RunSummary) -> str:
    """The closing table of a run."""
    rows = [
        ("run", summary.run),
        ("episodes", str(summary.episodes)),
        ("frames", str(summary.frames)),
        ("segments", str(summary.segments)),
        ("segments before merging", str(summary.phase1_segments)),
        ("gripper boundaries timed by", ", ".join(
            f"{source} ({count})" for source, count in sorted(summary.gripper_sources.items())
        ) or "-"),
        ("sync warnings", str(sum(summary.sync_warnings.values()))),
        ("skills added", str(summary.skills_added)),
        ("skills reused", str(summary.skills_reused)),
        ("episodes already in the shards", str(summary.duplicates)),
        ("inputs skipped", str(len(summary.skipped))),
        ("time", f"{summary.seconds:.1f} s"),
    ]
    lines = [f"{key:32s} {value}" for key, value in rows]
    warned = {path: n for path, n in summary.sync_warnings.items() if n}
    if warned:
        lines.append("sync warnings per input (all of them in manifest.json):")
        lines += [f"  {path}: {count}" for path, count in warned.items()]
    if summary.sequences:
        lines.append("skill sequence per task (first episode):")
        for task, names in summary.sequences.items():
            lines.append(f"  {task}: " + " -> ".join(names))
    return "\n".join(lines)


@app.command("run")
def run_command(
    demos: Annotated[Path, typer.Argument(help="A recording or a folder of recordings.")],
    out: Annotated[Path, typer.Option(help="Shards folder to create or append to.")],
    config: Annotated[
        Path | None,
        typer.Option(help="YAML config with sections read/segment/grounding/pipeline/match; "
                     "flags below override it."),
    ] = None,
    skill_base: Annotated[
        Path | None,
        typer.Option(help="Versioned JSON skill base to grow (shared between runs and "
                     "annotators; default: OUT/skillbase.json). OUT/skillbase.json is always "
                     "a copy of the version the shards use."),
    ] = None,
    grounder: Annotated[
        str | None, typer.Option(help="Phase 2 grounder: stub (default, offline), openai "
                                 "(any OpenAI-compatible server), transformers (local VLM).")
    ] = None,
    base_url: Annotated[
        str | None, typer.Option(help="openai: the server's API root, e.g. "
                                 "http://127.0.0.1:8000/v1.")
    ] = None,
    model: Annotated[str | None, typer.Option(help="openai: the model name to ask.")] = None,
    model_path: Annotated[
        Path | None, typer.Option(help="transformers: local Qwen2-VL/Qwen2.5-VL model folder.")
    ] = None,
    cache_dir: Annotated[
        Path | None, typer.Option(help="On-disk cache of grounder answers (openai, "
                                  "transformers): an identical rerun asks nothing.")
    ] = None,
    fallback: Annotated[
        str | None, typer.Option(help="When the model gives no valid answer after retries: "
                                 "fail (stop) or stub (name the segment with the stub).")
    ] = None,
    skill_names: Annotated[
        str | None, typer.Option(help="Granularity of the stub's skill names (and of the "
                                 "model grounders' stub fallback): object (default, \"grasp "
                                 "the can\") or action (\"grasp\", shared by every task).")
    ] = None,
    workers: Annotated[
        int | None, typer.Option(help="Processes for reading, segmentation and encoding; the "
                                 "result does not depend on it.")
    ] = None,
    executor: Annotated[
        str | None, typer.Option(help="local (process pool) or ray (the same steps on a Ray "
                                 "cluster).")
    ] = None,
    ray_address: Annotated[
        str | None, typer.Option(help="ray: cluster address (default: start a local Ray).")
    ] = None,
    flush_every: Annotated[
        int | None, typer.Option(help="Episodes per commit (parts, skill base, manifest); a "
                                 "kill loses at most this much work.")
    ] = None,
    resume: Annotated[
        bool, typer.Option(help="Finish the interrupted last run in OUT (safe after kill -9; "
                                 "same settings; workers and --skip-bad may change).")
    ] = False,
    abandon: Annotated[
        bool, typer.Option(help="Close the interrupted last run in OUT as it stands (the "
                                "episodes it committed stay) and start a new run with these "
                                "settings. A run that failed on an error needs neither this "
                                "nor --resume: it closed itself.")
    ] = False,
    preview: Annotated[
        Path | None, typer.Option(help="Write one PNG per episode here: key frames, segments "
                                  "coloured by skill, gripper and speed, boundaries.")
    ] = None,
    skip_bad: Annotated[
        bool, typer.Option(help="Record unreadable inputs with their reason and go on.")
    ] = False,
    cameras: Annotated[
        str | None, typer.Option(help="Comma-separated cameras to store (default: all).")
    ] = None,
    jpeg_quality: Annotated[int | None, typer.Option(help="JPEG quality of stored frames.")] = None,
    state: Annotated[
        str | None,
        typer.Option(
            help="observation.state: robot (eef pose, gripper, joints; "
            "the default), robot+objects (then each demo's object "
            "observation, HDF5 obs/object, which every demo must have) or eef (eef pose "
            "and gripper only, and only the cameras named by --cameras: the layout every "
            "recording has, for a folder that mixes HDF5 and ROS recordings)."
        ),
    ] = None,
    embedder_path: Annotated[
        Path | None, typer.Option(help="Local sentence-embedding model folder for matching "
                                  "candidate skill names by meaning (default: names only).")
    ] = None,
    match_threshold: Annotated[
        float | None, typer.Option(help="Cosine similarity needed to reuse a skill "
                                   "(with --embedder-path; default 0.85).")
    ] = None,
    fmt: FormatOption = None,
    topic_map: TopicMapOption = None,
    typestore: TypestoreOption = None,
    sync_rate: SyncRateOption = None,
    staleness: Annotated[
        float | None, typer.Option(help="As-of window (s): a frame whose stream is older is "
                                   "dropped (default 0.15).")
    ] = None,
    salvage: Annotated[
        bool | None, typer.Option(help="Read the complete chunks of truncated MCAP files.")
    ] = None,
    filter_key: FilterKeyOption = None,
    derive_actions: DeriveActionsOption = False,
    lerobot: Annotated[
        Path | None, typer.Option(help="Then export OUT as a LeRobot v3.0 dataset into this "
                                  "new folder (`export --format lerobot` with its defaults).")
    ] = None,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
) -> None:
    """Annotate DEMOS into skill-annotated Parquet shards in OUT (appending when OUT exists)."""
    from annotate.config import resolve_config
    from annotate.pipeline import annotate

    try:
        if lerobot is not None and lerobot.exists():  # before the run, not after it
            raise AnnotateError(f"{lerobot}: already exists; remove it or choose another "
                                "--lerobot")
        if topic_map is not None:
            load_topic_map(topic_map)
        resolved = resolve_config(
            config,
            {
                "read": {
                    "topic_map": topic_map, "typestore": typestore, "sync_rate": sync_rate,
                    "staleness": staleness, "salvage": salvage, "filter_key": filter_key,
                    "derive_actions": derive_actions or None,
                },
                "grounding": {
                    "grounder": grounder, "base_url": base_url, "model": model,
                    "model_path": model_path, "cache_dir": cache_dir, "fallback": fallback,
                    "skill_names": skill_names,
                },
                "pipeline": {
                    "workers": workers, "executor": executor, "ray_address": ray_address,
                    "flush_every": flush_every, "jpeg_quality": jpeg_quality, "format": fmt,
                    "skip_bad": skip_bad or None,
                    "state": state,
                    "cameras": tuple(c for c in cameras.split(",") if c) if cameras else None,
                },
                "match": {"embedder_path": embedder_path, "threshold": match_threshold},
            },
        )
        summary = annotate(
            demos, out, resolved, skill_base=skill_base, resume=resume, abandon=abandon,
            preview=preview,
            progress=not quiet,
            on_skip=lambda reason: typer.echo(f"skipped: {reason}", err=True),
        )
    except (AnnotateError, SkillBaseError) as error:
        _fail(error)
    typer.echo(format_summary(summary))
    typer.echo(f"shards: {out}")
    if lerobot is not None:
        from annotate.export import export_lerobot, format_report

        try:
            typer.echo(format_report(export_lerobot(out, lerobot, progress=not quiet)))
        except AnnotateError as error:
            _fail(error)


@app.command("skills")
def skills_command(
    base: Annotated[
        Path, typer.Argument(help="A skill base JSON file (e.g. SHARDS/skillbase.json).")
    ],
    diff_versions: Annotated[
        tuple[int, int] | None,
        typer.Option("--diff", help="Diff two versions of the base, e.g. --diff 1 2."),
    ] = None,
) -> None:
    """List the skills of a base (id, name, count, first seen, aliases), or diff two versions."""
    from skillbase import diff, format_diff, format_table, history_version, load

    try:
        current = load(base)
        if diff_versions is None:
            typer.echo(f"{base}: version {current.version}, {len(current.skills)} skills")
            typer.echo(format_table(current))
        else:
            old, new = (history_version(current, v) for v in diff_versions)
            typer.echo(format_diff(diff(old, new)))
    except SkillBaseError as error:
        _fail(error)


@app.command("export")
def export_command(
    shards: Annotated[Path, typer.Argument(help="A shards folder written by sce-annotate.")],
    out: Annotated[Path, typer.Option(help="Dataset folder to create (must not exist); "
                                      "built beside it in .NAME.incomplete, renamed when "
                                      "complete.")],
    fmt: Annotated[str, typer.Option("--format", help="Output format: lerobot (LeRobot "
                                     "dataset v3.0, the only one).")] = "lerobot",
    prompt: Annotated[str, typer.Option(help="The frame's language prompt (LeRobot's task): "
                                        "instruction (the episode's) or skill (the name of "
                                        "the skill the frame is grounded in).")] = "instruction",
    vcodec: Annotated[str, typer.Option(help="Video codec: h264 (libx264; every FFmpeg "
                                        "decodes it) or av1 (libsvtav1; smaller).")] = "h264",
    crf: Annotated[int | None, typer.Option(help="Encoder quality (constant rate factor): "
                                            "lower is closer to the shards' frames and "
                                            "larger (default: 18 h264, 30 av1).")] = None,
    gop: Annotated[int, typer.Option(help="Frames between keyframes (2, as LeRobot: fast "
                                     "random access for training).")] = 2,
    pix_fmt: Annotated[str, typer.Option(help="yuv420p (LeRobot's, plays everywhere) or "
                                         "yuv444p (h264 only: full-resolution colour).")
                       ] = "yuv420p",
    fps: Annotated[int | None, typer.Option(help="Dataset frame rate (default: from the "
                                            "shards' timestamps).")] = None,
    frames_per_file: Annotated[int, typer.Option(help="Frames per data file and mp4 before "
                                                 "the next file begins.")] = 20_000,
    robot_type: Annotated[str | None, typer.Option(help="robot_type in meta/info.json.")
                          ] = "panda",
    encoder_threads: Annotated[int | None, typer.Option(help="Threads per video encoder (0: "
                                                        "FFmpeg's choice; default: 1 for "
                                                        "frames up to 128x128 px, else 0).")
                               ] = None,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
) -> None:
    """Export annotated shards as a LeRobot v3.0 dataset: Parquet frames, MP4 video per
    camera, and each frame's skill as its subtask (subtask_index, meta/subtasks.parquet)."""
    from annotate.export import ExportConfig, export_lerobot, format_report

    try:
        if fmt != "lerobot":
            raise AnnotateError(f"--format {fmt}: unknown export format (known: lerobot)")
        config = ExportConfig(
            vcodec=vcodec, crf=crf, gop=gop, pix_fmt=pix_fmt, prompt=prompt,  # type: ignore[arg-type]
            fps=fps, frames_per_file=frames_per_file, robot_type=robot_type,
            encoder_threads=encoder_threads,
        )
        report = export_lerobot(shards, out, config, progress=not quiet)
    except AnnotateError as error:
        _fail(error)
    typer.echo(format_report(report))


if __name__ == "__main__":  # after every command is registered
    app()
