"""Topic names, message types, frames and the time base shared by the MCAP and rosbag writers.

Readers of any of the ROS formats rely on these names, so they are defined once, here.
"""

from __future__ import annotations

from sim.observation import ARM_JOINTS, FINGER_JOINTS
from sim.writers.options import ImageEncoding

# A fixed epoch (2023-11-14T22:13:20Z) instead of the wall clock keeps every file
# byte-reproducible for a seed while still looking like a plausible UNIX time to ROS tools.
BASE_TIME_NS = 1_700_000_000 * 1_000_000_000

EEF_POSE_TOPIC = "/robot/eef_pose"
JOINT_STATES_TOPIC = "/robot/joint_states"
ACTION_TOPIC = "/robot/action"
INSTRUCTION_TOPIC = "/task/instruction"
# The stable task id, so that readers name the task as the HDF5 files do.
TASK_TOPIC = "/task/name"

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_TYPE = "sensor_msgs/msg/CompressedImage"
POSE_TYPE = "geometry_msgs/msg/PoseStamped"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
ACTION_TYPE = "std_msgs/msg/Float64MultiArray"
STRING_TYPE = "std_msgs/msg/String"

WORLD_FRAME = "world"
ACTION_LABEL = "action"
JOINT_NAMES: tuple[str, ...] = (*ARM_JOINTS, *FINGER_JOINTS)


def camera_topic(camera: str, image_encoding: ImageEncoding) -> str:
    """`/camera/<cam>/image_raw`, or its `/compressed` sub-topic as image_transport names it."""
    base = f"/camera/{camera}/image_raw"
    return base if image_encoding == "raw" else f"{base}/compressed"


def camera_frame(camera: str) -> str:
    return f"{camera}_optical_frame"


def image_type(image_encoding: ImageEncoding) -> str:
    return IMAGE_TYPE if image_encoding == "raw" else COMPRESSED_IMAGE_TYPE


def topic_types(cameras: tuple[str, ...], image_encoding: ImageEncoding) -> dict[str, str]:
    """Topic -> ROS 2 message type, in the order the writers register them."""
    return {
        INSTRUCTION_TOPIC: STRING_TYPE,
        TASK_TOPIC: STRING_TYPE,
        EEF_POSE_TOPIC: POSE_TYPE,
        JOINT_STATES_TOPIC: JOINT_STATE_TYPE,
        ACTION_TOPIC: ACTION_TYPE,
        **{camera_topic(cam, image_encoding): image_type(image_encoding) for cam in cameras},
    }


def stamp_ns(timestamp: float) -> int:
    """Header stamp and log time (ns) of a step `timestamp` seconds into the episode."""
    return BASE_TIME_NS + round(timestamp * 1e9)


def episode_time(stamp: int) -> float:
    """Inverse of `stamp_ns`: seconds from the episode's first step."""
    return (stamp - BASE_TIME_NS) / 1e9
