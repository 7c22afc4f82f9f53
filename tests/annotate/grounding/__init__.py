"""Tests of `annotate.grounding`; helpers that build segment views by hand."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from annotate.grounding import MotionSummary, SegmentView

# (gripper event, displacement m) of a pick-and-place demo's segments, in order.
PICK_PLACE: tuple[tuple[str | None, tuple[float, float, float]], ...] = (
    (None, (0.10, 0.05, -0.12)),  # reach (down and sideways, open)
    ("close", (0.0, 0.0, 0.0)),  # grasp
    (None, (0.0, 0.01, 0.15)),  # lift
    (None, (0.25, -0.10, 0.02)),  # carry
    (None, (0.0, 0.01, -0.12)),  # lower
    ("open", (0.0, 0.0, 0.0)),  # release
    (None, (0.0, 0.0, 0.10)),  # retreat
)


def motion(
    event: str | None = None,
    displacement: tuple[float, float, float] = (0.0, 0.0, 0.0),
    duration_s: float = 1.0,
) -> MotionSummary:
    """A summary with a straight path of the given displacement."""
    path = math.dist((0.0, 0.0, 0.0), displacement)
    start, end = {"close": (1.0, 0.2), "open": (0.2, 1.0)}.get(event or "", (1.0, 1.0))
    return MotionSummary(start, end, event, displacement, path, path / duration_s,  # type: ignore[arg-type]
                         duration_s)


def view(
    instruction: str,
    summary: MotionSummary,
    *,
    grasps: int = 0,
    releases: int = 0,
    index: int = 0,
    frames: Sequence[np.ndarray] = (),
    episode: str = "ep0",
    task: str = "task",
) -> SegmentView:
    return SegmentView(episode, task, instruction, index, index * 10, index * 10 + 10,
                       "start" if index == 0 else "motion", summary, tuple(frames),
                       camera="agentview", grasps_before=grasps, releases_before=releases)


def episode(
    instruction: str,
    steps: Sequence[tuple[str | None, tuple[float, float, float]]] = PICK_PLACE,
    *,
    episode_id: str = "ep0",
    frames: Sequence[np.ndarray] = (),
) -> list[SegmentView]:
    """Views of one demo's segments, with the event counts a caller would keep."""
    views, grasps, releases = [], 0, 0
    for index, (event, displacement) in enumerate(steps):
        views.append(view(instruction, motion(event, displacement), grasps=grasps,
                          releases=releases, index=index, frames=frames, episode=episode_id))
        grasps += event == "close"
        releases += event == "open"
    return views


def frames(count: int = 3, size: int = 32, seed: int = 0) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    return tuple(rng.integers(0, 256, (size, size + 8, 3), dtype=np.uint8) for _ in range(count))
