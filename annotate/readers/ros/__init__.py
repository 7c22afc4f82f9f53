"""ROS recordings, MCAP files and ROS 1/ROS 2 bags: the two readers and the helpers they share.

`messages` turns decoded messages into arrays, `roles` assigns topics to roles, and `demo`
synchronises the role streams into the canonical demo; `mcap` and `rosbag` only open the
containers and feed them these helpers.
"""

from __future__ import annotations

from annotate.readers.ros.mcap import McapReader
from annotate.readers.ros.rosbag import RosbagReader

__all__ = ["McapReader", "RosbagReader"]
