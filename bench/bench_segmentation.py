"""Phase 1 boundaries against the experts' hidden phase labels, per task; Rule 1 on real demos.

Simulated suite: the recorder writes N demos per task (no cameras, HDF5) with a
`<stem>.phases.json` sidecar; each demo is read back with the HDF5 reader, segmented with the
default `SegmentConfig`, and its boundaries are matched one-to-one with the phase starts (all but
frame 0) within +-TOL frames and, separately, within +-SECONDS of demo time. Precision = matched
/ predicted, recall = matched / labelled.

Two columns more, "seen": the same with the phase starts that the robot state does not show
counted as don't-care (a boundary near one is neither right nor wrong, and it is not missed):
the phase starts in UNSEEN (measured, docs/SEGMENTATION.md), and any phase starting fewer than
`min_segment_seconds` before the demo ends (no segment can be that short). Also printed: which
phase starts are missed and the mean offset (found - labelled, frames) per phase.

Real demos (tests/data/robosuite-human): the only truth they carry is the recorded gripper
command (actions[:, -1]); its debounced flips are matched one-to-one with the gripper boundaries
(precision and recall, +-TOL frames and +-SECONDS), plus segments per demo, the shortest segment.

Both sets: segments per minute of demo, from Phase 1 and in the shards after Phase 2 (the
offline stub grounder; adjacent segments grounded to one skill merge), and the skill sequence
of the first demo of each task (`--sequences`, one `sce-annotate` run per set).

    .venv/bin/python bench/bench_segmentation.py [--demos DIR] [--tasks all] [--per-task 5]

Results go into bench/results.json under "segmentation" (other keys are kept).
"""

from __future__ import annotations

import argparse
import itertools
import json
import tempfile
import time
from collections import defaultdict
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from results_file import merge_results  # bench/ is on sys.path
from spread import QUICK_HELP

from annotate.readers import ReadOptions, get_reader
from annotate.segment import SegmentConfig, segment
from sim.recording import SIDECAR_SUFFIX, RecordConfig, record_demos
from sim.tasks import parse_task_list

HUMAN = Path(__file__).resolve().parents[1] / "tests" / "data" / "robosuite-human"

# Phase starts that the robot state does not show, measured (docs/SEGMENTATION.md).
UNSEEN = {
    # The lift expert passes its hover point without stopping: over seeds 0 and 1 the path
    # bends by 10-70 degrees and the speed dips to 0.37-0.92 of its neighbours (7 of 10 demos
    # above 0.56, the door expert's deepest unlabelled slow-down inside one phase).
    ("lift", "descend"),
}


def match(found: list[int], labelled: list[int], tol: int) -> list[tuple[int, int]]:
    """One-to-one pairs (f, l), |f - l| <= tol, of two sorted lists: a maximum matching."""
    pairs, i, j = [], 0, 0
    while i < len(found) and j < len(labelled):
        if abs(found[i] - labelled[j]) <= tol:
            pairs.append((found[i], labelled[j]))
            i, j = i + 1, j + 1
        elif found[i] < labelled[j]:
            i += 1
        else:
            j += 1
    return pairs


def command_flips(command: np.ndarray, frames: int) -> list[int]:
    """Sign flips of a -1/+1 command whose new sign holds `frames` frames (or to the end)."""
    closed = command > 0
    edges = [0, *(np.flatnonzero(np.diff(closed)) + 1).tolist(), len(closed)]
    state, flips = bool(closed[0]), []
    for s, e in itertools.pairwise(edges):
        if bool(closed[s]) != state and (e - s >= frames or e == len(closed)):
            state = bool(closed[s])
            flips.append(s)
    return flips


def score_demo(
    found: list[int], labels: list[dict[str, Any]], task: str, times: np.ndarray, tol: int,
    seconds: float, shortest: int,
) -> dict[str, Any]:
    """Counts for one demo: raw and "seen" (unseen phase starts are don't-care); `times` (T,)
    the demo's timestamps, for the match within +-`seconds`."""
    frames = int(times.shape[0])
    truth = [(p["start"], p["phase"]) for p in labels[1:]]
    unseen = {s for s, ph in truth if (task, ph) in UNSEEN or frames - s < shortest}
    seen = [s for s, _ in truth if s not in unseen]
    raw_pairs, seen_pairs = match(found, [s for s, _ in truth], tol), match(found, seen, tol)
    hit = {f for f, _ in seen_pairs}
    ignored = [f for f in found if f not in hit and any(abs(f - u) <= tol for u in unseen)]
    names = dict(truth)
    at = [float(times[min(s, frames - 1)]) for s, _ in truth]
    return {
        "found": len(found),
        "labelled": len(truth),
        "matched": len(raw_pairs),
        "matched_s": len(match([float(times[f]) for f in found], at, seconds)),
        "seen_found": len(found) - len(ignored),
        "seen_labelled": len(seen),
        "seen_matched": len(seen_pairs),
        "missed": [names[s] for s in sorted(set(names) - {lab for _, lab in raw_pairs})],
        "offsets": [(names[lab], f - lab) for f, lab in raw_pairs],
    }


def _ratio(num: int, den: int) -> float:
    return round(num / den, 3) if den else 1.0


def evaluate(
    demos: Path, tasks: list[str], config: SegmentConfig, tol: int, seconds: float = 0.1
) -> dict[str, Any]:
    """Per-task precision / recall / F1 of the default segmentation against the phase labels."""
    reader = get_reader("hdf5")
    table: dict[str, Any] = {}
    for task in tasks:
        counts: dict[str, int] = defaultdict(int)
        segments, phases, missed = [], [], defaultdict(int)
        offsets: dict[str, list[int]] = defaultdict(list)
        minutes = 0.0
        for path in sorted((demos / task).glob(f"{task}_*.hdf5")):
            labels = json.loads(path.with_name(path.stem + SIDECAR_SUFFIX).read_text())["phases"]
            for demo in reader.episodes(path, ReadOptions()):
                result = segment(demo, config)
                found = list(result.boundaries)
                row = score_demo(found, labels, task, demo.timestamps, tol, seconds,
                                 result.min_frames)
                minutes += _minutes(demo.timestamps)
                counts["matched_s"] += row["matched_s"]
                for key in ("found", "labelled", "matched"):
                    counts[key] += row[key]
                    counts[f"seen_{key}"] += row[f"seen_{key}"]
                segments.append(len(found) + 1)
                phases.append(len(labels))
                for name in row["missed"]:
                    missed[name] += 1
                for name, offset in row["offsets"]:
                    offsets[name].append(offset)
        if not segments:
            continue
        p = _ratio(counts["matched"], counts["found"])
        r = _ratio(counts["matched"], counts["labelled"])
        table[task] = {
            "demos": len(segments),
            "precision": p,
            "recall": r,
            "f1": round(2 * p * r / (p + r), 3) if p + r else 0.0,
            "precision_s": _ratio(counts["matched_s"], counts["found"]),
            "recall_s": _ratio(counts["matched_s"], counts["labelled"]),
            "segments_per_minute": round(sum(segments) / minutes, 1),
            "seen_precision": _ratio(counts["seen_matched"], counts["seen_found"]),
            "seen_recall": _ratio(counts["seen_matched"], counts["seen_labelled"]),
            "mean_segments": round(float(np.mean(segments)), 2),
            "mean_phases": round(float(np.mean(phases)), 2),
            "missed": dict(sorted(missed.items())),
            "mean_offset": {k: round(float(np.mean(v)), 2) for k, v in sorted(offsets.items())},
        }
    return table


def _minutes(times: np.ndarray) -> float:
    """A demo's duration in minutes: its span plus one frame period."""
    step = float(np.median(np.diff(times))) if times.shape[0] > 1 else 0.05
    return (float(times[-1] - times[0]) + step) / 60.0


def real(config: SegmentConfig, tol: int, seconds: float) -> dict[str, Any]:
    """Rule 1 against the recorded commands, and segment counts, on the real human demos."""
    reader = get_reader("hdf5")
    rows: dict[str, Any] = {}
    for path in sorted(HUMAN.glob("*.hdf5")):
        for k, demo in enumerate(reader.episodes(path, ReadOptions())):
            result = segment(demo, config)
            command = demo.actions[:, -1]
            flips = command_flips(np.where(command > command.min() / 2 + command.max() / 2, 1, -1),
                                  4)
            kinds = [s.boundary for s in result.segments]
            grip = [s.start for s in result.segments if s.boundary == "gripper"]
            t = demo.timestamps
            rows[f"{path.stem}#{k}"] = {
                "frames": demo.length,
                "minutes": round(_minutes(t), 3),
                "gripper_source": result.gripper_source,
                "command_flips": len(flips),
                "gripper_matched": len(match(grip, flips, tol)),
                "gripper_matched_s": len(match([float(t[f]) for f in grip],
                                               [float(t[f]) for f in flips], seconds)),
                "flips_at_boundary": sum(
                    any(abs(b - f) <= 2 for b in result.boundaries) for f in flips
                ),
                "segments": len(result.segments),
                "gripper_boundaries": kinds.count("gripper"),
                "motion_boundaries": kinds.count("motion"),
                "shortest": min(s.length for s in result.segments),
                "median_length": float(np.median([s.length for s in result.segments])),
            }
    return rows


def real_totals(rows: dict[str, Any]) -> dict[str, float]:
    """Gripper-boundary precision / recall over every real demo, and segments per minute."""
    found = sum(r["gripper_boundaries"] for r in rows.values())
    flips = sum(r["command_flips"] for r in rows.values())
    hit = sum(r["gripper_matched"] for r in rows.values())
    hit_s = sum(r["gripper_matched_s"] for r in rows.values())
    minutes = sum(r["minutes"] for r in rows.values())
    return {
        "gripper_precision": _ratio(hit, found), "gripper_recall": _ratio(hit, flips),
        "gripper_precision_s": _ratio(hit_s, found), "gripper_recall_s": _ratio(hit_s, flips),
        "segments_per_minute": round(sum(r["segments"] for r in rows.values()) / minutes, 1),
    }


def skill_sequences(demos: Path) -> dict[str, Any]:
    """One `sce-annotate` run (stub grounder) over `demos`: segments per minute in the shards,
    and the first episode's skill sequence per task."""
    from annotate.config import AnnotateConfig
    from annotate.pipeline import annotate

    with tempfile.TemporaryDirectory() as scratch:
        summary = annotate(demos, Path(scratch) / "shards", AnnotateConfig(), progress=False)
    minutes = summary.demo_seconds / 60.0
    return {
        "segments_per_minute": round(summary.segments / minutes, 1) if minutes else 0.0,
        "sequences": summary.sequences,
    }


def _print(table: dict[str, Any], rows: dict[str, Any], tol: int, seconds: float) -> None:
    print(f"\nsimulated suite: boundaries within +-{tol} frames (P, R) and +-{seconds} s (Ps, Rs)")
    head = ("task", "demos", "prec", "recall", "F1", "Ps", "Rs", "seenP", "seenR", "segs",
            "phases", "seg/min")
    print(f"{head[0]:20s}" + "".join(f"{h:>7s}" for h in head[1:]))
    for task, r in table.items():
        keys = ("precision", "recall", "f1", "precision_s", "recall_s", "seen_precision",
                "seen_recall")
        print(
            f"{task:20s}{r['demos']:7d}" + "".join(f"{r[k]:7.3f}" for k in keys)
            + f"{r['mean_segments']:7.2f}{r['mean_phases']:7.2f}{r['segments_per_minute']:7.1f}"
        )
    for task, r in table.items():
        print(f"  {task}: missed {r['missed'] or '-'}; mean offset {r['mean_offset']}")
    print("\nreal robosuite teleoperation (tests/data/robosuite-human)")
    for name, r in rows.items():
        print(
            f"  {name:26s}{r['frames']:5d} frames {r['gripper_source']:16s}"
            f" flips at a boundary {r['flips_at_boundary']}/{r['command_flips']}"
            f"  segments {r['segments']:3d} (gripper {r['gripper_boundaries']},"
            f" motion {r['motion_boundaries']}) shortest {r['shortest']}"
            f" median {r['median_length']:.0f}"
        )
    print(f"  totals: {real_totals(rows)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--demos", type=Path, help="a recording to reuse (recorded if absent)")
    parser.add_argument("--tasks", default="all")
    parser.add_argument("--per-task", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tolerance", type=int, default=2, help="frames")
    parser.add_argument("--seconds", type=float, default=0.1, help="tolerance in demo time")
    parser.add_argument("--sequences", action="store_true",
                        help="also annotate both sets (stub grounder): skill sequences")
    parser.add_argument("--no-save", action="store_true", help="print only")
    parser.add_argument("--quick", action="store_true", help=QUICK_HELP)
    args = parser.parse_args()
    if args.quick:
        args.tasks, args.per_task, args.no_save = "lift", 1, True
    tasks = [spec.id for spec in parse_task_list(args.tasks)]
    config = SegmentConfig()
    begin = time.perf_counter()
    phase2: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as scratch:
        demos = args.demos or Path(scratch) / "demos"
        if not (demos / "recording.json").exists():
            record_demos(RecordConfig(tuple(tasks), args.per_task, "hdf5", demos, args.seed, ()))
        table = evaluate(demos, tasks, config, args.tolerance, args.seconds)
        if args.sequences:
            phase2 = {"simulated": skill_sequences(demos), "real": skill_sequences(HUMAN)}
    rows = real(config, args.tolerance, args.seconds)
    _print(table, rows, args.tolerance, args.seconds)
    for name, entry in phase2.items():
        print(f"\n{name}, after Phase 2: {entry['segments_per_minute']} segments per minute")
        for task, names in entry["sequences"].items():
            print(f"  {task}: " + " -> ".join(names))
    if not args.no_save:
        merge_results(
            "segmentation",
            {
                "tolerance_frames": args.tolerance,
                "tolerance_seconds": args.seconds,
                "seed": args.seed,
                "per_task": args.per_task,
                "config": asdict(config),
                "simulated": table,
                "real": rows,
                "real_totals": real_totals(rows),
                "phase2": phase2,
                "seconds": round(time.perf_counter() - begin, 1),
            }
        )


if __name__ == "__main__":
    main()
