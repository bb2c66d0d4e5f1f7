"""The swinging foot above its foothold near lift-off and touch-down.

Four linear rows per foot and knot, ``z - x, z + x, z - y, z + y`` of the foot platform's
position, whose lower bounds carry the foothold: over the first and the last quarter of a
swing the foot stays inside an upward pyramid over the foothold it leaves or reaches, so
that it rises before it moves and lands from above. On a terrain, the same rows ramp the foot
up before a climb and after a descent (:func:`planner.optimization.terrain_bounds.swing_ground`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.optimization.families import Family, RowBlock, StepData, Symbols

__all__ = ["SwingPyramids"]


class SwingPyramids(Family):
    name = "pyramids"
    checked_by = frozenset({"sole_above_ground"})

    def rows(self, sym: Symbols) -> list[RowBlock]:
        x, rows = sym.var["x"], []
        for f in (1, 2):
            px, py, pz = x[6 * f, :], x[6 * f + 1, :], x[6 * f + 2, :]
            rows += [pz - px, pz + px, pz - py, pz + py]
        return [RowBlock(ca.vertcat(*rows), ["foot1_vertical_motion"] * 4 + ["foot2_vertical_motion"] * 4,
                         sym.knot_points)]

    def bounds(self, step: StepData) -> tuple[np.ndarray, np.ndarray]:
        lo = np.full((step.n + 1, 8), -np.inf)
        for p_idx, ph in enumerate(step.plan.phases):
            f = ph.swing_foot
            if f is None:
                continue
            k0, k1 = step.phase_knots[p_idx]
            ks = list(range(k0, k1 + 1))
            n_edge = max(1, len(ks) // 4)
            for kks, ref in ((ks[1 : 1 + n_edge], step.footholds[k0][f]), (ks[-1 - n_edge : -1], step.footholds[k1][f])):
                x, y, z = ref[0:3]
                for kk in kks:
                    lo[kk, 4 * (f - 1) : 4 * f] = [z - x, z + x, z - y, z + y]
        for kk, f, bounds in step.swing_ground[1]:  # (before a climb, after a descent)
            lo[kk, 4 * (f - 1) : 4 * f] = np.maximum(lo[kk, 4 * (f - 1) : 4 * f], bounds)
        return lo.ravel(), np.full(8 * (step.n + 1), np.inf)
