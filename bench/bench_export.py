"""`sce-annotate export --format lerobot` throughput against the floor of video encoding alone.

The floor: the same frames, already decoded from the shards' JPEG, encoded into one mp4 per
camera with the same encoder settings, nothing else. The export does that and everything
around it (reading the parts, decoding the JPEG, the Parquet rows, stats, metadata, the atomic
rename). Target ratio (export frames/s over floor frames/s) >= 0.8. Best of --repeats each.

Without --shards it records --demos demos of each task (hdf5, 64 px, as the default demo)
and annotates them first.

    .venv/bin/python bench/bench_export.py [--shards data/shards] [--demos 3]
        [--tasks lift,stack] [--repeats 3] [--vcodec h264] [--quick]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from results_file import merge_results  # bench/ is on sys.path
from spread import QUICK_HELP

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


def floor_seconds(frames: dict[str, list[np.ndarray]], work: Path, config: ExportConfig,
                  fps: int) -> float:
    """Encode every camera's frames into its own mp4 with the export's settings."""
    started = time.perf_counter()
    for camera, episodes in frames.items():
        height, width = episodes[0].shape[1:3]
        with VideoEncoder(work / f"{camera}.mp4", fps=fps, height=height, width=width,
                          config=config) as encoder:
            for episode in episodes:
                encoder.write(episode)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shards", type=Path, default=None)
    parser.add_argument("--tasks", default="lift,stack")
    parser.add_argument("--demos", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--vcodec", default="h264", choices=("h264", "av1"))
    parser.add_argument("--quick", action="store_true", help=QUICK_HELP)
    args = parser.parse_args()
    if args.quick:
        args.demos, args.tasks, args.repeats = 1, "lift", 1
    config = ExportConfig(vcodec=args.vcodec)
    with tempfile.TemporaryDirectory(prefix="bench-export-") as tmp:
        work = Path(tmp)
        shards = args.shards or make_shards(work, args.tasks, args.demos)
        frames = decoded_frames(shards)
        rows = sum(len(e) for e in next(iter(frames.values()), []))
        export_times, floor_times = [], []
        report = None
        for repeat in range(args.repeats):
            out = work / f"lerobot-{repeat}"
            report = export_lerobot(shards, out, config, progress=False)
            export_times.append(report.seconds)
            floor_times.append(floor_seconds(frames, work, config, report.fps))
            shutil.rmtree(out)
        assert report is not None
        shard_bytes = sum(p.stat().st_size for p in (shards / "data").rglob("*.parquet"))
        export_fps = report.frames / min(export_times)
        floor_fps = rows / min(floor_times)
        entry = {
            "vcodec": args.vcodec,
            "episodes": report.episodes,
            "frames": report.frames,
            "cameras": list(report.cameras),
            "export_frames_per_s": round(export_fps, 1),
            "encode_only_frames_per_s": round(floor_fps, 1),
            "ratio": round(export_fps / floor_fps, 3),
            "export_seconds": round(min(export_times), 3),
            "export_mb": round(report.bytes / 1e6, 3),
            "shards_parquet_mb": round(shard_bytes / 1e6, 3),
        }
    print(f"export {export_fps:.0f} frames/s, encoding alone {floor_fps:.0f} frames/s: "
          f"ratio {export_fps / floor_fps:.2f} (target >= 0.8); {report.frames} frames, "
          f"export {report.bytes / 1e6:.2f} MB vs shards {shard_bytes / 1e6:.2f} MB")
    if not args.quick:
        merge_results(f"export_{args.vcodec}", entry)


if __name__ == "__main__":
    main()
