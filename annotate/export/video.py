"""Camera frames -> one mp4 per camera and data file, encoded with PyAV (FFmpeg's libraries).

Episodes are appended one after another to the same stream, as LeRobot v3.0 stores them: frame
k of the file has presentation time k / fps, so an episode that starts at file frame s spans
[s / fps, (s + length) / fps) seconds (`from_timestamp`, `to_timestamp` in meta/episodes).
B-frames are off, so decode order is presentation order and the first frame's time is 0.

The encoder takes frames in its own pixel format (yuv420p); RGB frames are converted first,
on the calling thread (`write`) or on another thread a few frames ahead of the encoder
(`convert_on`, then `write_converted`): on 64 px frames the conversion is about a fifth of
`write`'s time, and it releases the GIL. Both convert with the same call, so the bytes are the
same either way.

The conversion is swscale's bit-exact one (BITEXACT | ACCURATE_RND). On a CI machine the two
ways gave two different files for the same frames, which never happened here; the likely
cause is swscale's default conversion, whose SIMD code rounds differently from its C code (by
one level here and there, measured here) and is chosen per CPU. The bit-exact call takes the
same C arithmetic on every CPU; it costs 56 against 52 us a 64 px frame (164 against 115 us at
160x144).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable
from concurrent.futures import Executor, Future
from fractions import Fraction
from pathlib import Path
from types import TracebackType
from typing import Any

import av
import numpy as np
from av.video.reformatter import Interpolation
from av.video.stream import VideoStream

from annotate.export.config import ExportConfig
from annotate.export.errors import ExportError

CONVERT_CHUNK = 8  # frames per conversion handed to the executor: the encoder waits for 8 at most
# swscale's bilinear filter (its default) with the flags that make its output bit-exact.
BIT_EXACT = Interpolation.BILINEAR | Interpolation.BITEXACT | Interpolation.ACCURATE_RND


def codec_options(config: ExportConfig, height: int, width: int) -> dict[str, str]:
    """Encoder options: the keyframe interval, the quality, no B-frames, the threads."""
    options = {"g": str(config.gop), "crf": str(config.quality)}
    threads = config.threads(height, width)
    if config.vcodec == "h264":
        options["bf"] = "0"
        if threads:
            options["threads"] = str(threads)
    else:
        # SVT-AV1's fastest preset, as LeRobot encodes; AV1 has no B-frames to turn off.
        options["preset"] = "12"
        if threads:
            options["svtav1-params"] = f"lp={threads}"
    return options


def video_info(config: ExportConfig, fps: int, height: int, width: int) -> dict[str, Any]:
    """The `info` block of a video feature in meta/info.json, as LeRobot writes it."""
    return {
        "video.height": height,
        "video.width": width,
        "video.codec": config.vcodec,
        "video.pix_fmt": config.pix_fmt,
        "video.is_depth_map": False,
        "video.fps": fps,
        "video.channels": 3,
        "has_audio": False,
    }


class VideoEncoder:
    """One mp4 file of one camera: `write` frames episode after episode, then `close`.

    Frames are uint8 (N, H, W, 3) RGB, top row first, all of one size (even height and width
    for yuv420p, whose chroma planes are half size).
    """

    def __init__(self, path: Path, *, fps: int, height: int, width: int, config: ExportConfig
                 ) -> None:
        if config.pix_fmt == "yuv420p" and (height % 2 or width % 2):
            raise ExportError(
                f"{path}: {width}x{height} frames need even sides for yuv420p; "
                "export with --pix-fmt yuv444p"
            )
        # FFmpeg logs every encoder's settings at INFO and SVT-AV1 prints its own banner to
        # stderr unless SVT_LOG says otherwise; keep the progress bar readable.
        logging.getLogger("libav").setLevel(logging.WARNING)
        os.environ.setdefault("SVT_LOG", "1")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.height, self.width = height, width
        self.frames = 0  # frames written so far: the next frame's index in the file
        try:
            self._container = av.open(str(path), mode="w", format="mp4")
            stream = self._container.add_stream(
                config.encoder, rate=Fraction(fps), options=codec_options(config, height, width)
            )
        except (av.FFmpegError, ValueError) as err:
            raise ExportError(f"{path}: cannot start the {config.encoder} encoder ({err})") from err
        if not isinstance(stream, VideoStream):  # an audio or subtitle codec's name
            self._container.close()
            raise ExportError(f"{path}: {config.encoder} is not a video encoder")
        self._closed = False
        stream.width, stream.height, stream.pix_fmt = width, height, config.pix_fmt
        stream.time_base = Fraction(1, fps)
        try:
            # Opened now, not at the first frame, so that its thread count (which the
            # conversion uses, as `encode` does) is settled before frames are converted.
            stream.codec_context.open()
        except av.FFmpegError as err:
            self._container.close()
            raise ExportError(f"{path}: cannot open the {config.encoder} encoder ({err})") from err
        self._stream = stream
        self._threads = stream.codec_context.thread_count
        self._format = stream.codec_context.format

    def write(self, frames: np.ndarray) -> None:
        """Append frames uint8 (N, H, W, 3) RGB, converted on this thread."""
        self._check(frames)
        self.write_converted(self.converted(frames))

    def convert_on(self, executor: Executor, frames: np.ndarray
                   ) -> list[Future[list[av.VideoFrame]]]:
        """Convert RGB frames uint8 (N, H, W, 3) for `write_converted` on `executor`, in chunks
        of CONVERT_CHUNK frames, so that the encoder can start on the first chunk."""
        self._check(frames)
        return [executor.submit(self.converted, frames[start:start + CONVERT_CHUNK])
                for start in range(0, len(frames), CONVERT_CHUNK)]

    def converted(self, frames: np.ndarray) -> list[av.VideoFrame]:
        """RGB frames in the encoder's pixel format, bit-exact (PyAV's reformatter with the
        codec's size, format and thread count); thread-safe."""
        # PyAV's stub types `format` as str; the implementation takes a VideoFormat as well
        # (av/video/reformatter.py, `_resolve_format`), which saves a name lookup a frame.
        return [self._frame(image).reformat(self.width, self.height,
                                            self._format,  # type: ignore[arg-type]
                                            interpolation=BIT_EXACT, threads=self._threads)
                for image in frames]

    def write_converted(self, frames: Iterable[av.VideoFrame]) -> None:
        """Append frames in the encoder's pixel format (`converted`)."""
        for frame in frames:
            frame.pts = self.frames
            self._container.mux(self._stream.encode(frame))
            self.frames += 1

    def _check(self, frames: np.ndarray) -> None:
        if frames.shape[1:] != (self.height, self.width, 3):
            raise ExportError(
                f"{self.path}: frames of {frames.shape[2]}x{frames.shape[1]} in a "
                f"{self.width}x{self.height} video (a camera changes size between episodes)"
            )

    @staticmethod
    def _frame(image: np.ndarray) -> av.VideoFrame:
        # The frame wraps the array's memory instead of copying it (5 against 14 us a 64 px
        # frame); the array outlives it, since the encoder only ever sees its conversion.
        return av.VideoFrame.from_numpy_buffer(np.ascontiguousarray(image), format="rgb24")

    def close(self) -> None:
        """Flush the encoder and finish the file."""
        if self._closed:
            return
        try:
            self._container.mux(self._stream.encode(None))
        finally:
            self._container.close()
            self._closed = True

    def __enter__(self) -> VideoEncoder:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()
