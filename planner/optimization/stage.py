"""Per-knot CasADi functions of the optimal-control problem, built from the one model.

The optimizer's platform coordinates are, per platform (hip, foot 1, foot 2), the position of
the frame origin and roll-pitch-yaw angles ``c = [p, rpy]`` (6) with their first and second
time derivatives (:mod:`planner.trajectory.coordinates`, whose
:func:`~planner.trajectory.coordinates.platform_map` turns them into the state layout of
:mod:`planner.kinematics.robot`: pose with quaternions, world twists, accelerations), and
:class:`KnotFunctions` evaluates, at one knot, everything the constraints and the cost need:
actuator lengths, rates and accelerations, the smooth joint limits, the generalized forces
``Q`` and the length Jacobian ``J`` of the virtual-work dynamics, and the sole corners.
These are a few functions of fixed signature, shared by every knot of every step (footholds
and polygons are parameters), so they are built (and, if asked, compiled) once.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.casadi_tools import compile_function
from planner.dynamics.friction import friction_force
from planner.kinematics.limits import smooth_limits
from planner.kinematics.robot import RobotKinematics
from planner.optimization.bounded import BoundedDict
from planner.trajectory.coordinates import platform_map

#: NLP structures kept per model (the most recently used; docs/service.md, *Memory*)
STRUCTURES_KEPT = 4

__all__ = ["KnotFunctions"]


class KnotFunctions:
    """The functions evaluated at every knot (and, for kinematics, at interior points).

    Parameters
    ----------
    kin
        Robot kinematics (the one symbolic model).
    compiled
        Compile to C and cache on disk (the knot functions at ``-O3``; the OCP's per-point
        rows and their Jacobians, see :meth:`point_functions`, at ``-O1``: the dynamics
        Jacobian is large, its first compilation takes minutes, later runs load the cached
        library).

    Attributes
    ----------
    kinematic
        ``(c, cd, cdd) -> (length 12, rate 12, accel 12, g_limits n_g, sole_z 2 x 4 corners,
        foot_xy 4)``; ``g_limits <= 0`` are the smooth joint limits (with the model's margins).
    dynamic
        ``(c, cd, cdd, tau) -> (J^T tau - Q (18,), rate 12)``: the virtual-work residual
        (6.46) over the three platforms' twist columns.
    n_limits
        Number of rows of ``g_limits``.
    limit_names
        Row labels of ``g_limits``.
    """

    def __init__(self, kin: RobotKinematics, compiled: bool = False) -> None:
        self.kin = kin
        model = kin.model
        pm = platform_map()
        c, cd, cdd = ca.SX.sym("c", 18), ca.SX.sym("cd", 18), ca.SX.sym("cdd", 18)
        pose, twist, accel = pm(c, cd, cdd)
        s = kin._sym
        ex = kin.expr
        pos = kin.position_outputs(ex)
        rate, lacc = kin.derivatives(pos["length"])
        from planner.kinematics.limits import dcj_boxes

        # paired two-sided rows (half the rows, the same set); the actuator lengths are rows of
        # their own with the planner's margins, so not repeated here
        limits = smooth_limits(model, pos, paired=True)
        limits.pop("length")
        boxes = dcj_boxes(model)
        #: smooth limits with the DCJ box that reaches furthest on axis 1 (turning)
        turning = smooth_limits(model, pos, dcj_box=max(boxes, key=lambda b: b[2]), paired=True)
        turning.pop("length")
        g_turn = ca.vertcat(*turning.values())
        self.limit_names = [f"{name}[{i}]" for name, g in limits.items() for i in range(g.numel())]
        #: 1 on rows that are angles [rad], 0 on the singularity rows [m]
        self.angle_rows = np.array([0.0 if n.startswith("singularity") else 1.0 for n in self.limit_names])
        g_lim = ca.vertcat(*limits.values())
        corners = []
        for i, leg in enumerate(model.legs):
            p_f, r_f = ex.feet[i]
            for v in leg.sole:
                corners.append((p_f + r_f @ ca.DM([v[0], v[1], -leg.sole_offset]))[2])
        foot_xy = ca.vertcat(ex.feet[0][0][:2], ex.feet[1][0][:2])
        # joint centres of both legs (6 hip, 3 foot points each, world): their convex hulls
        # contain the limbs, which keeps the legs apart when a plane separates the hulls
        joints = ca.vertcat(*[pt for leg in ex.legs for pt in (*leg.hip_points, *leg.foot_points)])
        outs = [pos["length"], rate, lacc, g_lim, ca.vertcat(*corners), foot_xy, g_turn, joints]
        outs = [kin.at_rest_point(o) for o in outs]
        inner = ca.Function("kin_inner", [s.pose, s.twist, s.accel], outs)
        kin_fn = ca.Function(
            "centaurob_knot_kinematic", [c, cd, cdd], inner(pose, twist, accel),
            ["c", "cd", "cdd"], ["length", "rate", "accel", "limits", "sole_z", "foot_xy", "limits_turn",
                                 "joint_points"],
            {"cse": True},
        )
        from planner.dynamics.generalized import GeneralizedForces

        gen = GeneralizedForces(kin).fn
        tau = ca.SX.sym("tau", 12)
        q_gen, j_flat, rate_d, _ = gen(pose, twist, accel)
        jac = ca.reshape(j_flat, 18, 12).T
        # virtual-work residual J^T tau - Q: zero on free platforms, minus the ground wrench
        # on standing ones
        dyn_fn = ca.Function(
            "centaurob_knot_dynamic", [c, cd, cdd, tau], [jac.T @ tau - q_gen, rate_d],
            ["c", "cd", "cdd", "tau"], ["residual", "rate"], {"cse": True},
        )
        self.n_limits = g_lim.numel()
        self.n_corners = len(corners)
        self._sx = (kin_fn, dyn_fn)  # symbolic originals, for derived functions
        if compiled:
            kin_fn = compile_function(kin_fn)
            dyn_fn = compile_function(dyn_fn)
        self.kinematic = kin_fn
        self.dynamic = dyn_fn
        self.platform_map = pm
        self.friction = lambda v: friction_force(model.actuator.friction, v, xp=ca)
        self.compiled = compiled
        self._points: dict = {}
        #: OCP structures built on these functions, by size (see transcription.build): the
        #: most recently used :data:`STRUCTURES_KEPT` (each 40-140 MB with its solvers)
        self.structures: dict = BoundedDict(STRUCTURES_KEPT)

    def point_functions(self, turn: bool = False) -> dict[str, ca.Function]:
        """Per-point constraint rows of the OCP with their Jacobians (built once, compiled to
        C when the knot functions are):

        - ``dynamics(z)`` with ``z = [x (54), tau / force_max (12), W / weight (12)]``: the
          scaled virtual-work rows ``(J^T tau - Q) / weight + [0; W]`` (18) and the force
          rows ``(tau + friction(l_dot)) / force_max`` (12); ``dynamics_jac(z)`` (30 x 78);
        - ``kinematics(x)``: lengths, rates, accelerations, smooth joint limits (the turning
          DCJ box if ``turn``), sole corner heights, squared distance of the feet, squared hip
          acceleration; ``kinematics_jac(x)``;
        - ``separation([x, theta, phi, d])``: signed distances [m] of the 18 joint centres
          (leg 1 then leg 2) to the plane of unit normal ``(cos theta cos phi, sin theta cos
          phi, sin phi)`` and offset ``d``; ``separation_jac``.
        """
        if turn in self._points:
            return self._points[turn]
        kin_sx, _ = self._sx
        xs = ca.SX.sym("x", 54)
        length, l_rate, l_acc, lim, sole_z, foot_xy, lim_turn, _ = kin_sx(xs[0:18], xs[18:36], xs[36:54])
        dist2 = (foot_xy[0] - foot_xy[2]) ** 2 + (foot_xy[1] - foot_xy[3]) ** 2
        kin = ca.vertcat(length, l_rate, l_acc, lim_turn if turn else lim, sole_z, dist2, ca.sumsqr(xs[36:39]))
        tag = "_turn" if turn else ""
        fns = {
            "kinematics": ca.Function(f"centaurob_point_kinematics{tag}", [xs], [kin], {"cse": True}),
            "kinematics_jac": ca.Function(f"centaurob_point_kinematics{tag}_jac", [xs], [ca.jacobian(kin, xs)]),
        }
        fns = {k: self._compiled(k, f) for k, f in fns.items()}
        fns.update(self._turn_free_functions())  # (the same for both: built and loaded once)
        self._points[turn] = fns
        return fns

    def _compiled(self, key: str, fn: ca.Function) -> ca.Function:
        """``fn`` compiled to C when the knot functions are (else ``fn``)."""
        if not self.compiled:
            return fn
        # the common-subexpression pass on the Jacobians takes seconds for 13% fewer
        # instructions: run only before their (minutes long, cached) compilation
        return compile_function(fn, flags=("-O1",), cse=key.endswith("_jac"))

    def _turn_free_functions(self) -> dict[str, ca.Function]:
        """The per-point functions of :meth:`point_functions` that do not depend on ``turn``:
        ``dynamics``, ``separation`` and their Jacobians (built once)."""
        if "turn_free" in self._points:
            return self._points["turn_free"]
        model = self.kin.model
        fmax = model.actuator.force_max
        weight = model.total_mass * model.gravity
        z = ca.SX.sym("z", 78)
        x, tau, wr = z[0:54], z[54:66], z[66:78]
        kin_sx, dyn_sx = self._sx
        resid, rate = dyn_sx(x[0:18], x[18:36], x[36:54], fmax * tau)
        dyn = ca.vertcat(resid / weight + ca.vertcat(ca.SX.zeros(6), wr), tau + self.friction(rate) / fmax)
        # signed distances of the joint centres to a plane (normal azimuth theta, elevation
        # phi, offset d): leg 1 on the negative side, leg 2 on the positive one (when the hip
        # stands over one foot the plane leans: no vertical one separates the legs then)
        zs = ca.SX.sym("zs", 57)
        pts = kin_sx(zs[0:18], zs[18:36], zs[36:54])[7]
        theta, phi, d = zs[54], zs[55], zs[56]
        normal = ca.vertcat(ca.cos(theta) * ca.cos(phi), ca.sin(theta) * ca.cos(phi), ca.sin(phi))
        sep = ca.vertcat(*[ca.dot(normal, pts[3 * i : 3 * i + 3]) - d for i in range(18)])
        fns = {
            "dynamics": ca.Function("centaurob_point_dynamics", [z], [dyn], {"cse": True}),
            "dynamics_jac": ca.Function("centaurob_point_dynamics_jac", [z], [ca.jacobian(dyn, z)]),
            "separation": ca.Function("centaurob_point_separation", [zs], [sep], {"cse": True}),
            "separation_jac": ca.Function("centaurob_point_separation_jac", [zs], [ca.jacobian(sep, zs)]),
        }
        self._points["turn_free"] = {k: self._compiled(k, f) for k, f in fns.items()}
        return self._points["turn_free"]
