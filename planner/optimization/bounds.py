"""Bounds on the step NLP's decision variables.

Everything that differs between two steps of one grid size enters as bounds or parameters,
so that one NLP serves them all: a standing foot's coordinates are variables with equal
bounds (ipopt turns them into parameters), and so are the hip's start and end poses and
rates, and the pose that ends a phase that names one. The hip's roll, pitch and yaw rate are
bounded for the passengers; a foot in the air carries no wrench; the jerk controls have their
box bounds (:func:`planner.optimization.families.jerk.jerk_bounds`).
"""

from __future__ import annotations

import numpy as np

from planner.optimization.families import StepData
from planner.optimization.families.jerk import jerk_bounds
from planner.optimization.layout import NJ, NS, NT, NW, NX, VariableLayout
from planner.optimization.stances import pose_coords

__all__ = ["variable_bounds"]


def variable_bounds(step: StepData, layout: VariableLayout) -> tuple[np.ndarray, np.ndarray]:
    """``(lbx, ubx)`` of one step."""
    model, opt, plan, n = step.model, step.options, step.plan, step.n
    lim = model.limits
    inf = np.inf
    x_lo, x_hi = np.full((n + 1, NX), -inf), np.full((n + 1, NX), inf)
    tilt, yaw_rate = opt.rate_safety * lim.hip_tilt_max, opt.rate_safety * lim.hip_yaw_rate_max
    x_lo[:, 3:5], x_hi[:, 3:5] = -tilt, tilt  # passengers ride on the hip
    x_lo[:, 23], x_hi[:, 23] = -yaw_rate, yaw_rate
    w_lo, w_hi = np.zeros((n + 1, NW)), np.zeros((n + 1, NW))
    for k in range(n + 1):
        for f, c in step.footholds[k].items():
            b = 6 * f
            x_lo[k, b : b + 6] = x_hi[k, b : b + 6] = c
            for o in (18, 36):
                x_lo[k, o + b : o + b + 6] = x_hi[k, o + b : o + b + 6] = 0.0
        for f in step.loaded[k]:
            w_lo[k, 6 * (f - 1) : 6 * f], w_hi[k, 6 * (f - 1) : 6 * f] = -inf, inf
    # the hip starts at rest, or moving (a window of a walk: StepPlan.start_rates), and ends at rest
    start_rates = np.zeros(12) if plan.start_rates is None else np.asarray(plan.start_rates, float)
    for k, c, rates in ((0, pose_coords(plan.start.hip), start_rates), (n, pose_coords(plan.goal.hip), np.zeros(12))):
        if k == 0 or plan.phases[-1].hip_end is not None:
            x_lo[k, 0:6] = x_hi[k, 0:6] = c
        x_lo[k, 18:24] = x_hi[k, 18:24] = rates[:6]
        x_lo[k, 36:42] = x_hi[k, 36:42] = rates[6:]
    for p_idx, ph in enumerate(plan.phases):
        if ph.hip_end is not None:
            k1 = step.phase_knots[p_idx][1]
            x_lo[k1, 0:6] = x_hi[k1, 0:6] = pose_coords(ph.hip_end)
    j_lo, j_hi = np.full((n, NJ), -inf), np.full((n, NJ), inf)
    j_lo[:], j_hi[:] = -jerk_bounds(model, opt), jerk_bounds(model, opt)
    for k in range(n):
        for f in (1, 2):
            if not step.moving[k, f]:
                j_lo[k, 6 * f : 6 * f + 6] = j_hi[k, 6 * f : 6 * f + 6] = 0.0
    t_lo, t_hi = np.full((n + 1, NT), -2.0), np.full((n + 1, NT), 2.0)  # tau / force_max
    r_lo, r_hi = (0.0, inf) if opt.objective == "fri_range" else (0.0, 0.0)
    s_lo, s_hi = np.full((n + 1, NS), -inf), np.full((n + 1, NS), inf)
    if opt.leg_separation is None:
        s_lo[:], s_hi[:] = 0.0, 0.0  # unused: fixed, its rows free
    return layout.pack(x_lo, t_lo, w_lo, s_lo, j_lo, r_lo), layout.pack(x_hi, t_hi, w_hi, s_hi, j_hi, r_hi)
