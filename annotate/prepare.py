"""The map step of a run: one input -> its episodes read, segmented (Phase 1) and encoded.

It runs in worker processes (or Ray tasks), so it takes and returns only picklable values and
keeps no state; what comes back is small (JPEG bytes, not decoded frames).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from annotate.config import AnnotateConfig
from annotate.demo import Demo, Source, SyncReport
from annotate.errors import BadInputError
from annotate.grounding import MotionSummary, SegmentView
from annotate.grounding.base import GripperEvent
from annotate.readers import detect, get_reader
from annotate.readers.base import EpisodeShape
from annotate.segment import SegmentResult, segment
from contract.layout import Layout, state_names


@dataclass(frozen=True)
class PreparedEpisode:
    """One episode after Phase 1, ready for grounding and writing.

    state float32 (T, 8 + J [+ K]) laid out as `contract.layout.state_names(J[, object names])`;
    action float32 (T, A);
    images camera -> T JPEG byte strings; segments (start, end exclusive, boundary);
    views: what the grounder sees per segment; speed (T,) m/s and gripper (T,) for previews;
    gripper_source: which signal timed the gripper boundaries (`SegmentResult`); skills: the
    (skill id, name) of each segment once Phase 2 has grounded it (empty before).
    """

    episode_id: str
    task: str
    instruction: str
    source: Source
    timestamps: np.ndarray
    state: np.ndarray
    state_names: tuple[str, ...]
    action: np.ndarray
    images: dict[str, Sequence[bytes]]
    segments: tuple[tuple[int, int, str], ...]
    views: tuple[SegmentView, ...]
    speed: np.ndarray
    gripper: np.ndarray
    sync: SyncReport
    gripper_source: str = "none"
    action_source: str = "recorded"
    skills: tuple[tuple[int, str], ...] = ()

    @property
    def length(self) -> int:
        return int(self.timestamps.shape[0])


@dataclass(frozen=True)
class PreparedInput:
    """Everything one input gave: its episodes, or the one-line error that stopped it."""

    path: str
    episodes: tuple[PreparedEpisode, ...]
    error: str | None = None
    known: int = 0  # episodes left out because the shards already hold them


def _jpeg(image: np.ndarray, quality: int) -> bytes:
    ok, data = cv2.imencode(
        ".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise BadInputError("<frame>", "JPEG encoding failed")
    return bytes(data.tobytes())


def _key_frame_indices(start: int, end: int, count: int) -> list[int]:
    if count <= 0:
        return []
    return sorted({round(float(i)) for i in np.linspace(start, end - 1, count)})


def _gripper_event(result: SegmentResult, start: int, end: int) -> GripperEvent:
    """Phase 1's own verdict on a gripper segment: the signal Rule 1 read, before vs inside.

    The opening alone can lag the command by several frames (an end-of-demo release may not
    show in it at all), so the summary's own before/after guess would miss it.
    """
    signal = result.gripper
    before = float(signal[max(start - 1, 0)])
    inside = float(signal[start:end].mean())
    return "close" if inside < before else "open"


def _views(demo: Demo, result: SegmentResult, key_frames: int) -> tuple[SegmentView, ...]:
    camera = sorted(demo.images)[0] if demo.images else ""
    summaries = [
        MotionSummary.from_arrays(
            demo.eef_pos[s.start : s.end],
            demo.gripper[s.start : s.end],
            demo.timestamps[s.start : s.end],
            event=_gripper_event(result, s.start, s.end) if s.boundary == "gripper" else "auto",
        )
        for s in result.segments
    ]
    views: list[SegmentView] = []
    grasps = releases = 0
    for i, seg in enumerate(result.segments):
        picks = _key_frame_indices(seg.start, seg.end, key_frames) if camera else []
        frames = tuple(demo.images[camera][j] for j in picks)
        views.append(
            SegmentView(
                episode_id=demo.episode_id,
                task=demo.task,
                instruction=demo.instruction,
                segment_index=i,
                start=seg.start,
                end=seg.end,
                boundary=seg.boundary,
                motion=summaries[i],
                key_frames=frames,
                camera=camera,
                grasps_before=grasps,
                releases_before=releases,
                previous=summaries[i - 1] if i > 0 else None,
                next=summaries[i + 1] if i + 1 < len(summaries) else None,
                segment_count=len(summaries),
            )
        )
        event = summaries[i].gripper_event
        grasps += event == "close"
        releases += event == "open" and grasps > releases
    return tuple(views)


def episode_layout(shape: EpisodeShape, config: AnnotateConfig) -> Layout:
    """The shard layout an episode of this shape gets under the run's settings (`--state`,
    `--cameras`); ValueError with the one-line reason when it cannot be stored as they ask.

    The one rule for both the run (`prepare_demo`) and the check before it
    (`annotate.layout_check`), so that the check refuses exactly what the run would.
    """
    cameras, mode = config.pipeline.cameras, config.pipeline.state
    every = [] if mode == "eef" else sorted(shape.cameras)  # "eef": only the cameras named
    chosen = every if cameras is None else list(cameras)
    missing = [c for c in chosen if c not in shape.cameras]
    if missing:
        raise ValueError(f"no camera {missing} (has {sorted(shape.cameras)})")
    objects: tuple[str, ...] = ()
    if mode == "robot+objects":
        if shape.objects is None:
            raise ValueError("no object observation (obs/object) for --state robot+objects")
        objects = shape.objects
    joints = 0 if mode == "eef" else shape.joints
    return Layout(state_names(joints, objects), shape.action_dim, tuple(chosen))


def demo_shape(demo: Demo) -> EpisodeShape:
    """The shape of a demo as read."""
    return EpisodeShape(
        cameras=tuple(sorted(demo.images)),
        joints=0 if demo.joints is None else int(demo.joints.shape[1]),
        action_dim=int(demo.actions.shape[1]),
        objects=None if demo.objects is None else demo.object_names,
    )


def prepare_demo(demo: Demo, config: AnnotateConfig) -> PreparedEpisode:
    """Phase 1 and encoding of one canonical demo."""
    try:
        layout = episode_layout(demo_shape(demo), config)
    except ValueError as err:
        raise BadInputError(demo.source.path, str(err), episode=demo.source.key) from err
    result = segment(demo, config.segment)
    chosen, mode = layout.cameras, config.pipeline.state
    joints = demo.joints if demo.joints is not None and mode != "eef" else None
    joints = joints if joints is not None else np.zeros((demo.length, 0), np.float32)
    parts = [demo.eef_pos, demo.eef_quat, demo.gripper[:, None], joints]
    if mode == "robot+objects":
        assert demo.objects is not None  # episode_layout refused a demo without
        parts.append(demo.objects)
    state = np.concatenate(parts, axis=1).astype(np.float32)
    quality = config.pipeline.jpeg_quality
    return PreparedEpisode(
        episode_id=demo.episode_id,
        task=demo.task,
        instruction=demo.instruction,
        source=demo.source,
        timestamps=demo.timestamps,
        state=state,
        state_names=layout.state_names,
        action=demo.actions.astype(np.float32),
        images={cam: [_jpeg(frame, quality) for frame in demo.images[cam]] for cam in chosen},
        segments=tuple((s.start, s.end, s.boundary) for s in result.segments),
        views=_views(demo, result, config.pipeline.key_frames),
        speed=np.asarray(result.speed, dtype=np.float32),
        gripper=np.asarray(result.gripper, dtype=np.float32),
        sync=demo.sync,
        gripper_source=result.gripper_source,
        action_source=demo.action_source,
    )


def prepare_input(path: str, config: AnnotateConfig, skip: frozenset[str]) -> PreparedInput:
    """Read, segment and encode every episode of one input (episodes in `skip` are left out).

    A bad input gives a `PreparedInput` with `error` set (and the episodes before the bad one),
    so that the caller decides between stopping and `--skip-bad`.
    """
    episodes: list[PreparedEpisode] = []
    known = 0
    try:
        reader = get_reader(config.pipeline.format or detect(Path(path)))
        for demo in reader.episodes(Path(path), config.read):
            if demo.episode_id in skip:
                known += 1
            else:
                episodes.append(prepare_demo(demo, config))
    except BadInputError as error:
        return PreparedInput(path, tuple(episodes), str(error), known)
    return PreparedInput(path, tuple(episodes), None, known)
