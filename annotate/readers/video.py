"""Decode the frames a reader needs from an mp4 (or any container FFmpeg opens) and image bytes.

Readers ask for frames by index (a dataset's rows map to frames via `round(t * fps)`); frames come
back RGB uint8, top row first, the way the canonical demo holds them. Errors are one-line
`BadInputError`s naming the video file; the caller re-labels them with its dataset and episode.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from annotate.errors import BadInputError

# Reading forward through a few frames is cheaper than a seek (which decodes from the previous
# keyframe anyway), so only jump when the next wanted frame is further ahead than this.
SEEK_GAP = 16


def _open(path: Path) -> cv2.VideoCapture:
    if not path.is_file():
        raise BadInputError(str(path), "video file is missing")
    try:
        capture = cv2.VideoCapture(str(path))
    except cv2.error as err:
        raise BadInputError(str(path), f"cannot open video: {err}") from err
    if not capture.isOpened():
        capture.release()
        raise BadInputError(
            str(path), "cannot open video (truncated or damaged file, or a codec FFmpeg lacks)"
        )
    return capture


def frame_count(path: Path) -> int:
    """Frames the container says it holds (0 when it does not say)."""
    capture = _open(path)
    try:
        return max(int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
    finally:
        capture.release()


def read_frames(path: Path, indices: Sequence[int]) -> np.ndarray:
    """Frames `indices` (non-decreasing, >= 0) of a video as uint8 (N, H, W, 3) RGB.

    Consecutive indices are decoded in one forward pass; repeated indices reuse the frame.
    Raises `BadInputError` when the file is missing or damaged or ends before a wanted frame.
    """
    wanted = [int(i) for i in indices]
    if any(b < a for a, b in itertools.pairwise(wanted)) or (wanted and wanted[0] < 0):
        raise ValueError("frame indices must be non-negative and non-decreasing")
    capture = _open(path)
    try:
        total = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        if wanted and total > 0 and wanted[-1] >= total:
            raise BadInputError(
                str(path),
                f"video has {total} frames but frame {wanted[-1]} is needed "
                "(fewer video frames than rows)",
            )
        frames: list[np.ndarray] = []
        position = 0  # index of the frame the next read() returns
        last: tuple[int, np.ndarray] | None = None
        for target in wanted:
            if last is not None and last[0] == target:
                frames.append(last[1])
                continue
            if target < position or target - position > SEEK_GAP:
                capture.set(cv2.CAP_PROP_POS_FRAMES, float(target))
                position = target
            frame: np.ndarray | None = None
            while position <= target:
                ok, frame = capture.read()
                if not ok or frame is None:
                    raise BadInputError(
                        str(path),
                        f"video ends or is damaged before frame {target} "
                        "(fewer video frames than rows)",
                    )
                position += 1
            assert frame is not None  # the loop ran at least once: position <= target
            rgb = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
            frames.append(rgb)
            last = (target, rgb)
    except cv2.error as err:
        raise BadInputError(str(path), f"cannot decode video: {err}") from err
    finally:
        capture.release()
    if not frames:
        return np.zeros((0, 0, 0, 3), dtype=np.uint8)
    shapes = {f.shape for f in frames}
    if len(shapes) != 1:
        raise BadInputError(str(path), f"video frames change size mid-stream: {sorted(shapes)}")
    return np.stack(frames)


def decode_image(data: bytes, where: str) -> np.ndarray:
    """One encoded image (PNG, JPEG, ...) as uint8 (H, W, 3) RGB; `where` names it in errors."""
    try:
        image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    except cv2.error as err:
        raise BadInputError(where, f"cannot decode image: {err}") from err
    if image is None:
        raise BadInputError(where, "cannot decode image (damaged or not PNG/JPEG)")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def decode_images(blobs: Sequence[bytes], where: str) -> np.ndarray:
    """Encoded images of one episode as uint8 (N, H, W, 3) RGB; they must share one size."""
    images = [decode_image(blob, f"{where} frame {i}") for i, blob in enumerate(blobs)]
    if not images:
        return np.zeros((0, 0, 0, 3), dtype=np.uint8)
    shapes = {image.shape for image in images}
    if len(shapes) != 1:
        raise BadInputError(where, f"images change size within the episode: {sorted(shapes)}")
    return np.stack(images)
