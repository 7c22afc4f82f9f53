"""`sce-annotate export --format lerobot` throughput against the floor of video encoding alone.

The floor: the same frames, already decoded from the shards' JPEG, encoded into one mp4 per
camera with the same encoder settings, nothing else (`VideoEncoder.write`: RGB in, converted
to yuv420p inside the encoder's call, on one thread). The export does that and everything
around it (reading the parts, decoding the JPEG, the Parquet rows, stats, metadata, fsync, the
atomic rename), spread over its threads: the encoder has one to itself, and the colour
conversion runs on another, ahead of it. Target ratio (export frames/s over floor frames/s)
>= 0.8.

Two more figures say what the ratio rests on: the same ratio in CPU seconds (the work the
export adds, whether or not a second core was free to take it), and the export against the
encoder alone on frames converted beforehand (what is left once the conversion is off the
encoder's thread, as it is in the export).

An untimed export and floor first (imports, codec set-up), then --repeats repeats, each timing
the export and both floors back to back in an order that rotates, so that all see the same
load from other processes; each ratio is taken per repeat and reported as the median over the
repeats with its min and max (`spread`), beside the load average before and after.

Without --shards it records --demos demos of each task (hdf5, 64 px, as the default demo)
and annotates them first.

    .venv/bin/python bench/bench_export.py [--shards data/shards] [--demos 3]
        [--tasks lift,stack] [--repeats 7] [--vcodec h264] [--quick] [--no-save]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import av
import numpy as np
from results_file import merge_results  # bench/ is on sys.path
from spread import QUICK_HELP, Spread, ratios

from annotate.export import ExportConfig, export_lerobot
from annotate.export.video import VideoEncoder
from annotate.readers.video import decode_images
from contract.reader import open_shards

BIN = Path(sys.executable).parent


def make_shards(work: Path, tasks: str, demos: int) -> Path:
    """Record and annotate a small demo set with the real commands."""
    subprocess.run([str(BIN / "sce-sim"), "record", "--tasks", tasks, "--demos-per-task",
                    str(demos), "--image-size", "64", "--format", "hdf5", "--out",
                    str(work / "demos")], check=True, capture_output=True)
    subprocess.run([str(BIN / "sce-annotate"), str(work / "demos"), "--out",
                    str(work / "shards"), "--quiet"], check=True, capture_output=True)
    return work / "shards"


def decoded_frames(shards: Path) -> dict[str, list[np.ndarray]]:
    """camera -> each episode's frames uint8 (T, H, W, 3), decoded from the shards' JPEG."""
    out: dict[str, list[np.ndarray]] = {}
    opened = open_shards(shards)
    for episode in opened.read(opened.episodes):
        for camera, jpegs in episode.images.items():
            out.setdefault(camera, []).append(decode_images(jpegs, camera))
    return out


@dataclass(frozen=True)
class Timing:
    """Wall seconds, and CPU seconds of every thread of this process, of one timed run."""

    wall: float
    cpu: float


def floor_seconds(frames: dict[str, list[np.ndarray]], work: Path, config: ExportConfig,
                  fps: int) -> Timing:
    """Encode every camera's frames into its own mp4 with the export's settings."""
    wall, cpu = time.perf_counter(), time.process_time()
    for camera, episodes in frames.items():
        height, width = episodes[0].shape[1:3]
        with VideoEncoder(work / f"{camera}.mp4", fps=fps, height=height, width=width,
                          config=config) as encoder:
            for episode in episodes:
                encoder.write(episode)
    return Timing(time.perf_counter() - wall, time.process_time() - cpu)


def converted_frames(frames: dict[str, list[np.ndarray]], work: Path, config: ExportConfig,
                     fps: int) -> dict[str, list[list[av.VideoFrame]]]:
    """The frames in the encoder's pixel format, converted as the export converts them."""
    out: dict[str, list[list[av.VideoFrame]]] = {}
    for camera, episodes in frames.items():
        height, width = episodes[0].shape[1:3]
        with VideoEncoder(work / "convert.mp4", fps=fps, height=height, width=width,
                          config=config) as encoder:
            out[camera] = [encoder.converted(episode) for episode in episodes]
    return out


def encoder_seconds(frames: dict[str, list[list[av.VideoFrame]]], work: Path,
                    config: ExportConfig, fps: int, size: tuple[int, int]) -> Timing:
    """Encode frames converted beforehand: the encoder's own share of the floor."""
    wall, cpu = time.perf_counter(), time.process_time()
    for camera, episodes in frames.items():
        with VideoEncoder(work / f"{camera}.mp4", fps=fps, height=size[0], width=size[1],
                          config=config) as encoder:
            for episode in episodes:
                encoder.write_converted(episode)
    return Timing(time.perf_counter() - wall, time.process_time() - cpu)


def export_seconds(shards: Path, out: Path, config: ExportConfig) -> tuple[Timing, int]:
    """One export's wall time (as the export reports it), its CPU time and its bytes."""
    cpu = time.process_time()
    report = export_lerobot(shards, out, config, progress=False)
    timing = Timing(report.seconds, time.process_time() - cpu)
    shutil.rmtree(out)
    return timing, report.bytes


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--shards", type=Path, default=None)
    parser.add_argument("--tasks", default="lift,stack")
    parser.add_argument("--demos", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--vcodec", default="h264", choices=("h264", "av1"))
    parser.add_argument("--quick", action="store_true", help=QUICK_HELP)
    parser.add_argument("--no-save", action="store_true", help="print only")
    args = parser.parse_args()
    if args.quick:
        args.demos, args.tasks, args.repeats = 1, "lift", 1
    config = ExportConfig(vcodec=args.vcodec)
    load_before = os.getloadavg()
    times: dict[str, list[Timing]] = {"export": [], "floor": [], "encoder": []}
    with tempfile.TemporaryDirectory(prefix="bench-export-") as tmp:
        work = Path(tmp)
        shards = args.shards or make_shards(work, args.tasks, args.demos)
        frames = decoded_frames(shards)
        rows = sum(len(e) for e in next(iter(frames.values()), []))
        report = export_lerobot(shards, work / "lerobot", config, progress=False)  # warm-up
        shutil.rmtree(work / "lerobot")
        fps, size = report.fps, next(iter(frames.values()))[0].shape[1:3]
        converted = converted_frames(frames, work, config, fps)
        floor_seconds(frames, work, config, fps)
        exported_bytes = report.bytes

        def export() -> Timing:
            nonlocal exported_bytes
            timing, exported_bytes = export_seconds(shards, work / "lerobot", config)
            return timing

        runs: dict[str, Callable[[], Timing]] = {
            "export": export,
            "floor": lambda: floor_seconds(frames, work, config, fps),
            "encoder": lambda: encoder_seconds(converted, work, config, fps, size),
        }
        names = list(runs)
        for repeat in range(args.repeats):
            for name in names[repeat % 3:] + names[:repeat % 3]:  # who goes first rotates
                times[name].append(runs[name]())
            print(f"repeat {repeat}: " + ", ".join(
                f"{name} {rows / times[name][-1].wall:.0f}" for name in names) + " frames/s",
                flush=True)
        shard_bytes = sum(p.stat().st_size for p in (shards / "data").rglob("*.parquet"))
    load_after = os.getloadavg()
    wall = {name: [t.wall for t in runs_] for name, runs_ in times.items()}
    # Frames/s over frames/s of the same frames: the floor's seconds over the export's.
    ratio = ratios(wall["floor"], wall["export"])
    cpu_ratio = ratios([t.cpu for t in times["floor"]], [t.cpu for t in times["export"]])
    encoder_ratio = ratios(wall["encoder"], wall["export"])
    rate = {name: rows / Spread.of(seconds).median for name, seconds in wall.items()}
    print(f"{args.vcodec}, {rows} frames, {args.repeats} repeats (median (min-max) of "
          f"per-repeat ratios); load average {load_before[0]:.2f} before, {load_after[0]:.2f} "
          "after")
    print(f"export {rate['export']:.0f} frames/s, encoding alone {rate['floor']:.0f}: "
          f"export/floor {ratio.text()} (target >= 0.8)")
    print(f"CPU seconds, floor/export: {cpu_ratio.text()}")
    print(f"encoder alone on frames converted beforehand {rate['encoder']:.0f} frames/s: "
          f"export/encoder {encoder_ratio.text()}")
    print(f"export {exported_bytes / 1e6:.2f} MB vs shards {shard_bytes / 1e6:.2f} MB")
    if not (args.quick or args.no_save):
        merge_results(f"export_{args.vcodec}", {
            "vcodec": args.vcodec,
            "episodes": report.episodes,
            "frames": rows,
            "cameras": list(report.cameras),
            "repeats": args.repeats,
            "export_frames_per_s": round(rate["export"], 1),
            "encode_only_frames_per_s": round(rate["floor"], 1),
            "encoder_on_converted_frames_per_s": round(rate["encoder"], 1),
            "ratio": ratio.to_json(),
            "cpu_seconds_ratio": cpu_ratio.to_json(),
            "ratio_vs_encoder_on_converted": encoder_ratio.to_json(),
            "export_seconds": Spread.of(wall["export"]).to_json(),
            "floor_seconds": Spread.of(wall["floor"]).to_json(),
            "export_mb": round(exported_bytes / 1e6, 3),
            "shards_parquet_mb": round(shard_bytes / 1e6, 3),
            "loadavg_before": [round(x, 2) for x in load_before],
            "loadavg_after": [round(x, 2) for x in load_after],
        })


if __name__ == "__main__":
    main()
