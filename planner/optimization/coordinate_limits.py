"""Per-coordinate velocity, acceleration and jerk bounds of the platforms at a stance.

The robot's limits are on its actuators (rates, accelerations) and its hip (acceleration,
yaw rate), not on the platforms' coordinates ``[x, y, z, roll, pitch, yaw]``. A coordinate's
bound is the actuator bound over the largest length rate a unit rate of that coordinate
causes at the stance (the length Jacobian, 4.84), capped by the hip's own bounds; the jerk
bound is the acceleration bound reached in :data:`JERK_RAMP_TIME_S`. The Ruckig initial guess
(:mod:`planner.optimization.ruckig_guess`) plans the platforms' motions under them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.casadi_tools import BatchFunction
from planner.kinematics.robot import RobotKinematics
from planner.model import RobotModel
from planner.optimization.stage import KnotFunctions

__all__ = ["CoordinateLimits", "coordinate_limits", "platform_poses", "JERK_RAMP_TIME_S"]

#: time for the acceleration to reach its bound at the jerk bound [s] (jerk = acceleration / this)
JERK_RAMP_TIME_S = 0.1


@dataclass(frozen=True)
class CoordinateLimits:
    """Per platform coordinate bounds (18,) each: hip, foot 1, foot 2 ``[x, y, z, roll, pitch,
    yaw]``: velocity [m/s, rad/s], acceleration [m/s^2, rad/s^2], jerk [m/s^3, rad/s^3]."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    def scaled(self, s: float) -> CoordinateLimits:
        """The limits under which a motion time-scaled by ``1/s`` is feasible: ``(s v, s^2 a, s^3 j)``."""
        return CoordinateLimits(self.velocity * s, self.acceleration * s**2, self.jerk * s**3)

    def select(self, dofs: np.ndarray) -> CoordinateLimits:
        """The limits of some coordinates (indices into the 18)."""
        return CoordinateLimits(self.velocity[dofs], self.acceleration[dofs], self.jerk[dofs])


def platform_poses(knots: KnotFunctions, coords: np.ndarray) -> np.ndarray:
    """Poses (N, 21) of the kinematics of platform coordinates (N, 18)."""
    zero = np.zeros_like(coords)
    return np.asarray(BatchFunction(knots.platform_map)(coords, zero, zero)["pose"])


def _rate_map(knots: KnotFunctions, coords: np.ndarray) -> np.ndarray:
    """(18, 18): platform twists (the kinematics' layout) per unit coordinate rate at ``coords``."""
    eye = np.eye(18)
    out = BatchFunction(knots.platform_map)(np.repeat(coords[None], 18, 0), eye, np.zeros((18, 18)))
    return np.asarray(out["twist"]).reshape(18, 18).T


def coordinate_limits(model: RobotModel, kin: RobotKinematics, knots: KnotFunctions, coords: np.ndarray,
                      rate_safety: float = 0.95, jerk_ramp_time_s: float = JERK_RAMP_TIME_S) -> CoordinateLimits:
    """Per coordinate limits derived from the model at a stance (see the module docstring).

    Parameters
    ----------
    model, kin, knots
        Robot description, numeric kinematics, the optimizer's knot functions (platform map).
    coords
        Stance (18,) ``[p, rpy]`` of hip, foot 1, foot 2 [m, rad] where the length Jacobian is
        taken.
    rate_safety
        Fraction of the actuator and hip bounds used (the OCP's ``rate_safety``).
    jerk_ramp_time_s
        Jerk bound = acceleration bound / this [s].

    Returns
    -------
    CoordinateLimits
    """
    act, lim = model.actuator, model.limits
    jac = kin.jacobian(platform_poses(knots, np.asarray(coords, float)[None]))[0] @ _rate_map(knots, coords)
    gain = np.maximum(np.abs(jac).max(axis=0), 1e-6)  # |length rate| per unit coordinate rate
    v = rate_safety * act.velocity_max / gain
    a = rate_safety * act.acceleration_max / gain
    a[0:3] = np.minimum(a[0:3], rate_safety * lim.hip_acceleration_max / np.sqrt(3.0))
    v[5] = min(v[5], rate_safety * lim.hip_yaw_rate_max)
    return CoordinateLimits(v, a, a / jerk_ramp_time_s)
