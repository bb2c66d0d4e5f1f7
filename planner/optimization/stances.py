"""Stance poses as optimizer coordinates, the sole of a standing foot, the keyframe ramp.

The step OCP's bounds and initial guess (:mod:`planner.optimization.transcription`) and the
Ruckig initial guess (:mod:`planner.optimization.ruckig_guess`) read footholds and hip
keyframes the same way; these are the shared pieces.
"""

from __future__ import annotations

import numpy as np

from planner.kinematics.robot import RobotKinematics
from planner.model import RobotModel
from planner.optimization.phases import Stance

__all__ = ["pose_coords", "stance_of", "nominal_stance", "smoothstep", "sole_geometry"]


def pose_coords(pose: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """``[p, rpy]`` (6,) of a pose ``(p (3,), rpy (3,))`` of a :class:`Stance`."""
    return np.concatenate([np.asarray(pose[0], float), np.asarray(pose[1], float)])


def stance_of(c: np.ndarray) -> Stance:
    """The :class:`Stance` of platform coordinates ``c`` (at least 18: hip, foot 1, foot 2
    ``[p, rpy]``; e.g. :attr:`planner.trajectory.poses.State.c` or a 54-row; rates ignored)."""
    c = np.asarray(c[:18], float)
    return Stance((c[0:3].copy(), c[3:6].copy()), (c[6:9].copy(), c[9:12].copy()),
                  (c[12:15].copy(), c[15:18].copy()))


def smoothstep(s: np.ndarray | float) -> np.ndarray | float:
    """The quintic ramp ``s^3 (10 - 15 s + 6 s^2)`` on ``[0, 1]``: zero first and second
    derivatives at both ends, so a keyframe interpolation starts and ends at rest."""
    return s * s * s * (10 - 15 * s + 6 * s * s)


def sole_geometry(model: RobotModel, foot: int, coords: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """World polygon (k, 2), inward normals (k, 2), target (2,) and sole height of a flat,
    standing foot at ``coords`` ([p, rpy])."""
    leg = model.legs[foot - 1]
    yaw = coords[5]
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    poly = leg.sole @ rot.T + coords[:2]
    edges = np.roll(poly, -1, axis=0) - poly
    inward = np.stack([-edges[:, 1], edges[:, 0]], 1) / np.linalg.norm(edges, axis=1)[:, None]
    target = rot @ leg.sole_centroid + coords[:2]
    return poly, inward, target, coords[2] - leg.sole_offset


def nominal_stance(kin: RobotKinematics, hip_height: float | None = None) -> Stance:
    """The nominal stance of ``kin`` as optimizer poses ``(p, rpy)`` [m, rad], the hip at ``hip_height`` [m] when given."""
    x = kin.nominal
    z = np.zeros(3)
    hip = x[0:3].copy()
    if hip_height is not None:
        hip[2] = hip_height
    return Stance((hip, z.copy()), (x[7:10].copy(), z.copy()), (x[14:17].copy(), z.copy()))
