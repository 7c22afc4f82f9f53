"""Decoded ROS and Foxglove messages -> numpy values, whichever library decoded them.

Three decoders hand us messages: rosbags (dataclasses, numpy arrays for numeric sequences),
mcap_ros2 (slotted objects, lists and bytes) and `json.loads` of JSON channels (dicts, base64
strings for bytes, Foxglove's `nsec` instead of ROS 2's `nanosec`). Every accessor here goes
through `get`, so one conversion serves all three.

Conversions raise `MessageError` (the reason only); the readers add the file and topic.
"""

from __future__ import annotations

import base64
import binascii
import functools
from enum import StrEnum
from typing import Any

import cv2
import numpy as np


class MessageError(ValueError):
    """A message that does not hold what its type promises (the reason, one line)."""


class Kind(StrEnum):
    """What a message type can contribute to the canonical demo."""

    IMAGE = "image"
    POSE = "pose"
    JOINT_STATE = "joint_state"
    VECTOR = "vector"
    STRING = "string"


# Canonical ROS 2 names ("pkg/msg/Type"); ROS 1 "pkg/Type" names are normalised to them.
TYPE_KINDS: dict[str, Kind] = {
    "sensor_msgs/msg/Image": Kind.IMAGE,
    "sensor_msgs/msg/CompressedImage": Kind.IMAGE,
    "foxglove.CompressedImage": Kind.IMAGE,
    "foxglove.RawImage": Kind.IMAGE,
    "geometry_msgs/msg/PoseStamped": Kind.POSE,
    "geometry_msgs/msg/Pose": Kind.POSE,
    "geometry_msgs/msg/TransformStamped": Kind.POSE,
    "geometry_msgs/msg/Transform": Kind.POSE,
    "foxglove.PoseInFrame": Kind.POSE,
    "foxglove.PosesInFrame": Kind.POSE,
    "sensor_msgs/msg/JointState": Kind.JOINT_STATE,
    "std_msgs/msg/Float32MultiArray": Kind.VECTOR,
    "std_msgs/msg/Float64MultiArray": Kind.VECTOR,
    "std_msgs/msg/Float32": Kind.VECTOR,
    "std_msgs/msg/Float64": Kind.VECTOR,
    "geometry_msgs/msg/Twist": Kind.VECTOR,
    "geometry_msgs/msg/TwistStamped": Kind.VECTOR,
    "std_msgs/msg/String": Kind.STRING,
}

_MISSING = object()


def canonical_type(msgtype: str) -> str:
    """ROS 1 "sensor_msgs/Image" -> "sensor_msgs/msg/Image"; other names unchanged."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else msgtype


@functools.lru_cache(maxsize=1024)  # asked per message by the conversions; few distinct types
def message_kind(msgtype: str, json_fields: frozenset[str] = frozenset()) -> Kind | None:
    """The kind of a message type; `json_fields` (top-level JSON schema properties) lets a
    generic JSON pose ({position, orientation} or {pose}) count as a pose."""
    kind = TYPE_KINDS.get(canonical_type(msgtype))
    if kind is not None:
        return kind
    if {"position", "orientation"} <= json_fields or "pose" in json_fields:
        return Kind.POSE
    return None


def get(message: Any, name: str, default: Any = _MISSING) -> Any:
    """Field `name` of a decoded message: an attribute, or a key of a JSON dict."""
    if isinstance(message, dict):
        value = message.get(name, default)
    else:
        value = getattr(message, name, default)
    if value is _MISSING:
        raise MessageError(f"message has no field {name!r}")
    return value


def has(message: Any, name: str) -> bool:
    return get(message, name, None) is not None


def field_path(message: Any, dotted: str | None) -> Any:
    """The sub-message at a dotted path ("pose.pose"); None returns the message itself."""
    for name in (dotted or "").split("."):
        if name:
            message = get(message, name)
    return message


def _stamp(stamp: Any) -> int | None:
    sec = get(stamp, "sec", None)
    nsec = get(stamp, "nanosec", None)
    if nsec is None:
        nsec = get(stamp, "nsec", 0)  # Foxglove's JSON time
    if sec is None:
        return None
    return int(sec) * 1_000_000_000 + int(nsec)


def stamp_ns(message: Any, log_time_ns: int) -> int:
    """The header stamp (ROS `header.stamp`, Foxglove `timestamp`) or else the log time.

    A zero stamp is what an unstamped publisher leaves behind, so it also falls back.
    """
    header = get(message, "header", None)
    stamp = get(header, "stamp", None) if header is not None else get(message, "timestamp", None)
    value = _stamp(stamp) if stamp is not None else None
    return value or int(log_time_ns)


def _bytes(data: Any) -> np.ndarray:
    """uint8 buffer of a `uint8[]` field: bytes, numpy array, list or base64 text (JSON)."""
    if isinstance(data, str):
        try:
            data = base64.b64decode(data, validate=True)
        except (binascii.Error, ValueError) as err:
            raise MessageError(f"image data is not valid base64 ({err})") from err
    if isinstance(data, bytes | bytearray | memoryview):
        return np.frombuffer(data, dtype=np.uint8)
    return np.asarray(data, dtype=np.uint8).reshape(-1)


# Raw pixel encodings -> (channels, OpenCV conversion to RGB or None when already RGB).
_RAW_ENCODINGS: dict[str, tuple[int, int | None]] = {
    "rgb8": (3, None),
    "bgr8": (3, cv2.COLOR_BGR2RGB),
    "8uc3": (3, cv2.COLOR_BGR2RGB),  # cv_bridge's reading of an untyped 3-channel image
    "rgba8": (4, cv2.COLOR_RGBA2RGB),
    "bgra8": (4, cv2.COLOR_BGRA2RGB),
    "8uc4": (4, cv2.COLOR_BGRA2RGB),
    "mono8": (1, cv2.COLOR_GRAY2RGB),
    "8uc1": (1, cv2.COLOR_GRAY2RGB),
    "bayer_rggb8": (1, cv2.COLOR_BayerBG2RGB),
    "bayer_bggr8": (1, cv2.COLOR_BayerRG2RGB),
    "bayer_gbrg8": (1, cv2.COLOR_BayerGR2RGB),
    "bayer_grbg8": (1, cv2.COLOR_BayerGB2RGB),
}


def _raw_image(message: Any) -> np.ndarray:
    encoding = str(get(message, "encoding")).lower()
    if encoding not in _RAW_ENCODINGS:
        known = ", ".join(_RAW_ENCODINGS)
        raise MessageError(f"unsupported image encoding {encoding!r} (supported: {known})")
    channels, conversion = _RAW_ENCODINGS[encoding]
    height, width = int(get(message, "height")), int(get(message, "width"))
    step = int(get(message, "step", 0)) or width * channels
    data = _bytes(get(message, "data"))
    if height <= 0 or width <= 0 or step < width * channels or data.size < height * step:
        raise MessageError(
            f"image of {data.size} bytes does not hold {height}x{width} {encoding} (step {step})"
        )
    # Rows may be padded to `step` bytes; the padding is not pixels.
    rows = data[: height * step].reshape(height, step)[:, : width * channels]
    image = rows.reshape(height, width, channels)
    if conversion is not None:
        image = cv2.cvtColor(image if channels > 1 else image[..., 0], conversion)
    return np.ascontiguousarray(image)


def _compressed_image(message: Any) -> np.ndarray:
    fmt = str(get(message, "format", "")).lower()
    if "compresseddepth" in fmt:
        raise MessageError(f"depth images ({fmt!r}) are not camera frames")
    data = _bytes(get(message, "data"))
    if data.size == 0:
        raise MessageError("compressed image with no data")
    # cv2 raises on some corrupt streams and returns None on others.
    try:
        bgr = cv2.imdecode(data, cv2.IMREAD_COLOR)
    except cv2.error as err:
        raise MessageError(f"cannot decode {fmt or 'compressed'} image ({err})") from err
    if bgr is None:
        raise MessageError(f"cannot decode {fmt or 'compressed'} image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def to_image(message: Any, msgtype: str) -> np.ndarray:
    """uint8 (H, W, 3) RGB, top row first, from any supported image message."""
    if get(message, "encoding", None) is not None and get(message, "height", None) is not None:
        return _raw_image(message)
    if has(message, "format") or canonical_type(msgtype).endswith("CompressedImage"):
        return _compressed_image(message)
    raise MessageError(f"{msgtype} is not an image message")


def _xyz(vector: Any) -> list[float]:
    return [float(get(vector, axis)) for axis in ("x", "y", "z")]


def to_pose(message: Any, dotted: str | None = None) -> np.ndarray:
    """float64 (7,) position xyz + quaternion xyzw of a pose-like message.

    Walks PoseStamped.pose, PoseWithCovariance.pose, TransformStamped.transform, and
    PosesInFrame.poses[0] until it finds position/orientation or translation/rotation.
    """
    node = field_path(message, dotted)
    for _ in range(4):
        # Each field is looked up once (`get(..., None)` is `has`): this runs per message.
        position, orientation = get(node, "position", None), get(node, "orientation", None)
        if position is not None and orientation is not None:
            break
        position, orientation = get(node, "translation", None), get(node, "rotation", None)
        if position is not None and orientation is not None:
            break
        for name in ("pose", "transform"):
            inner = get(node, name, None)
            if inner is not None:
                node = inner
                break
        else:
            poses = get(node, "poses", None)
            if not poses:
                raise MessageError("message holds no position/orientation")
            node = poses[0]
    else:
        raise MessageError("message holds no position/orientation")
    quat = [float(get(orientation, axis)) for axis in ("x", "y", "z", "w")]
    return np.array([*_xyz(position), *quat], dtype=np.float64)


def joint_state(message: Any) -> tuple[tuple[str, ...], np.ndarray]:
    """Joint names and float64 positions of a JointState."""
    names = tuple(str(name) for name in get(message, "name"))
    positions = np.asarray(get(message, "position"), dtype=np.float64).reshape(-1)
    if positions.shape[0] != len(names):
        raise MessageError(f"JointState has {len(names)} names but {positions.shape[0]} positions")
    return names, positions


def to_vector(message: Any, msgtype: str, dotted: str | None = None) -> np.ndarray:
    """float64 (A,) of an action-like message: multi-arrays, scalars, twists, joint states."""
    node = field_path(message, dotted)
    kind = message_kind(msgtype) if dotted is None else None
    if kind is Kind.JOINT_STATE:
        return joint_state(node)[1]
    if has(node, "twist"):
        node = get(node, "twist")
    if has(node, "linear") and has(node, "angular"):
        return np.array([*_xyz(get(node, "linear")), *_xyz(get(node, "angular"))])
    data = get(node, "data")
    if isinstance(data, int | float):
        return np.array([float(data)])
    values = np.asarray(data, dtype=np.float64).reshape(-1)
    layout = get(node, "layout", None)
    offset = int(get(layout, "data_offset", 0) or 0) if layout is not None else 0
    return values[offset:]


def to_text(message: Any) -> str:
    """The text of a std_msgs/String (or any message with a string `data`)."""
    return str(get(message, "data"))
