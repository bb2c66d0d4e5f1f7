"""The yaw part of the contact-wrench cone of a rectangular sole.

A sole whose corners each push inside a friction pyramid ``|f_x|, |f_y| <= mu f_z`` can
resist a yaw moment only within bounds that depend on the whole wrench: Caron, Pham and
Nakamura, "Stability of surface contacts for humanoid robots: closed-form formulae of the
contact wrench cone for rectangular support areas", ICRA 2015, Prop. 1. With the wrench
``[f, tau]`` about the rectangle's centre in its own axes and half side lengths ``X, Y``::

    tau_min = -mu (X + Y) f_z + |Y f_x - mu tau_x| + |X f_y - mu tau_y|
    tau_max = +mu (X + Y) f_z - |Y f_x + mu tau_x| - |X f_y + mu tau_y|

Each absolute value opens into two linear rows, so ``tau_min <= tau_z <= tau_max`` is eight
rows ``r . [f, tau] >= 0``: the optimizer's contact rows and the load split's QP use them as
they are; the dense check evaluates the closed form itself
(:func:`planner.optimization.verify.yaw_torque_bounds`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["sole_rectangle", "yaw_rows"]


def sole_rectangle(sole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre (2,) and half side lengths ``(X, Y)`` (2,) of a sole's bounding rectangle in its
    foot frame [m] (the model's soles are rectangles: the rectangle is the sole)."""
    sole = np.asarray(sole, float)
    lo, hi = sole.min(axis=0), sole.max(axis=0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def yaw_rows(half_x: float, half_y: float, mu: float) -> np.ndarray:
    """(8, 6) rows ``r`` with ``r . [f_x, f_y, f_z, tau_x, tau_y, tau_z] >= 0`` exactly when
    ``tau_min <= tau_z <= tau_max`` (the module docstring's bounds, Caron et al. 2015 Prop. 1).

    Parameters
    ----------
    half_x, half_y
        Half side lengths X, Y of the rectangle [m].
    mu
        Friction coefficient of the corners' pyramids.
    """
    x, y = half_x, half_y
    rows = []
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            # tau_max - tau_z >= 0 with |Y f_x + mu tau_x| >= s1 (...), |X f_y + mu tau_y| >= s2 (...)
            rows.append([-s1 * y, -s2 * x, mu * (x + y), -s1 * mu, -s2 * mu, -1.0])
            # tau_z - tau_min >= 0 with |Y f_x - mu tau_x| >= s1 (...), |X f_y - mu tau_y| >= s2 (...)
            rows.append([-s1 * y, -s2 * x, mu * (x + y), s1 * mu, s2 * mu, 1.0])
    return np.array(rows)
