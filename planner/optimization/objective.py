"""The step OCP's cost: a sum of squares of residuals that are linear in the variables.

The FRI moment about its target from the ground wrenches (the contacts' residuals,
:mod:`planner.optimization.families.contacts`), the hip's height above the standing feet,
its roll and pitch and its yaw rate (the passengers ride on it), the jerk (weighted by the
interval length), the actuator effort, and the FRI range ``r`` of the ``fri_range`` objective.
Being linear, the Gauss-Newton Hessian ``2 J_r^T J_r`` is the cost's exact Hessian, and cheap.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.optimization.layout import NJ, WEIGHTS

__all__ = ["residuals", "weights"]


def residuals(var: dict[str, ca.MX], par: dict[str, ca.MX], fri_residuals: ca.MX) -> ca.MX:
    """The residual vector (``cost = |residuals|^2``) from the blocks of ``w`` and ``p``
    (:mod:`planner.optimization.layout`)."""
    x = var["x"]
    return ca.vertcat(ca.vec(fri_residuals),
                      par["height"] * (x[2, :] - par["hip_height"]).T,  # the hip's height above the standing feet
                      par["attitude"] * ca.vec(x[3:5, :]),
                      par["yaw_rate"] * x[23, :].T,  # hip yaw rate: no needless turning of the passengers
                      ca.vec(ca.repmat(ca.sqrt(par["jerk"] * par["h"]), NJ, 1) * var["jerk"]),
                      par["effort"] * ca.vec(var["tau"]),
                      par["range"] * var["r"])


def weights(opt) -> dict[str, float]:
    """The weights of :data:`planner.optimization.layout.WEIGHTS` from the options (square
    roots where they multiply a residual)."""
    out = {"height": np.sqrt(opt.w_height), "attitude": np.sqrt(opt.w_attitude), "jerk": opt.w_jerk,
           "effort": np.sqrt(opt.w_effort), "range": np.sqrt(opt.w_range) if opt.objective == "fri_range" else 0.0,
           "yaw_rate": np.sqrt(opt.w_yaw_rate)}
    assert tuple(out) == WEIGHTS
    return out
