"""Rotations and the nominal pose of the independent Pinocchio model, written again here on
purpose: the check shares no code with the planner's kinematics."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from planner.errors import SingularConfigurationError
from planner.model import RobotModel

__all__ = ["EZ", "quat_to_matrix", "matrix_to_quat", "rot_x", "rot_y", "rot_z", "unit", "nominal_pose"]

EZ = np.array([0.0, 0.0, 1.0])


# --------------------------------------------------------------------------------------
# small rotation helpers (own implementation, no shared code)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion ``[qx, qy, qz, qw]`` (scalar last)."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[qx, qy, qz, qw]`` (qw >= 0) of a rotation matrix (3, 3)."""
    quat = pin.Quaternion(np.asarray(r, dtype=float))
    out = np.array([quat.x, quat.y, quat.z, quat.w])
    return out if out[3] >= 0 else -out


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise SingularConfigurationError("zero-length vector in the tree inverse kinematics")
    return v / n


def nominal_pose(model: RobotModel, hip_height: float | None = None) -> np.ndarray:
    """The nominal stance (21,) computed from the model data alone.

    Hip level with its origin at (0, 0, ``hip_height``); each foot flat with its origin at
    height ``leg.sole_offset`` (sole on the ground) straight below the centroid of its six hip
    joints.

    Parameters
    ----------
    model
        Robot description.
    hip_height
        Height of the {H} origin [m]; ``model.nominal_hip_height`` when None.

    Returns
    -------
    np.ndarray
        Pose vector (21,) [m, unit quaternions].
    """
    h = model.nominal_hip_height if hip_height is None else float(hip_height)
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    parts = [np.array([0.0, 0.0, h]), ident]
    for leg in model.legs:
        c = leg.origin_in_hip
        parts += [np.array([c[0], c[1], leg.sole_offset]), ident]
    return np.concatenate(parts)


# --------------------------------------------------------------------------------------
# data classes
