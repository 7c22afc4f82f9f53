"""The canonical demo: what every reader yields, one episode at a time (DESIGN.md)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from annotate.errors import BadInputError


@dataclass(frozen=True)
class Source:
    """Where a demo came from: file (or bag folder), format name, content hash, episode key."""

    path: str
    format: str
    sha256: str
    key: str


@dataclass(frozen=True)
class SyncReport:
    """What synchronisation did: frames kept, frames dropped per stale stream, warnings."""

    reference: str = ""
    kept: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class Demo:
    """One episode on a common clock.

    timestamps float64 (T,) seconds from the first frame, strictly increasing;
    images camera -> uint8 (T, H, W, 3) RGB top row first (may be empty);
    eef_pos float32 (T, 3) m; eef_quat float32 (T, 4) xyzw; gripper float32 (T,) opening in
    [0, 1], 1 = open; joints float32 (T, J) rad or None; actions float32 (T, A) as recorded;
    objects float32 (T, K) the recorded object observation or None, its columns named by
    object_names. action_source: "recorded", or "derived" from the poses (`annotate.derive`).
    """

    episode_id: str
    task: str
    instruction: str
    timestamps: np.ndarray
    images: dict[str, np.ndarray]
    eef_pos: np.ndarray
    eef_quat: np.ndarray
    gripper: np.ndarray
    joints: np.ndarray | None
    actions: np.ndarray
    source: Source
    sync: SyncReport = field(default_factory=SyncReport)
    objects: np.ndarray | None = None
    object_names: tuple[str, ...] = ()
    action_source: str = "recorded"

    @property
    def length(self) -> int:
        return int(self.timestamps.shape[0])


def episode_id(sha256: str, key: str) -> str:
    """Stable id from the source's content hash and the episode key."""
    return hashlib.sha256(f"{sha256}:{key}".encode()).hexdigest()[:16]


def file_sha256(path: Path) -> str:
    """Content hash of a file, or of every file of a folder (a bag) in name order."""
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(str(file.relative_to(path)).encode())
        with open(file, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    return digest.hexdigest()


def slugify(text: str) -> str:
    """Task id from an instruction: lower case, words joined by '-'."""
    words = "".join(c if c.isalnum() else " " for c in text.lower()).split()
    return "-".join(words) or "unnamed-task"


def validate(demo: Demo) -> Demo:
    """Check the canonical invariants; raise `BadInputError` naming the first violation."""
    path, key = demo.source.path, demo.source.key
    t = demo.length

    def bad(reason: str) -> BadInputError:
        return BadInputError(path, reason, episode=key)

    if t == 0:
        raise bad("zero-length demo (no frames)")
    if demo.timestamps.ndim != 1 or not np.all(np.isfinite(demo.timestamps)):
        raise bad("timestamps are not a finite 1-D array")
    if t > 1 and not np.all(np.diff(demo.timestamps) > 0):
        raise bad("timestamps are not strictly increasing (non-monotonic time)")
    arrays: dict[str, np.ndarray | None] = {
        "eef_pos": demo.eef_pos,
        "eef_quat": demo.eef_quat,
        "gripper": demo.gripper,
        "joints": demo.joints,
        "actions": demo.actions,
        "objects": demo.objects,
        **{f"images.{cam}": image for cam, image in demo.images.items()},
    }
    widths = {"eef_pos": 3, "eef_quat": 4}
    for name, array in arrays.items():
        if array is None:
            continue
        if array.shape[0] != t:
            raise bad(f"{name} has {array.shape[0]} rows but there are {t} timestamps")
        if name in widths and array.shape[1:] != (widths[name],):
            raise bad(f"{name} must be (T, {widths[name]}), got {array.shape}")
        if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
            rows = np.unique(np.nonzero(~np.isfinite(array))[0])
            raise bad(f"{name} holds NaN or infinite values (first at frame {rows[0]})")
    if demo.objects is not None and demo.objects.shape[1:] != (len(demo.object_names),):
        raise bad(
            f"objects must be (T, {len(demo.object_names)}) as its names say, "
            f"got {demo.objects.shape}"
        )
    for cam, image in demo.images.items():
        if image.dtype != np.uint8 or image.ndim != 4 or image.shape[-1] != 3:
            raise bad(f"images.{cam} must be uint8 (T, H, W, 3), got {image.dtype} {image.shape}")
    if demo.gripper.size and (demo.gripper.min() < 0.0 or demo.gripper.max() > 1.0):
        raise bad("gripper opening outside [0, 1] after normalisation")
    return demo
