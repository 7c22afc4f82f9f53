"""`WriterOptions`: the knobs every demo writer accepts."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from sim.errors import SimError

ImageEncoding = Literal["raw", "png", "jpeg"]
Rosbag2Storage = Literal["sqlite3", "mcap"]


@dataclass(frozen=True)
class WriterOptions:
    """image_encoding: how the ROS formats carry camera frames (hdf5 always stores raw pixels).

    camera_stride: publish the cameras on every n-th control step only (ROS formats), so the
    files are multi-rate like a real robot's logs. rosbag2_storage: the rosbag2 storage plugin.
    """

    image_encoding: ImageEncoding = "raw"
    camera_stride: int = 2
    rosbag2_storage: Rosbag2Storage = "sqlite3"

    def __post_init__(self) -> None:
        if self.image_encoding not in get_args(ImageEncoding):
            raise SimError(
                f"image_encoding must be one of {get_args(ImageEncoding)}, "
                f"got {self.image_encoding!r}"
            )
        # bool is an int subclass; True as a stride is a caller bug, not 1.
        if (
            not isinstance(self.camera_stride, int)
            or isinstance(self.camera_stride, bool)
            or self.camera_stride < 1
        ):
            raise SimError(f"camera_stride must be a positive integer, got {self.camera_stride!r}")
        if self.rosbag2_storage not in get_args(Rosbag2Storage):
            raise SimError(
                f"rosbag2_storage must be one of {get_args(Rosbag2Storage)}, "
                f"got {self.rosbag2_storage!r}"
            )
