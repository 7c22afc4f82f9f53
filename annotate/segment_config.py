"""Settings of Phase 1 (state-aware task decomposition, paper Sec. 3.3), validated on creation.

Defaults were chosen by measurement on the simulated suite (boundaries against the experts' phase
labels) and on the six real robosuite teleoperation files in tests/data; docs/SEGMENTATION.md has
the table. Frames are rows of the canonical demo; speeds and the `*_seconds` settings use its
timestamps, so they do not depend on the recording rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from annotate.errors import AnnotateError

GripperSignal = Literal["auto", "opening", "command"]


@dataclass(frozen=True)
class SegmentConfig:
    """How Rule 1 (gripper) and Rule 2 (end-effector motion) place boundaries, and merging."""

    # --- Rule 1: gripper state -------------------------------------------------------------
    # Which signal decides open/closed. "auto": the opening (robot state), its boundaries timed
    # by the recorded command where there is one; the command alone when the opening barely moves.
    gripper_signal: GripperSignal = "auto"
    # Fraction of the demo's own opening range (lo + f * (hi - lo)) under which the gripper is
    # closed. Relative, because a Panda closed on an object reads 0.4-0.7, not 0: a held object
    # sits at <= 0.49 of the range in every real and simulated demo measured, so 0.55.
    closed_below: float = 0.55
    # ... and over which it is open again (hysteresis: the state in between is kept). 0.8 sits
    # above every held opening and below every settled open one (>= 0.95 of the range).
    open_above: float = 0.8
    # Opening range (hi - lo, units of the [0, 1] opening) under which the opening "barely
    # moves" (a gripper that never closes, or a source without one): the command is used
    # instead. Real and simulated demos that grasp span >= 0.37.
    min_opening_span: float = 0.2
    # Column of `actions` holding the gripper command; None: no command. Any two-level column
    # counts (+-1, {-1, 0}, {0, 1}, or continuous values in two clusters); which level closes
    # is read from the opening (segment._command). Where there is a command, finger motion
    # while it holds makes no boundary (a start-up twitch, a bounce on contact).
    command_index: int | None = -1
    # Frames (at most) that a command flip may precede the opening's visible onset and still
    # give the boundary its time: the fingers of a Panda holding an object take up to 6 frames
    # (20 Hz) to move after an open command in the real demos.
    snap_frames: int = 8
    # A gripper state (from the opening or the command) must hold this many frames to count:
    # the real nut-assembly demo flips its command for 3 frames and back.
    gripper_debounce: int = 4
    # Seconds after the first frame in which finger motion makes no boundary when there is no
    # command to tell a grasp from a twitch: fingers settle after a reset (Sawyer demos twitch
    # in their first 10 frames, 0.5 s at 20 Hz); no demo measured grasps that early.
    settle_seconds: float = 0.5

    # --- Rule 2: end-effector motion trend ---------------------------------------------------
    # Centred moving average (frames, odd) over the forward-difference velocity: removes
    # per-step noise (the experts add ~5 mm per step, teleoperation jitters); 5 frames already
    # blur the experts' 3-frame last phases (lift recall 0.87 -> 0.73, seed 0).
    smooth_frames: int = 3
    # Rule 2 reads the end effector's twist: its linear velocity and this length (m) times its
    # angular velocity, i.e. the motion of a point this far from the wrist (~ the fingertips).
    # A hand that stops translating to finish a turn has not stopped (door precision, seeds 0 /
    # 1: 0.60 / 0.68 with 0, translation only; 0.94 / 0.94 with 0.1).
    rotation_radius: float = 0.1
    # Smoothed speed (m/s) above which the arm moves and under which it has stopped; in between
    # the previous state is kept. The experts move at 0.1-0.5 m/s and drift at 0.01-0.04 m/s
    # while they hold still (their action noise); teleoperation moves at 0.04-0.15 m/s.
    moving_above: float = 0.06
    stopped_below: float = 0.03
    # A motion state (moving / stopped) must hold this many frames (or last to the end of the
    # demo, which the experts end on success, often 3 frames into the last phase).
    motion_debounce: int = 3
    # Direction change: the angle (degrees) between the mean twist of the `turn_frames` frames
    # before and after a frame, both moving, over which the trend changes (45: door precision
    # 0.94 -> 0.68; 75: pick-place recall 0.86 -> 0.70). Rule 2 events closer than
    # `turn_frames` mark one change and give one boundary (3 or 5: door precision 0.83, 0.75).
    turn_degrees: float = 60.0
    turn_frames: int = 4
    # Near-stop: a local minimum of the smoothed speed under `dip_ratio` times the lower of the
    # peaks within `dip_frames` frames on either side (slow down, then speed up again) is a
    # boundary even when the arm never stops fully. The door expert's unlabelled slow-down
    # while it turns dips to 0.56-0.79; lift's labelled hover via-point to 0.37-0.92 (10
    # demos): 0.5 takes none of the first and the clearest of the second (docs/SEGMENTATION.md).
    dip_ratio: float = 0.5
    dip_frames: int = 10
    # A pause (stopped between two moves) shorter than this (s) makes no segment of its own:
    # it joins the move before it, and the move after it starts a segment only when it goes
    # another way (over `turn_degrees`). Teleoperators pause for 0.3-0.9 s inside one reach
    # (the real demos, docs/SEGMENTATION.md); 0 keeps every stop.
    pause_seconds: float = 1.0

    # --- merging ---------------------------------------------------------------------------
    # Segments shorter than this (seconds, so that 10-100 Hz recordings behave alike; in
    # frames at the demo's median frame period, at least 1) are merged into a neighbour,
    # removing their motion boundary before a gripper boundary. The experts' last phase often
    # lasts 3 frames at 20 Hz (they stop on success): 0.2 s drops lift recall to 0.53 (seed 1).
    min_segment_seconds: float = 0.15

    def __post_init__(self) -> None:
        def bad(message: str) -> AnnotateError:
            return AnnotateError(f"SegmentConfig: {message}")

        if self.gripper_signal not in ("auto", "opening", "command"):
            raise bad(f"gripper_signal must be auto, opening or command: {self.gripper_signal!r}")
        if not 0.0 < self.closed_below < self.open_above < 1.0:
            raise bad("need 0 < closed_below < open_above < 1 (fractions of the opening range)")
        floats = {
            "min_opening_span": self.min_opening_span,
            "moving_above": self.moving_above,
            "stopped_below": self.stopped_below,
            "turn_degrees": self.turn_degrees,
            "dip_ratio": self.dip_ratio,
        }
        for name, value in floats.items():
            if not math.isfinite(value) or value <= 0.0:
                raise bad(f"{name} must be a positive number, got {value}")
        non_negative = {
            "rotation_radius": self.rotation_radius,
            "settle_seconds": self.settle_seconds,
            "pause_seconds": self.pause_seconds,
            "min_segment_seconds": self.min_segment_seconds,
        }
        for name, value in non_negative.items():
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise bad(f"{name} must be a number, got {value!r}")
            if not math.isfinite(value) or value < 0.0:
                raise bad(f"{name} must be a finite number >= 0, got {value}")
        if self.stopped_below >= self.moving_above:
            raise bad("stopped_below must be smaller than moving_above (hysteresis)")
        if not self.turn_degrees < 180.0 or not self.dip_ratio < 1.0:
            raise bad("turn_degrees must be < 180 and dip_ratio < 1")
        frames = {
            "snap_frames": (self.snap_frames, 0),
            "gripper_debounce": (self.gripper_debounce, 1),
            "smooth_frames": (self.smooth_frames, 1),
            "motion_debounce": (self.motion_debounce, 1),
            "turn_frames": (self.turn_frames, 1),
            "dip_frames": (self.dip_frames, 1),
        }
        for name, (value, least) in frames.items():
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise bad(f"{name} must be an integer >= {least} (frames), got {value!r}")
        if self.smooth_frames % 2 == 0:
            raise bad(f"smooth_frames must be odd (a centred window), got {self.smooth_frames}")
