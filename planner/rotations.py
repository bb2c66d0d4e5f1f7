"""Small numeric helpers for orientations at the input/output boundary (files, CLI).

The physics never uses these: inside the model every orientation is a CasADi expression
(:mod:`planner.kinematics.symbolic`). Quaternions are ``[qx, qy, qz, qw]`` (scalar last).
"""

from __future__ import annotations

import numpy as np

__all__ = ["quat_from_rpy", "quat_from_axis_angle", "quat_multiply", "quat_from_matrix"]


def quat_from_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` [rad] about ``axis`` (normalised), shape (4,)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    return np.concatenate([a * np.sin(angle / 2.0), [np.cos(angle / 2.0)]])


def quat_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product ``q1 * q2`` (rotation q2 first, then q1), shape (4,)."""
    x1, y1, z1, w1 = q1
    x2, y2, z2, w2 = q2
    return np.array([
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    ])


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion of ``Rz(yaw) Ry(pitch) Rx(roll)`` (angles in rad), shape (4,)."""
    qx = quat_from_axis_angle([1.0, 0.0, 0.0], roll)
    qy = quat_from_axis_angle([0.0, 1.0, 0.0], pitch)
    qz = quat_from_axis_angle([0.0, 0.0, 1.0], yaw)
    return quat_multiply(qz, quat_multiply(qy, qx))


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """Quaternion (4,) of a rotation matrix (3, 3), with ``qw >= 0``."""
    r = np.asarray(r, float)
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0, 0.0, 0.0, (r[k, j] - r[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
    q = np.array(q)
    return q if q[3] >= 0 else -q
