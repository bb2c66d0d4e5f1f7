"""The yaw moment a rectangular sole can take, as linear rows on its contact wrench.

A sole that stands on the ground with friction transmits a wrench whose yaw moment is bounded
by its normal load, its tangential load and its tilting moments: Caron, Pham and Nakamura,
"Stability of surface contacts for humanoid robots: closed-form formulae of the contact wrench
cone for rectangular support areas" (ICRA 2015), Prop. 1, with the rectangle's corners in
friction pyramids of coefficient ``mu``:

``-mu (X + Y) f_z + |Y f_x - mu t_x| + |X f_y - mu t_y|  <=  t_z
<=  mu (X + Y) f_z - |Y f_x + mu t_x| - |X f_y + mu t_y|``

for the wrench ``[f, t]`` about the rectangle's centre on the sole plane, in the sole's axes,
and half side lengths X, Y. Each absolute value splits into its two signs, so the two bounds
are eight rows linear in the wrench: the optimizer's contact rows
(:mod:`planner.optimization.families.contacts`) and the double-support load split
(:func:`planner.stability.load_split.split_qp`) both use :func:`yaw_rows`. The dense check
(:mod:`planner.checks.contacts`) evaluates the closed form itself.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sole_rectangle", "yaw_rows", "YAW_ROWS"]

#: rows per foot of :func:`yaw_rows`
YAW_ROWS = 8


def sole_rectangle(sole: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Centre (2,) [m] and half side lengths X, Y [m] of a sole's axis-aligned bounding rectangle
    in its foot's x-y (the model's soles are rectangles: the rectangle is the sole)."""
    lo, hi = np.min(sole, axis=0), np.max(sole, axis=0)
    half = 0.5 * (hi - lo)
    return 0.5 * (lo + hi), float(half[0]), float(half[1])


def yaw_rows(half_x: float, half_y: float, mu: float) -> np.ndarray:
    """(8, 6) rows ``Y`` with ``Y @ [f_x, f_y, f_z, t_x, t_y, t_z] >= 0`` exactly when the yaw
    moment ``t_z`` lies within the contact-wrench cone's bounds (module docstring).

    The first four rows are the lower bound, one per sign pair of its two absolute values,
    the last four the upper bound.

    Parameters
    ----------
    half_x, half_y
        Half side lengths X, Y of the sole rectangle [m].
    mu
        Friction coefficient of the corner pyramids (``|f_x|, |f_y| <= mu f_z`` each).
    """
    x, y = half_x, half_y
    rows = []
    for upper in (False, True):
        for s1 in (1.0, -1.0):
            for s2 in (1.0, -1.0):
                # lower: t_z + mu (X+Y) f_z - s1 (Y f_x - mu t_x) - s2 (X f_y - mu t_y) >= 0
                # upper: mu (X+Y) f_z - s1 (Y f_x + mu t_x) - s2 (X f_y + mu t_y) - t_z >= 0
                t = -1.0 if upper else 1.0
                rows.append([-s1 * y, -s2 * x, mu * (x + y), t * s1 * mu, t * s2 * mu, t])
    return np.array(rows)
