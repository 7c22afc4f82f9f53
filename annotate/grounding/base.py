"""What a grounder sees, what it answers, its settings and its interface (Phase 2 of CSG).

A grounder gets one Phase 1 segment as a `SegmentView` (key frames, the instruction, a summary of
the robot state) and the current skill base as plain `KnownSkill` records, and proposes a
`Candidate` skill. Matching the candidate against the base and adding new skills is the caller's
job (skillbase); a grounder only points at an existing skill by id when it reuses one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal, Protocol, get_args, runtime_checkable

import numpy as np

from annotate.grounding.errors import GroundingError

Boundary = Literal["start", "gripper", "motion"]
GripperEvent = Literal["close", "open"]
Source = Literal["stub", "openai", "transformers", "fallback"]
Fallback = Literal["fail", "stub"]
SkillNames = Literal["object", "action"]

_BOUNDARIES = ("start", "gripper", "motion")
_EVENTS = ("close", "open", None)
_SOURCES = ("stub", "openai", "transformers", "fallback")


@dataclass(frozen=True)
class MotionSummary:
    """The robot state over one segment.

    gripper_start / gripper_end: opening in [0, 1] (1 = open) at the first / last frame.
    gripper_event: the gripper change inside the segment (Phase 1 starts a "gripper" segment on
    the last frame before the change, so the change belongs to that segment), None if none.
    displacement: end-effector (dx, dy, dz) last frame minus first, metres, world frame.
    path_length: metres travelled; mean_speed: m/s; duration_s: seconds.
    """

    gripper_start: float
    gripper_end: float
    gripper_event: GripperEvent | None
    displacement: tuple[float, float, float]
    path_length: float
    mean_speed: float
    duration_s: float

    def __post_init__(self) -> None:
        values = (self.gripper_start, self.gripper_end, *self.displacement, self.path_length,
                  self.mean_speed, self.duration_s)
        if not all(math.isfinite(v) for v in values):
            raise GroundingError(f"motion summary holds a non-finite value: {values}")
        if self.gripper_event not in _EVENTS:
            raise GroundingError(f"gripper_event must be 'close', 'open' or None, "
                                 f"got {self.gripper_event!r}")
        if min(self.path_length, self.mean_speed, self.duration_s) < 0:
            raise GroundingError("path_length, mean_speed and duration_s must be >= 0")

    @classmethod
    def from_arrays(
        cls,
        eef_pos: np.ndarray,
        gripper: np.ndarray,
        timestamps: np.ndarray,
        event: GripperEvent | Literal["auto"] | None = "auto",
        event_delta: float = 0.2,
    ) -> MotionSummary:
        """Summary of one segment's frames.

        eef_pos: (T, 3) metres; gripper: (T,) opening in [0, 1]; timestamps: (T,) seconds.

        event "auto" calls a change of the opening by at least `event_delta` between the first
        and last frame a close / open; pass Phase 1's own verdict instead where it has one.
        """
        pos = np.asarray(eef_pos, dtype=np.float64).reshape(-1, 3)
        grip = np.asarray(gripper, dtype=np.float64).reshape(-1)
        times = np.asarray(timestamps, dtype=np.float64).reshape(-1)
        if not (pos.shape[0] == grip.shape[0] == times.shape[0] >= 1):
            raise GroundingError("eef_pos, gripper and timestamps need the same number (>= 1) "
                                 "of frames")
        steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        path = float(steps.sum())
        duration = float(times[-1] - times[0])
        if event == "auto":
            change = float(grip[-1] - grip[0])
            event = "close" if change <= -event_delta else "open" if change >= event_delta else None
        dx, dy, dz = (float(v) for v in pos[-1] - pos[0])
        return cls(
            gripper_start=float(np.clip(grip[0], 0.0, 1.0)),
            gripper_end=float(np.clip(grip[-1], 0.0, 1.0)),
            gripper_event=event,
            displacement=(dx, dy, dz),
            path_length=path,
            mean_speed=path / duration if duration > 0 else 0.0,
            duration_s=max(duration, 0.0),
        )


@dataclass(frozen=True, eq=False)  # eq=False: the key frames are arrays
class SegmentView:
    """One Phase 1 segment as a grounder sees it.

    start / end: frames [start, end) of the episode (end exclusive); boundary: why it starts.
    key_frames: a few uint8 (H, W, 3) RGB images of one camera in time order (may be empty).
    grasps_before / releases_before: gripper closes / opens in the episode's earlier segments
    (whether the robot is holding something, and which object of the instruction is next).
    previous / next: the neighbouring segments' summaries, None at the episode's ends.
    segment_count: segments in the episode (0 when unknown).
    """

    episode_id: str
    task: str
    instruction: str
    segment_index: int
    start: int
    end: int
    boundary: Boundary
    motion: MotionSummary
    key_frames: tuple[np.ndarray, ...] = ()
    camera: str = ""
    grasps_before: int = 0
    releases_before: int = 0
    previous: MotionSummary | None = None
    next: MotionSummary | None = None
    segment_count: int = 0

    def __post_init__(self) -> None:
        where = f"episode {self.episode_id} segment {self.segment_index}"
        if self.boundary not in _BOUNDARIES:
            raise GroundingError(f"{where}: boundary must be one of {_BOUNDARIES}, "
                                 f"got {self.boundary!r}")
        if not 0 <= self.start < self.end:
            raise GroundingError(f"{where}: needs 0 <= start < end, got [{self.start}, {self.end})")
        if min(self.segment_index, self.grasps_before, self.releases_before) < 0:
            raise GroundingError(f"{where}: negative index or event count")
        frames = tuple(self.key_frames)
        for frame in frames:
            if not (isinstance(frame, np.ndarray) and frame.dtype == np.uint8
                    and frame.ndim == 3 and frame.shape[2] == 3 and frame.size > 0):
                got = getattr(frame, "dtype", type(frame).__name__), getattr(frame, "shape", None)
                raise GroundingError(f"{where}: key frames must be uint8 (H, W, 3), got {got}")
        object.__setattr__(self, "key_frames", frames)

    @property
    def holding(self) -> bool:
        """Whether the gripper holds something at the segment's start (event counts, not the
        opening: an opening closed on a big object depends on the source's normalisation)."""
        return self.grasps_before > self.releases_before


@dataclass(frozen=True)
class KnownSkill:
    """A skill of the current skill base, as the grounder is shown it."""

    id: int
    name: str
    description: str = ""


@dataclass(frozen=True)
class Candidate:
    """A grounder's proposal for one segment.

    existing_id: the id of the known skill it reuses, None for a new skill.
    source: who named it ("fallback": the stub, after the configured model failed).
    """

    name: str
    description: str
    existing_id: int | None
    source: Source

    def __post_init__(self) -> None:
        if not self.name.strip():
            raise GroundingError("a skill candidate needs a non-empty name")
        if self.source not in _SOURCES:
            raise GroundingError(f"candidate source must be one of {_SOURCES}, got {self.source!r}")


def normalize_name(name: str) -> str:
    """The form skill names are compared in: lower case, single spaces, no final full stop."""
    return " ".join(name.lower().split()).rstrip(".").strip()


def find_existing(name: str, skills: Sequence[KnownSkill]) -> int | None:
    """The id of the known skill named `name` (normalised), None if there is none."""
    key = normalize_name(name)
    return next((s.id for s in skills if normalize_name(s.name) == key), None)


@runtime_checkable
class Grounder(Protocol):
    """Proposes a skill for a segment, given the current skill base."""

    def ground(self, view: SegmentView, skills: Sequence[KnownSkill]) -> Candidate: ...


@runtime_checkable
class BatchGrounder(Grounder, Protocol):
    """A grounder that can work on several segments at once (answers in input order)."""

    def ground_many(
        self, views: Sequence[SegmentView], skills: Sequence[KnownSkill]
    ) -> list[Candidate]: ...


def ground_all(
    grounder: Grounder, views: Sequence[SegmentView], skills: Sequence[KnownSkill]
) -> list[Candidate]:
    """Candidates for `views` in their order, through the batch method where there is one.

    Every view sees the same `skills`: skills that the caller adds while working through a
    batch are not shown to the batch's later segments.
    """
    if isinstance(grounder, BatchGrounder):
        return list(grounder.ground_many(views, skills))
    return [grounder.ground(view, skills) for view in views]


@dataclass(frozen=True)
class GroundingConfig:
    """Settings of Phase 2 (stored with the shards' manifest; the API key itself never is).

    grounder: registry name ("stub", "openai", "transformers").
    model: the model name sent to an OpenAI-compatible server.
    base_url: the server's API root, e.g. http://127.0.0.1:8000/v1 (vLLM's default).
    api_key_env: the environment variable holding the key (unset: no Authorization header).
    timeout_s: per request (socket) timeout; retries: extra attempts after the first, waiting
    backoff_s * 2**attempt between them; concurrency: requests in flight at most.
    cache_dir: on-disk response cache (None: no cache).
    fallback: what happens when no valid answer comes: "fail" raises GroundingError, "stub"
    names the segment with the stub grounder (source "fallback").
    prompt_version: which prompt text (annotate.grounding.prompt.PROMPTS).
    model_path: the local model directory of the "transformers" grounder; device: its torch
    device (None: CUDA when available, else CPU).
    max_new_tokens: answer length limit; temperature: 0 = greedy, reproducible.
    skill_names: the granularity of the stub's names (and of the model grounders' stub
    fallback): "object" names the object ("grasp the can"), so only tasks that name the same
    object share a skill; "action" keeps the action alone ("grasp"), shared by every task that
    does it.
    """

    grounder: str = "stub"
    model: str = "Qwen/Qwen2.5-VL-7B-Instruct"
    base_url: str = "http://127.0.0.1:8000/v1"
    api_key_env: str = "OPENAI_API_KEY"
    timeout_s: float = 60.0
    retries: int = 3
    backoff_s: float = 1.0
    concurrency: int = 4
    cache_dir: Path | None = None
    fallback: Fallback = "fail"
    prompt_version: str = "csg-1"
    model_path: Path | None = None
    device: str | None = None
    max_new_tokens: int = 256
    temperature: float = 0.0
    skill_names: SkillNames = "object"

    def __post_init__(self) -> None:
        for name in ("cache_dir", "model_path"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, Path):
                object.__setattr__(self, name, Path(value))
        checks = [
            (bool(self.grounder.strip()), "grounder must be a registry name"),
            (self.timeout_s > 0, "timeout_s must be > 0"),
            (self.retries >= 0, "retries must be >= 0"),
            (self.backoff_s >= 0, "backoff_s must be >= 0"),
            (self.concurrency >= 1, "concurrency must be >= 1"),
            (self.fallback in ("fail", "stub"), "fallback must be 'fail' or 'stub'"),
            (self.skill_names in get_args(SkillNames),
             "skill_names must be one of " + ", ".join(get_args(SkillNames))),
            (self.max_new_tokens >= 1, "max_new_tokens must be >= 1"),
            (self.temperature >= 0, "temperature must be >= 0"),
            (bool(self.api_key_env.strip()), "api_key_env must name an environment variable"),
        ]
        for ok, message in checks:
            if not ok:
                raise GroundingError(f"grounding config: {message}")

    def to_dict(self) -> dict[str, object]:
        """JSON-ready settings (paths as strings); holds the key's variable name, not the key."""
        out = asdict(self)
        for name in ("cache_dir", "model_path"):
            out[name] = None if out[name] is None else str(out[name])
        return out
