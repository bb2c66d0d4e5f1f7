"""The jerk controls' bounds: a family without rows.

Constant jerk per interval makes box bounds on the 18 jerk controls exact for the whole
motion, not only at the knots; they are variable bounds (:func:`jerk_bounds`), tightened by
``jerk_safety`` when the dense check finds an actuator's or the hip's jerk too large (the
actuators' jerk is a nonlinear function of the platforms').
"""

from __future__ import annotations

import numpy as np

from planner.model import RobotModel
from planner.optimization.families import Family
from planner.optimization.layout import NJ

__all__ = ["JerkBounds", "jerk_bounds", "JERK_LIMITS"]

#: limits of the dense check that ``jerk_safety`` answers for
JERK_LIMITS = frozenset({"jerk", "hip_jerk"})


def jerk_bounds(model: RobotModel, opt) -> np.ndarray:
    """Bounds on the 18 jerk controls ``[hip, foot 1, foot 2] x [p, rpy]`` [m/s^3, rad/s^3]
    from the model's jerk bounds (infinite where the model gives none), times
    ``jerk_safety``.

    Every platform coordinate gets ``jerk_share`` of the actuators' ``jerk_max`` divided by
    ``sqrt(3)`` (the angular ones also by ``lever_arm``). The hip's linear jerk is split by
    ``hip_jerk_split`` (horizontal, vertical) so that the norm of its three axes stays within
    the passenger's ``hip_jerk_max`` (MODEL.md section 3; 7.4.5 of the source). Constant jerk
    per interval makes these box bounds exact for the whole motion, not only at the knots.
    """
    bound = np.full(NJ, np.inf)
    if not opt.jerk_limits:
        return bound
    jerk_max = getattr(model.actuator, "jerk_max", None)
    if jerk_max is not None and opt.jerk_share is not None:
        linear = opt.jerk_share * jerk_max / np.sqrt(3.0)
        for b in range(3):
            bound[6 * b : 6 * b + 3] = linear
            bound[6 * b + 3 : 6 * b + 6] = linear / opt.lever_arm
    hip_jerk_max = getattr(model.limits, "hip_jerk_max", None)
    if hip_jerk_max is not None:
        # the hip moves mostly in the horizontal plane: most of the bound goes to x and y,
        # a little to z, with the norm of the three within hip_jerk_max
        share = np.array([opt.hip_jerk_split[0], opt.hip_jerk_split[0], opt.hip_jerk_split[1]])
        share = share / np.linalg.norm(share)
        bound[0:3] = np.minimum(bound[0:3], hip_jerk_max * share)
    return opt.jerk_safety * bound


class JerkBounds(Family):
    name = "jerk"
    checked_by = JERK_LIMITS

    def tighten(self, options, model, limits: set[str]) -> bool:
        if not limits & JERK_LIMITS:
            return False
        options.jerk_safety *= 0.8
        return True
