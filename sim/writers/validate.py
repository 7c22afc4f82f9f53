"""`check_episode`: reject a malformed `RecordedEpisode` before any file is created."""

from __future__ import annotations

import numpy as np

from sim.episode import RecordedEpisode
from sim.errors import SimError
from sim.observation import OBJECT_STATE_NAMES

# Per-step trailing shape of each array field; None stands for "any size" (the state length).
_SHAPES: dict[str, tuple[int | None, ...]] = {
    "eef_pos": (3,),
    "eef_quat": (4,),
    "gripper_qpos": (2,),
    "joints": (7,),
    "gripper": (),
    "actions": (7,),
    "rewards": (),
    "dones": (),
    "states": (None,),
}


def check_episode(episode: RecordedEpisode) -> None:
    """Raise SimError unless every per-step array has the episode's length and layout."""
    length = episode.length
    if length == 0:
        raise SimError("episode has no steps")
    if episode.control_freq <= 0:
        raise SimError(f"episode control_freq must be positive, got {episode.control_freq}")
    for name, tail in _SHAPES.items():
        array = np.asarray(getattr(episode, name))
        if (
            array.ndim != 1 + len(tail)
            or array.shape[0] != length
            or any(
                want is not None and have != want
                for have, want in zip(array.shape[1:], tail, strict=True)
            )
        ):
            want_text = ", ".join(["T", *("S" if d is None else str(d) for d in tail)])
            raise SimError(
                f"episode {name} has shape {array.shape}, expected ({want_text}) with T={length}"
            )
    if episode.objects is not None:
        objects = np.asarray(episode.objects)
        if objects.shape != (length, len(OBJECT_STATE_NAMES)):
            raise SimError(
                f"episode objects has shape {objects.shape}, "
                f"expected (T, {len(OBJECT_STATE_NAMES)}) with T={length}"
            )
    for camera, frames in episode.images.items():
        if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
            raise SimError(
                f"episode images[{camera!r}] must be uint8 (T, H, W, 3), "
                f"got {frames.dtype} {frames.shape}"
            )
        if frames.shape[0] != length:
            raise SimError(f"episode images[{camera!r}] has {frames.shape[0]} frames, T={length}")
