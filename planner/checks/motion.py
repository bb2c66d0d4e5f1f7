"""The motion's own limits: actuator rates, accelerations, jerk, and the passenger's comfort.

The actuators' velocity, acceleration and jerk bounds (the model's ``actuator`` table) and the
hip's tilt, yaw rate, acceleration and jerk (its ``limits``, 7.4.5). Jerk is measured from the
delivered motion (:func:`sample_jerk`): the accelerations at consecutive samples differenced
over the interval. On a grid of at least
:data:`planner.trajectory.verification.MIN_CHECK_HZ` this is the jerk of the motion to within
its variation over one interval; on a coarse grid it is an average.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from planner.checks.findings import Report
from planner.kinematics.robot import ACTUATOR_NAMES
from planner.model import RobotModel
from planner.trajectory.dense import DenseTrajectory

__all__ = ["sample_jerk", "MotionMeasures", "motion_violations", "RELATIVE_TOL"]

#: relative slack of a bound [-]: a value within it of the bound is on the bound
RELATIVE_TOL = 1e-6

def sample_jerk(t: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """Jerk on each sample interval from accelerations at the samples.

    Parameters
    ----------
    t
        (M,) sample times [s], increasing.
    accel
        (M, ...) accelerations at the samples [m/s^2].

    Returns
    -------
    np.ndarray
        (M, ...): ``(a[i+1] - a[i]) / (t[i+1] - t[i])`` [m/s^3] at sample ``i`` (the last
        sample takes the last interval's); zero for a single sample.

    >>> sample_jerk(np.array([0.0, 0.5, 1.0]), np.array([0.0, 1.0, 1.0]))
    array([2., 0., 0.])
    """
    t = np.asarray(t, float)
    accel = np.asarray(accel, float)
    if len(t) < 2:
        return np.zeros_like(accel)
    dt = np.diff(t).reshape((-1,) + (1,) * (accel.ndim - 1))
    j = np.diff(accel, axis=0) / np.maximum(dt, 1e-12)
    return np.concatenate([j, j[-1:]], axis=0)


class MotionMeasures(NamedTuple):
    """Per-sample measures of :func:`motion_violations` for the ``checks`` record."""

    #: (M, 12) actuator jerk [m/s^3]
    length_jerk: np.ndarray
    #: (M,) norm of the hip's linear acceleration [m/s^2]
    hip_acceleration: np.ndarray
    #: (M,) norm of the hip's linear jerk [m/s^3]
    hip_jerk: np.ndarray


def motion_violations(model: RobotModel, traj: DenseTrajectory, rate: np.ndarray, accel: np.ndarray,
                      report: Report) -> MotionMeasures:
    """Report every actuator rate, acceleration and jerk beyond the model's bounds, and the
    hip beyond the passenger's (tilt, yaw rate, acceleration, jerk).

    Parameters
    ----------
    model
        Robot description (``actuator`` and ``limits``).
    traj
        The sampled motion.
    rate, accel
        (M, 12) actuator length rates [m/s] and accelerations [m/s^2] (4.84).
    report
        Called once per violation (at most 50 per actuator limit and 20 per hip limit).
    """
    act, lim = model.actuator, model.limits
    tol = 1 + RELATIVE_TOL
    for name, arr, bound in (("velocity", rate, act.velocity_max), ("acceleration", accel, act.acceleration_max)):
        for s_, c_ in np.argwhere(np.abs(arr) > bound * tol)[:50]:
            report(name, ACTUATOR_NAMES[c_], s_, arr[s_, c_], bound)
    hip = traj.coords
    for s_ in np.flatnonzero(np.abs(hip[:, 3:5]).max(axis=1) > lim.hip_tilt_max * tol)[:20]:
        report("hip_tilt", "hip", s_, np.abs(hip[s_, 3:5]).max(), lim.hip_tilt_max)
    for s_ in np.flatnonzero(np.abs(traj.twist[:, 5]) > lim.hip_yaw_rate_max * tol)[:20]:
        report("hip_yaw_rate", "hip", s_, traj.twist[s_, 5], lim.hip_yaw_rate_max)
    a_hip = np.linalg.norm(traj.accel[:, 0:3], axis=1)
    for s_ in np.flatnonzero(a_hip > lim.hip_acceleration_max * tol)[:20]:
        report("hip_acceleration", "hip", s_, a_hip[s_], lim.hip_acceleration_max)
    # jerk from the delivered accelerations (the passenger: no drastic changes, 7.4.5)
    ljerk = sample_jerk(traj.t, accel)
    hip_jerk = np.linalg.norm(sample_jerk(traj.t, traj.accel[:, 0:3]), axis=1)
    jerk_max = getattr(act, "jerk_max", None)
    if jerk_max is not None:
        for s_, c_ in np.argwhere(np.abs(ljerk) > jerk_max * tol)[:50]:
            report("jerk", ACTUATOR_NAMES[c_], s_, ljerk[s_, c_], jerk_max)
    hip_jerk_max = getattr(lim, "hip_jerk_max", None)
    if hip_jerk_max is not None:
        for s_ in np.flatnonzero(hip_jerk > hip_jerk_max * tol)[:20]:
            report("hip_jerk", "hip", s_, hip_jerk[s_], hip_jerk_max)
    return MotionMeasures(ljerk, a_hip, hip_jerk)
