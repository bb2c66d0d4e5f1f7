"""Dynamics and force limits at every knot.

Virtual-work dynamics (6.46) ``J^T tau - Q + [0; W] = 0`` over all 18 platform coordinates
(zero on the hip and a swinging foot, the ground wrench on a standing foot), and
``|tau + friction(l_dot)| <= force_max`` (6.55), both from the per-point function
``dynamics`` of :class:`planner.optimization.stage.KnotFunctions`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.optimization.families import Family, RowBlock, StepData, Symbols, chain

__all__ = ["Dynamics"]


class Dynamics(Family):
    name = "dynamics"
    checked_by = frozenset({"force"})

    def rows(self, sym: Symbols) -> list[RowBlock]:
        z = ca.vertcat(sym.var["x"], sym.var["tau"], sym.var["wrench"])
        return [RowBlock(sym.point["dynamics"].map(sym.n_int + 1)(z), ["dynamics"] * 18 + ["force"] * 12,
                         sym.knot_points, chain(sym, sym.point["dynamics_jac"], z))]

    def bounds(self, step: StepData) -> tuple[np.ndarray, np.ndarray]:
        act = step.model.actuator
        fmax = act.force_max if step.options.force_max is None else step.options.force_max
        f_rel = fmax / act.force_max
        return (np.tile(np.r_[np.zeros(18), np.full(12, -f_rel)], step.n + 1),
                np.tile(np.r_[np.zeros(18), np.full(12, f_rel)], step.n + 1))

    def tighten(self, options, model, limits: set[str]) -> bool:
        if "force" not in limits:
            return False
        options.force_max = 0.97 * (model.actuator.force_max if options.force_max is None else options.force_max)
        return True
