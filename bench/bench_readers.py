"""Reader throughput against the bare library loop, and memory over a folder of many demos.

For each format, the recorder writes the same demos; the reader's frames/s (canonical frames out
per second) is compared with a loop that only iterates and decodes the same file with the bare
library (h5py, mcap + mcap_ros2, rosbags AnyReader). Target ratio >= 0.8.

Memory: peak RSS of reading a folder of N demos against 10 N demos, each in a fresh process
(target <= 1.2x: memory is bounded by one episode, not by the folder).

    .venv/bin/python bench/bench_readers.py [--task stack] [--demos 6] [--image-size 84]
        [--formats mcap,rosbag2]
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import h5py
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from results_file import merge_results, update_results  # bench/ is on sys.path
from rosbags.highlevel import AnyReader
from spread import QUICK_HELP

from annotate.readers import ReadOptions, get_reader
from annotate.readers.detect import iter_inputs
from sim import make_env
from sim.record import record_episode
from sim.writers import WriterOptions, output_name, write_episode

FORMATS = ("hdf5", "mcap", "rosbag1", "rosbag2")


def bare_hdf5(path: Path) -> None:
    with h5py.File(path, "r") as f:
        for demo in f["data"].values():
            for dataset in demo["obs"].values():
                dataset[()]
            demo["actions"][()]


def bare_mcap(path: Path) -> None:
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _ in reader.iter_decoded_messages(log_time_order=True):
            pass


def bare_rosbag(path: Path) -> None:
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)


BARE: dict[str, Callable[[Path], None]] = {
    "hdf5": bare_hdf5,
    "mcap": bare_mcap,
    "rosbag1": bare_rosbag,
    "rosbag2": bare_rosbag,
}


def best_of(runs: int, work: Callable[[], int]) -> tuple[float, int]:
    """Fastest wall time of `runs` calls and the count the work returned."""
    best, count = float("inf"), 0
    for _ in range(runs):
        start = time.perf_counter()
        count = work()
        best = min(best, time.perf_counter() - start)
    return best, count


def record_set(
    root: Path, demos: int, image_size: int, formats: Sequence[str], task: str
) -> None:
    env = make_env(task, image_size=image_size)
    try:
        episodes = [e for e in (record_episode(env, seed) for seed in range(demos + 3)) if e]
    finally:
        env.close()
    for fmt in formats:
        for i, episode in enumerate(episodes[:demos]):
            path = root / fmt / output_name(f"{task}_{i:03d}", fmt)
            path.parent.mkdir(parents=True, exist_ok=True)
            write_episode(episode, path, fmt, WriterOptions())


def throughput(root: Path, runs: int, formats: Sequence[str]) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for fmt in formats:
        files = list(iter_inputs(root / fmt))
        reader = get_reader(fmt)

        def read_all(reader=reader, files=files) -> int:
            return sum(d.length for f in files for d in reader.episodes(f, ReadOptions()))

        def bare_all(fmt=fmt, files=files) -> int:
            for f in files:
                BARE[fmt](f)
            return 0

        reader_time, frames = best_of(runs, read_all)
        bare_time, _ = best_of(runs, bare_all)
        out[fmt] = {
            "frames": frames,
            "reader_frames_per_s": round(frames / reader_time, 1),
            "bare_frames_per_s": round(frames / bare_time, 1),
            "ratio": round(bare_time / reader_time, 3),
        }
        print(
            f"{fmt:8s} reader {frames / reader_time:8.1f} frames/s  bare loop "
            f"{frames / bare_time:8.1f} frames/s  ratio {bare_time / reader_time:.3f}"
        )
    return out


def peak_rss_mb(folder: Path) -> float:
    """Peak resident memory (MB) of a fresh process that reads every demo under `folder`."""
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss across exec from this (large) parent.
    code = (
        "import sys\n"
        "from pathlib import Path\n"
        "from annotate.inputs import iter_demos\n"
        "from annotate.readers import ReadOptions\n"
        "n = sum(d.length for d in iter_demos(Path(sys.argv[1]), ReadOptions()))\n"
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
        "print(int(hwm.split()[1]) / 1024)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(folder)], capture_output=True, text=True, check=True
    )
    return float(done.stdout.strip().splitlines()[-1])


def memory(root: Path, demos: int) -> dict[str, float]:
    small, large = root / "mem-small", root / "mem-large"
    source = sorted((root / "mcap").glob("*.mcap"))
    for folder, copies in ((small, 1), (large, 10)):
        folder.mkdir()
        for c in range(copies):
            for path in source:
                shutil.copy(path, folder / f"{path.stem}-{c:02d}.mcap")
    small_mb, large_mb = peak_rss_mb(small), peak_rss_mb(large)
    ratio = large_mb / small_mb
    print(
        f"memory   {demos} demos {small_mb:.0f} MB, {10 * demos} demos {large_mb:.0f} MB, "
        f"ratio {ratio:.3f}"
    )
    return {
        "demos_small": demos,
        "demos_large": 10 * demos,
        "peak_rss_mb_small": round(small_mb, 1),
        "peak_rss_mb_large": round(large_mb, 1),
        "ratio": round(ratio, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="stack", help="task whose demos are read")
    parser.add_argument("--demos", type=int, default=6)
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument(
        "--formats",
        type=lambda text: [f for f in text.split(",") if f],
        default=list(FORMATS),
        help=f"comma-separated subset of {','.join(FORMATS)} (default: all, and the memory "
        "check); a subset updates only its formats' throughput in results.json",
    )
    parser.add_argument("--quick", action="store_true", help=QUICK_HELP)
    args = parser.parse_args()
    if args.quick:
        args.demos, args.image_size, args.runs = 1, 32, 1
    unknown = sorted(set(args.formats) - set(FORMATS))
    if unknown or not args.formats:
        parser.error(f"--formats: unknown {unknown}, choose from {','.join(FORMATS)}")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        record_set(root, args.demos, args.image_size, args.formats, args.task)
        measured = throughput(root, args.runs, args.formats)
        full = set(args.formats) == set(FORMATS)
        memory_mb = memory(root, args.demos) if full else None
    if args.quick:
        return
    if full:
        merge_results("readers", {
            "throughput": measured,
            "memory": memory_mb,
            "image_size": args.image_size,
            "peak_rss_mb_this_process": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        })
    else:  # a subset updates its formats' throughput only
        update_results(
            lambda r: r.setdefault("readers", {}).setdefault("throughput", {}).update(measured)
        )


if __name__ == "__main__":
    main()
