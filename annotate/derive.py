"""Actions derived from the robot state, for recordings that log no action stream.

Many teleoperation recordings log only poses and joint states. With `--derive-actions` the
action of frame t is what would have taken the end effector from its pose at t to its pose at
t + 1, in the convention of the robots the toolkit trains on (robosuite OSC_POSE, as
`sim.SimEnv` documents): position delta / 0.05 m and axis-angle rotation delta / 0.5 rad, each
clipped to [-1, 1], then the gripper command (-1 open, +1 close) read from the opening. The
last frame repeats the motion before it. No recorded command times the gripper then: Rule 1
reads the opening alone. The manifest marks such episodes (`"action": "derived"`).
"""

from __future__ import annotations

import numpy as np

from annotate.rotation import relative_rotations

__all__ = ["ACTION_DIM", "POSITION_SCALE_M", "ROTATION_SCALE_RAD", "derive_actions"]

POSITION_SCALE_M = 0.05  # OSC_POSE: an action of 1 moves the end effector 5 cm
ROTATION_SCALE_RAD = 0.5  # ... and turns it 0.5 rad
ACTION_DIM = 7  # position delta (3), axis-angle delta (3), gripper command (1)


def derive_actions(eef_pos: np.ndarray, eef_quat: np.ndarray, gripper: np.ndarray) -> np.ndarray:
    """float32 (T, 7) actions from eef_pos (T, 3) m, eef_quat (T, 4) xyzw, gripper (T,) opening.

    The gripper command is +1 (close) where the opening is under the middle of its own range
    (from the onset of the finger motion that took it there), -1 elsewhere; -1 throughout when
    it never moves by 0.2 of its [0, 1] scale.
    """
    frames = eef_pos.shape[0]
    actions = np.zeros((frames, ACTION_DIM))
    if frames > 1:
        actions[:-1, :3] = np.diff(eef_pos.astype(np.float64), axis=0) / POSITION_SCALE_M
        actions[:-1, 3:6] = relative_rotations(eef_quat) / ROTATION_SCALE_RAD
        actions[-1, :6] = actions[-2, :6]
    actions[:, :6] = np.clip(actions[:, :6], -1.0, 1.0)
    actions[:, 6] = np.where(_closed(gripper.astype(np.float64)), 1.0, -1.0)
    return actions.astype(np.float32)


def _closed(opening: np.ndarray) -> np.ndarray:
    """bool (T,): the command that closed the fingers, from the frame their motion began.

    The fingers cross the middle of their range a few frames after the command (they take
    ~4-8 frames to close), so each crossing is moved back to the onset of that motion: the
    frames before it where the opening moved that way by over 5 % of its range per frame.
    """
    frames = opening.shape[0]
    span = float(np.ptp(opening)) if frames else 0.0
    if span < 0.2:
        return np.zeros(frames, dtype=bool)
    closed = opening < float(opening.min()) + 0.5 * span
    out = closed.copy()
    step = np.diff(opening) / span
    for flip in np.flatnonzero(np.diff(closed)) + 1:
        way = -1.0 if closed[flip] else 1.0  # closing: the opening falls
        onset = flip
        while onset > 0 and step[onset - 1] * way > 0.05:
            onset -= 1
        out[onset:flip] = closed[flip]
    return out
