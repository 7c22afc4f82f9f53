"""Gripper opening in [0, 1] (1 = fully open) from whatever a source records.

Sources record finger joint positions, a finger gap (width) or a command. The range that maps
to [0, 1] is set in the topic map, known for common grippers, or found per dataset from the
observed extremes (the usual case for teleoperation data, where the gripper opens and closes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

GripperMode = Literal["fingers", "width", "command"]

# Finger gap (m) spanned by known grippers' finger joints, fully closed to fully open.
KNOWN_GAPS: dict[str, tuple[float, float]] = {
    "panda": (0.0, 0.08),
}


@dataclass(frozen=True)
class GripperSpec:
    """How to read the gripper.

    mode: "fingers" (T, F) finger joint positions summed by magnitude into a gap, "width" (T,)
    a gap, "command" (T,) a command where `closed_value` means closed.
    range: the (closed, open) gap in source units; None finds it from the data.
    """

    mode: GripperMode = "fingers"
    range: tuple[float, float] | None = None
    closed_value: float = 1.0
    open_value: float = -1.0


def finger_gap(fingers: np.ndarray) -> np.ndarray:
    """Gap (T,) from finger joint positions (T, F); mirrored fingers have opposite signs."""
    fingers = np.asarray(fingers, dtype=np.float64)
    if fingers.ndim == 1:
        return np.abs(fingers)
    return np.abs(fingers).sum(axis=1)


def observed_range(values: np.ndarray) -> tuple[float, float]:
    """(closed, open) from the extremes of a dataset's gaps."""
    values = np.asarray(values, dtype=np.float64)
    return float(values.min()), float(values.max())


def opening(
    values: np.ndarray, spec: GripperSpec, data_range: tuple[float, float] | None = None
) -> np.ndarray:
    """Normalise `values` (see `GripperSpec`) to float32 (T,) in [0, 1].

    data_range: the dataset-wide (closed, open) range when `spec.range` is None; without either
    the episode's own extremes are used.
    """
    if spec.mode == "command":
        command = np.asarray(values, dtype=np.float64).reshape(-1)
        span = spec.open_value - spec.closed_value
        result = (command - spec.closed_value) / span
        return np.clip(result, 0.0, 1.0).astype(np.float32)
    gap = finger_gap(values) if spec.mode == "fingers" else np.asarray(values, np.float64)
    closed, opened = spec.range or data_range or observed_range(gap)
    if opened - closed <= 1e-9:
        # A gripper that never moves: report it as open rather than inventing motion.
        return np.ones(gap.shape[0], dtype=np.float32)
    return np.clip((gap - closed) / (opened - closed), 0.0, 1.0).astype(np.float32)
