"""The encoder's two ways in give the same file: RGB frames converted on the calling thread
(`write`, what the benchmark's floor times) and converted on another thread first (`convert_on`,
then `write_converted`, what the export does); the conversion is bit-exact, so the file does not
depend on the CPU's SIMD paths either."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import av
import numpy as np
import pytest
from av.video.reformatter import Interpolation

from annotate.export import ExportConfig
from annotate.export.video import VideoEncoder


def moving(frames: int, height: int, width: int) -> np.ndarray:
    """A smooth pattern that moves: what a codec meets in camera images."""
    y, x = np.mgrid[0:height, 0:width]
    t = np.arange(frames)[:, None, None]
    base = 127 + 100 * np.sin((x + 2 * t) / 7.0) * np.cos((y - t) / 9.0)
    return np.stack([base, base[:, ::-1] * 0.8, 255 - base], axis=-1).clip(0, 255).astype(np.uint8)


@pytest.mark.parametrize(("config", "height", "width"), [
    (ExportConfig(), 64, 64),  # one encoder thread (frames up to SMALL_FRAME)
    # Two encoder threads, which the conversion then uses too. Not FFmpeg's own count (0):
    # x264 promises the same bytes for a fixed thread count, and with FFmpeg's choice the two
    # files differed in 2 of many runs under pytest-xdist (once on CI's CPU), never in 300
    # back-to-back encodes here, alone or beside three busy processes.
    (ExportConfig(encoder_threads=2), 144, 160),
    (ExportConfig(pix_fmt="yuv444p"), 64, 64),
    (ExportConfig(vcodec="av1"), 64, 64),
], ids=["h264", "h264-threads", "yuv444p", "av1"])
def test_converting_ahead_writes_the_same_bytes(tmp_path: Path, config: ExportConfig,
                                                height: int, width: int) -> None:
    episodes = [moving(n, height, width) for n in (13, 20)]  # not multiples of the chunk
    with VideoEncoder(tmp_path / "inside.mp4", fps=20, height=height, width=width,
                      config=config) as encoder:
        for frames in episodes:
            encoder.write(frames)
    with ThreadPoolExecutor(max_workers=1) as pool, VideoEncoder(
        tmp_path / "ahead.mp4", fps=20, height=height, width=width, config=config
    ) as encoder:
        for frames in episodes:
            for chunk in encoder.convert_on(pool, frames):
                encoder.write_converted(chunk.result())
        assert encoder.frames == 33
    assert (tmp_path / "ahead.mp4").read_bytes() == (tmp_path / "inside.mp4").read_bytes()


def test_the_conversion_is_swscales_bit_exact_one(tmp_path: Path) -> None:
    """The C code's rounding, which every CPU shares, not the default SIMD code's (which
    differs by a level here and there and is chosen per CPU)."""
    frames = moving(3, 64, 64)
    with VideoEncoder(tmp_path / "a.mp4", fps=20, height=64, width=64,
                      config=ExportConfig()) as encoder:
        ours = [frame.to_ndarray() for frame in encoder.converted(frames)]
    flags = (Interpolation.BILINEAR | Interpolation.BITEXACT | Interpolation.ACCURATE_RND)
    for image, converted in zip(frames, ours, strict=True):
        expected = av.VideoFrame.from_ndarray(image, format="rgb24").reformat(
            64, 64, "yuv420p", interpolation=flags, threads=1).to_ndarray()
        assert np.array_equal(converted, expected)
