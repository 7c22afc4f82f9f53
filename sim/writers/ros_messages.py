"""The ROS message stream of an episode, in a library-neutral form.

The MCAP, rosbag1 and rosbag2 writers all publish exactly this stream, so the three files carry
the same data on the same topics at the same times; each writer only converts the field values
to what its serialization library accepts.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from sim.episode import RecordedEpisode
from sim.errors import SimError
from sim.writers import topics
from sim.writers.options import ImageEncoding, WriterOptions

# Fields follow the ROS 2 message layout: nested Mappings for sub-messages, numpy arrays for
# numeric sequences, bytes for uint8[] and lists of Mappings for sequences of messages.
Fields = Mapping[str, Any]

_CV2_EXTENSION = {"png": ".png", "jpeg": ".jpg"}


@dataclass(frozen=True)
class RosMessage:
    """One message: where, when (log time = header stamp, ns) and what."""

    topic: str
    msgtype: str
    log_time_ns: int
    fields: Fields


def ros_time(stamp: int) -> dict[str, int]:
    """builtin_interfaces/Time of a nanosecond stamp."""
    sec, nanosec = divmod(stamp, 1_000_000_000)
    return {"sec": sec, "nanosec": nanosec}


def _header(stamp: int, frame_id: str) -> dict[str, Any]:
    return {"stamp": ros_time(stamp), "frame_id": frame_id}


def encode_image(rgb: np.ndarray, image_encoding: ImageEncoding) -> bytes:
    """PNG/JPEG bytes of a top-row-first RGB frame (OpenCV codecs expect BGR)."""
    ok, buffer = cv2.imencode(_CV2_EXTENSION[image_encoding], cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise SimError(f"OpenCV could not encode a {rgb.shape} frame as {image_encoding}")
    return buffer.tobytes()


def _image(rgb: np.ndarray, stamp: int, camera: str, image_encoding: ImageEncoding) -> Fields:
    header = _header(stamp, topics.camera_frame(camera))
    if image_encoding == "raw":
        height, width = rgb.shape[:2]
        return {
            "header": header,
            "height": height,
            "width": width,
            "encoding": "rgb8",
            "is_bigendian": 0,
            "step": 3 * width,
            "data": np.ascontiguousarray(rgb).tobytes(),
        }
    return {"header": header, "format": image_encoding, "data": encode_image(rgb, image_encoding)}


def _pose(position: np.ndarray, quat_xyzw: np.ndarray, stamp: int) -> Fields:
    x, y, z = (float(v) for v in position)
    qx, qy, qz, qw = (float(v) for v in quat_xyzw)
    return {
        "header": _header(stamp, topics.WORLD_FRAME),
        "pose": {
            "position": {"x": x, "y": y, "z": z},
            "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
        },
    }


def _joint_state(joints: np.ndarray, fingers: np.ndarray, stamp: int) -> Fields:
    # Joint positions have no spatial frame; ROS leaves JointState's frame_id empty.
    return {
        "header": _header(stamp, ""),
        "name": list(topics.JOINT_NAMES),
        "position": np.concatenate([joints, fingers]).astype(np.float64),
        # The recorder keeps no joint velocities or efforts; ROS allows empty arrays for them.
        "velocity": np.zeros(0, dtype=np.float64),
        "effort": np.zeros(0, dtype=np.float64),
    }


def _action(action: np.ndarray) -> Fields:
    values = np.asarray(action, dtype=np.float64)
    size = int(values.shape[0])
    dim = {"label": topics.ACTION_LABEL, "size": size, "stride": size}
    return {"layout": {"dim": [dim], "data_offset": 0}, "data": values}


def episode_messages(episode: RecordedEpisode, options: WriterOptions) -> Iterator[RosMessage]:
    """Every message of the episode in log-time order (a fixed topic order within a step).

    Header stamps and log times are `topics.stamp_ns` of the step; cameras appear on every
    `camera_stride`-th step only, starting with the first.
    """
    encoding = options.image_encoding
    image_type = topics.image_type(encoding)
    stamps = [topics.stamp_ns(t) for t in episode.timestamps]
    yield RosMessage(
        topics.INSTRUCTION_TOPIC, topics.STRING_TYPE, stamps[0], {"data": episode.instruction}
    )
    yield RosMessage(topics.TASK_TOPIC, topics.STRING_TYPE, stamps[0], {"data": episode.task})
    for step, stamp in enumerate(stamps):
        yield RosMessage(
            topics.EEF_POSE_TOPIC,
            topics.POSE_TYPE,
            stamp,
            _pose(episode.eef_pos[step], episode.eef_quat[step], stamp),
        )
        yield RosMessage(
            topics.JOINT_STATES_TOPIC,
            topics.JOINT_STATE_TYPE,
            stamp,
            _joint_state(episode.joints[step], episode.gripper_qpos[step], stamp),
        )
        yield RosMessage(
            topics.ACTION_TOPIC, topics.ACTION_TYPE, stamp, _action(episode.actions[step])
        )
        if step % options.camera_stride == 0:
            for camera, frames in episode.images.items():
                yield RosMessage(
                    topics.camera_topic(camera, encoding),
                    image_type,
                    stamp,
                    _image(frames[step], stamp, camera, encoding),
                )
