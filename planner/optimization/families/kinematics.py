"""Kinematic limits at every knot and, for the groups ``OcpOptions.midpoints`` names, at the
interval midpoints.

Per point, from the per-point function ``kinematics`` of
:class:`planner.optimization.stage.KnotFunctions`, in this order: the 12 actuator lengths
within their range minus ``length_margin``, their rates and accelerations within the actuator
limits (times ``rate_safety``), the smooth joint limits and I_s (5.1)-(5.5) (``joint_limits``),
the sole corners of a swinging foot above the ground (``swing_clearance`` at mid-swing; on a
terrain the highest ground the sole passes over, :mod:`planner.optimization.terrain_bounds`),
the two feet apart (``foot_collision``) and the hip's acceleration (``hip_acceleration``).
"""

from __future__ import annotations

import numpy as np

from planner.optimization.families import Family, RowBlock, StepData, Symbols, chain
from planner.optimization.families.gaps import integrate

__all__ = ["Kinematics", "KINEMATIC_GROUPS", "MIDPOINT_ROWS", "midpoint_imposes", "midpoint_rows",
           "TERRAIN_EDGE_MARGIN", "SOLE_MARGIN_TAPER", "RATE_LIMITS", "JOINT_ANGLE_LIMITS"]

#: what ``OcpOptions.midpoints`` may ask for at the interval midpoints: which row groups
_MIDPOINT_GROUPS = {"all": lambda g: True, "motion": lambda g: g != "joint_limits",
                    "rates": lambda g: g in ("velocity", "acceleration"), "velocity": lambda g: g == "velocity",
                    "none": lambda g: False}
MIDPOINT_ROWS = tuple(_MIDPOINT_GROUPS)
#: row groups of the per-point kinematics, in order
KINEMATIC_GROUPS = ("length", "velocity", "acceleration", "joint_limits", "sole_above_ground", "foot_collision",
                    "hip_acceleration")
#: how far above a step's edge a swinging sole passes it at least, besides ``sole_margin`` [m]
TERRAIN_EDGE_MARGIN = 0.025
#: on a terrain, how long before touch-down (and after lift-off) ``sole_margin`` closes [s]
SOLE_MARGIN_TAPER = 0.25
#: limits of the dense check that ``rate_safety`` scales (the hip's tilt and yaw rate are
#: variable bounds, scaled by it too)
RATE_LIMITS = frozenset({"velocity", "acceleration", "hip_acceleration", "hip_yaw_rate", "hip_tilt"})
#: limits of the dense check that the OCP imposes as its ``joint_limits`` row group
JOINT_ANGLE_LIMITS = frozenset({"cardan_sum", "cardan_af_curve", "dcj_section", "flare", "singularity_indicator"})


def midpoint_imposes(midpoints: str, group: str) -> bool:
    """Whether the ``midpoints`` option (:func:`midpoint_rows`) imposes the kinematic row group
    ``group`` at the interval midpoints."""
    return _MIDPOINT_GROUPS[midpoints](group)


def midpoint_rows(midpoints: str, kin_names: list[str]) -> list[int]:
    """Rows of the per-point kinematics (row groups ``kin_names``) imposed at the interval
    midpoints: ``all`` of them; the ``motion`` rows (all but the joint-angle limits: actuator
    lengths, rates and accelerations, sole heights, the feet apart, hip acceleration); the
    actuator ``rates`` (velocities and accelerations) or ``velocity`` only; or ``none``."""
    if midpoints not in _MIDPOINT_GROUPS:
        raise ValueError(f"OcpOptions.midpoints: '{midpoints}' ({', '.join(MIDPOINT_ROWS)})")
    return [i for i, g in enumerate(kin_names) if midpoint_imposes(midpoints, g)]


class Kinematics(Family):
    name = "kinematics"
    checked_by = frozenset({"length", "sole_above_ground", "foot_collision"}) | RATE_LIMITS | JOINT_ANGLE_LIMITS

    def rows(self, sym: Symbols) -> list[RowBlock]:
        knots, n = sym.knots, sym.n_int
        self.n_limits, self.n_corners = knots.n_limits, knots.n_corners
        self.names = (["length"] * 12 + ["velocity"] * 12 + ["acceleration"] * 12 + ["joint_limits"] * self.n_limits
                      + ["sole_above_ground"] * self.n_corners + ["foot_collision", "hip_acceleration"])
        assert set(self.names) == set(KINEMATIC_GROUPS)
        x, kin, jac = sym.var["x"], sym.point["kinematics"], sym.point["kinematics_jac"]
        out = [RowBlock(kin.map(n + 1)(x), self.names, sym.knot_points, chain(sym, jac, x))]
        #: rows of the per-point kinematics imposed at the midpoints
        self.mid_rows = midpoint_rows(sym.midpoints, self.names)
        if self.mid_rows:
            mid = integrate(x[:, :n], sym.var["jerk"], sym.par["h"] / 2)
            out.append(RowBlock(kin.map(n)(mid)[self.mid_rows, :], [self.names[i] for i in self.mid_rows],
                                n + 1 + np.arange(n), chain(sym, jac, mid, self.mid_rows)))
        return out

    def _group(self, group: str) -> slice:
        rows = [i for i, g in enumerate(self.names) if g == group]
        return slice(rows[0], rows[-1] + 1)

    def bounds(self, step: StepData) -> tuple[np.ndarray, np.ndarray]:
        model, opt, n = step.model, step.options, step.n
        lim, act = model.limits, model.actuator
        margin = lim.length_margin + opt.length_margin_extra
        vmax, amax = opt.rate_safety * act.velocity_max, opt.rate_safety * act.acceleration_max
        d_min = opt.foot_clearance_radius
        if d_min is None:
            d_min = sum(np.linalg.norm(leg.sole, axis=1).max() for leg in model.legs) + 0.02
        lo, hi = np.full(len(self.names), -np.inf), np.full(len(self.names), np.inf)
        group = self._group
        lo[group("length")], hi[group("length")] = act.length_min + margin, act.length_max - margin
        lo[group("velocity")], hi[group("velocity")] = -vmax, vmax
        lo[group("acceleration")], hi[group("acceleration")] = -amax, amax
        hi[group("joint_limits")] = -opt.angle_margin * step.structure.knots.angle_rows
        lo[group("foot_collision")] = d_min**2
        lo[group("hip_acceleration")] = 0.0
        hi[group("hip_acceleration")] = (opt.rate_safety * lim.hip_acceleration_max) ** 2
        point_swing = step.point_swing
        k_lo, k_hi = np.tile(lo, (len(point_swing), 1)), np.tile(hi, (len(point_swing), 1))
        corners = group("sole_above_ground")
        half = self.n_corners // 2

        def sole(f: int) -> slice:  # foot f's corners
            return slice(corners.start + (f - 1) * half, corners.start + f * half)

        terrain = step.terrain
        ground, _, near = step.swing_ground
        for i, f in enumerate(point_swing):
            if f is not None:  # (at lift-off and touch-down the sole is on the ground)
                if i <= n and f in step.footholds[i]:  # (its pose is the foothold's; on a terrain its corners follow the patch)
                    k_lo[i, sole(f)] = 0.0 if terrain.is_flat else -np.inf
                else:
                    # (on a terrain the margin closes towards the footholds, where the foot arrives
                    # at rest on the ground: within a few tens of ms no jerk-bounded motion is more
                    # than a fraction of a millimetre above it)
                    m = opt.sole_margin if terrain.is_flat else opt.sole_margin * min(1.0, near[i] / SOLE_MARGIN_TAPER) ** 3
                    k_lo[i, sole(f)] = ground[i, :half] + m
        for p_idx, ph in enumerate(step.plan.phases):  # swing_clearance at mid-swing
            f = ph.swing_foot
            if f is not None:
                k0, k1 = step.phase_knots[p_idx]
                k_mid = list(range(k0, k1 + 1))[(k1 - k0 + 1) // 2]
                k_lo[k_mid, sole(f)] = ground[k_mid, :half] + lim.swing_clearance
        return (np.concatenate([k_lo[: n + 1].ravel(), k_lo[n + 1 :, self.mid_rows].ravel()]),
                np.concatenate([k_hi[: n + 1].ravel(), k_hi[n + 1 :, self.mid_rows].ravel()]))

    def tighten(self, options, model, limits: set[str]) -> bool:
        changed = False
        if limits & RATE_LIMITS:
            options.rate_safety *= 0.96
            changed = True
        if limits & JOINT_ANGLE_LIMITS:
            options.angle_margin += 0.01
            changed = True
        if "length" in limits:
            options.length_margin_extra += 0.002
            changed = True
        if "sole_above_ground" in limits:
            options.sole_margin += 0.002
            changed = True
        return changed
