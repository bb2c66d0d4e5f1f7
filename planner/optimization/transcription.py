"""Transcription of a step into a parametric nonlinear program (multiple shooting, jerk controls).

The decision vector holds, knot by knot, the platforms' states, the actuator forces, the
ground wrenches and a plane between the legs, the constant jerk of each interval, and the
FRI range of the ``fri_range`` objective (:mod:`planner.optimization.layout` names every
block). The constraints are families of rows written once for every knot
(:mod:`planner.optimization.families`: gaps, dynamics and forces, contacts and FRI,
kinematic limits, the legs apart, swing pyramids, jerk), the cost a sum of squares of linear
residuals (:mod:`planner.optimization.objective`).

Everything that differs between two steps with the same number of intervals -- footholds,
start and goal, phase end poses, which feet stand, sole polygons, FRI targets, interval
lengths, weights -- enters as *bounds* (a standing foot's coordinates are variables with equal
bounds, :mod:`planner.optimization.bounds`; ipopt turns them into parameters) or as the
parameter vector ``p``. So one NLP, and one solver instance, serves every step of that size:
:class:`OcpStructure` builds it once per ``(N, turn limits, midpoints)`` and keeps it;
:func:`build` only fills in one step's numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from planner.model import RobotModel
from planner.optimization import objective
from planner.optimization.bounds import variable_bounds
from planner.optimization.families import StepData, Symbols, families
from planner.optimization.families.contacts import parameter_count, sole_edges
from planner.optimization.families.jerk import jerk_bounds
from planner.optimization.families.kinematics import (KINEMATIC_GROUPS, MIDPOINT_ROWS, midpoint_imposes,
                                                      midpoint_rows)
from planner.optimization.guess import initial_guess
from planner.optimization.layout import NJ, NK, NS, NT, NW, NX, STAGE, ParameterLayout, VariableLayout
from planner.optimization.options import OcpOptions
from planner.optimization.phases import StepPlan
from planner.optimization.plan_distance import pose_distance, same_timing_free
from planner.optimization.sparse import stacked
from planner.optimization.stage import KnotFunctions
from planner.optimization.stances import pose_coords
from planner.optimization.terrain_bounds import ground_under_feet
from planner.terrain import FLAT

__all__ = ["OcpOptions", "OcpStructure", "StepProblem", "build", "grid", "jerk_bounds", "pose_distance", "state_at",
           "initial_guess", "KINEMATIC_GROUPS", "MIDPOINT_ROWS", "midpoint_imposes", "midpoint_rows",
           "NX", "NT", "NW", "NS", "NJ", "NK", "STAGE"]


def state_at(x: np.ndarray, j: np.ndarray, dt: float | np.ndarray) -> np.ndarray:
    """Exact state after ``dt`` of constant jerk ``j`` from ``x`` (54,) (cubic in dt)."""
    c, cd, cdd = x[..., :18], x[..., 18:36], x[..., 36:54]
    dt = np.asarray(dt)[..., None]
    return np.concatenate([
        c + dt * cd + dt**2 / 2 * cdd + dt**3 / 6 * j,
        cd + dt * cdd + dt**2 / 2 * j,
        cdd + dt * j,
    ], axis=-1)


class OcpStructure:
    """The NLP of every step with ``n_int`` intervals, built once and reused.

    Parameters
    ----------
    model
        Robot description.
    knots
        The per-knot functions of the one model (possibly compiled).
    n_int
        Number of intervals ``N``.
    turn
        Use the DCJ box that reaches furthest on axis 1 (turning steps).
    midpoints
        Kinematic row groups imposed at the interval midpoints as well (:func:`midpoint_rows`).

    Attributes
    ----------
    nlp
        ``{"x", "p", "f", "g"}`` (MX).
    residuals
        The cost's residual vector (``f = |residuals|^2``).
    row_group, row_point, row_sub
        Per constraint row: its group (``length``, ``dynamics`` ...), the point it belongs to
        (``0..N`` knots, ``N+1..2N`` midpoints) and its index within the group at that point
        (e.g. the actuator index).
    """

    def __init__(self, model: RobotModel, knots: KnotFunctions, n_int: int, turn: bool = False,
                 midpoints: str = "rates") -> None:
        self.model, self.knots, self.n_int, self.turn, self.midpoints = model, knots, n_int, turn, midpoints
        #: the constraint families, in the order of their rows (each keeps what its bounds need)
        self.families = families()
        contacts = self.family("contacts")
        self.variables = VariableLayout(n_int)
        self.parameters = ParameterLayout(n_int, parameter_count(sole_edges(model)))
        self.n_w, self.n_p = self.variables.n_w, self.parameters.n_p
        self.n_pc = self.parameters.n_knot  #: per-knot parameters: the contacts', then the hip's height target
        w, p = ca.MX.sym("w", self.n_w), ca.MX.sym("p", self.n_p)
        sym = Symbols(model, knots, n_int, turn, midpoints, w, p, self.variables.symbols(w), self.parameters.symbols(p),
                      knots.point_functions(turn))
        g, jac, groups, points, subs = [], [], [], [], []
        for family in self.families:
            for block in family.rows(sym):
                g.append(ca.vec(block.expr))
                jac.append(ca.jacobian(ca.vec(block.expr), w) if block.jac is None else block.jac)
                groups.append(np.tile(np.array(block.names, dtype=object), len(block.points)))
                points.append(np.repeat(block.points, len(block.names)))
                sub = np.array([block.names[:i].count(name) for i, name in enumerate(block.names)], dtype=int)
                subs.append(np.tile(sub, len(block.points)))
        self.n_edges = contacts.n_edges
        self.residuals = objective.residuals(sym.var, sym.par, contacts.residuals)
        self.nlp = {"x": w, "p": p, "f": ca.sumsqr(self.residuals), "g": ca.vertcat(*g)}
        #: the constraint Jacobian, assembled from the per-point Jacobians (CasADi's AD through
        #: the mapped calls is several times slower), by placing their nonzeros rather than
        #: multiplying by selections and stacking, which is faster (docs/benchmarks.md, "Tuning")
        self.jacobian = stacked(jac)
        self.row_group = np.concatenate(groups)
        self.row_point = np.concatenate(points)
        self.row_sub = np.concatenate(subs)
        self.n_g = len(self.row_group)
        kinematics = self.family("kinematics")
        self.kin_names, self.mid_rows = kinematics.names, kinematics.mid_rows
        self.n_limits, self.n_corners = kinematics.n_limits, kinematics.n_corners
        self.contact_names = contacts.names
        self._solvers: dict = {}
        self._g_fn: ca.Function | None = None
        self._residual_jacobian: ca.MX | None = None

    def family(self, name: str):
        """The constraint family ``name`` (:mod:`planner.optimization.families`)."""
        return next(f for f in self.families if f.name == name)

    def constraint_values(self, w: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``g(w, p)`` (for reporting the violated rows of a failed solve)."""
        if self._g_fn is None:
            self._g_fn = ca.Function("g", [self.nlp["x"], self.nlp["p"]], [self.nlp["g"]])
        return np.asarray(self._g_fn(w, p)).ravel()

    def jacobian_function(self) -> ca.Function:
        """``(x, p) -> (g, jac_g)`` in the form ``nlpsol``'s ``jac_g`` option takes."""
        x, p = self.nlp["x"], self.nlp["p"]
        return ca.Function("nlp_jac_g", [x, p], [self.nlp["g"], self.jacobian], ["x", "p"], ["g", "jac_g_x"])

    @property
    def residual_jacobian(self) -> ca.MX:
        """``J_r``, the Jacobian of the cost's residuals with respect to the decision variables
        (the residuals are linear: the cost's Hessian is ``2 J_r^T J_r``)."""
        if self._residual_jacobian is None:
            self._residual_jacobian = ca.jacobian(self.residuals, self.nlp["x"])
        return self._residual_jacobian

    def gauss_newton_hessian(self) -> ca.Function:
        """``2 lam_f J_r^T J_r`` (upper triangle): the cost's exact Hessian (its residuals
        are linear); the constraints' curvature is left out."""
        x, p = self.nlp["x"], self.nlp["p"]
        jr = self.residual_jacobian
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self.n_g)
        hess = ca.triu(2 * lam_f * (jr.T @ jr))
        return ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])


@dataclass
class StepProblem:
    """A transcribed step: the shared NLP structure and this step's numbers."""

    plan: StepPlan
    options: OcpOptions
    structure: OcpStructure
    times: np.ndarray  # (N+1,) knot times
    steps: np.ndarray  # (N,) interval lengths
    support: list[str]  # per knot
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    p: np.ndarray
    x0: np.ndarray
    index: dict = field(default_factory=dict)

    @property
    def n_knots(self) -> int:
        return len(self.times)

    @property
    def point_times(self) -> np.ndarray:
        """Times of the constraint points: knots, then interval midpoints [s]."""
        return np.concatenate([self.times, self.times[:-1] + self.steps / 2])

    def row_label(self, row: int) -> str:
        """``group@t=...s`` of a constraint row."""
        s = self.structure
        group = s.row_group[row]
        if group == "sole_above_ground" and self.lbg[row] > 0:
            group = "swing_clearance"
        return f"{group}@t={self.point_times[s.row_point[row]]:.3f}s"

    @property
    def g_labels(self) -> list[str]:
        return [self.row_label(i) for i in range(len(self.lbg))]

    def _split(self, w: np.ndarray):
        """``(x, tau, wrench, jerk, sep)`` blocks of ``w`` (:class:`planner.optimization.layout.VariableLayout`)."""
        b = self.structure.variables.unpack(w)
        return b["x"], b["tau"], b["wrench"], b["jerk"], b["sep"]

    def _join(self, x, tau, wrench, sep, jerk, r) -> np.ndarray:
        return self.structure.variables.pack(x, tau, wrench, sep, jerk, r)

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """States (N+1, 54), forces (N+1, 12) [N] and jerks (N, 18) of a solution vector."""
        x, tau, _, j, _ = self._split(np.asarray(w, float))
        return x, tau * self.structure.model.actuator.force_max, j

    def ground_wrenches(self, w: np.ndarray) -> np.ndarray:
        """(N+1, 12) ground wrenches ``[f, n]`` of foot 1 and foot 2 [N, N m]."""
        m = self.structure.model
        return self._split(np.asarray(w, float))[2] * m.total_mass * m.gravity

    def separation(self, w: np.ndarray) -> np.ndarray:
        """(N+1, 3) separating planes ``(theta, phi, d)`` [rad, rad, m] of a solution vector."""
        return self._split(np.asarray(w, float))[4]

    def moved(self, w: np.ndarray, delta_xy: np.ndarray, planes: bool = True) -> np.ndarray:
        """A solution vector of this problem with every platform moved by ``delta_xy`` [m]
        horizontally: the same motion somewhere else (the ground wrenches are about the feet's
        origins, forces and jerks do not change, each separating plane moves along unless
        ``planes`` is False, e.g. for bounds)."""
        x, tau, wr, j, sep = (a.copy() for a in self._split(np.asarray(w, float)))
        for b in range(3):
            x[:, 6 * b : 6 * b + 2] += delta_xy
        if planes:
            normal_xy = np.column_stack([np.cos(sep[:, 0]), np.sin(sep[:, 0])]) * np.cos(sep[:, 1])[:, None]
            sep[:, 2] += normal_xy @ np.asarray(delta_xy, float)
        return self._join(x, tau, wr, sep, j, np.asarray(w, float)[-1])

    def is_moved(self, other: StepProblem, delta_xy: np.ndarray) -> bool:
        """Whether ``other`` is this problem moved horizontally by ``delta_xy`` [m]: the same
        grid, the bounds moved with it (the footholds' pyramid rows carry ``x`` and ``y``)."""
        if not (np.array_equal(self.steps, other.steps) and len(self.lbx) == len(other.lbx)
                and len(self.lbg) == len(other.lbg)):
            return False
        with np.errstate(invalid="ignore"):
            for b0, b1 in ((self.lbx, other.lbx), (self.ubx, other.ubx)):
                if not np.allclose(self.moved(b0, delta_xy, planes=False), b1, atol=1e-9, equal_nan=True):
                    return False
            # the swing-foot pyramid rows  z - x, z + x, z - y, z + y  (4 per foot and knot)
            shift = np.zeros(len(self.lbg))
            pyramid = np.char.endswith(self.structure.row_group.astype(str), "_vertical_motion")
            sub = self.structure.row_sub
            dx, dy = float(delta_xy[0]), float(delta_xy[1])
            shift[pyramid] = np.choose(sub[pyramid] % 4, [-dx, dx, -dy, dy])
            return all(np.allclose(g0 + shift, g1, atol=1e-9, equal_nan=True)
                       for g0, g1 in ((self.lbg, other.lbg), (self.ubg, other.ubg)))

    def retimed(self, other: StepProblem, w: np.ndarray, pose_tolerance: float = 0.0) -> np.ndarray | None:
        """``other``'s solution ``w`` as a start on this problem's grid, when the two steps
        differ in their phase durations and by at most ``pose_tolerance`` [m, rad] in their
        start, goal and phase-end poses (same phases and supports); None otherwise.

        Each phase is mapped onto its counterpart by the ratio ``r`` of their durations: the
        state at a knot is ``other``'s exact state (constant jerk between its knots) at the
        mapped time, with rates scaled by ``r``, ``r^2`` and the jerk by ``r^3``; forces,
        wrenches and the separating plane are interpolated linearly between ``other``'s knots.
        """
        if not same_timing_free(self.plan, other.plan, pose_tolerance):
            return None
        xo, tau_o, wr_o, jo, sep_o = other._split(np.asarray(w, float))
        ends_o = np.cumsum([0.0] + [ph.duration for ph in other.plan.phases])
        ends = np.cumsum([0.0] + [ph.duration for ph in self.plan.phases])
        if abs(ends_o[-1] - other.times[-1]) > 1e-9 or abs(ends[-1] - self.times[-1]) > 1e-9:
            return None  # (a plan changed after its transcription)

        def mapped(t: float) -> tuple[float, float]:
            i = int(np.clip(np.searchsorted(ends, t, side="right") - 1, 0, len(ends) - 2))
            r = (ends_o[i + 1] - ends_o[i]) / (ends[i + 1] - ends[i])
            return ends_o[i] + (t - ends[i]) * r, r

        def interval(t_o: float) -> int:
            return int(np.clip(np.searchsorted(other.times, t_o, side="right") - 1, 0, len(other.steps) - 1))

        n1 = self.n_knots
        x, tau, wr, sep = np.zeros((n1, NX)), np.zeros((n1, NT)), np.zeros((n1, NW)), np.zeros((n1, NS))
        for i, t in enumerate(self.times):
            t_o, r = mapped(float(t))
            k = interval(t_o)
            dt = t_o - other.times[k]
            st = state_at(xo[k], jo[k], dt)
            x[i] = np.concatenate([st[:18], r * st[18:36], r * r * st[36:54]])
            f = dt / other.steps[k]
            tau[i], wr[i], sep[i] = ((1 - f) * a[k] + f * a[k + 1] for a in (tau_o, wr_o, sep_o))
        jerk = np.zeros((n1 - 1, NJ))
        for i in range(n1 - 1):
            t_o, r = mapped(0.5 * float(self.times[i] + self.times[i + 1]))
            jerk[i] = r**3 * jo[interval(t_o)]
        return np.clip(self._join(x, tau, wr, sep, jerk, float(w[-1])), self.lbx, self.ubx)

    def pack(self, x: np.ndarray, tau: np.ndarray, j: np.ndarray, wrench: np.ndarray | None = None,
             r: float = 0.0, separation: np.ndarray | None = None) -> np.ndarray:
        """Inverse of :meth:`unpack` (ground wrenches [N, N m] zero unless given; the
        separating plane through the hip across its y axis unless given)."""
        m = self.structure.model
        n = len(self.times) - 1
        wr = np.zeros((n + 1, NW)) if wrench is None else np.asarray(wrench) / (m.total_mass * m.gravity)
        tau_s = np.asarray(tau) / m.actuator.force_max
        if separation is None:
            theta = x[:, 5] + np.pi / 2  # normal along the hip's y axis (towards leg 2)
            separation = np.column_stack([theta, np.zeros(len(x)),
                                          np.cos(theta) * x[:, 0] + np.sin(theta) * x[:, 1]])
        return self._join(x, tau_s, wr, separation, j, r)


def grid(plan: StepPlan, opt: OcpOptions) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Knot times (N+1,) [s], interval lengths (N,) [s] and the phase of each interval: at
    least 3 intervals per phase, ``knots_per_second`` otherwise."""
    times, steps, phase_of = [0.0], [], []
    for p_idx, ph in enumerate(plan.phases):
        n = max(3, int(np.ceil(ph.duration * opt.knots_per_second - 1e-9)))
        for _ in range(n):
            steps.append(ph.duration / n)
            times.append(times[-1] + ph.duration / n)
            phase_of.append(p_idx)
    return np.array(times), np.array(steps), phase_of


def build(model: RobotModel, knots: KnotFunctions, plan: StepPlan, options: OcpOptions | None = None,
          structures: dict | None = None) -> StepProblem:
    """Transcribe a step plan: pick (or build) the NLP structure of its size and fill in the
    step's bounds and parameters (see the module docstring).

    Parameters
    ----------
    model
        Robot description.
    knots
        The per-knot functions (built once per model).
    plan
        Phases and boundary conditions.
    options
        Weights and grid.
    structures
        Cache of :class:`OcpStructure` by ``(N, turn, midpoints)`` (the planner keeps one).

    Returns
    -------
    StepProblem
    """
    opt = options or OcpOptions()
    if opt.objective not in ("track", "fri_range"):
        raise ValueError(f"unknown objective '{opt.objective}' (track, fri_range)")
    times, steps, phase_of = grid(plan, opt)
    n = len(steps)
    terrain = FLAT if plan.terrain is None else plan.terrain
    turn = plan.kind == "turn" and opt.turn_limits == "limits_turn"
    key = (n, turn, opt.midpoints)
    structures = {} if structures is None else structures
    if key not in structures:
        structures[key] = OcpStructure(model, knots, n, turn=turn, midpoints=opt.midpoints)
    s = structures[key]
    step = _step_data(model, plan, opt, s, times, steps, phase_of, terrain)
    lbx, ubx = variable_bounds(step, s.variables)
    hip_target = plan.hip_height + ground_under_feet(model, plan, terrain, times, step.phase_knots, step.footholds)
    p = s.parameters.pack(steps, s.family("contacts").parameters(step), hip_target, objective.weights(opt))
    lbg, ubg = zip(*(family.bounds(step) for family in s.families))
    problem = StepProblem(
        plan=plan, options=opt, structure=s, times=times, steps=steps, support=step.support,
        lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg), p=p, x0=np.zeros(s.n_w),
        index={"phase_of": phase_of, "footholds": step.footholds, "phase_knots": step.phase_knots,
               "loaded": step.loaded, "hip_height": hip_target, "step": step},
    )
    assert len(problem.lbg) == s.n_g, (len(problem.lbg), s.n_g)
    problem.x0 = initial_guess(model, problem)
    return problem


def _step_data(model: RobotModel, plan: StepPlan, opt: OcpOptions, structure: OcpStructure, times: np.ndarray,
               steps: np.ndarray, phase_of: list[int], terrain) -> StepData:
    """Which feet stand, carry load and move at each knot, and where (the families' bounds
    are filled in from these)."""
    n = len(steps)
    support = []
    for k in range(n + 1):
        cands = [plan.phases[phase_of[k - 1]].support if k > 0 else None,
                 plan.phases[phase_of[k]].support if k < n else None]
        single = [c for c in cands if c not in (None, "both")]
        support.append(single[0] if single else "both")
    foothold = {1: pose_coords(plan.start.foot1), 2: pose_coords(plan.start.foot2)}
    fh = [dict() for _ in range(n + 1)]  # per knot: foot -> coords if standing
    phase_knots = []
    for p_idx, ph in enumerate(plan.phases):
        ks = [k for k in range(n) if phase_of[k] == p_idx]
        k0, k1 = ks[0], ks[-1] + 1
        phase_knots.append((k0, k1))
        for k in range(k0, k1 + 1):
            for f in (1, 2):
                if ph.swing_foot != f:
                    fh[k][f] = foothold[f].copy()
        if ph.swing_foot is not None:
            fh[k0][ph.swing_foot] = foothold[ph.swing_foot].copy()
            foothold[ph.swing_foot] = pose_coords(ph.foot_end)
            fh[k1][ph.swing_foot] = foothold[ph.swing_foot].copy()
    # feet carrying load at a knot: at lift-off and touch-down instants only the stance foot
    loaded = [[f for f in fh[k] if support[k] in ("both", f"foot{f}")] for k in range(n + 1)]
    moving = np.ones((n, 3), bool)
    for k in range(n):
        for f in (1, 2):
            if f in fh[k] and f in fh[k + 1]:
                moving[k, f] = False
    return StepData(model, plan, opt, structure, times, steps, phase_of, terrain, support, fh, phase_knots, loaded,
                    moving)
