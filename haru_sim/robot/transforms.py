"""Small rotation helpers (quaternions are MuJoCo's w, x, y, z order)."""

from __future__ import annotations

import math

import numpy as np


def quat_mul(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = q1
    w2, x2, y2, z2 = q2
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def axis_angle_quat(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    s = math.sin(angle / 2.0)
    return np.array([math.cos(angle / 2.0), axis[0] * s, axis[1] * s, axis[2] * s])


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def yaw_pitch_roll_quat(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Local rotation: yaw about z (positive turns left), then pitch about y (positive looks up),
    then roll about x (positive tilts the top to the right)."""
    q = axis_angle_quat((0.0, 0.0, 1.0), yaw)
    q = quat_mul(q, axis_angle_quat((0.0, -1.0, 0.0), pitch))
    return quat_mul(q, axis_angle_quat((1.0, 0.0, 0.0), roll))
