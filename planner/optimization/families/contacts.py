"""Contacts: the ground wrench on each standing foot, in the frame of the plane its sole lies in.

Per standing foot and knot (linear in the wrench ``W``): the normal load at least ``fz_min``,
the friction pyramid (``friction_mu / sqrt 2`` along the contact frame's axes), the FRI
(CoP) of the sole plane (7.14) inside the sole polygon by ``fri_margin``, and the yaw moment
inside the sole rectangle's contact-wrench cone (:mod:`planner.stability.wrench_cone`, with
the same pyramid); the rows of a foot in the air get infinite bounds. In double support with
the ``fri_range`` objective, the FRI of both feet within ``r`` of the support's centre. The same function gives the cost's FRI
residuals (the FRI moment about its target).

The per-knot contact parameters, per foot: origin (3), ``rz`` (the origin's distance from the
sole plane), the polygon's inward normals (2 per edge) and offsets (1 per edge) in the
contact frame's x-y, the FRI target (2), the square root of its weight (1), the contact
frame (9, column-major; the identity on level ground); then, for the whole support: target
(2), sole height (1), weight (1), centre (2). :func:`foot_fields` and :data:`SUPPORT_FIELDS`
name them.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.model import RobotModel
from planner.optimization.families import Family, RowBlock, StepData, Symbols
from planner.optimization.stances import smoothstep, sole_geometry
from planner.stability.wrench_cone import sole_rectangle, yaw_rows
from planner.terrain import contact_frame
from planner.trajectory.coordinates import matrix_from_rpy

__all__ = ["Contacts", "contact_function", "contact_geometry", "foot_fields", "parameter_count", "sole_edges",
           "SUPPORT_FIELDS"]

#: the whole support's parameters after both feet's, in order, with their sizes
SUPPORT_FIELDS = {"target": 2, "z_sole": 1, "weight": 1, "centre": 2}


def _slices(fields: dict[str, int], start: int = 0) -> dict[str, slice]:
    out, at = {}, start
    for name, size in fields.items():
        out[name] = slice(at, at + size)
        at += size
    return out


def foot_fields(n_edges: int) -> dict[str, int]:
    """One foot's contact parameters, in order, with their sizes (module docstring)."""
    return {"origin": 3, "rz": 1, "normals": 2 * n_edges, "offsets": n_edges, "target": 2, "weight": 1, "frame": 9,
            "centre": 3, "axes": 9}


def sole_edges(model: RobotModel) -> int:
    """Edges of the larger sole polygon: each foot's parameters have room for that many."""
    return max(len(leg.sole) for leg in model.legs)


def parameter_count(n_edges: int) -> int:
    """Contact parameters of a knot: both feet's, then the whole support's."""
    return 2 * sum(foot_fields(n_edges).values()) + sum(SUPPORT_FIELDS.values())


def contact_function(n_edges: int, mu: float, rectangles: list[tuple[float, float]]) -> tuple[ca.Function, list[str], int]:
    """Contact rows and FRI residuals of one knot as a function of the scaled ground wrenches.

    Inputs ``W`` (12: ``[f, n]`` of foot 1 and 2 about their origins, world, / weight), ``r``
    (FRI range [m]) and the knot's contact parameters ``P`` (module docstring).

    Each foot's rows hold on its wrench in its contact frame about the sole point ``s = o -
    rz n``: ``f_l = R^T f``, ``n_l = R^T (n + rz n x f)``: normal load, the friction pyramid
    along the frame's axes, and the FRI (CoP) of the sole plane (7.14), ``(R^T o)_xy + (-n_l,y,
    n_l,x) / f_l,z``, inside the polygon: ``m . fri >= m . v + margin`` times ``f_l,z`` is
    linear in the wrench. On level ground (``R = I``) these are the world rows, FRI ``o_xy +
    (-n_y - rz f_x, n_x - rz f_y) / f_z``, exactly. The yaw rows hold on the wrench about the
    sole rectangle's centre ``c`` in the sole's axes ``A``: ``A^T f``, ``A^T (n + (o - c) x f)``;
    ``rectangles`` gives each foot's half side lengths (X, Y) [m].

    Returns
    -------
    (function, row names, number of parameters)
    """
    fields = foot_fields(n_edges)
    n_foot = sum(fields.values())
    n_p = parameter_count(n_edges)
    W, r, P = ca.SX.sym("W", 12), ca.SX.sym("r"), ca.SX.sym("P", n_p)
    rows, names, res = [], [], []
    f_sum, n_sum = 0, 0
    for f in (0, 1):
        q = {k: P[s] for k, s in _slices(fields, f * n_foot).items()}
        origin, rz = q["origin"], q["rz"]
        normals = ca.reshape(q["normals"], 2, n_edges)
        offsets, target, sw = q["offsets"], q["target"], q["weight"]
        rot = ca.reshape(q["frame"], 3, 3)
        fo, no = W[6 * f : 6 * f + 3], W[6 * f + 3 : 6 * f + 6]
        fl = rot.T @ fo
        nl = rot.T @ (no + rz * ca.cross(rot[:, 2], fo))
        ot = rot.T @ origin
        px = ot[0] * fl[2] - nl[1]  # f_z * FRI_x in the contact frame
        py = ot[1] * fl[2] + nl[0]
        rows += [fl[2], mu * fl[2] - fl[0], mu * fl[2] + fl[0], mu * fl[2] - fl[1], mu * fl[2] + fl[1]]
        rows += [normals[0, e] * px + normals[1, e] * py - offsets[e] * fo[2] for e in range(n_edges)]
        axes = ca.reshape(q["axes"], 3, 3)
        about_centre = ca.vertcat(axes.T @ fo, axes.T @ (no + ca.cross(origin - q["centre"], fo)))
        yaw = ca.mtimes(ca.DM(yaw_rows(*rectangles[f], mu)), about_centre)
        rows += [yaw[i] for i in range(yaw.shape[0])]
        names += ([f"foot{f + 1}_vertical_load"] + [f"foot{f + 1}_friction"] * 4 + [f"foot{f + 1}_fri_in_sole"] * n_edges
                  + [f"foot{f + 1}_yaw_torque"] * yaw.shape[0])
        arm = ca.vertcat(origin[0] - target[0], origin[1] - target[1], rz)
        res.append(sw * (no + ca.cross(arm, fo))[0:2])
        f_sum = f_sum + fo
        n_sum = n_sum + no + ca.cross(origin, fo)
    g = {k: P[s] for k, s in _slices(SUPPORT_FIELDS, 2 * n_foot).items()}
    tg = ca.vertcat(g["target"], g["z_sole"])
    res.append(g["weight"] * (n_sum - ca.cross(tg, f_sum))[0:2])
    ctr = ca.vertcat(g["centre"], g["z_sole"])
    m_c = n_sum - ca.cross(ctr, f_sum)
    # |FRI - centre| <= r  <=>  |m_c,xy| <= r f_z  (f_z > 0)
    rows.append(m_c[0] ** 2 + m_c[1] ** 2 - (r * f_sum[2]) ** 2)
    names.append("fri_range")
    fn = ca.Function("knot_contact", [W, r, P], [ca.vertcat(*rows), ca.vertcat(*res)],
                     ["W", "r", "P"], ["rows", "residuals"], {"cse": True})
    return fn, names, n_p


def contact_geometry(model: RobotModel, foot: int, coords: np.ndarray):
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


def _phase_target(model: RobotModel, phase, footholds) -> np.ndarray:
    """Global FRI target at the end of a double-support phase, world x-y."""
    targets = {f: sole_geometry(model, f, footholds[f])[2] for f in (1, 2)}
    if phase.fri_target in ("foot1", "foot2"):
        return targets[int(phase.fri_target[-1])]
    return 0.5 * (targets[1] + targets[2])


class Contacts(Family):
    name = "contacts"
    checked_by = frozenset({"fri_margin", "friction", "vertical_load", "yaw_torque"})

    def rows(self, sym: Symbols) -> list[RowBlock]:
        model = sym.model
        self.n_edges = sole_edges(model)
        mu = model.limits.friction_mu / np.sqrt(2.0)  # pyramid inside the friction cone
        rectangles = [sole_rectangle(leg.sole)[1:] for leg in model.legs]
        fn, self.names, self.n_params = contact_function(self.n_edges, mu, rectangles)
        n = sym.n_int
        rows, self.residuals = fn.map(n + 1)(sym.var["wrench"], ca.repmat(sym.var["r"], 1, n + 1), sym.par["contact"])
        return [RowBlock(rows, self.names, sym.knot_points)]

    def parameters(self, step: StepData) -> np.ndarray:
        """(N+1, n_params): each knot's contact parameters (module docstring)."""
        model, opt, n, n_e = step.model, step.options, step.n, self.n_edges
        fri_margin = model.limits.fri_margin if opt.fri_margin is None else opt.fri_margin
        fields = foot_fields(n_e)
        n_foot = sum(fields.values())
        pc = np.zeros((n + 1, self.n_params))
        global_prev = None
        for k in range(n + 1):
            sup = step.support[k]
            fh = step.footholds[k]
            for f in step.loaded[k]:
                c = fh[f]
                poly, inward, target, _, frame, rz = contact_geometry(model, f, c)
                sl = _slices(fields, (f - 1) * n_foot)
                q = pc[k]
                q[sl["origin"]], q[sl["rz"]] = c[0:3], rz
                q[sl["normals"].start : sl["normals"].start + 2 * len(poly)] = inward.ravel()  # (n_x, n_y) per edge
                q[sl["offsets"].start : sl["offsets"].start + len(poly)] = np.einsum("ij,ij->i", inward, poly) + fri_margin
                q[sl["target"]] = target
                q[sl["weight"]] = np.sqrt(opt.w_fri if sup != "both" else 0.1 * opt.w_fri)
                q[sl["frame"]] = frame.ravel(order="F")
                axes = matrix_from_rpy(c[3:6])
                rect_centre = sole_rectangle(model.legs[f - 1].sole)[0]
                q[sl["centre"]] = c[0:3] + axes @ np.append(rect_centre, -model.legs[f - 1].sole_offset)
                q[sl["axes"]] = axes.ravel(order="F")
            if sup == "both":
                p_idx = step.phase_of[min(k, n - 1)]
                k0, k1 = step.phase_knots[p_idx]
                tg = _phase_target(model, step.plan.phases[p_idx], fh)
                start_t = global_prev if global_prev is not None else tg
                t_now = start_t + smoothstep(min(1.0, (k - k0) / max(1, k1 - k0))) * (tg - start_t)
                if k == k1 or k == n:
                    global_prev = tg
                z_s = np.mean([sole_geometry(model, f, fh[f])[3] for f in (1, 2)])
                ctr = 0.5 * sum(sole_geometry(model, f, fh[f])[2] for f in (1, 2))
                sg = np.sqrt(opt.w_fri) if opt.objective == "track" else 0.0
                g = _slices(SUPPORT_FIELDS, 2 * n_foot)
                pc[k, g["target"]], pc[k, g["z_sole"]], pc[k, g["weight"]] = t_now[:2], z_s, sg
                pc[k, g["centre"]] = ctr[:2]
        return pc

    def bounds(self, step: StepData) -> tuple[np.ndarray, np.ndarray]:
        opt = step.options
        weight = step.model.total_mass * step.model.gravity
        names = np.array(self.names)
        lo, hi = np.full((step.n + 1, len(names)), -np.inf), np.full((step.n + 1, len(names)), np.inf)
        for k in range(step.n + 1):
            for f in step.loaded[k]:
                lo[k, np.char.startswith(names, f"foot{f}_")] = 0.0
                lo[k, names == f"foot{f}_vertical_load"] = opt.fz_min / weight
            if opt.objective == "fri_range" and step.support[k] == "both":
                hi[k, names == "fri_range"] = 0.0
        return lo.ravel(), hi.ravel()

    def tighten(self, options, model, limits: set[str]) -> bool:
        if "fri_margin" not in limits:
            return False
        options.fri_margin = (model.limits.fri_margin if options.fri_margin is None else options.fri_margin) + 0.005
        return True
