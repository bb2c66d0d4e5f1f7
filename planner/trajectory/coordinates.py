"""The optimizer's platform coordinates and their one map onto poses, twists and accelerations.

Per platform (hip, foot 1, foot 2, the order of :data:`planner.trajectory.platforms.PLATFORMS`)
the coordinates are the position of the frame origin and roll-pitch-yaw angles
``c = [p, rpy]`` (6) with ``R = Rz(yaw) Ry(pitch) Rx(roll)``, and their first and second time
derivatives. :func:`platform_map` turns ``(c, cd, cdd)`` into the state layout of
:mod:`planner.kinematics.robot` (pose with quaternions, world twists, accelerations). These
are CasADi expressions: the optimizer differentiates them, the numeric code evaluates them
(one definition of each).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from planner.casadi_tools import BatchFunction

__all__ = ["platform_map", "batch_platform_map", "rpy_rotation", "rpy_rate_matrix", "matrix_from_rpy"]


def rpy_rotation(rpy: ca.SX) -> ca.SX:
    """``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy[0], rpy[1], rpy[2]
    cr, sr, cp, sp, cy, sy = ca.cos(r), ca.sin(r), ca.cos(p), ca.sin(p), ca.cos(y), ca.sin(y)
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr),
    )


@functools.cache
def _rpy_matrix_function() -> ca.Function:
    x = ca.SX.sym("rpy", 3)
    return ca.Function("rpy_matrix", [x], [rpy_rotation(x)])


def matrix_from_rpy(rpy) -> np.ndarray:
    """:func:`rpy_rotation` evaluated: the (3, 3) rotation of ``rpy`` = roll, pitch, yaw [rad]."""
    return np.asarray(_rpy_matrix_function()(np.asarray(rpy, float)))


def _rpy_quaternion(rpy: ca.SX) -> ca.SX:
    hr, hp, hy = rpy[0] / 2, rpy[1] / 2, rpy[2] / 2
    cr, sr, cp, sp, cy, sy = ca.cos(hr), ca.sin(hr), ca.cos(hp), ca.sin(hp), ca.cos(hy), ca.sin(hy)
    return ca.vertcat(
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def rpy_rate_matrix(rpy: ca.SX) -> ca.SX:
    """E with omega_world = E(rpy) d(rpy)/dt for Rz Ry Rx."""
    p, y = rpy[1], rpy[2]
    return ca.horzcat(
        ca.vertcat(ca.cos(y) * ca.cos(p), ca.sin(y) * ca.cos(p), -ca.sin(p)),
        ca.vertcat(-ca.sin(y), ca.cos(y), 0),
        ca.vertcat(0, 0, 1),
    )


def platform_map() -> ca.Function:
    """``(c, cd, cdd)`` (18 each: hip, foot1, foot2 ``[p, rpy]``) -> ``(pose 21, twist 18,
    accel 18)`` of :mod:`planner.kinematics.robot`."""
    c, cd, cdd = ca.SX.sym("c", 18), ca.SX.sym("cd", 18), ca.SX.sym("cdd", 18)
    pose, twist, accel = [], [], []
    for b in range(3):
        p, r = c[6 * b : 6 * b + 3], c[6 * b + 3 : 6 * b + 6]
        pd, rd = cd[6 * b : 6 * b + 3], cd[6 * b + 3 : 6 * b + 6]
        pdd, rdd = cdd[6 * b : 6 * b + 3], cdd[6 * b + 3 : 6 * b + 6]
        e = rpy_rate_matrix(r)
        e_dot = ca.jtimes(e, r, rd)
        pose += [p, _rpy_quaternion(r)]
        twist += [pd, e @ rd]
        accel += [pdd, e @ rdd + e_dot @ rd]
    return ca.Function("platform_map", [c, cd, cdd],
                       [ca.vertcat(*pose), ca.vertcat(*twist), ca.vertcat(*accel)],
                       ["c", "cd", "cdd"], ["pose", "twist", "accel"])


@functools.cache
def batch_platform_map() -> BatchFunction:
    """:func:`platform_map` on batches of rows ``(M, 18)`` each, built on first use (importing a
    module that samples trajectories builds no CasADi function)."""
    return BatchFunction(platform_map())
