"""`sce-annotate export SHARDS --format lerobot --out DIR`: shards -> a LeRobot v3.0 dataset.

The shards are read through the contract's reader (`contract.manifest`, `contract.reader`),
one episode at a time; JPEG frames are decoded and re-encoded as video (`annotate.export.video`);
the skill annotation rides along in LeRobot's subtask convention (`annotate.export.skills`).
The dataset is built in `.<name>.incomplete` beside DIR and renamed to DIR when complete, so
DIR either does not exist or is a whole dataset; a killed export leaves only the staging
folder, which the next export removes.
"""

from __future__ import annotations

import shutil
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from annotate.errors import BadInputError
from annotate.export.config import ExportConfig
from annotate.export.errors import ExportError
from annotate.export.lerobot_format import fsync_tree, write_json
from annotate.export.skills import subtask_names
from annotate.export.writer import DatasetWriter
from annotate.readers.video import decode_images
from contract import ContractError
from contract.manifest import MANIFEST, SKILLBASE_COPY, TOOL_VERSION, EpisodeRecord, read_manifest
from contract.reader import read_rows
from contract.writer import EpisodeRows
from skillbase import SkillBaseError
from skillbase import load as load_skillbase

PROVENANCE_PATH = "meta/sce_export.json"  # where the shards came from, the skill base version
SKILLBASE_PATH = "meta/skillbase.json"  # the skill base the subtask indices refer to


@dataclass(frozen=True)
class ExportReport:
    """What an export wrote. seconds: wall time; bytes: size of the dataset folder.

    max_retime_s: the largest gap between a shard timestamp and the frame's LeRobot time
    (frame_index / fps); more than half a frame period means frames were dropped or the rate
    varies, which a LeRobot dataset (one fixed fps) cannot express.
    """

    out: Path
    episodes: int
    frames: int
    cameras: tuple[str, ...]
    fps: int
    skills: int
    skillbase_version: int
    seconds: float
    bytes: int
    max_retime_s: float


def folder_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file())


def infer_fps(shards: Path, first: EpisodeRows) -> int:
    """The shards' frame rate: the median timestamp step of the first episode, rounded."""
    steps = np.diff(first.timestamps)
    if steps.size == 0 or not np.median(steps) > 0:
        raise ExportError(f"{shards}: cannot tell the frame rate from a one-frame episode; "
                          "pass --fps")
    return max(1, round(1.0 / float(np.median(steps))))


def _read(shards: Path, entry: EpisodeRecord) -> EpisodeRows:
    path = shards / entry.file
    try:
        episode = read_rows(path, entry.row_start)
    except ContractError as err:
        raise ExportError(f"{path}: cannot read episode {entry.episode_id} ({err})") from err
    if episode.episode_id != entry.episode_id or len(episode.timestamps) != entry.frames:
        raise ExportError(f"{path}: rows at {entry.row_start} are not episode "
                          f"{entry.episode_id} of the manifest (shards out of date?)")
    return episode


def _decode(episode: EpisodeRows, path: Path) -> dict[str, np.ndarray]:
    try:
        return {c: decode_images(jpegs, f"{path} episode {episode.episode_id} camera {c}")
                for c, jpegs in episode.images.items()}
    except BadInputError as err:
        raise ExportError(str(err)) from err


def export_lerobot(shards: Path, out: Path, config: ExportConfig | None = None, *,
                   progress: bool = True) -> ExportReport:
    """Export the shards folder `shards` as a LeRobot v3.0 dataset in `out` (must not exist)."""
    config = config or ExportConfig()
    started = time.perf_counter()
    if out.exists():
        raise ExportError(f"{out}: already exists; remove it or choose another --out")
    if not (shards / MANIFEST).is_file():
        raise ExportError(f"{shards}: no {MANIFEST} (not a shards folder written by sce-annotate)")
    try:
        manifest = read_manifest(shards)
    except ContractError as err:
        raise ExportError(str(err)) from err
    entries = manifest.episodes
    if manifest.layout is None or not entries:
        raise ExportError(f"{shards}: the shards hold no episodes")
    # The first episode is read and decoded while the rest is set up, each next one while
    # this one is encoded (both release the GIL): the export then runs at about the encoder's
    # own speed.
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="export-read") as reader:
        def load(entry: EpisodeRecord) -> tuple[EpisodeRows, dict[str, np.ndarray]]:
            episode = _read(shards, entry)
            return episode, _decode(episode, shards / entry.file)

        ahead: Future[tuple[EpisodeRows, dict[str, np.ndarray]]] = reader.submit(
            load, entries[0])
        try:
            base = load_skillbase(shards / SKILLBASE_COPY)
        except SkillBaseError as err:
            raise ExportError(str(err)) from err
        names = subtask_names(base, shards / SKILLBASE_COPY)
        staging = out.parent / f".{out.name}.incomplete"
        if staging.exists():
            shutil.rmtree(staging)  # a killed export's leftover: nothing in it is reused
        staging.mkdir(parents=True)
        writer: DatasetWriter | None = None
        retime = 0.0
        try:
            bar = tqdm(total=sum(e.frames for e in entries), unit="frame", desc="export",
                       disable=not progress)
            with bar:
                for number, entry in enumerate(entries):
                    episode, images = ahead.result()
                    if number + 1 < len(entries):
                        ahead = reader.submit(load, entries[number + 1])
                    if writer is None:  # the frame rate from the first episode, once read
                        fps = config.fps or infer_fps(shards, episode)
                        writer = DatasetWriter(staging, manifest.layout, fps, config)
                    times = episode.timestamps - episode.timestamps[0]
                    retime = max(retime,
                                 float(np.abs(times - np.arange(len(times)) / fps).max()))
                    writer.add(episode, images, names)
                    bar.update(entry.frames)
            assert writer is not None  # there is at least one entry
            writer.finish(names, config.robot_type)
            shutil.copyfile(shards / SKILLBASE_COPY, staging / SKILLBASE_PATH)
            write_json(staging / PROVENANCE_PATH, {
                "tool": "sce-annotate export", "tool_version": TOOL_VERSION,
                "shards": str(shards.resolve()),
                "shards_skillbase": manifest.skillbase.to_json() if manifest.skillbase else {},
                "skillbase_version": base.version,
                "subtasks": "skill id = subtask_index (meta/subtasks.parquet, "
                            "meta/skillbase.json)",
                "config": config.to_json(),
                "max_retime_s": retime,
            })
            fsync_tree(staging)
            staging.rename(out)
        except BaseException:
            if writer is not None:
                writer.close()
            shutil.rmtree(staging, ignore_errors=True)
            raise
    return ExportReport(
        out=out, episodes=len(entries), frames=writer.frames,
        cameras=manifest.layout.cameras, fps=fps, skills=len(names),
        skillbase_version=base.version, seconds=time.perf_counter() - started,
        bytes=folder_bytes(out), max_retime_s=retime,
    )


def format_report(report: ExportReport) -> str:
    """The closing table of an export."""
    rows = [
        ("dataset", str(report.out)),
        ("format", "LeRobot v3.0"),
        ("episodes", str(report.episodes)),
        ("frames", str(report.frames)),
        ("fps", str(report.fps)),
        ("cameras", ", ".join(report.cameras) or "none"),
        ("skills (subtasks)", f"{report.skills} (skill base version {report.skillbase_version})"),
        ("size", f"{report.bytes / 1e6:.2f} MB"),
        ("time", f"{report.seconds:.1f} s"),
    ]
    lines = [f"{key:20s} {value}" for key, value in rows]
    if report.max_retime_s > 0.5 / report.fps:
        lines.append(
            f"warning: timestamps move by up to {report.max_retime_s:.3f} s onto frame_index / "
            f"fps (dropped frames or a varying rate in the shards)"
        )
    return "\n".join(lines)

