"""Poses and states at the boundary between requests and the optimizer.

Requests and plans carry a pose as ``{"p": [x, y, z], "q": [qx, qy, qz, qw]}`` (world frame,
scalar-last quaternion) and a twist as ``[v, omega]`` (6, world frame, velocity of the frame
origin then angular velocity). The optimizer's platform coordinates are ``c = [p, rpy]`` with
``R = Rz(yaw) Ry(pitch) Rx(roll)`` (:mod:`planner.trajectory.coordinates`). This module converts
between them; the physics never goes through here.

A :class:`State` is the full robot state in optimizer coordinates: ``c``, ``cd``, ``cdd``
(18 each: hip, foot 1, foot 2), i.e. one 54-row of :class:`DenseTrajectory.coords`.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.kinematics.symbolic import quat_to_rotation
from planner.rotations import quat_from_rpy
from planner.trajectory import coordinates
from planner.trajectory.platforms import PLATFORMS

__all__ = [
    "State", "rpy_from_quat", "rpy_from_quats", "rotations_from_quats", "pose_to_coords", "coords_to_pose",
    "rpy_rate_matrix", "rpy_rate_matrices",
    "state_from_request", "state_to_request",
]


_QUAT = ca.SX.sym("q", 4)
_RPY = ca.SX.sym("rpy", 3)
#: the kinematics' quaternion-to-rotation map and the optimizer's rpy-rate matrix, evaluated
#: numerically (one definition of each, in the CasADi model)
_ROTATION = ca.Function("rotation_from_quat", [_QUAT], [quat_to_rotation(_QUAT)])
_RATE_MATRIX = ca.Function("rpy_rate_matrix", [_RPY], [coordinates.rpy_rate_matrix(_RPY)])


def rotations_from_quats(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of quaternions (N, 4) ``[qx, qy, qz, qw]``."""
    q = np.atleast_2d(np.asarray(q, float))
    flat = np.asarray(_ROTATION.map(len(q))(q.T))  # (3, 3 N), column-major blocks
    return flat.reshape(3, len(q), 3).transpose(1, 0, 2)


def rpy_from_quat(q: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw [rad] with ``R = Rz(yaw) Ry(pitch) Rx(roll)`` of a quaternion (4,).

    Pitch is in [-pi/2, pi/2]; the inverse of :func:`planner.rotations.quat_from_rpy` away
    from pitch = +-pi/2 (never reached by this robot's platforms).
    """
    return rpy_from_quats(np.asarray(q, float)[None, :])[0]


def rpy_from_quats(q: np.ndarray) -> np.ndarray:
    """:func:`rpy_from_quat` of many quaternions (N, 4): (N, 3) [rad]."""
    r = rotations_from_quats(q)
    return np.column_stack([np.arctan2(r[:, 2, 1], r[:, 2, 2]), -np.arcsin(np.clip(r[:, 2, 0], -1.0, 1.0)),
                            np.arctan2(r[:, 1, 0], r[:, 0, 0])])


def rpy_rate_matrix(rpy: np.ndarray) -> np.ndarray:
    """``E`` (3, 3) with ``omega_world = E(rpy) d(rpy)/dt`` for ``Rz Ry Rx``."""
    return np.asarray(_RATE_MATRIX(np.asarray(rpy, float)))


def rpy_rate_matrices(rpy: np.ndarray) -> np.ndarray:
    """:func:`rpy_rate_matrix` of many angle triples (N, 3): (N, 3, 3)."""
    rpy = np.atleast_2d(np.asarray(rpy, float))
    flat = np.asarray(_RATE_MATRIX.map(len(rpy))(rpy.T))  # (3, 3 N), column-major blocks
    return flat.reshape(3, len(rpy), 3).transpose(1, 0, 2)


def pose_to_coords(pose: dict) -> np.ndarray:
    """``[p, rpy]`` (6,) of a ``{"p", "q"}`` pose."""
    return np.concatenate([np.asarray(pose["p"], float), rpy_from_quat(np.asarray(pose["q"], float))])


def coords_to_pose(c: np.ndarray) -> dict:
    """``{"p", "q"}`` of ``[p, rpy]`` (6,)."""
    return {"p": [float(v) for v in c[:3]], "q": [float(v) for v in quat_from_rpy(*c[3:6])]}


@dataclass
class State:
    """Robot state in optimizer coordinates.

    Attributes
    ----------
    c, cd, cdd
        (18,) each: ``[p, rpy]`` of hip, foot 1, foot 2 [m, rad] and their first and second
        time derivatives [m/s, rad/s, m/s^2, rad/s^2].
    """

    c: np.ndarray
    cd: np.ndarray
    cdd: np.ndarray

    @classmethod
    def from_row(cls, row: np.ndarray) -> State:
        """From one 54-row ``[c, cd, cdd]``."""
        row = np.asarray(row, float)
        return cls(row[:18].copy(), row[18:36].copy(), row[36:54].copy())

    @property
    def row(self) -> np.ndarray:
        return np.concatenate([self.c, self.cd, self.cdd])

    def at_rest(self, tol: float = 1e-9) -> bool:
        """All platform rates and accelerations below ``tol``."""
        return bool(np.abs(self.cd).max() <= tol and np.abs(self.cdd).max() <= tol)


def state_from_request(start: dict) -> State:
    """State of a request's ``start`` ``{"hip", "foot1", "foot2"}`` poses with optional
    twists ``"hip_v"``, ``"foot1_v"``, ``"foot2_v"`` ([v, omega], world). Accelerations are
    taken as zero (the contract carries none)."""
    c = np.concatenate([pose_to_coords(start[name]) for name in PLATFORMS])
    cd = np.zeros(18)
    for b, name in enumerate(PLATFORMS):
        tw = start.get(f"{name}_v")
        if tw is None:
            continue
        tw = np.asarray(tw, float)
        rpy = c[6 * b + 3 : 6 * b + 6]
        cd[6 * b : 6 * b + 3] = tw[:3]
        cd[6 * b + 3 : 6 * b + 6] = np.linalg.solve(rpy_rate_matrix(rpy), tw[3:6])
    return State(c, cd, np.zeros(18))


def state_to_request(state: State) -> dict:
    """The ``start`` record of a state (poses, and twists when moving)."""
    out: dict = {}
    for b, name in enumerate(PLATFORMS):
        c = state.c[6 * b : 6 * b + 6]
        out[name] = coords_to_pose(c)
        if not state.at_rest():
            w = rpy_rate_matrix(c[3:6]) @ state.cd[6 * b + 3 : 6 * b + 6]
            out[f"{name}_v"] = [float(v) for v in np.concatenate([state.cd[6 * b : 6 * b + 3], w])]
    return out
