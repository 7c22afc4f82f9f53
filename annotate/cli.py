"""`sce-annotate`: read recordings into canonical demos (`inspect`, `check`)."""

from __future__ import annotations

import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Annotated

import typer
from tqdm import tqdm

from annotate.errors import AnnotateError
from annotate.inputs import Skipped, iter_demos
from annotate.readers import get_reader
from annotate.readers.base import Inspection, ReadOptions
from annotate.readers.detect import FORMATS, detect, iter_inputs
from annotate.topic_map import load_topic_map

app = typer.Typer(
    help="Turn recorded manipulation demos (HDF5, MCAP, ROS 1/2 bags, LeRobot) into "
    "canonical demos; `inspect` shows what a recording holds, `check` reads every episode.",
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
                typer.echo(format_inspection(reader.inspect(path, options)))
    except AnnotateError as error:
        _fail(error)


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
        options = _options(topic_map, typestore, sync_rate, staleness, salvage, filter_key)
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
        tmp = report.with_name(f".{report.name}.tmp-{os.getpid()}")
        payload = {"episodes": episodes, "skipped": [asdict(s) for s in skipped]}
        tmp.write_text(json.dumps(payload, indent=1) + "\n", encoding="utf-8")
        os.replace(tmp, report)


if __name__ == "__main__":
    app()
