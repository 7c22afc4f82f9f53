"""LeRobot datasets (v2.0, v2.1, v3.0) on local disk: the reader and its helpers.

`meta` reads `meta/` (info, episodes, tasks), `roles` maps features to the demo's roles, and
`reader` yields one canonical demo per episode.
"""

from __future__ import annotations

from annotate.readers.lerobot.reader import LeRobotReader

__all__ = ["LeRobotReader"]
