"""Transcription of a step into a nonlinear program (direct multiple shooting, jerk controls).

Decision variables, stage by stage (the order fatrop's structure detection wants):
``x_0, tau_0, j_0, x_1, tau_1, j_1, ..., x_N, tau_N`` with

- ``x_k`` (54): platform coordinates ``c = [p, rpy]`` of hip, foot 1, foot 2 and their first
  and second derivatives (see :mod:`planner.optimization.stage`);
- ``tau_k`` (12): actuator forces at the knot [N] (rigid-body part; friction is added in the
  force limit);
- ``j_k`` (18): constant jerk on the interval ``[t_k, t_k+1]``.

Gaps are closed exactly (a constant jerk integrates to a cubic), so the dynamics constraints
between knots are linear. At every knot the virtual-work dynamics ``J[:, free]^T tau =
Q[free]`` hold (hip and swing foot free; standing feet fixed), the ground wrench on each
standing foot ``W = Q[foot] - J[:, foot]^T tau`` keeps its FRI inside the sole by
``fri_margin``, its vertical load positive and its horizontal load in the friction pyramid, and
``|tau + friction(l_dot)| <= force_max``; in double support the split of the load between the
feet is part of the decision. Kinematic limits (lengths with ``length_margin``, rates,
accelerations, the smooth joint limits, I_s) hold at the knots and at the interval midpoints.

The cost is a sum of squares (FRI moment about its target, hip height and attitude, jerk,
effort), so a Gauss-Newton Hessian is natural.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from planner.model import RobotModel
from planner.optimization.phases import StepPlan
from planner.optimization.stage import KnotFunctions

__all__ = ["OcpOptions", "StepProblem", "build", "state_at"]

NX, NT, NJ = 54, 12, 18


@dataclass
class OcpOptions:
    """Weights and discretisation of the step OCP.

    Attributes
    ----------
    knots_per_second
        Grid density (at least 3 intervals per phase).
    w_fri, w_height, w_attitude, w_jerk, w_effort
        Cost weights (dimensionless after scaling by the robot's weight, metres, radians).
    fz_min
        Smallest vertical load of a standing foot [N].
    foot_clearance_radius
        Bound on the distance between the two foot origins [m] (soles as discs).
    midpoints
        Also impose the kinematic limits at the interval midpoints.
    rate_safety
        Fraction of the actuator velocity and acceleration limits imposed at knots and
        midpoints, so that the dense check between them passes.
    angle_margin
        Margin kept on the smooth joint-angle limits at knots and midpoints [rad].
    objective
        ``track`` (FRI towards its targets) or ``fri_range``: minimise the largest distance of
        the global FRI from the centre of the two feet's targets in double support (the
        source's "FRI range" of 7.4.5), as a min-max with one slack variable.
    w_range
        Weight of the FRI range [1/m^2].
    turn_limits
        Which smooth DCJ box turns use: ``limits`` (Section 1) or ``limits_turn`` (the box
        reaching furthest on axis 1); :class:`StepPlanner` picks the one that admits the
        larger hip yaw.
    """

    knots_per_second: float = 8.0
    w_fri: float = 10.0
    w_height: float = 30.0
    w_attitude: float = 30.0
    w_jerk: float = 1e-4
    w_effort: float = 1e-3
    fz_min: float = 20.0
    foot_clearance_radius: float | None = None
    midpoints: bool = True
    rate_safety: float = 0.97
    objective: str = "track"
    turn_limits: str = "limits_turn"
    w_range: float = 100.0
    angle_margin: float = 0.01
    fri_margin: float | None = None
    force_max: float | None = None


@dataclass
class StepProblem:
    """A transcribed step: the NLP and what is needed to read its solution."""

    plan: StepPlan
    options: OcpOptions
    times: np.ndarray  # (N+1,) knot times
    steps: np.ndarray  # (N,) interval lengths
    support: list[str]  # per knot
    nlp: dict
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    x0: np.ndarray
    g_labels: list[str]
    residuals: ca.MX
    index: dict = field(default_factory=dict)

    @property
    def n_knots(self) -> int:
        return len(self.times)

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """States (N+1, 54), forces (N+1, 12) and jerks (N, 18) of a solution vector."""

        def read(entries):
            out = []
            for free, pos, const, scale in entries:
                v = const.copy()
                v[free] = scale * w[pos]
                out.append(v)
            return np.array(out)

        return read(self.index["x"]), read(self.index["tau"]), read(self.index["j"])

    def pack(self, x: np.ndarray, tau: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`unpack` (fixed entries are ignored)."""
        w = np.zeros(len(self.lbx))
        for arr, entries in ((x, self.index["x"]), (tau, self.index["tau"]), (j, self.index["j"])):
            for row, (free, pos, _, scale) in zip(arr, entries):
                w[pos] = row[free] / scale
        return w


def state_at(x: np.ndarray, j: np.ndarray, dt: float | np.ndarray) -> np.ndarray:
    """Exact state after ``dt`` of constant jerk ``j`` from ``x`` (54,) (cubic in dt)."""
    c, cd, cdd = x[..., :18], x[..., 18:36], x[..., 36:54]
    dt = np.asarray(dt)[..., None]
    return np.concatenate([
        c + dt * cd + dt**2 / 2 * cdd + dt**3 / 6 * j,
        cd + dt * cdd + dt**2 / 2 * j,
        cdd + dt * j,
    ], axis=-1)


def _gap(x, j, h):
    c, cd, cdd = x[:18], x[18:36], x[36:54]
    return ca.vertcat(c + h * cd + h**2 / 2 * cdd + h**3 / 6 * j, cd + h * cdd + h**2 / 2 * j, cdd + h * j)


def _coords(pose) -> np.ndarray:
    return np.concatenate([np.asarray(pose[0], float), np.asarray(pose[1], float)])


def _smoothstep(s):
    return s * s * s * (10 - 15 * s + 6 * s * s)


def _sole_geometry(model: RobotModel, foot: int, coords: np.ndarray):
    """World polygon (k, 2), inward normals (k, 2), target (2,) and sole height of a flat,
    standing foot at ``coords`` ([p, rpy])."""
    leg = model.legs[foot - 1]
    yaw = coords[5]
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    poly = leg.sole @ rot.T + coords[:2]
    edges = np.roll(poly, -1, axis=0) - poly
    inward = np.stack([-edges[:, 1], edges[:, 0]], 1) / np.linalg.norm(edges, axis=1)[:, None]
    target = rot @ leg.sole_centroid + coords[:2]
    return poly, inward, target, coords[2] - leg.sole_offset


def build(model: RobotModel, knots: KnotFunctions, plan: StepPlan, options: OcpOptions | None = None) -> StepProblem:
    """Transcribe a step plan into an NLP (see the module docstring).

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

    Returns
    -------
    StepProblem
    """
    opt = options or OcpOptions()
    lim = model.limits
    act = model.actuator
    fmax = act.force_max if opt.force_max is None else opt.force_max
    fri_margin = lim.fri_margin if opt.fri_margin is None else opt.fri_margin
    weight = model.total_mass * model.gravity
    # ---------------------------------------------------------------- grid and supports
    times, steps, support, phase_of = [0.0], [], [], []
    for p_idx, ph in enumerate(plan.phases):
        n = max(3, int(np.ceil(ph.duration * opt.knots_per_second)))
        for _ in range(n):
            steps.append(ph.duration / n)
            times.append(times[-1] + ph.duration / n)
            phase_of.append(p_idx)
    times = np.array(times)
    steps = np.array(steps)
    n_int = len(steps)
    for k in range(n_int + 1):
        before = plan.phases[phase_of[k - 1]].support if k > 0 else None
        after = plan.phases[phase_of[k]].support if k < n_int else None
        cands = [s for s in (before, after) if s is not None]
        single = [s for s in cands if s != "both"]
        support.append(single[0] if single else "both")
    # footholds per knot (standing feet fixed), hip boundary poses
    foothold = {1: _coords(plan.start.foot1), 2: _coords(plan.start.foot2)}
    hold = []  # per knot: dict foot -> coords if standing
    k_phase_start = 0
    knot_footholds = [dict() for _ in range(n_int + 1)]
    for p_idx, ph in enumerate(plan.phases):
        ks = [k for k in range(n_int) if phase_of[k] == p_idx]
        k0, k1 = ks[0], ks[-1] + 1
        for k in range(k0, k1 + 1):
            for f in (1, 2):
                if ph.swing_foot != f:
                    knot_footholds[k][f] = foothold[f].copy()
        if ph.swing_foot is not None:
            knot_footholds[k0][ph.swing_foot] = foothold[ph.swing_foot].copy()
            foothold[ph.swing_foot] = _coords(ph.foot_end)
            knot_footholds[k1][ph.swing_foot] = foothold[ph.swing_foot].copy()
    del hold, k_phase_start
    # ---------------------------------------------------------------- variables and bounds
    # bounds of the full per-knot state; entries whose bounds coincide (standing feet, the
    # start state) become constants, so the expanded NLP only carries what can move
    hip_start = _coords(plan.start.hip)
    hip_goal = _coords(plan.goal.hip)
    x_lo, x_hi, j_lo, j_hi = [], [], [], []
    for k in range(n_int + 1):
        lo = np.full(NX, -np.inf)
        hi = np.full(NX, np.inf)
        # passengers ride on the hip (with the rate safety factor: knots bound the cubics
        # between them only approximately)
        tilt, yaw_rate = opt.rate_safety * lim.hip_tilt_max, opt.rate_safety * lim.hip_yaw_rate_max
        lo[3:5], hi[3:5] = -tilt, tilt
        lo[18 + 5], hi[18 + 5] = -yaw_rate, yaw_rate
        for f, coords in knot_footholds[k].items():
            base = 6 * f
            lo[base : base + 6] = hi[base : base + 6] = coords
            lo[18 + base : 18 + base + 6] = hi[18 + base : 18 + base + 6] = 0.0
            lo[36 + base : 36 + base + 6] = hi[36 + base : 36 + base + 6] = 0.0
        if k == 0 or k == n_int:
            if k == 0 or plan.phases[-1].hip_end is not None:
                lo[0:6] = hi[0:6] = hip_start if k == 0 else hip_goal
            lo[18:24] = hi[18:24] = 0.0
            lo[36:42] = hi[36:42] = 0.0
        x_lo.append(lo)
        x_hi.append(hi)
        if k < n_int:
            lo_j = np.full(NJ, -np.inf)
            hi_j = np.full(NJ, np.inf)
            for f in (1, 2):
                if f in knot_footholds[k] and f in knot_footholds[k + 1]:
                    lo_j[6 * f : 6 * f + 6] = hi_j[6 * f : 6 * f + 6] = 0.0
            j_lo.append(lo_j)
            j_hi.append(hi_j)
    w, lbw, ubw = [], [], []
    offset = 0
    x_idx, t_idx, j_idx = [], [], []

    def declare(name, lo, hi, scale=1.0):
        """A vector whose fixed entries are constants and the others new variables (stored
        divided by ``scale``, so that the solver sees numbers of order one)."""
        nonlocal offset
        free = np.flatnonzero(lo != hi)
        sym = ca.SX.sym(name, len(free))
        entries = [ca.SX(float(lo[i])) for i in range(len(lo))]
        for n_f, i in enumerate(free):
            entries[i] = scale * sym[n_f]
        w.append(sym); lbw.append(lo[free] / scale); ubw.append(hi[free] / scale)
        idx = (free, np.arange(offset, offset + len(free)), lo.copy(), scale)
        offset += len(free)
        return ca.vertcat(*entries), idx

    X, T, Jk = [], [], []
    fri_range = None
    if opt.objective == "fri_range":
        fri_range = ca.SX.sym("fri_range")
        w.append(fri_range); lbw.append(np.array([0.0])); ubw.append(np.array([np.inf]))
        offset += 1
    elif opt.objective != "track":
        raise ValueError(f"unknown objective '{opt.objective}' (track, fri_range)")
    for k in range(n_int + 1):
        xk, ix = declare(f"x{k}", x_lo[k], x_hi[k])
        X.append(xk); x_idx.append(ix)
        tk, it = declare(f"tau{k}", np.full(NT, -2 * fmax), np.full(NT, 2 * fmax), scale=fmax)
        T.append(tk); t_idx.append(it)
        if k < n_int:
            jk, ij = declare(f"j{k}", j_lo[k], j_hi[k])
            Jk.append(jk); j_idx.append(ij)
    # ---------------------------------------------------------------- constraints and cost
    g, lbg, ubg, labels = [], [], [], []
    res = []

    def add(expr, lo, hi, label):
        expr = ca.vec(expr)
        g.append(expr)
        n = expr.numel()
        lbg.append(np.broadcast_to(lo, (n,)).astype(float))
        ubg.append(np.broadcast_to(hi, (n,)).astype(float))
        labels.extend([label] * n)

    for p_idx, ph in enumerate(plan.phases):
        if ph.hip_end is not None:
            k_end = max(k for k in range(n_int) if phase_of[k] == p_idx) + 1
            if k_end < n_int or plan.phases[-1] is not ph:
                add(X[k_end][0:6] - _coords(ph.hip_end), 0.0, 0.0, f"hip_pose@{ph.name}")
    lmin, lmax = act.length_min + lim.length_margin, act.length_max - lim.length_margin
    d_min = opt.foot_clearance_radius
    if d_min is None:
        d_min = sum(np.linalg.norm(leg.sole, axis=1).max() for leg in model.legs) + 0.02
    n_corner = knots.n_corners // 2

    def kinematic_rows(xk, k_label, swing):
        c, cd, cdd = xk[:18], xk[18:36], xk[36:54]
        length, rate, lacc, glim, sole_z, foot_xy, glim_turn = knots.kinematic(c, cd, cdd)
        if plan.kind == "turn" and opt.turn_limits == "limits_turn":
            glim = glim_turn  # feet yawed against the hip: the DCJ box reaching far on axis 1
        add(length, lmin, lmax, f"length@{k_label}")
        vmax, amax = opt.rate_safety * act.velocity_max, opt.rate_safety * act.acceleration_max
        add(rate, -vmax, vmax, f"velocity@{k_label}")
        add(lacc, -amax, amax, f"acceleration@{k_label}")
        add(glim + opt.angle_margin * ca.DM(knots.angle_rows), -np.inf, 0.0, f"joint_limits@{k_label}")
        if swing is not None:
            add(sole_z[(swing - 1) * n_corner : swing * n_corner], 0.0, np.inf, f"sole_above_ground@{k_label}")
        add(ca.sumsqr(foot_xy[0:2] - foot_xy[2:4]), d_min**2, np.inf, f"foot_collision@{k_label}")
        add(ca.sumsqr(cdd[0:3]), 0.0, (opt.rate_safety * lim.hip_acceleration_max) ** 2,
            f"hip_acceleration@{k_label}")
        return sole_z

    global_target_prev = None
    for k in range(n_int + 1):
        xk = X[k]
        sup = support[k]
        swing = {"foot1": 2, "foot2": 1}.get(sup)
        t_lab = f"t={times[k]:.3f}s"
        if k < n_int:
            moving = [b for b in range(3) if not (b in knot_footholds[k] and b in knot_footholds[k + 1])]
            rows = [o + 6 * b + i for o in (0, 18, 36) for b in moving for i in range(6)]
            add((X[k + 1] - _gap(xk, Jk[k], steps[k]))[rows], 0.0, 0.0, f"gap@{t_lab}")
        sole_z = kinematic_rows(xk, t_lab, swing)
        if opt.midpoints and k < n_int:
            h = steps[k] / 2
            c, cd, cdd = xk[:18], xk[18:36], xk[36:54]
            xm = ca.vertcat(c + h * cd + h**2 / 2 * cdd + h**3 / 6 * Jk[k], cd + h * cdd + h**2 / 2 * Jk[k],
                            cdd + h * Jk[k])
            sw_mid = {"foot1": 2, "foot2": 1}.get(plan.phases[phase_of[k]].support)
            kinematic_rows(xm, f"t={times[k] + h:.3f}s", sw_mid)
        # dynamics
        c, cd, cdd = xk[:18], xk[18:36], xk[36:54]
        resid, rate = knots.dynamic(c, cd, cdd, T[k])
        free = list(range(0, 6)) + ([6 * swing + i for i in range(6)] if swing else [])
        # rows in newtons are divided by the robot's weight (or force_max) so that the
        # solver's tolerances mean the same on every row
        add(resid[free] / weight, 0.0, 0.0, f"dynamics@{t_lab}")
        add((T[k] + knots.friction(rate)) / fmax, -1.0, 1.0, f"force@{t_lab}")
        res.append(np.sqrt(opt.w_effort) * T[k] / fmax)
        standing = [f for f in (1, 2) if f != swing]
        wrench_world_sum = 0
        for f in standing:
            cols = list(range(6 * f, 6 * f + 6))
            wr = -resid[cols]  # ground wrench on the standing foot
            fo, n_o = wr[:3], wr[3:]
            coords = knot_footholds[k][f]
            poly, inward, target, z_s = _sole_geometry(model, f, coords)
            origin = coords[:3]
            rz = origin[2] - z_s
            add(fo[2] / weight, opt.fz_min / weight, np.inf, f"foot{f}_vertical_load@{t_lab}")
            mu = lim.friction_mu / np.sqrt(2.0)
            add(ca.vertcat(mu * fo[2] - fo[0], mu * fo[2] + fo[0], mu * fo[2] - fo[1], mu * fo[2] + fo[1]) / weight,
                0.0, np.inf, f"foot{f}_friction@{t_lab}")
            rows = []
            for m_e, v in zip(inward, poly):
                px_f = origin[0] * fo[2] - (n_o[1] + rz * fo[0])  # f_z * FRI_x
                py_f = origin[1] * fo[2] + (n_o[0] - rz * fo[1])
                rows.append(m_e[0] * px_f + m_e[1] * py_f - (m_e @ v + fri_margin) * fo[2])
            add(ca.vertcat(*rows) / weight, 0.0, np.inf, f"foot{f}_fri_in_sole@{t_lab}")
            # moment about the target point on the sole plane, horizontal part
            arm = ca.DM([origin[0] - target[0], origin[1] - target[1], rz])
            m_t = n_o + ca.cross(arm, fo)
            w_local = opt.w_fri if sup != "both" else 0.1 * opt.w_fri
            res.append(np.sqrt(w_local) * m_t[:2] / weight)
            wrench_world_sum = wrench_world_sum + ca.vertcat(fo, n_o + ca.cross(ca.DM(origin), fo))
        if sup == "both":
            ph = plan.phases[phase_of[min(k, n_int - 1)]]
            tg = _phase_target(model, ph, knot_footholds[k])
            ks = [kk for kk in range(n_int) if phase_of[kk] == phase_of[min(k, n_int - 1)]]
            s = (k - ks[0]) / max(1, len(ks))
            start_t = global_target_prev if global_target_prev is not None else tg
            t_now = start_t + _smoothstep(min(1.0, s)) * (tg - start_t)
            if k == ks[-1] + 1 or k == n_int:
                global_target_prev = tg
            fo, n_e = wrench_world_sum[:3], wrench_world_sum[3:]
            z_s = np.mean([_sole_geometry(model, f, knot_footholds[k][f])[3] for f in (1, 2)])
            if fri_range is None:
                m_t = n_e - ca.cross(ca.DM([t_now[0], t_now[1], z_s]), fo)
                res.append(np.sqrt(opt.w_fri) * m_t[:2] / weight)
            else:
                ctr = 0.5 * sum(_sole_geometry(model, f, knot_footholds[k][f])[2] for f in (1, 2))
                m_c = n_e - ca.cross(ca.DM([ctr[0], ctr[1], z_s]), fo)
                # |FRI - centre| <= fri_range  <=>  |m_c,xy| <= fri_range f_z  (f_z > 0)
                add((m_c[0] ** 2 + m_c[1] ** 2) / weight**2 - (fri_range * fo[2] / weight) ** 2,
                    -np.inf, 0.0, f"fri_range@{t_lab}")
        # hip height and attitude
        res.append(np.sqrt(opt.w_height) * (xk[2] - plan.hip_height))
        res.append(np.sqrt(opt.w_attitude) * xk[3:5])
        if k < n_int:
            res.append(np.sqrt(opt.w_jerk * steps[k]) * Jk[k])
    # swing specifics: clearance at mid-swing, vertical lift-off and touch-down
    for p_idx, ph in enumerate(plan.phases):
        if ph.swing_foot is None:
            continue
        f = ph.swing_foot
        ks = [k for k in range(n_int) if phase_of[k] == p_idx] + [max(k for k in range(n_int) if phase_of[k] == p_idx) + 1]
        k_mid = ks[len(ks) // 2]
        c_mid = X[k_mid][:18]
        sole_z = knots.kinematic(c_mid, X[k_mid][18:36], X[k_mid][36:54])[4]
        add(sole_z[(f - 1) * n_corner : f * n_corner], lim.swing_clearance, np.inf, f"swing_clearance@foot{f}")
        lift = knot_footholds[ks[0]][f]
        land = knot_footholds[ks[-1]][f]
        n_edge = max(1, len(ks) // 4)
        # near lift-off and touch-down the foot stays inside a pyramid above its foothold,
        # |dx|, |dy| <= dz: linear rows (a cone written with squares has no gradient at its
        # apex, which stalls the solver)
        for kks, ref, name in ((ks[1 : 1 + n_edge], lift, "lift_off_vertical"),
                               (ks[-1 - n_edge : -1], land, "touch_down_vertical")):
            for kk in kks:
                d = X[kk][6 * f : 6 * f + 3] - ca.DM(ref[:3])
                add(ca.vertcat(d[2] - d[0], d[2] + d[0], d[2] - d[1], d[2] + d[1]), 0.0, np.inf,
                    f"{name}@foot{f}")
    if fri_range is not None:
        res.append(np.sqrt(opt.w_range) * fri_range)
    residuals = ca.vertcat(*[ca.vec(r) for r in res])
    nlp = {"x": ca.vertcat(*w), "f": ca.sumsqr(residuals), "g": ca.vertcat(*g)}
    problem = StepProblem(
        plan=plan, options=opt, times=times, steps=steps, support=support, nlp=nlp,
        lbx=np.concatenate(lbw), ubx=np.concatenate(ubw), lbg=np.concatenate(lbg),
        ubg=np.concatenate(ubg), x0=np.zeros(offset), g_labels=labels, residuals=residuals,
        index={"x": x_idx, "tau": t_idx, "j": j_idx, "phase_of": phase_of,
               "footholds": knot_footholds},
    )
    problem.x0 = initial_guess(model, problem)
    return problem


def _phase_target(model: RobotModel, phase, footholds) -> np.ndarray:
    """Global FRI target at the end of a double-support phase, world x-y."""
    targets = {f: _sole_geometry(model, f, footholds[f])[2] for f in (1, 2)}
    if phase.fri_target in ("foot1", "foot2"):
        return targets[int(phase.fri_target[-1])]
    return 0.5 * (targets[1] + targets[2])


def initial_guess(model: RobotModel, problem: StepProblem) -> np.ndarray:
    """A smooth, kinematically sensible start: platforms interpolated with a quintic
    smoothstep between the phase boundary poses, the hip leaning towards the stance foot
    during single support; forces zero (the solver finds them from the dynamics)."""
    plan = problem.plan
    times = problem.times
    n = len(times)
    coords = np.zeros((n, 18))
    fh = problem.index["footholds"]
    phase_of = problem.index["phase_of"]
    # hip keyframes: the start, every phase end that fixes the hip, the goal
    keys_t, keys_c = [0.0], [_coords(plan.start.hip)]
    t_end = 0.0
    for ph in plan.phases:
        t_end += ph.duration
        if ph.hip_end is not None:
            keys_t.append(t_end)
            keys_c.append(_coords(ph.hip_end))
    if keys_t[-1] < times[-1] - 1e-9:
        keys_t.append(times[-1])
        keys_c.append(_coords(plan.goal.hip))
    for k in range(n):
        i = min(int(np.searchsorted(keys_t, times[k], side="right")) - 1, len(keys_t) - 2)
        s = _smoothstep(np.clip((times[k] - keys_t[i]) / (keys_t[i + 1] - keys_t[i]), 0.0, 1.0))
        coords[k, 0:6] = keys_c[i] + s * (keys_c[i + 1] - keys_c[i])
        coords[k, 2] = plan.hip_height if 0 < k < n - 1 else coords[k, 2]
        for f in (1, 2):
            if f in fh[k]:
                coords[k, 6 * f : 6 * f + 6] = fh[k][f]
    # swing feet: interpolate between lift-off and touch-down with a lift
    for p_idx, ph in enumerate(plan.phases):
        ks = [k for k in range(n - 1) if phase_of[k] == p_idx]
        k0, k1 = ks[0], ks[-1] + 1
        if ph.swing_foot is not None:
            f = ph.swing_foot
            a, b = fh[k0][f], fh[k1][f]
            for k in range(k0, k1 + 1):
                s = (times[k] - times[k0]) / (times[k1] - times[k0])
                coords[k, 6 * f : 6 * f + 6] = a + _smoothstep(s) * (b - a)
                coords[k, 6 * f + 2] += 4 * (model.limits.swing_clearance + 0.03) * s * (1 - s)
            stance = 3 - f
            for k in range(k0, k1 + 1):
                s = (times[k] - times[k0]) / (times[k1] - times[k0])
                lean = fh[k][stance][:2] - coords[k, 0:2]
                coords[k, 0:2] += 0.6 * np.sin(np.pi * s) * lean
    dcoords = np.gradient(coords, times, axis=0)
    ddcoords = np.gradient(dcoords, times, axis=0)
    x = np.concatenate([coords, dcoords, ddcoords], axis=1)
    jerk = np.diff(ddcoords, axis=0) / problem.steps[:, None]
    w = problem.pack(x, np.zeros((n, NT)), jerk)
    return np.clip(w, problem.lbx, problem.ubx)
