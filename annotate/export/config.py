"""Settings of `sce-annotate export` (one frozen dataclass, validated on construction)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

from annotate.export.errors import ExportError

VideoCodec = Literal["h264", "av1"]
PixelFormat = Literal["yuv420p", "yuv444p"]
Prompt = Literal["instruction", "skill"]

DEFAULT_CRF: dict[str, int] = {"h264": 18, "av1": 30}
SMALL_FRAME = 128 * 128  # pixels up to which one encoder thread is the default

# PyAV's encoder name for each codec LeRobot's decoders (pyav, torchcodec) read.
ENCODERS: dict[str, str] = {"h264": "libx264", "av1": "libsvtav1"}


@dataclass(frozen=True)
class ExportConfig:
    """How shards become a LeRobot v3.0 dataset.

    vcodec: h264 (libx264, the default: every FFmpeg build decodes it, LeRobot's pyav and
    torchcodec backends included) or av1 (libsvtav1, LeRobot's own default; smaller files).
    crf: constant rate factor of the encoder (lower = closer to the shards' frames, larger);
    None: 18 for h264 (visually lossless on x264's scale), 30 for av1 (LeRobot's setting).
    gop: frames between keyframes; 2 as LeRobot writes, so a random frame decodes from at most
    one earlier frame (training reads frames in random order).
    pix_fmt: yuv420p (what LeRobot writes and every player shows) or yuv444p (no chroma
    subsampling: less colour loss on small images, larger files).
    prompt: the frame's language prompt (`task` in LeRobot): the episode's instruction, or the
    name of the skill the frame is grounded in.
    fps: frames per second of the dataset; None takes it from the shards' timestamps.
    frames_per_file: rows per data file (and frames per mp4) before the next file begins.
    robot_type: `robot_type` in meta/info.json.
    encoder_threads: threads of each video encoder; None: one for frames of at most
    SMALL_FRAME pixels (measured on 64 px frames: x264's own threads gave nothing there, and one
    thread leaves the other core to reading and JPEG decoding), FFmpeg's choice above.
    """

    vcodec: VideoCodec = "h264"
    crf: int | None = None
    gop: int = 2
    pix_fmt: PixelFormat = "yuv420p"
    prompt: Prompt = "instruction"
    fps: int | None = None
    frames_per_file: int = 20_000
    robot_type: str | None = "panda"
    encoder_threads: int | None = None

    def __post_init__(self) -> None:
        if self.vcodec not in ENCODERS:
            raise ExportError(f"vcodec must be one of {', '.join(ENCODERS)}, not {self.vcodec!r}")
        if self.pix_fmt not in ("yuv420p", "yuv444p"):
            raise ExportError(f"pix_fmt must be yuv420p or yuv444p, not {self.pix_fmt!r}")
        if self.vcodec == "av1" and self.pix_fmt == "yuv444p":
            raise ExportError("libsvtav1 encodes yuv420p only; use --vcodec h264 for yuv444p")
        if self.prompt not in ("instruction", "skill"):
            raise ExportError(f"prompt must be instruction or skill, not {self.prompt!r}")
        top = 51 if self.vcodec == "h264" else 63  # libx264's and SVT-AV1's scales
        if self.crf is not None and not 0 <= self.crf <= top:
            raise ExportError(f"crf must be in [0, {top}] for {self.vcodec}, got {self.crf}")
        if self.gop < 1:
            raise ExportError(f"gop must be at least 1, got {self.gop}")
        if self.fps is not None and self.fps <= 0:
            raise ExportError(f"fps must be positive, got {self.fps}")
        if self.encoder_threads is not None and self.encoder_threads < 0:
            raise ExportError(f"encoder_threads must be >= 0 (0: FFmpeg's choice), got "
                              f"{self.encoder_threads}")
        if self.frames_per_file < 1:
            raise ExportError(f"frames_per_file must be at least 1, got {self.frames_per_file}")

    @property
    def encoder(self) -> str:
        return ENCODERS[self.vcodec]

    @property
    def quality(self) -> int:
        """The crf the encoder gets."""
        return self.crf if self.crf is not None else DEFAULT_CRF[self.vcodec]

    def threads(self, height: int, width: int) -> int:
        """Encoder threads for frames of this size (0: FFmpeg's choice)."""
        if self.encoder_threads is not None:
            return self.encoder_threads
        return 1 if height * width <= SMALL_FRAME else 0

    def to_json(self) -> dict[str, object]:
        return asdict(self)
