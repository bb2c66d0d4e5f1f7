"""Gaps: the state at each knot is the previous one integrated under constant jerk.

``x_k+1 = Phi(h_k) x_k + Gamma(h_k) j_k``, exact for constant jerk (linear rows); equalities
on what moves, free rows on a standing foot (its coordinates are fixed by their bounds).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.optimization.families import Family, RowBlock, StepData, Symbols
from planner.optimization.layout import NX

__all__ = ["Gaps", "integrate"]


def integrate(x: ca.MX, jerk: ca.MX, h: ca.MX) -> ca.MX:
    """Constant-jerk integration of states ``x`` (54, n) by ``h`` (1, n) [s] (MX)."""
    c, cd, cdd = x[0:18, :], x[18:36, :], x[36:54, :]
    hh = ca.repmat(h, 18, 1)
    return ca.vertcat(c + hh * cd + hh**2 / 2 * cdd + hh**3 / 6 * jerk,
                      cd + hh * cdd + hh**2 / 2 * jerk,
                      cdd + hh * jerk)


class Gaps(Family):
    name = "gaps"
    checked_by = frozenset()  # (the dense check samples the exact cubics between the knots)

    def rows(self, sym: Symbols) -> list[RowBlock]:
        n, x = sym.n_int, sym.var["x"]
        return [RowBlock(x[:, 1:] - integrate(x[:, :n], sym.var["jerk"], sym.par["h"]), ["gap"] * NX,
                         sym.knot_points[:n])]

    def bounds(self, step: StepData) -> tuple[np.ndarray, np.ndarray]:
        free = np.zeros((step.n, NX), bool)
        for k in range(step.n):
            for b in range(3):
                if not step.moving[k, b]:
                    for o in (0, 18, 36):
                        free[k, o + 6 * b : o + 6 * b + 6] = True
        return np.where(free, -np.inf, 0.0).ravel(), np.where(free, np.inf, 0.0).ravel()
