"""mp4 videos of rollouts: every camera side by side, written with OpenCV."""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np

from contract.atomic import temp_path
from evaluate.errors import EvaluateError
from sim.env import CONTROL_FREQ


def tile(images: dict[str, np.ndarray], cameras: tuple[str, ...]) -> np.ndarray:
    """uint8 (H, W * n, 3) RGB: the cameras' images left to right in `cameras` order."""
    return np.concatenate([images[cam] for cam in cameras], axis=1)


class VideoWriter:
    """Frames into `path` (mp4v); written under a temporary name and renamed on a clean close,
    so a killed evaluation never leaves a truncated video under the final name."""

    def __init__(self, path: Path, fps: int = CONTROL_FREQ) -> None:
        self.path = path
        self.fps = fps
        # The temp name keeps the extension: OpenCV picks the container by it.
        self._tmp = temp_path(path, path.suffix)
        self._writer: cv2.VideoWriter | None = None

    def write(self, frame_rgb: np.ndarray) -> None:
        """One uint8 (H, W, 3) RGB frame; the first frame fixes the size."""
        if self._writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            height, width = frame_rgb.shape[:2]
            fourcc = cv2.VideoWriter.fourcc(*"mp4v")
            self._writer = cv2.VideoWriter(str(self._tmp), fourcc, self.fps, (width, height))
            if not self._writer.isOpened():
                raise EvaluateError(f"OpenCV cannot write mp4 video {self._tmp}")
        self._writer.write(cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2BGR))

    def close(self, keep: bool = True) -> None:
        if self._writer is None:
            return
        self._writer.release()
        self._writer = None
        if keep:
            os.replace(self._tmp, self.path)
        else:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close(keep=exc_type is None)
