"""`RecordedEpisode`: one successful expert demo in memory, before a writer stores it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class RecordedEpisode:
    """T control steps of one demo; row t is the observation before action t.

    images: canonical camera -> uint8 (T, H, W, 3), RGB, top row first.
    eef_pos (T, 3) m, eef_quat (T, 4) xyzw, gripper_qpos (T, 2) m, joints (T, 7) rad,
    gripper (T,) opening in [0, 1]; actions (T, 7) OSC_POSE deltas; rewards (T,), dones (T,)
    (1 on the last step); states (T, S) flattened MuJoCo states; phases: the expert's phase
    label per step (ground truth for segmentation tests, stored in a sidecar file only);
    objects (T, 20) the object state (`OBJECT_STATE_NAMES`) when it was observed, else None.
    """

    task: str
    instruction: str
    env_name: str
    seed: int
    control_freq: int
    images: dict[str, np.ndarray]
    eef_pos: np.ndarray
    eef_quat: np.ndarray
    gripper_qpos: np.ndarray
    joints: np.ndarray
    gripper: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    states: np.ndarray
    phases: tuple[str, ...]
    model_xml: str = ""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    objects: np.ndarray | None = None

    @property
    def length(self) -> int:
        return int(self.actions.shape[0])

    @property
    def timestamps(self) -> np.ndarray:
        """float64 (T,) seconds from the first step."""
        return np.arange(self.length, dtype=np.float64) / self.control_freq

    def phase_segments(self) -> list[dict[str, Any]]:
        """Run-length phases: [{"phase", "start", "end"}] with `end` exclusive (frames)."""
        segments: list[dict[str, Any]] = []
        for index, phase in enumerate(self.phases):
            if segments and segments[-1]["phase"] == phase:
                segments[-1]["end"] = index + 1
            else:
                segments.append({"phase": phase, "start": index, "end": index + 1})
        return segments
