"""Phase 1 of CSG: split a demo into contiguous segments by robot state (paper Sec. 3.3).

Rule 1: a boundary where the gripper state (open / closed) changes between adjacent frames.
Rule 2: a boundary where the end-effector motion trend changes abruptly: the arm starts or stops,
turns sharply while moving, or nearly stops and speeds up again.

Frame t pairs the observation before action t with that action, so both rules put a boundary on
the frame whose action starts the change: the last frame at the old gripper opening, the first
frame of a new velocity (forward differences). Segments shorter than `min_segment_seconds` are
merged, a motion boundary giving way to a gripper one. Deterministic: same demo and config, same
segments. Settings and their measured defaults: `SegmentConfig`, docs/SEGMENTATION.md.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np

from annotate.demo import Demo
from annotate.rotation import relative_rotations
from annotate.segment_config import SegmentConfig

__all__ = [
    "Boundary",
    "GripperCommand",
    "GripperSource",
    "Segment",
    "SegmentConfig",
    "SegmentResult",
    "describe_gripper",
    "gripper_command",
    "min_frames",
    "segment",
]

Boundary = Literal["start", "gripper", "motion"]
GripperSource = Literal["opening", "opening+command", "command", "none"]

# Merging removes the lower-priority boundary of a sliver first (Rule 1 over Rule 2).
_PRIORITY = {"motion": 1, "gripper": 2}
# Rule 2 events, in the order they win when several mark one trend change (within
# `turn_frames`): a start or stop is the plainest sign, a turn next, a near-stop last.
_START, _STOP, _TURN, _DIP = 0, 1, 2, 3
Event = tuple[int, float, int]  # (kind, score: lower is stronger, frame)


@dataclass(frozen=True)
class Segment:
    """Frames [start, end) of a demo (end exclusive); `boundary` says why the segment starts."""

    index: int
    start: int
    end: int
    boundary: Boundary

    @property
    def length(self) -> int:
        return self.end - self.start


@dataclass(frozen=True, eq=False)
class SegmentResult:
    """Segments covering [0, T) contiguously, and the signals the rules saw (for previews).

    speed: float64 (T,) smoothed end-effector speed (m/s, rotation included, see
    `rotation_radius`). gripper: float64 (T,) the signal Rule 1 read, as an opening in [0, 1]
    (a command's open / closed level maps to 1 / 0). gripper_source: "opening" (robot
    state), "opening+command" (the opening, boundaries timed by the recorded command),
    "command" (the opening barely moves), "none" (no gripper signal: Rule 1 added nothing).
    min_frames: `config.min_segment_seconds` in this demo's frames.
    """

    segments: tuple[Segment, ...]
    speed: np.ndarray
    gripper: np.ndarray
    gripper_source: GripperSource
    config: SegmentConfig
    min_frames: int

    @property
    def boundaries(self) -> tuple[int, ...]:
        """Start frames of every segment but the first."""
        return tuple(seg.start for seg in self.segments[1:])


def _hysteresis(high: np.ndarray, low: np.ndarray, initial: bool) -> np.ndarray:
    """State (T,) that turns True where `high`, False where `low`, and otherwise holds."""
    state, current = np.empty(high.shape[0], dtype=bool), initial
    for t in range(high.shape[0]):
        current = True if high[t] else False if low[t] else current
        state[t] = current
    return state


def _changes(state: np.ndarray) -> list[int]:
    """Frames t where state[t] != state[t - 1]."""
    return (np.flatnonzero(np.diff(state)) + 1).tolist()


def _debounce(state: np.ndarray, frames: int) -> np.ndarray:
    """`state` whose runs shorter than `frames` keep the state before them.

    A run reaching the end counts whatever its length (the experts stop on success, a few frames
    into their last phase); a short first run takes the first state that holds, so a transient
    at frame 0 (fingers still opening after reset) is no change.
    """
    runs = list(itertools.pairwise([0, *_changes(state), state.shape[0]]))
    held = [s for s, e in runs if e - s >= frames]
    current, out = bool(state[held[0] if held else 0]), state.copy()
    for start, end in runs:
        if bool(state[start]) != current and (end - start >= frames or end == state.shape[0]):
            current = bool(state[start])
        out[start:end] = current
    return out


@dataclass(frozen=True)
class GripperCommand:
    """A recorded two-level gripper command: closed (bool (T,)) and its two levels."""

    closed: np.ndarray
    open_level: float
    closed_level: float


def _command(demo: Demo, config: SegmentConfig) -> np.ndarray | None:
    """The recorded gripper command as "closed" (bool (T,)), or None if there is none."""
    command = gripper_command(demo, config)
    return None if command is None else command.closed


def gripper_command(demo: Demo, config: SegmentConfig | None = None) -> GripperCommand | None:
    """The recorded gripper command (`config.command_index`), or None if there is none.

    Any two-level column counts: +-1 (robosuite), {-1, 0} (older robosuite human demos),
    {0, 1}, or a continuous command whose values sit in two clusters (>= 90 % of frames within
    a quarter of the range from its lowest or highest value, the rarer level on >= 5 % of the
    frames, so that a motion column with a few spikes is none); a constant +-1 is a command
    that never changes, any other constant none. Which level closes: the one under which the
    fingers are less open, where the opening moves; otherwise the higher one (robosuite: +1
    closes).
    """
    config = config or SegmentConfig()
    width, index = demo.actions.shape[-1] if demo.actions.ndim == 2 else 0, config.command_index
    if index is None or not -width <= index < width or demo.length == 0:
        return None
    column = demo.actions[:, index].astype(np.float64)
    lo, hi = float(column.min()), float(column.max())
    if hi - lo < 1e-6:
        # A constant +-1 is a robosuite command never changed (a door is never grasped); any
        # other constant (0: an unused column) cannot be told from a motion column.
        if abs(abs(lo) - 1.0) >= 1e-6:
            return None
        return GripperCommand(np.full(column.shape, lo > 0), -1.0, 1.0)
    high = column > (lo + hi) / 2
    near = np.minimum(column - lo, hi - column) <= 0.25 * (hi - lo)
    if np.mean(near) < 0.9 or min(np.mean(high), np.mean(~high)) < 0.05:
        return None
    opening = demo.gripper.astype(np.float64)
    moves = opening.size > 0 and float(np.ptp(opening)) >= config.min_opening_span
    if moves and opening[high].mean() > opening[~high].mean():
        return GripperCommand(~high, hi, lo)  # this recording's higher level opens
    return GripperCommand(high, lo, hi)


def describe_gripper(demo: Demo, config: SegmentConfig | None = None) -> str:
    """One line: which signal times the gripper boundaries of `demo`, and the command's levels
    (what `sce-annotate inspect` prints)."""
    config = config or SegmentConfig()
    result = segment(demo, config)
    command = gripper_command(demo, config)
    line = f"gripper boundaries timed by {result.gripper_source}"
    if command is None:
        return f"{line} (no two-level gripper command in actions[:, {config.command_index}])"
    return (
        f"{line} (command actions[:, {config.command_index}]: open {command.open_level:g}, "
        f"closed {command.closed_level:g})"
    )


def _opening_events(opening: np.ndarray, config: SegmentConfig) -> list[tuple[int, bool, int]]:
    """Rule 1 on the opening: (onset, closing, settled) for each debounced open/closed flip.

    Thresholds are fractions of the demo's own range; `onset` is the last frame at the old
    opening (at most `snap_frames` before the flip), `settled` the frame the fingers stop.
    """
    lo, span = float(opening.min()), float(np.ptp(opening))
    is_open = _hysteresis(
        opening > lo + config.open_above * span,
        opening < lo + config.closed_below * span,
        bool(opening[0] >= lo + 0.5 * span),
    )
    is_open = _debounce(is_open, config.gripper_debounce)
    events = []
    for flip in _changes(is_open):
        closing = bool(not is_open[flip])
        # Finger motion "that way", as a fraction of the range per frame: 10-25 % while they close
        # or open. The onset needs 5 % (sensor noise stays under it); they have settled once
        # under 1 % (the grip still creeps a few frames, and the arm settles with it).
        step = np.diff(opening) * (-1.0 if closing else 1.0) / span
        onset, settled = flip, flip
        while onset > max(0, flip - config.snap_frames) and step[onset - 1] > 0.05:
            onset -= 1
        while settled < step.shape[0] and step[settled] > 0.01:
            settled += 1
        events.append((onset, closing, settled))
    return events


def _gripper_rule(
    demo: Demo, config: SegmentConfig
) -> tuple[list[tuple[int, int]], np.ndarray, GripperSource]:
    """Rule 1: boundaries (frame, settled), the signal read (as an opening) and its name.

    Frames [frame, settled] are the finger motion: the arm settling meanwhile belongs to the
    same event, so Rule 2's stops and turns are not used there.
    """
    opening = demo.gripper.astype(np.float64)
    command = _command(demo, config) if config.gripper_signal != "opening" else None
    flips = []
    if command is not None:
        closed = _debounce(command, config.gripper_debounce)
        flips = [(f, bool(closed[f])) for f in _changes(closed)]
    moves = opening.size > 0 and float(np.ptp(opening)) >= config.min_opening_span
    if config.gripper_signal == "command" or (config.gripper_signal == "auto" and not moves):
        if command is None:
            return [], opening, "none"
        signal = np.where(command, 0.0, 1.0)
        return [(f, f + config.gripper_debounce) for f, _ in flips], signal, "command"
    if not moves:
        return [], opening, "none"
    frames, used = [], set()
    settle = float(demo.timestamps[0]) + config.settle_seconds
    for onset, closing, settled in _opening_events(opening, config):
        # The fingers lag the command: time the boundary by the nearest same-way flip.
        near = [f for f, c in flips if c == closing and -config.snap_frames <= f - onset <= 2]
        if command is not None and not near:
            continue  # the fingers moved while the command held (a twitch, a bounce): no event
        if command is None and demo.timestamps[onset] < settle:
            continue  # the fingers settle after a reset (a Sawyer twitches its fingers)
        frame = min(near, key=lambda f: (abs(f - onset), f)) if near else onset
        used.add(frame)
        frames.append((frame, settled))
    if command is None:
        return frames, opening, "opening"
    # A flip the fingers have not followed yet: demos stop on success, often a few frames after
    # the release command, so the command is the only record of the new state.
    frames += [(f, f + config.gripper_debounce) for f, _ in flips if f not in used]
    return sorted(frames), opening, "opening+command"


def _twist(demo: Demo, radius: float) -> np.ndarray:
    """Forward-difference twist (T, 6): linear velocity (m/s), `radius` (m) x angular (rad/s).

    Row t is the motion that action t caused; the last row repeats the one before.
    """
    pos = demo.eef_pos.astype(np.float64)
    if pos.shape[0] < 2:
        return np.zeros((pos.shape[0], 6))
    turn = relative_rotations(demo.eef_quat)
    twist = np.hstack([np.diff(pos, axis=0), radius * turn]) / np.diff(demo.timestamps)[:, None]
    return np.vstack([twist, twist[-1:]])


def _smooth(values: np.ndarray, frames: int) -> np.ndarray:
    """Centred moving average (T, D) over `frames` rows (odd), the window shrinking at the ends."""
    kernel = np.ones(frames)
    counts = np.convolve(np.ones(values.shape[0]), kernel, mode="same")
    return np.stack([np.convolve(c, kernel, mode="same") / counts for c in values.T], axis=1)


def _turns(vel: np.ndarray, moving: np.ndarray, config: SegmentConfig) -> list[tuple[float, int]]:
    """Rule 2, direction: (cos, frame) where the mean twist turns by over `turn_degrees`."""
    w, cos_max = config.turn_frames, np.cos(np.radians(config.turn_degrees))
    scores = []
    for t in range(w, vel.shape[0] - w + 1):
        before, after = vel[t - w : t].mean(axis=0), vel[t : t + w].mean(axis=0)
        nb, na = np.linalg.norm(before), np.linalg.norm(after)
        if not moving[t - w : t + w].all() or min(nb, na) <= config.moving_above:
            continue
        if (cos := float(before @ after / (nb * na))) < cos_max:
            scores.append((cos, t))
    return scores


def _dips(speed: np.ndarray, moving: np.ndarray, config: SegmentConfig) -> list[tuple[float, int]]:
    """Rule 2, near-stop: (depth, frame) where the arm slows well under its peaks, speeds up.

    A local speed minimum under `dip_ratio` x the lower peak within `dip_frames` either side;
    the boundary is where the new move begins: the last frame before the speed has recovered a
    quarter of the way from the minimum to the next peak.
    """
    scores = []
    for t in range(1, speed.shape[0] - 1):
        if not moving[t] or not speed[t - 1] >= speed[t] < speed[t + 1]:
            continue
        right = speed[t + 1 : t + 1 + config.dip_frames]
        peak = min(speed[max(0, t - config.dip_frames) : t].max(), right.max())
        if peak > config.moving_above and speed[t] < config.dip_ratio * peak:
            rising = right > speed[t] + 0.25 * (right.max() - speed[t])
            scores.append((float(speed[t] / peak), t + int(np.argmax(rising))))
    return scores


def _brief_pauses(
    vel: np.ndarray, moving: np.ndarray, busy: np.ndarray, times: np.ndarray,
    config: SegmentConfig,
) -> set[int]:
    """Frames of `moving`'s flips (T,) that make no boundary: the ends of brief pauses.

    A brief pause is a stopped run between two moving runs that lasts under `pause_seconds`
    with no gripper event in it (`busy`: the fingers move; a stop to grasp is no pause): a
    teleoperator lets go of the device for a moment. Its stop is no boundary (the pause joins
    the move before it); its start is none either when the mean twist of the `turn_frames`
    frames before and after the pause differ by under `turn_degrees` (the same move goes on).
    """
    drop, w = set(), config.turn_frames
    cos_max = np.cos(np.radians(config.turn_degrees))
    for start, end in itertools.pairwise([0, *_changes(moving), moving.shape[0]]):
        if moving[start] or start == 0 or end == moving.shape[0]:
            continue
        if times[end] - times[start] >= config.pause_seconds or busy[start : end + 1].any():
            continue
        drop.add(start)
        before, after = vel[max(0, start - w) : start].mean(axis=0), vel[end : end + w].mean(axis=0)
        norms = float(np.linalg.norm(before) * np.linalg.norm(after))
        if norms > 0.0 and float(before @ after) / norms >= cos_max:
            drop.add(end)
    return drop


def _motion_rule(
    demo: Demo, busy: np.ndarray, config: SegmentConfig
) -> tuple[list[Event], np.ndarray]:
    """Rule 2: motion events and the smoothed speed (T,) in m/s; busy (T + 1,) the frames
    where the fingers move (Rule 1's events)."""
    vel = _twist(demo, config.rotation_radius)
    speed = np.linalg.norm(_smooth(vel, config.smooth_frames), axis=1)
    slow = speed < config.stopped_below
    moving = _hysteresis(speed > config.moving_above, slow, bool(speed[0] >= config.stopped_below))
    moving = _debounce(moving, config.motion_debounce)
    events = [(_DIP, score, t) for score, t in _dips(speed, moving, config)]
    events += [(_TURN, score, t) for score, t in _turns(vel, moving, config)]
    brief = _brief_pauses(vel, moving, busy, demo.timestamps, config)
    for flip in _changes(moving):
        if flip in brief:
            continue
        start = flip
        # A start goes back to where the arm began to speed up (the acceleration onset).
        while moving[flip] and start > 0 and not slow[start - 1]:
            if speed[start - 1] >= speed[start]:
                break
            start -= 1
        events.append((_START if moving[flip] else _STOP, 0.0, start))
    return events, speed


def _motion_boundaries(events: list[Event], busy: np.ndarray, radius: int) -> list[int]:
    """One boundary per trend change: of events within `radius` frames the best kind wins.

    While the fingers close or open (`busy`) the arm settles: that belongs to the gripper event,
    so stops and turns there are dropped; a start or a speed-up is a new move and stays.
    """
    kept: list[int] = []
    for kind, _, frame in sorted(events):
        settling = kind in (_STOP, _TURN) and busy[frame]
        if not settling and all(abs(frame - k) > radius for k in kept):
            kept.append(frame)
    return kept


def _merge(
    candidates: dict[int, Boundary], length: int, min_segment: int
) -> list[tuple[int, Boundary]]:
    """Sorted (frame, kind) boundaries once no segment is shorter than `min_segment` frames.

    The shortest sliver goes first; of its two boundaries the motion one goes before a gripper
    one, and on a tie its start (it joins the segment before): a brief stop between two moves
    then keeps the boundary where the new move begins.
    """
    bounds = sorted((f, k) for f, k in candidates.items() if 0 < f < length)
    while bounds:
        sizes = np.diff([0, *(f for f, _ in bounds), length])
        i = int(np.argmin(sizes))  # segment i starts at bounds[i - 1] and ends at bounds[i]
        if sizes[i] >= min_segment:
            break
        if i == 0 or i == len(bounds):
            del bounds[0 if i == 0 else i - 1]
        else:
            right_weaker = _PRIORITY[bounds[i][1]] < _PRIORITY[bounds[i - 1][1]]
            del bounds[i if right_weaker else i - 1]
    return bounds


def min_frames(times: np.ndarray, seconds: float) -> int:
    """`seconds` as a number of frames at the demo's median frame period (at least 1)."""
    if times.shape[0] < 2:
        return 1
    return max(1, round(seconds / float(np.median(np.diff(times)))))


def segment(demo: Demo, config: SegmentConfig | None = None) -> SegmentResult:
    """Phase 1 on one demo: contiguous segments covering frames [0, demo.length)."""
    config = config or SegmentConfig()
    length = demo.length
    shortest = min_frames(demo.timestamps, config.min_segment_seconds)
    gripper_events, signal, source = _gripper_rule(demo, config)
    busy = np.zeros(length + 1, dtype=bool)  # frames where the fingers are moving
    for frame, settled in gripper_events:
        busy[frame : settled + 1] = True
    events, speed = _motion_rule(demo, busy, config)
    motion = _motion_boundaries(events, busy, config.turn_frames)
    candidates: dict[int, Boundary] = dict.fromkeys(motion, "motion")
    candidates.update({f: "gripper" for f, _ in gripper_events})  # Rule 1 wins a shared frame
    bounds = _merge(candidates, length, shortest)
    edges = [*(f for f, _ in bounds), length]
    kinds: list[Boundary] = ["start", *(k for _, k in bounds)]
    segments = tuple(
        Segment(i, start, end, kind)
        for i, (start, end, kind) in enumerate(zip([0, *edges[:-1]], edges, kinds, strict=True))
    )
    speed.setflags(write=False)
    signal.setflags(write=False)
    return SegmentResult(segments, speed, signal, source, config, shortest)
