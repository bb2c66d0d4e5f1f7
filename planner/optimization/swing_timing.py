"""How long a swing must last under the actuators' jerk bound (the kinds' default timings are
set by the velocity bound alone)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from planner.model import RobotModel
from planner.optimization.phases import StepPlan
from planner.optimization.transcription import OcpOptions, jerk_bounds

__all__ = ["swings_within_jerk", "SWING_JERK_FACTOR", "TERRAIN_LIFT_FACTOR"]

#: a swing lasts at least this many times the shortest rest-to-rest motion of its foot's
#: displacement under the OCP's per-axis jerk bound (the lift-off and touch-down take the rest)
SWING_JERK_FACTOR = 1.2
#: how many metres of travel a swing's climb over a step counts for, in its shortest duration
TERRAIN_LIFT_FACTOR = 4.0


def swings_within_jerk(plan: StepPlan, model: RobotModel, options: OcpOptions) -> StepPlan:
    """``plan`` with every swing phase at least as long as its foot can travel with the
    model's actuator jerk bound (no change without one).

    A rest-to-rest motion over ``d`` [m] with jerk bounded by ``J`` [m/s^3] takes at least
    ``(32 d / J)^(1/3)`` [s] (bang-bang jerk); the bound ``J`` is the OCP's per-axis one
    (:func:`planner.optimization.transcription.jerk_bounds`), and the swing gets
    :data:`SWING_JERK_FACTOR` times that. Over a terrain, the climb to the highest ground
    between the footholds counts :data:`TERRAIN_LIFT_FACTOR` times its height as travel.
    """
    bound = jerk_bounds(model, options)[6]
    if not np.isfinite(bound):
        return plan
    feet = {1: np.asarray(plan.start.foot1[0], float), 2: np.asarray(plan.start.foot2[0], float)}
    terrain = plan.terrain
    phases = []
    for ph in plan.phases:
        f = ph.swing_foot
        if f is not None and ph.foot_end is not None:
            end = np.asarray(ph.foot_end[0], float)
            travel = float(np.linalg.norm(end - feet[f]))
            if terrain is not None and not terrain.is_flat:
                # over a step the sole climbs to the highest ground between the footholds
                # within the first part of the swing (terrain_bounds), and comes down late
                top = terrain.highest_in(_swept(model, f, feet[f], end))
                lift = max(top - (feet[f][2] - model.legs[f - 1].sole_offset),
                           top - (end[2] - model.legs[f - 1].sole_offset), 0.0)
                travel += TERRAIN_LIFT_FACTOR * lift
            shortest = (32.0 * travel / bound) ** (1.0 / 3.0)
            feet[f] = end
            ph = replace(ph, duration=max(ph.duration, SWING_JERK_FACTOR * shortest))
        phases.append(ph)
    return replace(plan, phases=phases)


def _swept(model: RobotModel, foot: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(4, 2) rectangle holding a foot's sole at two origins ``a``, ``b`` (3,) [m], axis-aligned."""
    sole = model.legs[foot - 1].sole
    reach = float(np.linalg.norm(sole, axis=1).max())
    lo = np.minimum(a[:2], b[:2]) - reach
    hi = np.maximum(a[:2], b[:2]) + reach
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
