"""`AnnotateConfig`: every setting of one `sce-annotate` run, loadable from YAML.

The YAML file (`--config`) has one section per stage; CLI flags override single fields:

```yaml
read: {staleness: 0.15, typestore: ros2_humble}
segment: {min_segment_seconds: 0.15}
grounding: {grounder: openai, base_url: http://127.0.0.1:8000/v1, cache_dir: .cache/vlm}
pipeline: {workers: 2, flush_every: 64, jpeg_quality: 90}
match: {embedder_path: models/minilm, threshold: 0.85}
```
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from annotate.errors import AnnotateError
from annotate.grounding import GroundingConfig
from annotate.readers.base import ReadOptions
from annotate.segment_config import SegmentConfig
from skillbase import DEFAULT_THRESHOLD

Executor = Literal["local", "ray"]
# `observation.state` modes (the first two as `sce-sim record --state` names them; "eef" is
# the layout every reader gives, for folders that mix recordings of different layouts).
STATE_MODES = ("robot", "robot+objects", "eef")
# Pipeline settings that change how a run executes, not what it writes (a resumed run may
# change them).
EXECUTION_SETTINGS = ("workers", "executor", "ray_address", "skip_bad")


@dataclass(frozen=True)
class PipelineConfig:
    """How the run is executed and what it writes.

    workers: local processes for reading, segmentation and encoding (1 = in process).
    executor: "local" (a process pool) or "ray" (the same map steps on a Ray cluster).
    ray_address: the cluster to join (None: a local Ray instance).
    flush_every: episodes per commit; a kill loses at most this many episodes of work.
    jpeg_quality: JPEG quality of the stored frames (0-100).
    key_frames: frames per segment shown to the grounder.
    cameras: cameras to store (None: every camera of the first episode).
    skip_bad: record unreadable inputs with their reason and go on.
    format: force one input format (None: detect).
    state: what `observation.state` holds: "robot" (eef pose, gripper, joints),
        "robot+objects" (followed by each demo's object observation, HDF5 `obs/object`) or
        "eef" (eef pose and gripper only, and only the cameras named in `cameras`: the layout
        every recording has, so that one run annotates a folder mixing HDF5 and ROS files).
    """

    workers: int = 1
    executor: Executor = "local"
    ray_address: str | None = None
    flush_every: int = 64
    jpeg_quality: int = 90
    key_frames: int = 3
    cameras: tuple[str, ...] | None = None
    skip_bad: bool = False
    format: str | None = None
    state: str = "robot"

    def __post_init__(self) -> None:
        if self.state not in STATE_MODES:
            known = ", ".join(STATE_MODES)
            raise AnnotateError(f"state must be one of {known}, got {self.state!r}")
        if self.workers < 1:
            raise AnnotateError(f"workers must be >= 1, got {self.workers}")
        if self.executor not in ("local", "ray"):
            raise AnnotateError(f"executor must be local or ray, got {self.executor!r}")
        if self.flush_every < 1:
            raise AnnotateError(f"flush_every must be >= 1, got {self.flush_every}")
        if not 1 <= self.jpeg_quality <= 100:
            raise AnnotateError(f"jpeg_quality must be within 1..100, got {self.jpeg_quality}")
        if self.key_frames < 0:
            raise AnnotateError(f"key_frames must be >= 0, got {self.key_frames}")


@dataclass(frozen=True)
class MatchConfig:
    """How candidate skill names are matched to the skills of the base (they change the output).

    embedder_path: a local sentence-embedding model folder; a candidate whose name matches no
        skill by name or alias reuses the most similar skill by meaning (None: names only).
    threshold: the cosine similarity needed to reuse a skill, in (0, 1].
    """

    embedder_path: Path | None = None
    threshold: float = DEFAULT_THRESHOLD

    def __post_init__(self) -> None:
        if isinstance(self.threshold, bool) or not isinstance(self.threshold, int | float):
            raise AnnotateError(f"threshold must be a number, got {self.threshold!r}")
        if not 0 < self.threshold <= 1:
            raise AnnotateError(f"threshold must be within (0, 1], got {self.threshold}")


@dataclass(frozen=True)
class AnnotateConfig:
    """The resolved settings of a run (stored in the shards' manifest)."""

    read: ReadOptions = field(default_factory=ReadOptions)
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    grounding: GroundingConfig = field(default_factory=GroundingConfig)
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    match: MatchConfig = field(default_factory=MatchConfig)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready and free of machine-specific noise (paths as strings)."""

        def plain(value: Any) -> Any:
            if isinstance(value, Path):
                return str(value)
            if isinstance(value, tuple):
                return [plain(v) for v in value]
            if isinstance(value, dict):
                return {k: plain(v) for k, v in value.items()}
            return value

        return {
            section: plain(dataclasses.asdict(getattr(self, section)))
            for section in _SECTIONS
        }

    def output_settings(self) -> dict[str, Any]:
        """`to_json` without the settings that only decide how the run executes."""
        return self.output_part(self.to_json())

    @staticmethod
    def output_part(settings: dict[str, Any]) -> dict[str, Any]:
        """The settings (as `to_json` gives them) that change what a run writes: all but
        EXECUTION_SETTINGS (the shards do not depend on the workers or on --skip-bad)."""
        out = {section: dict(values) for section, values in settings.items()}
        # Runs recorded before the match section existed matched by names only (the defaults).
        out.setdefault("match", {"embedder_path": None, "threshold": DEFAULT_THRESHOLD})
        # ... and before `state` existed, stored the robot state only.
        out.setdefault("pipeline", {}).setdefault("state", "robot")
        for key in EXECUTION_SETTINGS:
            out.get("pipeline", {}).pop(key, None)
        return out


_SECTIONS: dict[str, type] = {
    "read": ReadOptions,
    "segment": SegmentConfig,
    "grounding": GroundingConfig,
    "pipeline": PipelineConfig,
    "match": MatchConfig,
}
_PATH_FIELDS = {"topic_map", "cache_dir", "model_path", "embedder_path"}


def _build(section: str, values: dict[str, Any], source: str) -> Any:
    cls = _SECTIONS[section]
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = set(values) - known
    if unknown:
        # Renamed when the minimum became a duration (frames differ between recording rates).
        hint = "; min_segment (frames) is now min_segment_seconds (0.15 = 3 frames at 20 Hz)"
        raise AnnotateError(
            f"{source}: unknown {section} settings {sorted(unknown)}"
            + (hint if section == "segment" and "min_segment" in unknown else "")
        )
    fixed: dict[str, Any] = {
        k: (Path(v) if k in _PATH_FIELDS and v is not None else v) for k, v in values.items()
    }
    if section == "pipeline" and fixed.get("cameras") is not None:
        fixed["cameras"] = tuple(fixed["cameras"])
    try:
        return cls(**fixed)
    except AnnotateError as err:
        raise AnnotateError(f"{source}: bad {section} settings: {err}") from err
    except (TypeError, ValueError) as err:
        raise AnnotateError(f"{source}: bad {section} settings: {err}") from err


def resolve_config(
    path: Path | None, overrides: dict[str, dict[str, Any]] | None = None
) -> AnnotateConfig:
    """The YAML file's settings (if any) with `overrides` (section -> field -> value) on top."""
    data: dict[str, Any] = {}
    if path is not None:
        try:
            data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        except (OSError, yaml.YAMLError) as err:
            reason = " ".join(str(err).split())
            raise AnnotateError(f"{path}: cannot read config: {reason}") from err
        if not isinstance(data, dict):
            raise AnnotateError(f"{path}: a config must be a YAML mapping")
        unknown = set(data) - set(_SECTIONS)
        if unknown:
            raise AnnotateError(f"{path}: unknown sections {sorted(unknown)}")
    merged = {s: dict(data.get(s) or {}) for s in _SECTIONS}
    for section, values in (overrides or {}).items():
        merged[section].update({k: v for k, v in values.items() if v is not None})
    source = str(path) if path else "settings"
    return AnnotateConfig(**{s: _build(s, merged[s], source) for s in _SECTIONS})
