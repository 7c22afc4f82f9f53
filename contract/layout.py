"""The row layout of a shards folder and the state-name convention.

Every row of a shards folder has the same layout, fixed by its first episode: the names of
`observation.state`'s dimensions, the width of `action` and the cameras. The state's names
follow one convention, which the simulator observes too, so that a policy trained on recorded
demos reads the same state when it is evaluated.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

# eef position (m), orientation as a quaternion (x, y, z, w), gripper opening in [0, 1].
ROBOT_STATE_NAMES: tuple[str, ...] = (
    "eef_pos.x",
    "eef_pos.y",
    "eef_pos.z",
    "eef_quat.x",
    "eef_quat.y",
    "eef_quat.z",
    "eef_quat.w",
    "gripper",
)


def state_names(joints: int, objects: tuple[str, ...] = ()) -> tuple[str, ...]:
    """The canonical state layout: eef position, quaternion (xyzw), gripper opening, joints,
    then the object observation's columns when the run stores it (`--state robot+objects`)."""
    return (*ROBOT_STATE_NAMES, *(f"joint.{i}" for i in range(joints)), *objects)


QUATERNION_AXES = ("x", "y", "z", "w")


def bounded_state(name: str) -> bool:
    """Whether a state dimension's range is known before any data is seen: a quaternion
    component in [-1, 1] (`eef_quat.x`, and an object's `<object>.quat.x` as the simulator
    names it), the gripper opening in [0, 1] or a joint angle (rad, within the arm's limits).
    A position is not: where it lies depends on the task."""
    parts = name.split(".")
    if name == "gripper" or parts[0] == "joint":
        return True
    return len(parts) >= 2 and parts[-2] in ("eef_quat", "quat") and parts[-1] in QUATERNION_AXES


@dataclass(frozen=True)
class Layout:
    """What every row of a shards folder holds: fixed for the folder's lifetime.

    state_names: names of `observation.state`'s dimensions; action_dim: width of `action`;
    cameras: the `observation.images.<camera>` columns (JPEG bytes).
    """

    state_names: tuple[str, ...]
    action_dim: int
    cameras: tuple[str, ...]

    def to_json(self) -> dict[str, Any]:
        return {
            "state_names": list(self.state_names),
            "action_dim": self.action_dim,
            "cameras": list(self.cameras),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> Layout:
        """KeyError / TypeError / ValueError when `data` is not a layout."""
        return cls(
            state_names=tuple(str(n) for n in data["state_names"]),
            action_dim=int(data["action_dim"]),
            cameras=tuple(str(c) for c in data["cameras"]),
        )
