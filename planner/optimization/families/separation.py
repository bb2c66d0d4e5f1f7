"""The legs apart: a plane between them at every knot (when ``leg_separation`` is set).

The joint centres of leg 1 and of leg 2 (whose convex hulls contain the limbs) lie on either
side of the plane ``s_k`` (a decision variable: normal azimuth and elevation, offset) by
``leg_separation``, so that no limb of one leg comes nearer than ``2 leg_separation`` to a
limb of the other. Without ``leg_separation`` the rows are free and the plane fixed.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.optimization.families import Family, RowBlock, StepData, Symbols, chain

__all__ = ["Separation"]


class Separation(Family):
    name = "separation"
    checked_by = frozenset({"leg_collision"})

    def rows(self, sym: Symbols) -> list[RowBlock]:
        z = ca.vertcat(sym.var["x"], sym.var["sep"])
        return [RowBlock(sym.point["separation"].map(sym.n_int + 1)(z), ["leg1_separation"] * 9 + ["leg2_separation"] * 9,
                         sym.knot_points, chain(sym, sym.point["separation_jac"], z))]

    def bounds(self, step: StepData) -> tuple[np.ndarray, np.ndarray]:
        n, sep = step.n, step.options.leg_separation
        if sep is None:
            return np.full(18 * (n + 1), -np.inf), np.full(18 * (n + 1), np.inf)
        return (np.tile(np.r_[np.full(9, -np.inf), np.full(9, sep)], n + 1),
                np.tile(np.r_[np.full(9, -sep), np.full(9, np.inf)], n + 1))

    def tighten(self, options, model, limits: set[str]) -> bool:
        if "leg_collision" not in limits:
            return False
        options.leg_separation = 0.025 if options.leg_separation is None else options.leg_separation + 0.01
        return True
