"""Transcription of a step into a parametric nonlinear program (multiple shooting, jerk controls).

Decision variables, knot by knot (the stage-wise order structure-exploiting solvers want):
``x_0, tau_0, W_0, j_0, x_1, ..., x_N, tau_N, W_N`` and one scalar ``r``, with

- ``x_k`` (54): platform coordinates ``c = [p, rpy]`` of hip, foot 1, foot 2 and their first
  and second derivatives (see :mod:`planner.optimization.stage`);
- ``tau_k`` (12): actuator forces at the knot divided by ``force_max`` (rigid-body part;
  friction is added in the force limit);
- ``W_k`` (12): ground wrench on each foot ``[f, n]`` (force, moment about the foot origin,
  world frame) divided by the robot's weight; zero for a foot in the air;
- ``s_k`` (3): azimuth and elevation of the normal and offset [rad, rad, m] of a plane that
  separates the two legs;
- ``j_k`` (18): constant jerk on the interval ``[t_k, t_k+1]``;
- ``r``: the FRI range of the ``fri_range`` objective [m] (fixed to 0 otherwise).

Everything that differs between two steps with the same number of intervals -- footholds,
start and goal, phase end poses, which feet stand, sole polygons, FRI targets, interval
lengths, weights -- enters as *bounds* (a standing foot's coordinates are variables with equal
bounds; ipopt turns them into parameters) or as the parameter vector ``p``. So one NLP, and
one solver instance, serves every step of that size: :class:`OcpStructure` builds it once per
``(N, turn limits, midpoints)`` and keeps it; a request only fills in numbers.

Constraints, all of them written once for every knot:

- gaps: ``x_k+1 = Phi(h_k) x_k + Gamma(h_k) j_k``, exact for constant jerk (linear);
- virtual-work dynamics (6.46) ``J^T tau - Q + [0; W] = 0`` over all 18 platform coordinates:
  zero on the hip and a swinging foot, the ground wrench on a standing foot;
- ``|tau + friction(l_dot)| <= force_max`` (6.55);
- per standing foot: vertical load ``>= fz_min``, friction pyramid, FRI inside the sole by
  ``fri_margin`` (7.14), all linear in ``W``; rows of a foot in the air get infinite bounds;
- at knots: lengths within the range minus ``length_margin``, rates and accelerations within
  the actuator limits (times ``rate_safety``), the smooth joint limits and I_s (5.1)-(5.5),
  sole corners of a swinging foot above the ground (``swing_clearance`` at mid swing), the two
  feet apart, hip acceleration; at the interval midpoints the row groups that
  ``OcpOptions.midpoints`` names (:func:`midpoint_rows`; by default the actuator rates and
  accelerations, which peak between the knots);
- near lift-off and touch-down the swinging foot stays in a pyramid above its foothold
  (linear rows whose bounds carry the foothold);
- the legs apart (when ``leg_separation`` is set): at every knot the joint centres of leg 1
  and of leg 2 (whose convex hulls contain the limbs) lie on either side of the plane ``s_k``
  by ``leg_separation``, so that no limb of one leg comes nearer than ``2 leg_separation``
  to a limb of the other.

The cost is a sum of squares of residuals that are *linear* in the variables (FRI moment
about its target from ``W``, hip height, roll, pitch and yaw rate, jerk, effort), so the Gauss-Newton
Hessian ``2 J_r^T J_r`` is exact for the cost and cheap.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from planner.model import RobotModel
from planner.optimization.phases import StepPlan
from planner.optimization.stage import KnotFunctions
from planner.optimization.terrain_bounds import ground_under_feet, swing_ground
from planner.trajectory.coordinates import matrix_from_rpy
from planner.terrain import FLAT, contact_frame
from planner.optimization.stances import pose_coords, smoothstep, sole_geometry

__all__ = ["OcpOptions", "OcpStructure", "StepProblem", "build", "grid", "jerk_bounds", "pose_distance", "state_at"]

NX, NT, NW, NS, NJ = 54, 12, 12, 3, 18
NK = NX + NT + NW + NS  # variables of a knot (the jerk follows, but for the last knot)
STAGE = NK + NJ


@dataclass
class OcpOptions:
    """Weights and discretisation of the step OCP.

    Attributes
    ----------
    knots_per_second
        Grid density (at least 3 intervals per phase).
    w_fri, w_height, w_attitude, w_jerk, w_effort, w_yaw_rate
        Cost weights (dimensionless after scaling by the robot's weight, metres, radians,
        radians per second for the hip's yaw rate).
    fz_min
        Smallest vertical load of a standing foot [N].
    foot_clearance_radius
        Bound on the distance between the two foot origins [m] (soles as discs).
    midpoints
        Kinematic limits imposed at the interval midpoints as well (:func:`midpoint_rows`):
        ``rates`` (default: the actuator velocities and accelerations, which peak between
        the knots), ``velocity``, ``motion`` (all but the joint-angle limits), ``all`` or
        ``none``. Every midpoint row costs: with ``all`` a straight step's NLP has 10.9k rows
        and an Ipopt iteration takes about 1.7 times as long as with ``rates`` (8.2k rows). The
        dense check guards the rest; when it finds a limit violated that only the knots
        imposed, the planner re-solves with ``all``.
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
    fri_margin, force_max
        Override the model's values (None: the model's).
    leg_separation
        Distance of every joint centre from the plane separating the legs [m]; the limb axes
        of the two legs then stay ``2 leg_separation`` apart. None (default): no plane (it is
        conservative: a hip standing over one foot leaves little room for one); the dense
        check measures the limbs' true distance, and the planner turns the plane on when that
        check finds the legs too close.
    length_margin_extra
        Kept inside the model's ``length_margin`` as well [m].
    sole_margin
        Height the swinging sole's corners keep above the ground at knots and midpoints [m]
        (raised when the dense check finds a corner below the ground between them).
    initial_guess
        ``ruckig`` (default): jerk-limited Ruckig motions between the phase keyframes
        (:mod:`planner.optimization.ruckig_guess`), used when its poses keep every leg limit,
        else the default; ``default``: quintic smoothsteps between the same keyframes
        (:func:`initial_guess`). A changed step of a known size starts from the previous
        solution instead.
    screen_slack
        Rows of the joint-angle limits (rad) and of the actuator forces (fraction of
        ``force_max``) that are further than this from their bounds at the solver's start
        are left out of the solve; at its solution every row is evaluated, and if a left-out
        one is crossed the solve goes on from there with the crossed rows and those near
        their bounds (every row in the third round; :func:`planner.optimization.solve.
        screened_rows`). None: every row always. A straight step keeps about 4.2k of its 6.3k
        bounded rows.
    jerk_limits
        Whether the jerk controls are bounded by the model's jerk bounds (False for a path
        that a time law retimes: its timing is not the one delivered).
    jerk_safety
        Fraction of the model's jerk bounds imposed on the platforms' jerk controls (lowered
        when the dense check finds a jerk bound crossed).
    jerk_share
        Share of the actuators' ``jerk_max`` given to each platform coordinate's jerk (None:
        none): an actuator's length jerk is, to first order, its unit vector dotted with the
        jerk of its two joints; the terms of the velocities and accelerations come on top and
        are left to the dense check, which lowers ``jerk_safety`` when they matter.
    hip_jerk_split
        Relative shares of the hip's ``hip_jerk_max`` for each horizontal axis and for the
        vertical (the hip moves mostly in the horizontal plane).
    lever_arm
        Distance of the joints from a platform's origin used to turn the actuators' jerk share
        into a bound on the platform's angular jerk [m].
    """

    knots_per_second: float = 8.0
    w_fri: float = 10.0
    w_height: float = 30.0
    w_attitude: float = 30.0
    w_jerk: float = 1e-4
    w_effort: float = 1e-3
    w_yaw_rate: float = 3.0
    fz_min: float = 20.0
    foot_clearance_radius: float | None = None
    midpoints: str = "rates"
    rate_safety: float = 0.95
    objective: str = "track"
    turn_limits: str = "limits_turn"
    w_range: float = 100.0
    angle_margin: float = 0.01
    fri_margin: float | None = None
    force_max: float | None = None
    leg_separation: float | None = None
    length_margin_extra: float = 0.0
    sole_margin: float = 0.0
    initial_guess: str = "ruckig"
    screen_slack: float | None = 0.3
    jerk_limits: bool = True
    jerk_safety: float = 0.9
    jerk_share: float | None = 0.8
    hip_jerk_split: tuple[float, float] = (1.0, 0.25)
    lever_arm: float = 0.4


#: threads evaluating the compiled per-point Jacobians (the machines here have two cores)
_JAC_THREADS = 2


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
    """Constant-jerk integration of states ``x`` (54, n) by ``h`` (1, n) [s] (MX)."""
    c, cd, cdd = x[0:18, :], x[18:36, :], x[36:54, :]
    hh = ca.repmat(h, 18, 1)
    return ca.vertcat(c + hh * cd + hh**2 / 2 * cdd + hh**3 / 6 * j,
                      cd + hh * cdd + hh**2 / 2 * j,
                      cdd + hh * j)


#: what ``OcpOptions.midpoints`` may ask for at the interval midpoints: which row groups
_MIDPOINT_GROUPS = {"all": lambda g: True, "motion": lambda g: g != "joint_limits",
                    "rates": lambda g: g in ("velocity", "acceleration"), "velocity": lambda g: g == "velocity",
                    "none": lambda g: False}
MIDPOINT_ROWS = tuple(_MIDPOINT_GROUPS)
#: row groups of the per-point kinematics (``OcpStructure.kin_names``)
KINEMATIC_GROUPS = ("length", "velocity", "acceleration", "joint_limits", "sole_above_ground", "foot_collision",
                    "hip_acceleration")


def midpoint_imposes(midpoints: str, group: str) -> bool:
    """Whether the ``midpoints`` option (:func:`midpoint_rows`) imposes the kinematic row group
    ``group`` at the interval midpoints."""
    return _MIDPOINT_GROUPS[midpoints](group)


def midpoint_rows(midpoints: str, kin_names: list[str]) -> list[int]:
    """Rows of the per-point kinematics (:meth:`KnotFunctions.point_functions`, row groups
    ``kin_names``) imposed at the interval midpoints: ``all`` of them; the ``motion`` rows
    (all but the joint-angle limits: actuator lengths, rates and accelerations, sole heights,
    the feet apart, hip acceleration); the actuator ``rates`` (velocities and accelerations)
    or ``velocity`` only; or ``none``."""
    if midpoints not in _MIDPOINT_GROUPS:
        raise ValueError(f"OcpOptions.midpoints: '{midpoints}' ({', '.join(MIDPOINT_ROWS)})")
    return [i for i, g in enumerate(kin_names) if midpoint_imposes(midpoints, g)]


def _join(x, tau, wrench, sep, jerk, r) -> np.ndarray:
    """The decision vector of per-knot states, scaled forces, scaled wrenches and planes
    (N+1 rows each), per-interval jerks (N rows) and the FRI range ``r``: stage by stage
    ``[knot k, jerk k]``, then the last knot, then ``r`` (the inverse of ``StepProblem._split``)."""
    knots = np.hstack([x, tau, wrench, sep])
    n = len(knots) - 1
    return np.concatenate([np.hstack([knots[:n], jerk]).ravel(), knots[n], np.atleast_1d(r)])


def _contact_function(n_edges: int, mu: float) -> tuple[ca.Function, list[str], int]:
    """Contact rows and FRI residuals of one knot as a function of the scaled ground wrenches.

    Inputs ``W`` (12: ``[f, n]`` of foot 1 and 2 about their origins, world, / weight), ``r``
    (FRI range [m]) and the knot's parameters ``P``: per foot ``origin (3), rz (1)`` (distance
    of the origin from the sole plane along its normal), ``normals (2 n_edges), offsets
    (n_edges)`` of the sole polygon in the contact frame's x-y, ``target (2)``, ``sqrt weight
    (1)``, ``frame (9)`` (the contact frame ``R``, column-major; the identity on level
    ground); then the global ``target (2), z_sole (1), sqrt weight (1), centre (2)``.

    Each foot's rows hold on its wrench in its contact frame about the sole point ``s = o -
    rz n``: ``f_l = R^T f``, ``n_l = R^T (n + rz n x f)``: normal load, the friction pyramid
    along the frame's axes, and the FRI (CoP) of the sole plane (7.14), ``(R^T o)_xy + (-n_l,y,
    n_l,x) / f_l,z``, inside the polygon: ``m . fri >= m . v + margin`` times ``f_l,z`` is
    linear in the wrench. On level ground (``R = I``) these are the world rows, FRI ``o_xy +
    (-n_y - rz f_x, n_x - rz f_y) / f_z``, exactly.
    """
    n_foot = 16 + 3 * n_edges
    n_p = 2 * n_foot + 6
    W, r, P = ca.SX.sym("W", 12), ca.SX.sym("r"), ca.SX.sym("P", n_p)
    rows, names, res = [], [], []
    f_sum, n_sum = 0, 0
    for f in (0, 1):
        q = P[f * n_foot : (f + 1) * n_foot]
        origin, rz = q[0:3], q[3]
        normals = ca.reshape(q[4 : 4 + 2 * n_edges], 2, n_edges)
        offsets = q[4 + 2 * n_edges : 4 + 3 * n_edges]
        target, sw = q[4 + 3 * n_edges : 6 + 3 * n_edges], q[6 + 3 * n_edges]
        rot = ca.reshape(q[7 + 3 * n_edges : 16 + 3 * n_edges], 3, 3)
        fo, no = W[6 * f : 6 * f + 3], W[6 * f + 3 : 6 * f + 6]
        fl = rot.T @ fo
        nl = rot.T @ (no + rz * ca.cross(rot[:, 2], fo))
        ot = rot.T @ origin
        px = ot[0] * fl[2] - nl[1]  # f_z * FRI_x in the contact frame
        py = ot[1] * fl[2] + nl[0]
        rows += [fl[2], mu * fl[2] - fl[0], mu * fl[2] + fl[0], mu * fl[2] - fl[1], mu * fl[2] + fl[1]]
        rows += [normals[0, e] * px + normals[1, e] * py - offsets[e] * fo[2] for e in range(n_edges)]
        names += [f"foot{f + 1}_vertical_load"] + [f"foot{f + 1}_friction"] * 4 + [f"foot{f + 1}_fri_in_sole"] * n_edges
        arm = ca.vertcat(origin[0] - target[0], origin[1] - target[1], rz)
        res.append(sw * (no + ca.cross(arm, fo))[0:2])
        f_sum = f_sum + fo
        n_sum = n_sum + no + ca.cross(origin, fo)
    g = P[2 * n_foot :]
    tg = ca.vertcat(g[0], g[1], g[2])
    res.append(g[3] * (n_sum - ca.cross(tg, f_sum))[0:2])
    ctr = ca.vertcat(g[4], g[5], g[2])
    m_c = n_sum - ca.cross(ctr, f_sum)
    # |FRI - centre| <= r  <=>  |m_c,xy| <= r f_z  (f_z > 0)
    rows.append(m_c[0] ** 2 + m_c[1] ** 2 - (r * f_sum[2]) ** 2)
    names.append("fri_range")
    fn = ca.Function("knot_contact", [W, r, P], [ca.vertcat(*rows), ca.vertcat(*res)],
                     ["W", "r", "P"], ["rows", "residuals"], {"cse": True})
    return fn, names, n_p


#: groups of the kinematic rows at a point, in order, with their row counts filled in later
_KIN_GROUPS = ("length", "velocity", "acceleration", "joint_limits", "sole_above_ground",
               "foot_collision", "hip_acceleration")


def _placement(blocks: ca.Sparsity, width: int, select: ca.DM) -> tuple[ca.Sparsity, np.ndarray] | None:
    """Sparsity and nonzeros of ``diagcat(blocks split every width columns) @ select`` when
    ``select`` picks one distinct entry of ``w`` per row (so that every nonzero of the product
    is one nonzero of the blocks): ``(sparsity, indices into the blocks' nonzeros)``; None
    for any other ``select``."""
    sel = select.sparsity()
    rows_sel, cols_sel = sel.get_triplet()
    values = np.asarray(select.nonzeros())
    if (len(rows_sel) != select.shape[0] or len(set(rows_sel)) != len(rows_sel) or len(set(cols_sel)) != len(cols_sel)
            or not np.all(values == 1.0)):
        return None
    tagged = ca.DM(blocks, np.arange(1.0, blocks.nnz() + 1.0))
    product = ca.diagcat(*ca.horzsplit(tagged, width)) @ select
    return product.sparsity(), np.asarray(product.nonzeros(), dtype=np.int64) - 1


def _stacked(blocks: list[ca.MX]) -> ca.MX:
    """``vertcat(blocks)`` as one placement of the blocks' nonzeros (CasADi evaluates a
    vertical concatenation of wide sparse matrices through transposes)."""
    sparsity = ca.vertcat(*[b.sparsity() for b in blocks])
    offset = np.cumsum([0] + [b.nnz() for b in blocks])
    tagged = ca.vertcat(*[ca.DM(b.sparsity(), offset[i] + np.arange(1.0, b.nnz() + 1.0)) for i, b in enumerate(blocks)])
    perm = np.asarray(tagged.nonzeros(), dtype=np.int64) - 1
    nonzeros = ca.vertcat(*[b.nz[:] for b in blocks if b.nnz() > 0])
    return ca.sparsity_cast(nonzeros[perm.tolist()], sparsity)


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
        n = n_int
        self.n_edges = max(len(leg.sole) for leg in model.legs)
        mu = model.limits.friction_mu / np.sqrt(2.0)  # pyramid inside the friction cone
        contact, contact_names, n_contact = _contact_function(self.n_edges, mu)
        #: per-knot parameters: the contacts', then the hip's height target [m]
        self.n_pc = n_contact + 1
        self.n_w = (n + 1) * NK + n * NJ + 1
        self.n_p = n + (n + 1) * self.n_pc + 6
        w = ca.MX.sym("w", self.n_w)
        p = ca.MX.sym("p", self.n_p)
        base = np.arange(n + 1) * STAGE

        def gather(offset: int, size: int, count: int) -> ca.MX:
            idx = (base[:count, None] + offset + np.arange(size)[None, :]).ravel()
            return ca.reshape(w[idx.tolist()], size, count)

        X, TAU, WR = gather(0, NX, n + 1), gather(NX, NT, n + 1), gather(NX + NT, NW, n + 1)
        SEP, JJ = gather(NX + NT + NW, NS, n + 1), gather(NK, NJ, n)
        r = w[self.n_w - 1]
        h = ca.reshape(p[0:n], 1, n)
        PC = ca.reshape(p[n : n + (n + 1) * self.n_pc], self.n_pc, n + 1)
        sw_h, sw_a, w_j, sw_e, sw_r, sw_y = (p[self.n_p - 6 + i] for i in range(6))
        hip_h = PC[n_contact, :]
        fmax = model.actuator.force_max
        weight = model.total_mass * model.gravity
        g, jac, groups, points, subs = [], [], [], [], []
        pf = knots.point_functions(turn)

        def add(expr: ca.MX, names: list[str], pts: np.ndarray, jac_expr: ca.MX | None = None) -> None:
            """A block of rows: ``expr`` is (len(names), len(pts)), one column per point;
            ``jac_expr`` its Jacobian w.r.t. ``w`` (by AD of ``expr`` when None: linear rows)."""
            g.append(ca.vec(expr))
            jac.append(ca.jacobian(ca.vec(expr), w) if jac_expr is None else jac_expr)
            groups.append(np.tile(np.array(names, dtype=object), len(pts)))
            points.append(np.repeat(pts, len(names)))
            sub = np.zeros(len(names), dtype=int)
            for i, name in enumerate(names):
                sub[i] = names[:i].count(name)
            subs.append(np.tile(sub, len(pts)))

        def chain(jac_fn: ca.Function, args: list, z: ca.MX, rows: list[int] | None = None) -> ca.MX:
            """Jacobian of a per-point function mapped over the columns of ``z`` (its first
            argument): block-diagonal per-point Jacobians (of the output ``rows`` only, if
            given) times ``d vec(z) / d w``."""
            m, nz = z.shape[1], z.shape[0]
            # compiled per-point Jacobians are thread-safe C: evaluate them on two threads
            blocks = (jac_fn.map(m, "thread", _JAC_THREADS) if knots.compiled else jac_fn.map(m))(z, *args)
            dz = ca.jacobian(ca.vec(z), w)
            if rows is None and not ca.symvar(dz):
                # z gathers entries of w: the product only places the blocks' nonzeros
                placed = _placement(blocks.sparsity(), nz, ca.evalf(dz))
                if placed is not None:
                    sp, perm = placed
                    return ca.sparsity_cast(blocks.nz[perm.tolist()], sp)
            split = ca.horzsplit(blocks, nz)
            if rows is not None:
                split = [b[rows, :] for b in split]
            return ca.diagcat(*split) @ dz

        knots_idx = np.arange(n + 1)
        # gaps (linear)
        add(X[:, 1:] - _gap(X[:, :n], JJ, h), ["gap"] * NX, knots_idx[:n])
        # dynamics J^T tau - Q + [0; W] = 0 on all 18 coordinates, force limits with friction
        Z = ca.vertcat(X, TAU, WR)
        add(pf["dynamics"].map(n + 1)(Z), ["dynamics"] * 18 + ["force"] * 12, knots_idx,
            chain(pf["dynamics_jac"], [], Z))
        # contacts (linear in W but for the FRI range row)
        rows_c, res_c = contact.map(n + 1)(WR, ca.repmat(r, 1, n + 1), PC[:n_contact, :])
        add(rows_c, contact_names, knots_idx)
        # kinematic rows at knots and (all or some of them) at interval midpoints
        self.n_limits = knots.n_limits
        self.n_corners = knots.n_corners
        kin_names = (["length"] * 12 + ["velocity"] * 12 + ["acceleration"] * 12 + ["joint_limits"] * self.n_limits
                     + ["sole_above_ground"] * self.n_corners + ["foot_collision", "hip_acceleration"])
        assert set(kin_names) == set(KINEMATIC_GROUPS)
        kin = pf["kinematics"]
        add(kin.map(n + 1)(X), kin_names, knots_idx, chain(pf["kinematics_jac"], [], X))
        #: rows of the per-point kinematics imposed at the midpoints
        self.mid_rows = midpoint_rows(midpoints, kin_names)
        if self.mid_rows:
            mid = _gap(X[:, :n], JJ, h / 2)
            add(kin.map(n)(mid)[self.mid_rows, :], [kin_names[i] for i in self.mid_rows], n + 1 + np.arange(n),
                chain(pf["kinematics_jac"], [], mid, self.mid_rows))
        # the legs apart
        Zs = ca.vertcat(X, SEP)
        add(pf["separation"].map(n + 1)(Zs), ["leg1_separation"] * 9 + ["leg2_separation"] * 9, knots_idx,
            chain(pf["separation_jac"], [], Zs))
        # swing-foot pyramid rows (bounds carry the foothold)
        pyr = []
        for f in (1, 2):
            px, py, pz = X[6 * f, :], X[6 * f + 1, :], X[6 * f + 2, :]
            pyr += [pz - px, pz + px, pz - py, pz + py]
        add(ca.vertcat(*pyr), ["foot1_vertical_motion"] * 4 + ["foot2_vertical_motion"] * 4, knots_idx)
        # cost residuals (linear in w)
        res = [ca.vec(res_c),
               sw_h * (X[2, :] - hip_h).T,  # the hip's height above the standing feet
               sw_a * ca.vec(X[3:5, :]),
               sw_y * X[23, :].T,  # hip yaw rate: no needless turning of the passengers
               ca.vec(ca.repmat(ca.sqrt(w_j * h), NJ, 1) * JJ),
               sw_e * ca.vec(TAU),
               sw_r * r]
        self.residuals = ca.vertcat(*res)
        self.nlp = {"x": w, "p": p, "f": ca.sumsqr(self.residuals), "g": ca.vertcat(*g)}
        #: the constraint Jacobian, assembled from the per-point Jacobians (CasADi's AD through
        #: the mapped calls is several times slower), by placing their nonzeros rather than
        #: multiplying by selections and stacking, which is faster (docs/benchmarks.md, "Tuning")
        self.jacobian = _stacked(jac)
        self.row_group = np.concatenate(groups)
        self.row_point = np.concatenate(points)
        self.row_sub = np.concatenate(subs)
        self.n_g = len(self.row_group)
        self.kin_names = kin_names
        self.contact_names = contact_names
        self._solvers: dict = {}
        self._g_fn: ca.Function | None = None
        self._residual_jacobian: ca.MX | None = None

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
        n = len(self.times) - 1
        stages = w[: n * STAGE].reshape(n, STAGE)
        knots = np.vstack([stages[:, :NK], w[n * STAGE : n * STAGE + NK][None, :]])
        x, tau = knots[:, :NX], knots[:, NX : NX + NT]
        wr, sep = knots[:, NX + NT : NX + NT + NW], knots[:, NX + NT + NW :]
        return x, tau, wr, stages[:, NK:], sep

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
        return _join(x, tau, wr, sep, j, np.asarray(w, float)[-1])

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
        if not _same_timing_free(self.plan, other.plan, pose_tolerance):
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
        return np.clip(_join(x, tau, wr, sep, jerk, float(w[-1])), self.lbx, self.ubx)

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
        return _join(x, tau_s, wr, separation, j, r)


def _same_poses(a, b, tol: float = 0.0) -> bool:
    """Whether two poses, stances or None (nested tuples of arrays) agree to ``tol`` [m, rad]
    in every component (equal when 0)."""
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same_poses(u, v, tol) for u, v in zip(a, b))
    return np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=0.0, atol=max(tol, 1e-12))


def _same_timing_free(a: StepPlan, b: StepPlan, tol: float = 0.0) -> bool:
    """Whether two plans have the same kind, phases (names, supports, FRI targets) and poses
    (start, goal, phase ends; to ``tol`` [m, rad]), so that they may differ in their
    durations only as far as a start for the solver goes (the hip height target is not
    compared: it sets the cost, not a pose)."""
    if a.kind != b.kind or len(a.phases) != len(b.phases):
        return False
    stances = [(s.hip, s.foot1, s.foot2) for s in (a.start, b.start, a.goal, b.goal)]
    if not (_same_poses(stances[0], stances[1], tol) and _same_poses(stances[2], stances[3], tol)):
        return False
    return all(p.name == q.name and p.support == q.support and p.fri_target == q.fri_target
               and _same_poses(p.hip_end, q.hip_end, tol) and _same_poses(p.foot_end, q.foot_end, tol)
               for p, q in zip(a.phases, b.phases))


def pose_distance(a: StepPlan, b: StepPlan, delta_xy: np.ndarray | None = None) -> tuple[float, float]:
    """How far two plans with the same phases lie apart: the largest difference of any
    position [m] and of any angle [rad, wrapped] between their goals and phase-end poses, ``b`` moved
    back by ``delta_xy`` [m] (the offset between the two start hips; None: not moved).
    ``(inf, inf)`` when the plans differ in their phases or in which poses they name."""
    far = (np.inf, np.inf)
    if a.kind != b.kind or len(a.phases) != len(b.phases):
        return far
    shift = np.zeros(3) if delta_xy is None else np.r_[np.asarray(delta_xy, float)[:2], 0.0]
    pairs = list(zip((a.goal.hip, a.goal.foot1, a.goal.foot2), (b.goal.hip, b.goal.foot1, b.goal.foot2)))
    for p, q in zip(a.phases, b.phases):
        for pa, pb in ((p.hip_end, q.hip_end), (p.foot_end, q.foot_end)):
            if (pa is None) != (pb is None):
                return far
            if pa is not None:
                pairs.append((pa, pb))
    d_pos = max(float(np.max(np.abs(np.asarray(pa[0], float) - (np.asarray(pb[0], float) - shift))))
                for pa, pb in pairs)
    d_ang = max(float(np.max(np.abs(_wrapped(np.asarray(pa[1], float) - np.asarray(pb[1], float)))))
                for pa, pb in pairs)
    return d_pos, d_ang


def _wrapped(angle: np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped to [-pi, pi)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi


#: how far above a step's edge a swinging sole passes it at least, besides ``sole_margin`` [m]
TERRAIN_EDGE_MARGIN = 0.025
#: on a terrain, how long before touch-down (and after lift-off) ``sole_margin`` closes [s]
SOLE_MARGIN_TAPER = 0.25


def _contact_geometry(model: RobotModel, foot: int, coords: np.ndarray):
    """Contact of a standing foot at ``coords`` ([p, rpy]) with the plane its sole lies in:
    polygon (k, 2) and inward normals (k, 2) in the x-y of its contact frame, target (2,)
    (world x-y of the sole's centroid), height of the sole point under the origin, contact
    frame (3, 3) (:func:`planner.terrain.contact_frame`; the identity on level ground, where
    the polygon is world x-y) and the origin's distance from the sole plane [m]."""
    if coords[3] == 0.0 and coords[4] == 0.0:
        poly, inward, target, z_s = sole_geometry(model, foot, coords)
        return poly, inward, target, z_s, np.eye(3), coords[2] - z_s
    leg = model.legs[foot - 1]
    rot = matrix_from_rpy(coords[3:6])
    normal = rot[:, 2]
    frame = contact_frame(normal)
    world = coords[:3] + np.column_stack([leg.sole, np.full(len(leg.sole), -leg.sole_offset)]) @ rot.T
    poly = (world @ frame)[:, :2]
    edges = np.roll(poly, -1, axis=0) - poly
    inward = np.stack([-edges[:, 1], edges[:, 0]], 1) / np.linalg.norm(edges, axis=1)[:, None]
    target = (coords[:3] + rot @ np.append(leg.sole_centroid, -leg.sole_offset))[:2]
    return poly, inward, target, coords[2] - leg.sole_offset * normal[2], frame, leg.sole_offset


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


def jerk_bounds(model: RobotModel, opt: OcpOptions) -> np.ndarray:
    """Bounds on the 18 jerk controls ``[hip, foot 1, foot 2] x [p, rpy]`` [m/s^3, rad/s^3]
    from the model's jerk bounds (infinite where the model gives none), times
    ``jerk_safety``.

    Every platform coordinate gets ``jerk_share`` of the actuators' ``jerk_max`` divided by
    ``sqrt(3)`` (the angular ones also by ``lever_arm``). The hip's linear jerk is split by
    ``hip_jerk_split`` (horizontal, vertical) so that the norm of its three axes stays within
    the passenger's ``hip_jerk_max`` (MODEL.md section 3; 7.4.5 of the source). Constant jerk
    per interval makes these box bounds exact for the whole motion, not only at the knots.
    """
    bound = np.full(NJ, np.inf)
    if not opt.jerk_limits:
        return bound
    jerk_max = getattr(model.actuator, "jerk_max", None)
    if jerk_max is not None and opt.jerk_share is not None:
        linear = opt.jerk_share * jerk_max / np.sqrt(3.0)
        for b in range(3):
            bound[6 * b : 6 * b + 3] = linear
            bound[6 * b + 3 : 6 * b + 6] = linear / opt.lever_arm
    hip_jerk_max = getattr(model.limits, "hip_jerk_max", None)
    if hip_jerk_max is not None:
        # the hip moves mostly in the horizontal plane: most of the bound goes to x and y,
        # a little to z, with the norm of the three within hip_jerk_max
        share = np.array([opt.hip_jerk_split[0], opt.hip_jerk_split[0], opt.hip_jerk_split[1]])
        share = share / np.linalg.norm(share)
        bound[0:3] = np.minimum(bound[0:3], hip_jerk_max * share)
    return opt.jerk_safety * bound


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
    lim = model.limits
    act = model.actuator
    fmax = act.force_max if opt.force_max is None else opt.force_max
    fri_margin = lim.fri_margin if opt.fri_margin is None else opt.fri_margin
    weight = model.total_mass * model.gravity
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
    # ---------------------------------------------------------------- supports, footholds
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
    # ---------------------------------------------------------------- variable bounds
    inf = np.inf
    x_lo, x_hi = np.full((n + 1, NX), -inf), np.full((n + 1, NX), inf)
    tilt, yaw_rate = opt.rate_safety * lim.hip_tilt_max, opt.rate_safety * lim.hip_yaw_rate_max
    x_lo[:, 3:5], x_hi[:, 3:5] = -tilt, tilt  # passengers ride on the hip
    x_lo[:, 23], x_hi[:, 23] = -yaw_rate, yaw_rate
    w_lo, w_hi = np.zeros((n + 1, NW)), np.zeros((n + 1, NW))
    # feet carrying load at a knot: at lift-off and touch-down instants only the stance foot
    loaded = [[f for f in fh[k] if support[k] in ("both", f"foot{f}")] for k in range(n + 1)]
    for k in range(n + 1):
        for f, c in fh[k].items():
            b = 6 * f
            x_lo[k, b : b + 6] = x_hi[k, b : b + 6] = c
            for o in (18, 36):
                x_lo[k, o + b : o + b + 6] = x_hi[k, o + b : o + b + 6] = 0.0
        for f in loaded[k]:
            w_lo[k, 6 * (f - 1) : 6 * f], w_hi[k, 6 * (f - 1) : 6 * f] = -inf, inf
    # the hip starts at rest, or moving (a window of a walk: StepPlan.start_rates), and ends at rest
    start_rates = np.zeros(12) if plan.start_rates is None else np.asarray(plan.start_rates, float)
    for k, c, rates in ((0, pose_coords(plan.start.hip), start_rates), (n, pose_coords(plan.goal.hip), np.zeros(12))):
        if k == 0 or plan.phases[-1].hip_end is not None:
            x_lo[k, 0:6] = x_hi[k, 0:6] = c
        x_lo[k, 18:24] = x_hi[k, 18:24] = rates[:6]
        x_lo[k, 36:42] = x_hi[k, 36:42] = rates[6:]
    for p_idx, ph in enumerate(plan.phases):
        if ph.hip_end is not None:
            k1 = phase_knots[p_idx][1]
            x_lo[k1, 0:6] = x_hi[k1, 0:6] = pose_coords(ph.hip_end)
    j_lo, j_hi = np.full((n, NJ), -inf), np.full((n, NJ), inf)
    j_lo[:], j_hi[:] = -jerk_bounds(model, opt), jerk_bounds(model, opt)
    moving = np.ones((n, 3), bool)
    for k in range(n):
        for f in (1, 2):
            if f in fh[k] and f in fh[k + 1]:
                j_lo[k, 6 * f : 6 * f + 6] = j_hi[k, 6 * f : 6 * f + 6] = 0.0
                moving[k, f] = False
    t_lo, t_hi = np.full((n + 1, NT), -2.0), np.full((n + 1, NT), 2.0)  # tau / force_max
    r_lo, r_hi = (0.0, inf) if opt.objective == "fri_range" else (0.0, 0.0)

    s_lo, s_hi = np.full((n + 1, NS), -inf), np.full((n + 1, NS), inf)
    if opt.leg_separation is None:
        s_lo[:], s_hi[:] = 0.0, 0.0  # unused: fixed, its rows free

    lbx, ubx = _join(x_lo, t_lo, w_lo, s_lo, j_lo, r_lo), _join(x_hi, t_hi, w_hi, s_hi, j_hi, r_hi)
    # ---------------------------------------------------------------- parameters
    n_e = s.n_edges
    n_foot = 16 + 3 * n_e
    pc = np.zeros((n + 1, s.n_pc))
    global_prev = None
    for k in range(n + 1):
        sup = support[k]
        for f in loaded[k]:
            c = fh[k][f]
            poly, inward, target, z_s, frame, rz = _contact_geometry(model, f, c)
            q = np.zeros(n_foot)
            q[0:3], q[3] = c[0:3], rz
            q[4 : 4 + 2 * len(poly)] = inward.ravel()  # (n_x, n_y) per edge
            q[4 + 2 * n_e : 4 + 2 * n_e + len(poly)] = np.einsum("ij,ij->i", inward, poly) + fri_margin
            q[4 + 3 * n_e : 6 + 3 * n_e] = target
            q[6 + 3 * n_e] = np.sqrt(opt.w_fri if sup != "both" else 0.1 * opt.w_fri)
            q[7 + 3 * n_e : 16 + 3 * n_e] = frame.ravel(order="F")
            pc[k, (f - 1) * n_foot : f * n_foot] = q
        if sup == "both":
            p_idx = phase_of[min(k, n - 1)]
            k0, k1 = phase_knots[p_idx]
            tg = _phase_target(model, plan.phases[p_idx], fh[k])
            start_t = global_prev if global_prev is not None else tg
            t_now = start_t + smoothstep(min(1.0, (k - k0) / max(1, k1 - k0))) * (tg - start_t)
            if k == k1 or k == n:
                global_prev = tg
            z_s = np.mean([sole_geometry(model, f, fh[k][f])[3] for f in (1, 2)])
            ctr = 0.5 * sum(sole_geometry(model, f, fh[k][f])[2] for f in (1, 2))
            sg = np.sqrt(opt.w_fri) if opt.objective == "track" else 0.0
            pc[k, 2 * n_foot : 2 * n_foot + 6] = [t_now[0], t_now[1], z_s, sg, ctr[0], ctr[1]]
    hip_target = plan.hip_height + ground_under_feet(model, plan, terrain, times, phase_knots, fh)
    pc[:, -1] = hip_target
    weights = [np.sqrt(opt.w_height), np.sqrt(opt.w_attitude), opt.w_jerk, np.sqrt(opt.w_effort),
               np.sqrt(opt.w_range) if opt.objective == "fri_range" else 0.0, np.sqrt(opt.w_yaw_rate)]
    p = np.concatenate([steps, pc.ravel(), weights])
    # ---------------------------------------------------------------- constraint bounds
    lbg, ubg = [], []
    # gaps: equalities on what moves, free rows on standing feet
    gl = np.zeros((n, NX))
    for k in range(n):
        for b in range(3):
            if not moving[k, b]:
                for o in (0, 18, 36):
                    gl[k, o + 6 * b : o + 6 * b + 6] = np.nan
    lo = np.where(np.isnan(gl), -inf, 0.0)
    hi = np.where(np.isnan(gl), inf, 0.0)
    lbg.append(lo.ravel()); ubg.append(hi.ravel())
    # per knot: 18 dynamics rows (equalities), 12 force rows
    f_rel = fmax / act.force_max
    lbg.append(np.tile(np.r_[np.zeros(18), np.full(12, -f_rel)], n + 1))
    ubg.append(np.tile(np.r_[np.zeros(18), np.full(12, f_rel)], n + 1))
    nc = len(s.contact_names)
    c_lo, c_hi = np.full((n + 1, nc), -inf), np.full((n + 1, nc), inf)
    for k in range(n + 1):
        for f in loaded[k]:
            sl = slice((f - 1) * (5 + n_e), f * (5 + n_e))
            c_lo[k, sl] = 0.0
            c_lo[k, (f - 1) * (5 + n_e)] = opt.fz_min / weight
        if opt.objective == "fri_range" and support[k] == "both":
            c_hi[k, -1] = 0.0
    lbg.append(c_lo.ravel()); ubg.append(c_hi.ravel())
    # kinematic rows per point
    margin = lim.length_margin + opt.length_margin_extra
    lmin, lmax = act.length_min + margin, act.length_max - margin
    vmax, amax = opt.rate_safety * act.velocity_max, opt.rate_safety * act.acceleration_max
    d_min = opt.foot_clearance_radius
    if d_min is None:
        d_min = sum(np.linalg.norm(leg.sole, axis=1).max() for leg in model.legs) + 0.02
    n_l, n_c = s.n_limits, s.n_corners
    row_lo = np.concatenate([np.full(12, lmin), np.full(12, -vmax), np.full(12, -amax), np.full(n_l, -inf),
                             np.full(n_c, -inf), [d_min**2], [0.0]])
    row_hi = np.concatenate([np.full(12, lmax), np.full(12, vmax), np.full(12, amax),
                             -opt.angle_margin * knots.angle_rows, np.full(n_c, inf), [inf],
                             [(opt.rate_safety * lim.hip_acceleration_max) ** 2]])
    point_swing = [{"foot1": 2, "foot2": 1}.get(support[k]) for k in range(n + 1)]
    if s.mid_rows:
        point_swing += [plan.phases[phase_of[k]].swing_foot for k in range(n)]
    k_lo = np.tile(row_lo, (len(point_swing), 1))
    k_hi = np.tile(row_hi, (len(point_swing), 1))
    corner0 = 36 + n_l
    half = n_c // 2
    ground, ramps, near = swing_ground(model, plan, terrain, times, phase_knots, fh, len(point_swing) > n + 1,
                                 margin=opt.sole_margin + TERRAIN_EDGE_MARGIN,
                                 lift_jerk=float(jerk_bounds(model, opt)[8]) if opt.jerk_limits else np.inf)
    for i, f in enumerate(point_swing):
        if f is not None:  # (at lift-off and touch-down the sole is on the ground)
            on_ground = i <= n and f in fh[i]
            if on_ground:  # (its pose is the foothold's; on a terrain its corners follow the patch)
                k_lo[i, corner0 + (f - 1) * half : corner0 + f * half] = 0.0 if terrain.is_flat else -inf
            else:
                # (on a terrain the margin closes towards the footholds, where the foot arrives
                # at rest on the ground: within a few tens of ms no jerk-bounded motion is more
                # than a fraction of a millimetre above it)
                margin = opt.sole_margin if terrain.is_flat else opt.sole_margin * min(1.0, near[i] / SOLE_MARGIN_TAPER) ** 3
                k_lo[i, corner0 + (f - 1) * half : corner0 + f * half] = ground[i, :half] + margin
    # pyramid rows near lift-off and touch-down
    y_lo = np.full((n + 1, 8), -inf)
    for p_idx, ph in enumerate(plan.phases):
        f = ph.swing_foot
        if f is None:
            continue
        k0, k1 = phase_knots[p_idx]
        ks = list(range(k0, k1 + 1))
        k_mid = ks[len(ks) // 2]
        k_lo[k_mid, corner0 + (f - 1) * half : corner0 + f * half] = ground[k_mid, :half] + lim.swing_clearance
        n_edge = max(1, len(ks) // 4)
        for kks, ref in ((ks[1 : 1 + n_edge], fh[k0][f]), (ks[-1 - n_edge : -1], fh[k1][f])):
            x, y, z = ref[0:3]
            for kk in kks:
                y_lo[kk, 4 * (f - 1) : 4 * f] = [z - x, z + x, z - y, z + y]
    for kk, f, bounds in ramps:  # (before a climb, after a descent: terrain_bounds.swing_ground)
        y_lo[kk, 4 * (f - 1) : 4 * f] = np.maximum(y_lo[kk, 4 * (f - 1) : 4 * f], bounds)
    lbg += [k_lo[: n + 1].ravel(), k_lo[n + 1 :, s.mid_rows].ravel()]
    ubg += [k_hi[: n + 1].ravel(), k_hi[n + 1 :, s.mid_rows].ravel()]
    if opt.leg_separation is None:
        lbg.append(np.full(18 * (n + 1), -inf)); ubg.append(np.full(18 * (n + 1), inf))
    else:
        sep = opt.leg_separation
        lbg.append(np.tile(np.r_[np.full(9, -inf), np.full(9, sep)], n + 1))
        ubg.append(np.tile(np.r_[np.full(9, -sep), np.full(9, inf)], n + 1))
    lbg.append(y_lo.ravel()); ubg.append(np.full(8 * (n + 1), inf))
    problem = StepProblem(
        plan=plan, options=opt, structure=s, times=times, steps=steps, support=support,
        lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg), p=p, x0=np.zeros(s.n_w),
        index={"phase_of": phase_of, "footholds": fh, "phase_knots": phase_knots, "loaded": loaded,
               "hip_height": hip_target},
    )
    assert len(problem.lbg) == s.n_g, (len(problem.lbg), s.n_g)
    problem.x0 = initial_guess(model, problem)
    return problem


def _phase_target(model: RobotModel, phase, footholds) -> np.ndarray:
    """Global FRI target at the end of a double-support phase, world x-y."""
    targets = {f: sole_geometry(model, f, footholds[f])[2] for f in (1, 2)}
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
    keys_t, keys_c = [0.0], [pose_coords(plan.start.hip)]
    t_end = 0.0
    for ph in plan.phases:
        t_end += ph.duration
        if ph.hip_end is not None:
            keys_t.append(t_end)
            keys_c.append(pose_coords(ph.hip_end))
    if keys_t[-1] < times[-1] - 1e-9:
        keys_t.append(times[-1])
        keys_c.append(pose_coords(plan.goal.hip))
    for k in range(n):
        i = min(int(np.searchsorted(keys_t, times[k], side="right")) - 1, len(keys_t) - 2)
        s = smoothstep(np.clip((times[k] - keys_t[i]) / (keys_t[i + 1] - keys_t[i]), 0.0, 1.0))
        coords[k, 0:6] = keys_c[i] + s * (keys_c[i + 1] - keys_c[i])
        coords[k, 2] = problem.index["hip_height"][k] if 0 < k < n - 1 else coords[k, 2]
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
                coords[k, 6 * f : 6 * f + 6] = a + smoothstep(s) * (b - a)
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
    # the weight shared by the standing feet
    wrench = np.zeros((n, NW))
    weight = model.total_mass * model.gravity
    for k in range(n):
        for f in problem.index["loaded"][k]:
            wrench[k, 6 * (f - 1) + 2] = weight / len(problem.index["loaded"][k])
    # the separating plane: through the midpoint of the two legs' joint centroids, normal
    # along the line between them
    from planner.casadi_tools import BatchFunction

    kin_out = BatchFunction(problem.structure.knots.kinematic)(x[:, :18], x[:, 18:36], x[:, 36:54])
    joints = np.asarray(kin_out["joint_points"]).reshape(n, 18, 3)
    c1, c2 = joints[:, :9].mean(axis=1), joints[:, 9:].mean(axis=1)
    normal = (c2 - c1) / np.linalg.norm(c2 - c1, axis=1, keepdims=True)
    theta = np.arctan2(normal[:, 1], normal[:, 0])
    phi = np.arcsin(np.clip(normal[:, 2], -1.0, 1.0))
    offset = np.einsum("ij,ij->i", normal, 0.5 * (c1 + c2))
    w = problem.pack(x, np.zeros((n, NT)), jerk, wrench, separation=np.column_stack([theta, phi, offset]))
    return np.clip(w, problem.lbx, problem.ubx)
