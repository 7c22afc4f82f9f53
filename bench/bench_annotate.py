"""`sce-annotate` throughput against its floor, the speedup of workers, memory over many demos.

(a) Annotation frames/s (stub grounder, one process) against the floor: the same frames read by
    the same readers, JPEG-encoded and written as the same Parquet rows, with no segmentation,
    grounding, skill base or manifest. Target ratio (floor time / annotation time) >= 0.8: the
    median of the per-repeat ratios over --repeats (the two alternate within a repeat), with
    the ratio of CPU seconds beside it, which moves less with the load of other processes.
(b) Speedup of --workers 2 over --workers 1 on enough inputs that the pool start-up is
    amortised. Target >= 1.7; the machine may have 2 cores shared with other work, and the
    grounding + writing in the main process is serial, so read the number with that in mind.
(c) Peak memory (VmHWM) of a fresh process annotating N demos against 10 N demos. Target
    <= 1.2x: memory is bounded by the flush window and the workers' window, not by the inputs.

    .venv/bin/python bench/bench_annotate.py [--demos 3] [--copies 24] [--image-size 84] [--runs 3]
        [--repeats 5]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
from results_file import merge_results  # bench/ is on sys.path
from spread import QUICK_HELP, ratios

from annotate.config import AnnotateConfig
from annotate.pipeline import annotate
from annotate.prepare import _jpeg
from annotate.readers import get_reader
from annotate.readers.detect import detect, iter_inputs
from contract.layout import Layout, state_names
from contract.schema import part_path, schema
from contract.writer import EpisodeRows, write_part
from sim.recording import RecordConfig, record_demos

TASKS = ("lift", "stack")


def record_set(root: Path, demos: int, image_size: int) -> Path:
    """`demos` MCAP demos of each task (two cameras) under root/demos."""
    out = root / "demos"
    record_demos(RecordConfig(tasks=TASKS, demos_per_task=demos, fmt="mcap", out=out,
                              image_size=image_size))
    return out


def copies(source: Path, folder: Path, times: int) -> Path:
    """`times` copies of every MCAP demo under `source` (new names: new episode ids)."""
    folder.mkdir(parents=True)
    for c in range(times):
        for path in sorted(source.rglob("*.mcap")):
            shutil.copy(path, folder / f"{path.stem}-{c:02d}.mcap")
    return folder


def floor(inputs: Path, out: Path, config: AnnotateConfig) -> int:
    """Read, JPEG-encode and write the frames of every demo as shard rows; returns frames.

    The rows are those of the annotation with one segment and one skill per episode, buffered
    per task and written with the same writer (zstd, a row group per episode, fsync).
    """
    pending: dict[str, list[EpisodeRows]] = {}
    layout: Layout | None = None
    frames = index = 0
    quality = config.pipeline.jpeg_quality
    for path in iter_inputs(inputs):
        for demo in get_reader(detect(path)).episodes(path, config.read):
            joints = demo.joints if demo.joints is not None else np.zeros((demo.length, 0))
            state = np.concatenate([demo.eef_pos, demo.eef_quat, demo.gripper[:, None], joints],
                                   axis=1).astype(np.float32)
            cameras = sorted(demo.images)
            layout = layout or Layout(state_names(joints.shape[1]), demo.actions.shape[1],
                                      tuple(cameras))
            pending.setdefault(demo.task, []).append(EpisodeRows(
                episode_id=demo.episode_id, episode_index=index, task=demo.task, task_index=0,
                instruction=demo.instruction, timestamps=demo.timestamps, state=state,
                action=demo.actions.astype(np.float32),
                images={c: [_jpeg(f, quality) for f in demo.images[c]] for c in cameras},
                segments=((0, demo.length, "start"),), skills=((0, "skill"),),
            ))
            frames += demo.length
            index += 1
    assert layout is not None
    for task, rows in pending.items():
        write_part(part_path(out, task, 0), rows, schema(layout))
    return frames


def best_of(runs: int, work: Callable[[Path], int], scratch: Path) -> tuple[float, int]:
    """Fastest wall time of `runs` calls of work(fresh folder) and the frames it returned."""
    best, frames = float("inf"), 0
    for i in range(runs):
        out = scratch / f"out-{time.monotonic_ns()}-{i}"
        start = time.perf_counter()
        frames = work(out)
        best = min(best, time.perf_counter() - start)
        shutil.rmtree(out)
    return best, frames


def annotation(inputs: Path, config: AnnotateConfig) -> Callable[[Path], int]:
    def work(out: Path) -> int:
        return annotate(inputs, out, config, progress=False).frames

    return work


def _timed(work: Callable[[Path], int], scratch: Path) -> tuple[float, float, int]:
    """Wall and CPU seconds (this process: --workers 1 runs in it) of work(fresh folder)."""
    out = scratch / f"out-{time.monotonic_ns()}"
    cpu = _cpu(resource.getrusage(resource.RUSAGE_SELF))
    start = time.perf_counter()
    frames = work(out)
    wall = time.perf_counter() - start
    cpu = _cpu(resource.getrusage(resource.RUSAGE_SELF)) - cpu
    shutil.rmtree(out)
    return wall, cpu, frames


def throughput(inputs: Path, scratch: Path, repeats: int) -> dict[str, object]:
    """(a) as the other scripts measure a ratio (`spread`): annotation and floor alternate
    within every repeat, first one then the other, the ratio is taken per repeat (wall and
    CPU seconds), and the median is reported with its min and max, beside the best-of figures
    and the load average before and after."""
    config = AnnotateConfig()
    jobs = {"annotate": annotation(inputs, config),
            "floor": lambda out: floor(inputs, out, config)}
    wall: dict[str, list[float]] = {name: [] for name in jobs}
    cpu: dict[str, list[float]] = {name: [] for name in jobs}
    frames: dict[str, int] = {}
    load_before = os.getloadavg()
    for repeat in range(repeats):
        for name in (list(jobs) if repeat % 2 == 0 else list(jobs)[::-1]):
            seconds, cpu_seconds, frames[name] = _timed(jobs[name], scratch)
            wall[name].append(seconds)
            cpu[name].append(cpu_seconds)
    load_after = os.getloadavg()
    assert frames["annotate"] == frames["floor"], frames
    count = frames["annotate"]
    ratio = ratios(wall["floor"], wall["annotate"])
    cpu_ratio = ratios(cpu["floor"], cpu["annotate"])
    best = {name: min(times) for name, times in wall.items()}
    best_ratio = best["floor"] / best["annotate"]
    print(f"(a) annotate {count / best['annotate']:8.1f} frames/s  floor "
          f"{count / best['floor']:8.1f} frames/s (best of {repeats})  ratio {ratio.text()} "
          f"per repeat (target >= 0.8; best over best {best_ratio:.3f}); CPU seconds "
          f"{cpu_ratio.text()}; load average {load_before[0]:.2f} before, "
          f"{load_after[0]:.2f} after")
    return {"frames": count, "annotate_frames_per_s": round(count / best["annotate"], 1),
            "floor_frames_per_s": round(count / best["floor"], 1),
            "ratio": round(ratio.median, 3), "ratio_spread": ratio.to_json(),
            "ratio_best_over_best": round(best_ratio, 3), "cpu_ratio": cpu_ratio.to_json(),
            "loadavg_before": [round(x, 2) for x in load_before],
            "loadavg_after": [round(x, 2) for x in load_after]}


def _spin(rounds: int) -> int:
    """A fixed amount of pure-Python work (a few hundred ms for 3e6 rounds)."""
    total = 0
    for i in range(rounds):
        total += i * i % 7
    return total


def available_parallelism(rounds: int = 3_000_000) -> float:
    """Throughput of 2 processes doing the same fixed work at once over that of 1, right now.

    2.0 on two idle physical cores; less when other processes hold the CPUs or the two CPUs
    are hyper-threads of one core: the ceiling of (b).
    """
    with ProcessPoolExecutor(max_workers=2) as pool:
        list(pool.map(_spin, [rounds // 10] * 2))  # start both workers first
        start = time.perf_counter()
        list(pool.map(_spin, [rounds]))
        one = time.perf_counter() - start
        start = time.perf_counter()
        list(pool.map(_spin, [rounds, rounds]))
        two = time.perf_counter() - start
    return 2 * one / two


def _cpu(usage: resource.struct_rusage) -> float:
    return usage.ru_utime + usage.ru_stime


def speedup(inputs: Path, scratch: Path, runs: int) -> dict[str, float]:
    """Best-of-`runs` wall times of --workers 1 and 2, with the CPU seconds of the best
    workers-2 run: the main process (grounding, writing) and the workers (reading, Phase 1,
    encoding). That run cannot take less than max(total / 2, main) on two free cores: the
    speedup its CPU work allows (CPU seconds grow when the CPUs are shared, so it is a guide)."""
    ceiling = available_parallelism()
    base = AnnotateConfig()
    times: dict[int, float] = {1: float("inf"), 2: float("inf")}
    main_cpu = workers_cpu = 0.0
    frames = 0
    for _ in range(runs):
        for workers in (1, 2):  # alternate, so that both see the same load
            config = replace(base, pipeline=replace(base.pipeline, workers=workers))
            main_0, children_0 = (resource.getrusage(resource.RUSAGE_SELF),
                                  resource.getrusage(resource.RUSAGE_CHILDREN))
            seconds, frames = best_of(1, annotation(inputs, config), scratch)
            main_1, children_1 = (resource.getrusage(resource.RUSAGE_SELF),
                                  resource.getrusage(resource.RUSAGE_CHILDREN))
            if seconds < times[workers]:
                times[workers] = seconds
                if workers == 2:  # the pool's workers are reaped when it shuts down
                    main_cpu = _cpu(main_1) - _cpu(main_0)
                    workers_cpu = _cpu(children_1) - _cpu(children_0)
    ratio = times[1] / times[2]
    ceiling = min(ceiling, available_parallelism())  # before and after: the worse one
    allowed = times[1] / max((main_cpu + workers_cpu) / 2, main_cpu)
    inputs_n = len(list(iter_inputs(inputs)))
    print(f"(b) {inputs_n} inputs, {frames} frames: workers 1 {times[1]:.2f} s, workers 2 "
          f"{times[2]:.2f} s, speedup {ratio:.3f} (target >= 1.7; {os.cpu_count()} cores, "
          f"2 busy processes got {ceiling:.2f}x the work of 1 meanwhile; CPU work of the "
          f"workers-2 run: main {main_cpu:.2f} s + workers {workers_cpu:.2f} s, which allows "
          f"{allowed:.2f}x on two free cores)")
    return {"inputs": inputs_n, "frames": frames, "seconds_workers_1": round(times[1], 3),
            "seconds_workers_2": round(times[2], 3), "speedup": round(ratio, 3),
            "cpu_count": os.cpu_count() or 0, "available_parallelism": round(ceiling, 3),
            "cpu_s_main_workers_2": round(main_cpu, 3),
            "cpu_s_workers_workers_2": round(workers_cpu, 3),
            "speedup_allowed_by_cpu_work": round(allowed, 3)}


def peak_rss_mb(inputs: Path, out: Path) -> float:
    """Peak resident memory (MB) of a fresh process that annotates `inputs` into `out`."""
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss across exec from this (large) parent.
    code = (
        "import sys\n"
        "from pathlib import Path\n"
        "from annotate.config import AnnotateConfig\n"
        "from annotate.pipeline import annotate\n"
        "annotate(Path(sys.argv[1]), Path(sys.argv[2]), AnnotateConfig(), progress=False)\n"
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
        "print(int(hwm.split()[1]) / 1024)\n"
    )
    done = subprocess.run([sys.executable, "-c", code, str(inputs), str(out)],
                          capture_output=True, text=True, check=True)
    return float(done.stdout.strip().splitlines()[-1])


def memory(demos: Path, scratch: Path) -> dict[str, float]:
    small = copies(demos, scratch / "mem-small", 1)
    large = copies(demos, scratch / "mem-large", 10)
    small_n, large_n = len(list(iter_inputs(small))), len(list(iter_inputs(large)))
    small_mb = peak_rss_mb(small, scratch / "mem-small-out")
    large_mb = peak_rss_mb(large, scratch / "mem-large-out")
    ratio = large_mb / small_mb
    print(f"(c) memory {small_n} demos {small_mb:.0f} MB, {large_n} demos {large_mb:.0f} MB, "
          f"ratio {ratio:.3f} (target <= 1.2)")
    return {"demos_small": small_n, "demos_large": large_n,
            "peak_rss_mb_small": round(small_mb, 1), "peak_rss_mb_large": round(large_mb, 1),
            "ratio": round(ratio, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--demos", type=int, default=3, help="recorded demos per task")
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--runs", type=int, default=3, help="repeats of (b)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats of (a)")
    parser.add_argument("--copies", type=int, default=24,
                        help="copies of the recorded demos that (a) and (b) annotate")
    parser.add_argument("--quick", action="store_true", help=QUICK_HELP)
    args = parser.parse_args()
    if args.quick:
        args.demos, args.image_size, args.runs, args.repeats, args.copies = 1, 32, 1, 1, 2
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        demos = record_set(root, args.demos, args.image_size)
        # Copies under new names are new episodes: enough work to amortise the fixed costs of
        # a run (the pool's start-up, the first Parquet write, the commits).
        many = copies(demos, root / "many", args.copies)
        measured = {
            "throughput": throughput(many, root, args.repeats),
            "workers": speedup(many, root, args.runs),
            "memory": memory(demos, root),
            "image_size": args.image_size,
            "demos_per_task": args.demos,
        }
    if not args.quick:
        merge_results("annotate", measured)


if __name__ == "__main__":
    main()
