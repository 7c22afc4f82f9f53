"""Rotation conversions between axis-angle and quaternions (xyzw, the canonical demo's order).

Axis-angle vectors are the rotation axis scaled by the angle in radians, as robosuite's
`quat2axisangle` and LIBERO's `ee_ori` store them.
"""

from __future__ import annotations

import numpy as np

# Below this angle (rad) sin(θ/2)/θ is replaced by its limit 1/2; float64 is exact there.
_SMALL_ANGLE = 1e-12


def axis_angle_to_quat(axis_angle: np.ndarray) -> np.ndarray:
    """(N, 3) axis-angle (rad) -> (N, 4) unit quaternions xyzw, float64.

    The inverse of robosuite's `quat2axisangle` for every angle it produces (0..2π), so the
    quaternion's sign is recovered too; the zero vector gives the identity.
    """
    vectors = np.asarray(axis_angle, dtype=np.float64)
    if vectors.ndim != 2 or vectors.shape[1] != 3:
        raise ValueError(f"axis-angle must be (N, 3), got shape {vectors.shape}")
    angle = np.linalg.norm(vectors, axis=1)  # (N,)
    small = angle < _SMALL_ANGLE
    scale = np.where(small, 0.5, np.sin(angle / 2.0) / np.where(small, 1.0, angle))
    return np.concatenate([vectors * scale[:, None], np.cos(angle / 2.0)[:, None]], axis=1)


def quat_to_axis_angle(quat_xyzw: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions xyzw -> (N, 3) axis-angle (rad), float64, angle in [0, 2π].

    Matches robosuite's `quat2axisangle` (no sign canonicalisation; identity -> zeros).
    """
    quat = np.asarray(quat_xyzw, dtype=np.float64)
    if quat.ndim != 2 or quat.shape[1] != 4:
        raise ValueError(f"quaternions must be (N, 4), got shape {quat.shape}")
    w = np.clip(quat[:, 3], -1.0, 1.0)
    sin_half = np.sqrt(1.0 - w * w)
    angle = 2.0 * np.arccos(w)
    scale = np.divide(angle, sin_half, out=np.zeros_like(sin_half), where=sin_half > 0.0)
    return quat[:, :3] * scale[:, None]


def relative_rotations(quat_xyzw: np.ndarray) -> np.ndarray:
    """(T, 4) quaternions xyzw -> (T - 1, 3) axis-angle (rad) of q[t + 1] * conj(q[t]).

    Each step is taken the short way round (w >= 0), so its angle is in [0, π]; the input need
    not be normalised.
    """
    q = np.asarray(quat_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    a, b = q[1:], q[:-1] * [-1.0, -1.0, -1.0, 1.0]
    w = a[:, 3:] * b[:, 3:] - np.sum(a[:, :3] * b[:, :3], axis=1, keepdims=True)
    xyz = a[:, 3:] * b[:, :3] + b[:, 3:] * a[:, :3] + np.cross(a[:, :3], b[:, :3])
    return quat_to_axis_angle(np.hstack([xyz, w]) * np.where(w < 0.0, -1.0, 1.0))
