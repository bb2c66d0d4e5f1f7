"""Limits along a fixed geometric path as linear constraints in ``(s'', s'^2)``.

Along a path ``c(s)`` traversed with ``s(t)``, every platform rate is ``c' s'`` and every
acceleration ``c' s'' + c'' s'^2``. The quantities the robot's limits bound are therefore

- actuator length rates ``l_dot = l_s s'`` (``l_s = dl/ds``): ``l_s^2 x <= v_max^2``;
- actuator accelerations ``l_ddot = l_s u + l_ss x`` (``u = s''``, ``x = s'^2``);
- the hip's linear acceleration (norm bound, here an inscribed 16-gon in the plane of its two
  coefficient vectors) and its yaw rate;
- actuator forces: the inverse dynamics (6.46)-(6.54) is linear in the platform accelerations
  and quadratic in their rates, so ``tau = A(s) u + B(s) x + C(s)``, obtained by evaluating the
  model's inverse dynamics three times per path point: at unit ``s''`` (rates zero), at unit
  ``s'^2`` (with the matching rates), and gravity only (at rest), minus the gravity part;
- the FRI in its support polygon, as ``f_z``-weighted rows linear in the ground wrench
  (7.8)-(7.9): stance foot in single support, global FRI in the hull of both soles in double
  support; vertical load positive and the friction pyramid.

So every limit is a row ``a(s) u + b(s) x + c(s) <= 0`` (the form of TOPP with ZMP
constraints), normalised to order one. Friction (6.55) is bounded conservatively: its sign is
that of ``l_s`` (``s' >= 0``), its Coulomb/static part by its largest value over all speeds,
and its viscous part ``b |l_s| s'`` by the tangent of the concave ``sqrt(x)`` at a reference
``x0`` (``s' <= (x + x0) / (2 sqrt(x0))``), exact at ``x = x0``.

In double support the forces are not unique (the load split chooses them); the rows use the
least-norm split as a proxy, and the dense check after the retiming (with the QP split)
decides.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from planner import stability as st
from planner.dynamics import InverseDynamics
from planner.dynamics.friction import friction_force
from planner.kinematics.robot import RobotKinematics
from planner.trajectory.coordinates import batch_platform_map

__all__ = ["PathRows", "PathTerms", "path_rows", "path_terms", "static_friction_bound"]

_HIP_SIDES = 16

@dataclass
class PathRows:
    """Constraint rows ``a u + b x + c <= 0`` at path points.

    Attributes
    ----------
    s
        (N+1,) path points.
    a, b, c
        (N+1, m) coefficients (dimensionless, each row scaled by its bound).
    labels
        (m,) limit of each row: ``velocity``, ``hip_yaw_rate``, ``acceleration``,
        ``hip_acceleration``, ``force``, ``fri_margin``, ``vertical_load``, ``friction``,
        ``path_speed``.
    support
        (N+1,) support label used at each point.
    force
        (3, N+1, 12) the rigid-body actuator forces as ``force[0] u + force[1] x + force[2]``
        [N] (double support: the least-norm split).
    """

    s: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    labels: np.ndarray
    support: np.ndarray
    force: np.ndarray

    def values(self, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Row values (N+1, m) for path accelerations ``u`` and squared speeds ``x`` (N+1,)."""
        return self.a * u[:, None] + self.b * x[:, None] + self.c


def static_friction_bound(idm: InverseDynamics) -> float:
    """Largest Coulomb-plus-breakaway part of the friction force over all speeds [N]:
    ``max_v (f(v) - b v)`` with the model's friction function (6.55)."""
    fr = idm.model.actuator.friction
    v = np.linspace(0.0, 50.0 * fr.smooth_velocity, 5001)
    return float(np.max(friction_force(fr, v) - fr.viscous * v))


def _cop_matrix(origin: np.ndarray, sole_height: np.ndarray) -> np.ndarray:
    """(N, 2, 6) ``P`` with ``f_z * FRI = P @ W`` for ground wrenches ``W = [f, n_origin]``
    on the plane ``z = sole_height`` (the numerators of (7.8)-(7.9); see
    :func:`planner.stability.fri_from_wrench`)."""
    n = len(origin)
    rz = origin[:, 2] - sole_height
    p = np.zeros((n, 2, 6))
    p[:, 0, 0], p[:, 0, 2], p[:, 0, 4] = -rz, origin[:, 0], -1.0
    p[:, 1, 1], p[:, 1, 2], p[:, 1, 3] = -rz, origin[:, 1], 1.0
    return p


class PolygonRows(NamedTuple):
    """The margin-free rows of :func:`_wrench_rows` on the ground wrench ``W``: FRI-in-polygon
    rows first (as many per point as the largest polygon has edges; unused ones always
    hold), then vertical load and the friction pyramid (filled in by :func:`_wrench_rows`)."""

    rows: np.ndarray  #: (N, k, 6) coefficients on W
    const: np.ndarray  #: (N, k) constants
    scale: np.ndarray  #: (k,) each row's scale [N or N m]
    n_poly: int  #: polygon rows per point


def _polygon_rows(cop: np.ndarray, polygons: list[np.ndarray], weight: float) -> PolygonRows:
    """:class:`PolygonRows` of support polygons ``polygons`` (N, each (k_i, 2) [m]) with the
    FRI numerators ``cop`` (:func:`_cop_matrix`) and the robot's weight [N]."""
    n = len(cop)
    n_poly = max(len(p) for p in polygons)
    rows = np.zeros((n, n_poly + 5, 6))
    const = np.zeros((n, n_poly + 5))
    scale = np.full(n_poly + 5, weight)
    scale[:n_poly] = 0.1 * weight  # f_z times 10 cm
    ez = np.array([0, 0, 1.0, 0, 0, 0])
    for i in range(n):
        poly = polygons[i]
        edges = np.roll(poly, -1, axis=0) - poly
        inward = np.stack([-edges[:, 1], edges[:, 0]], 1) / np.linalg.norm(edges, axis=1)[:, None]
        # inside:  m . (f_z FRI) - (m . v) f_z >= 0  (the margin is added by _wrench_rows)
        rows[i, : len(poly)] = -(inward @ cop[i] - (np.sum(inward * poly, axis=1))[:, None] * ez)
        const[i, len(poly) : n_poly] = -scale[len(poly) : n_poly]  # unused slots: always satisfied
    return PolygonRows(rows, const, scale, n_poly)


def _wrench_rows(wrenches: tuple[np.ndarray, np.ndarray, np.ndarray], geometry: PolygonRows, margin: float,
                 fz_min: float, mu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """FRI-in-polygon by ``margin``, vertical-load and friction-pyramid rows of wrenches
    ``W = W_u u + W_x x + W_g`` (each (N, 6)) on the polygon rows ``geometry`` of
    :func:`_polygon_rows`; returns (a, b, c) (N, k) and labels."""
    poly_rows, const, scale, n_poly = geometry
    rows = poly_rows.copy()
    const = const.copy()
    e = np.eye(6)
    used = poly_rows[:, :n_poly].any(axis=2)  # (unused slots stay empty)
    rows[:, :n_poly, 2] += margin * used  # inside by `margin`: ... - margin f_z >= 0
    mu_p = mu / np.sqrt(2.0)
    rows[:, n_poly] = -e[2]
    const[:, n_poly] = fz_min
    for j, r in enumerate((e[0] - mu_p * e[2], -e[0] - mu_p * e[2], e[1] - mu_p * e[2], -e[1] - mu_p * e[2])):
        rows[:, n_poly + 1 + j] = r
    w_u, w_x, w_g = wrenches
    a = np.einsum("nkj,nj->nk", rows, w_u) / scale
    b = np.einsum("nkj,nj->nk", rows, w_x) / scale
    c = (np.einsum("nkj,nj->nk", rows, w_g) + const) / scale
    labels = ["fri_margin"] * n_poly + ["vertical_load"] + ["friction"] * 4
    return a, b, c, labels


@dataclass
class PathTerms:
    """The model along a path, per unit path acceleration ``u`` and squared speed ``x``
    (what :func:`path_rows` needs that does not depend on its limits and margins).

    Attributes
    ----------
    s, support
        (N+1,) path points [s] and support labels.
    length_rate
        (N+1, 12) ``dl/ds`` [m per unit s].
    length_accel_u, length_accel_x
        (N+1, 12) actuator accelerations per unit ``u`` and per unit ``x`` [m/s^2].
    hip_yaw_rate
        (N+1,) hip yaw rate per unit ``s'`` [rad/s].
    hip_accel
        (N+1, 3, 2) the hip's linear acceleration per unit ``u`` and ``x`` [m/s^2].
    force
        (3, N+1, 12) rigid-body actuator forces ``force[0] u + force[1] x + force[2]`` [N].
    wrench
        (3, N+1, 6) the ground wrench the FRI rows bound, in the same form [N, N m].
    polygons
        Rows of the support polygons (:class:`PolygonRows`).
    """

    s: np.ndarray
    support: np.ndarray
    length_rate: np.ndarray
    length_accel_u: np.ndarray
    length_accel_x: np.ndarray
    hip_yaw_rate: np.ndarray
    hip_accel: np.ndarray
    force: np.ndarray
    wrench: np.ndarray
    polygons: PolygonRows


def path_terms(kin: RobotKinematics, idm: InverseDynamics, path, s: np.ndarray, support: np.ndarray) -> PathTerms:
    """The model's evaluations along a path that :func:`path_rows` turns into rows.

    Parameters
    ----------
    kin, idm
        The numeric model.
    path
        A segment whose own time is the path parameter (``path.coords(s)``).
    s
        (N+1,) path points [s of the path's own clock].
    support
        (N+1,) ``both``/``foot1``/``foot2`` at each point.

    Returns
    -------
    PathTerms
        Actuator rates and accelerations, the hip's yaw rate and acceleration, the inverse
        dynamics (6.46)-(6.54) at unit ``s''``, unit ``s'^2`` and at rest (the least-norm
        split in double support), the ground wrench the FRI rows bound (7.8)-(7.9) and the
        support polygons, at every point.
    """
    model = kin.model
    weight = model.total_mass * model.gravity
    s = np.asarray(s, float)
    support = np.asarray(support)
    n = len(s)
    row = path.coords(s)
    c, c1, c2 = row[:, :18], row[:, 18:36], row[:, 36:54]
    z = np.zeros((n, 18))
    pm = batch_platform_map()
    pose = pm(c, z, z)["pose"]
    tw1 = pm(c, c1, z)["twist"]  # twist per unit s'
    acc_u = pm(c, z, c1)["accel"]  # acceleration per unit s''
    acc_x = pm(c, c1, c2)["accel"]  # acceleration per unit s'^2
    l_s = kin.motion(pose, tw1, z)["length_rate"]
    la_u = kin.motion(pose, z, acc_u)["length_accel"]
    la_x = kin.motion(pose, tw1, acc_x)["length_accel"]
    # forces and ground wrenches, affine in (u, x)
    tau = np.zeros((3, n, 12))  # u, x, gravity
    wrench = np.zeros((3, n, 6))
    pos = kin.positions(pose)
    contacts = st.foot_contacts(model, pos)
    cop = np.zeros((n, 2, 6))
    polygons: list = [None] * n
    for sup in ("foot1", "foot2", "both"):
        rows = np.flatnonzero(support == sup)
        if rows.size == 0:
            continue
        args = [(z[rows], z[rows]), (z[rows], acc_u[rows]), (tw1[rows], acc_x[rows])]
        if sup == "both":
            zero3 = np.zeros((len(rows), 3))
            out = []
            for tw, ac in args:
                tw, ac = tw.copy(), ac.copy()
                tw[:, 6:], ac[:, 6:] = 0.0, 0.0
                ds = idm.double_support(pose[rows], tw, ac)
                t_ = np.einsum("nij,nj->ni", np.linalg.pinv(ds.A), ds.b)
                w = ds.ground_wrenches(t_)
                w_sum = sum(st.transport_wrench(w[:, i], contacts.origin[rows, i], zero3) for i in range(2))
                out.append((t_, w_sum))
            h = contacts.sole_height[rows].mean(axis=1)
            cop[rows] = _cop_matrix(np.zeros((len(rows), 3)), h)
            hulls, which = st.support_hulls(np.concatenate([contacts.polygon[0][rows], contacts.polygon[1][rows]], 1))
            for r_, g in zip(rows, which):
                polygons[r_] = hulls[g]
        else:
            stance = int(sup[-1])
            out = []
            for tw, ac in args:
                tw, ac = tw.copy(), ac.copy()
                cols = slice(6 * stance, 6 * stance + 6)
                tw[:, cols], ac[:, cols] = 0.0, 0.0
                ss = idm.single_support(pose[rows], tw, ac, stance=stance)
                out.append((ss.force, ss.ground_wrench))
            cop[rows] = _cop_matrix(contacts.origin[rows, stance - 1], contacts.sole_height[rows, stance - 1])
            for r_ in rows:
                polygons[r_] = contacts.polygon[stance - 1][r_]
        (t_g, w_g), (t_u, w_u), (t_x, w_x) = out
        tau[0, rows], tau[1, rows], tau[2, rows] = t_u - t_g, t_x - t_g, t_g
        wrench[0, rows], wrench[1, rows], wrench[2, rows] = w_u - w_g, w_x - w_g, w_g
    return PathTerms(s=s, support=support, length_rate=l_s, length_accel_u=la_u, length_accel_x=la_x,
                     hip_yaw_rate=tw1[:, 5], hip_accel=np.stack([acc_u[:, 0:3], acc_x[:, 0:3]], axis=2),
                     force=tau, wrench=wrench, polygons=_polygon_rows(cop, polygons, weight))


def path_rows(
    kin: RobotKinematics,
    idm: InverseDynamics,
    path,
    s: np.ndarray,
    support: np.ndarray,
    *,
    safety: float = 0.97,
    acceleration_safety: float | None = None,
    fri_margin: float | None = None,
    x_ref: np.ndarray | None = None,
    fz_min: float = 10.0,
    max_path_speed: float = 50.0,
    terms: PathTerms | None = None,
) -> PathRows:
    """Every rate-dependent limit at path points ``s`` (see the module docstring).

    Parameters
    ----------
    kin, idm
        The numeric model.
    path
        A segment whose own time is the path parameter: ``path.coords(s)`` gives
        ``[c, c', c'']`` (N+1, 54).
    s
        (N+1,) path points [s of the path's own clock].
    support
        (N+1,) ``both``/``foot1``/``foot2`` at each point.
    safety
        Fraction of the velocity, acceleration, force, hip-acceleration and yaw-rate limits
        imposed.
    acceleration_safety
        Fraction of the actuator-acceleration and hip-acceleration limits imposed (None:
        ``safety``).
    fri_margin
        FRI margin inside the polygon [m] (model's ``fri_margin`` when None).
    x_ref
        (N+1,) reference squared path speeds for the viscous-friction tangent (the
        velocity-limit curve when None).
    fz_min
        Smallest vertical load [N].
    max_path_speed
        Cap on ``s'`` (near the path's rest points the platforms barely move) [1].
    terms
        :func:`path_terms` of the same path, points and supports (computed when None): the
        model's evaluations, which do not depend on the other arguments.

    Returns
    -------
    PathRows
    """
    model = kin.model
    act = model.actuator
    lim = model.limits
    margin = lim.fri_margin if fri_margin is None else fri_margin
    if terms is None:
        terms = path_terms(kin, idm, path, s, support)
    elif (len(terms.s) != len(s) or not np.array_equal(terms.s, np.asarray(s, float))
          or not np.array_equal(terms.support, np.asarray(support))):
        raise ValueError("path_rows: terms of other path points or supports")
    s, n = terms.s, len(terms.s)
    l_s, la_u, la_x, tau, wrench = terms.length_rate, terms.length_accel_u, terms.length_accel_x, terms.force, terms.wrench
    acc_safety = safety if acceleration_safety is None else acceleration_safety
    vmax, fmax = safety * act.velocity_max, safety * act.force_max
    amax = acc_safety * act.acceleration_max
    blocks_a, blocks_b, blocks_c, labels = [], [], [], []

    def add(a, b, c_, label):
        blocks_a.append(a); blocks_b.append(b); blocks_c.append(c_)
        labels.extend([label] * a.shape[1])

    zero12 = np.zeros((n, 12))
    add(zero12, (l_s / vmax) ** 2, zero12 - 1.0, "velocity")
    yaw = terms.hip_yaw_rate[:, None] / (safety * lim.hip_yaw_rate_max)
    add(np.zeros((n, 1)), yaw**2, -np.ones((n, 1)), "hip_yaw_rate")
    add(la_u / amax, la_x / amax, zero12 - 1.0, "acceleration")
    add(-la_u / amax, -la_x / amax, zero12 - 1.0, "acceleration")
    # hip acceleration |G [u, x]| <= A: inscribed polygon in the plane of G's columns
    r_mat = np.linalg.qr(terms.hip_accel, mode="r")  # (n, 2, 2), |G z| = |R z|
    ang = 2 * np.pi * (np.arange(_HIP_SIDES) + 0.5) / _HIP_SIDES
    normals = np.stack([np.cos(ang), np.sin(ang)], 1)
    a_hip = acc_safety * lim.hip_acceleration_max * np.cos(np.pi / _HIP_SIDES)
    nr = np.einsum("kd,nde->nke", normals, r_mat) / a_hip
    add(nr[:, :, 0], nr[:, :, 1], -np.ones((n, _HIP_SIDES)), "hip_acceleration")
    # friction bound (conservative, see the module docstring)
    visc = act.friction.viscous
    f_s = static_friction_bound(idm)
    if x_ref is None:
        speed = np.abs(l_s).max(axis=1)
        x_ref = np.where(speed > 1e-12, (act.velocity_max / np.maximum(speed, 1e-12)) ** 2, max_path_speed**2)
    x0 = np.clip(np.asarray(x_ref, float), 1e-6, max_path_speed**2)[:, None]
    moving = np.abs(l_s) > 1e-12
    coef_x = visc * np.abs(l_s) / (2 * np.sqrt(x0))
    coef_c = f_s + visc * np.abs(l_s) * np.sqrt(x0) / 2
    pos_side = moving & (l_s > 0)
    neg_side = moving & (l_s < 0)
    add(tau[0] / fmax, (tau[1] + pos_side * coef_x) / fmax, (tau[2] + pos_side * coef_c) / fmax - 1.0, "force")
    add(-tau[0] / fmax, (-tau[1] + neg_side * coef_x) / fmax, (-tau[2] + neg_side * coef_c) / fmax - 1.0, "force")
    a_w, b_w, c_w, lab_w = _wrench_rows((wrench[0], wrench[1], wrench[2]), terms.polygons, margin, fz_min,
                                        lim.friction_mu)
    add(a_w, b_w, c_w, "")
    labels[-len(lab_w):] = lab_w
    add(np.zeros((n, 1)), np.full((n, 1), 1.0 / max_path_speed**2), -np.ones((n, 1)), "path_speed")
    return PathRows(s=s, a=np.hstack(blocks_a), b=np.hstack(blocks_b), c=np.hstack(blocks_c),
                    labels=np.array(labels), support=terms.support, force=tau)
