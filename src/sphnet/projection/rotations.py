"""Rotations of point clouds.

Convention: right-handed frames, z up; ``rotation_matrix_rpy(roll, pitch, yaw)`` = Rz(yaw) Ry(pitch) Rx(roll)
(roll about x first, then pitch about y, then yaw about z, all about the fixed axes; the ROS convention).
"""

from __future__ import annotations

import numpy as np


def _axis_rotation(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def rotation_matrix_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix Rz(yaw) @ Ry(pitch) @ Rx(roll), angles in radians. Returns `[3, 3]` float64."""
    return _axis_rotation(2, yaw) @ _axis_rotation(1, pitch) @ _axis_rotation(0, roll)


def rotate_points(points: np.ndarray, rotation: np.ndarray, translation: np.ndarray | None = None) -> np.ndarray:
    """Apply p' = R p + t to every row of ``points`` `[N, 3]`; the dtype of ``points`` is kept."""
    out = points @ np.asarray(rotation, dtype=np.float64).T
    if translation is not None:
        out = out + np.asarray(translation, dtype=np.float64)
    return out.astype(points.dtype, copy=False)
