"""Contacts and balance (7.3)-(7.9): the ground wrench on every standing foot, and the FRI.

In single support the stance foot carries the whole gravito-inertial wrench; in double
support a load split (:func:`planner.stability.split_qp` or the source's rule
:func:`planner.stability.split_source`) divides it. Every standing foot's wrench is then
judged in its own contact frame: ``vertical_load`` (at least :data:`CONTACT_FZ_MIN`),
``friction`` (inside the cone of ``friction_mu``), ``fri_margin`` (its CoP in its sole; in
double support also the FRI in the support polygon of coplanar level soles) and
``yaw_torque`` (the contact-wrench cone of the rectangular sole, :func:`yaw_torque_bounds`,
evaluated here in its closed form: the split and the optimizer impose it as rows).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner import stability as st
from planner.checks.collisions import PART_SAMPLES
from planner.checks.findings import Report
from planner.checks.loads import double_support, single_support
from planner.model import RobotModel
from planner.stability.load_split import LoadSplitInfeasible
from planner.trajectory.dense import DenseTrajectory

__all__ = ["CONTACT_FZ_MIN", "SupportRecord", "support_record", "contact_violations", "yaw_torque_bounds",
           "local_cop"]

#: smallest vertical load of a standing foot [N]: a foot the ground does not press is not a
#: contact (the double-support split of the check imposes the same)
CONTACT_FZ_MIN = 1.0


@dataclass
class SupportRecord:
    """Forces and the stability record of every sample (M samples).

    Attributes
    ----------
    force
        (M, 12) actuator forces without friction [N].
    fri
        (M, 2) the FRI [m]: in the stance sole in single support, in the plane of coplanar
        level soles in double support (NaN on other double supports).
    fri_local
        Per sample, per foot, the local FRI ``[x, y]`` [m] or None where the foot does not stand.
    margin
        (M,) the FRI's distance inside its support polygon [m] (the smaller CoP margin where
        no global FRI exists).
    cop_margin, friction_margin, yaw_margin
        (M, 2) per standing foot, NaN elsewhere (:class:`planner.trajectory.verification.Verification`).
    polygons
        Per sample, the support polygon (k, 2) [m] or None.
    """

    force: np.ndarray
    fri: np.ndarray
    fri_local: list
    margin: np.ndarray
    cop_margin: np.ndarray
    friction_margin: np.ndarray
    polygons: list
    yaw_margin: np.ndarray | None = None


def support_record(model: RobotModel, gen: dict[str, np.ndarray], traj: DenseTrajectory,
                   pos: dict[str, np.ndarray], report: Report, load_split: str = "qp",
                   fri_margin: float = 0.0) -> SupportRecord:
    """The actuator forces of every sample and each standing foot's contact, reporting every
    contact condition broken (the module docstring lists them).

    Parameters
    ----------
    model
        Robot description.
    gen
        :meth:`planner.dynamics.InverseDynamics.generalized` of the samples (standing feet
        held at rest).
    traj, pos
        The samples and their kinematic outputs.
    report
        Called once per violation.
    load_split
        ``qp`` or ``source`` (:func:`planner.checks.verify`).
    fri_margin
        The margin [m] the local FRIs (and the split) keep inside their soles.
    """
    m = len(traj.t)
    mu = model.limits.friction_mu
    rec = SupportRecord(force=np.zeros((m, 12)), fri=np.full((m, 2), np.nan), fri_local=[[None, None] for _ in range(m)],
                        margin=np.full(m, np.nan), cop_margin=np.full((m, 2), np.nan),
                        friction_margin=np.full((m, 2), np.nan), polygons=[None] * m,
                        yaw_margin=np.full((m, 2), np.nan))
    contacts = st.foot_contacts(model, pos)
    for sup in ("foot1", "foot2", "both"):
        every = np.flatnonzero(traj.support == sup)
        # (in parts of PART_SAMPLES samples: the contacts and splits of a long motion's 1 kHz
        # grid would otherwise take hundreds of MB at a time)
        for rows in np.array_split(every, max(1, -(-every.size // PART_SAMPLES))):
            if rows.size == 0:
                continue
            sub = contacts.take(rows)
            if sup != "both":
                stance = int(sup[-1])
                ss = single_support(gen, rows, stance)
                rec.force[rows] = ss.force
                rec.fri[rows], cop = local_cop(ss.ground_wrench, sub, stance - 1)
                poly = sub.polygon[stance - 1]
                rec.margin[rows] = st.polygon_margin(cop, poly)
                rec.cop_margin[rows, stance - 1] = rec.margin[rows]
                rec.friction_margin[rows, stance - 1] = _friction_margin(ss.ground_wrench, sub, stance - 1, mu)
                for j, (r_, p_) in enumerate(zip(rows, rec.fri[rows])):
                    rec.fri_local[r_][stance - 1] = p_.tolist()
                    rec.polygons[r_] = poly[j]
                # (the FRI in the stance sole is the support polygon's margin, checked by the caller)
                rec.yaw_margin[rows, stance - 1] = contact_violations(model, stance, rows, ss.ground_wrench, pos, sub,
                                                                      None, fri_margin, report, yaw=True)
                continue
            ds = double_support(gen, rows)
            split_failed = False
            if load_split == "source":
                tau = st.split_source(ds, sub, model.gravity)
            else:
                try:
                    tau = st.split_qp(ds, sub, model, fri_margin=fri_margin, fz_min=CONTACT_FZ_MIN)
                except LoadSplitInfeasible as exc:
                    # no split keeps the feet's contacts: the condition the QP names (the stand-in
                    # forces below are not checked against the contacts)
                    report(*_split_condition(exc.details.get("condition", "")), rows[exc.details["sample"]], -1.0,
                           fri_margin)
                    tau = np.einsum("nij,nj->ni", np.linalg.pinv(ds.A), ds.b)
                    split_failed = True
            rec.force[rows] = tau
            w = ds.ground_wrenches(tau)
            zero = np.zeros((len(rows), 3))
            w_sum = sum(st.transport_wrench(w[:, i], sub.origin[:, i], zero) for i in range(2))
            # the global FRI (7.20) lives in the plane both soles stand on: level feet at one
            # height; on other contacts each foot's own CoP in its sole is the criterion (the
            # split keeps both inside, which is the Minkowski sum of their cones)
            coplanar = sub.level & (np.ptp(sub.sole_height, axis=1) <= 1e-9)
            rec.fri[rows] = np.where(coplanar[:, None], st.fri_from_wrench(w_sum, zero, sub.sole_height.mean(axis=1)),
                                     np.nan)
            local_margins = np.full((len(rows), 2), np.inf)
            for i in range(2):
                loc, cop = local_cop(w[:, i], sub, i)
                for r_, p_ in zip(rows, loc):
                    rec.fri_local[r_][i] = p_.tolist()
                local_margins[:, i] = st.polygon_margin(cop, sub.polygon[i])
                rec.cop_margin[rows, i] = local_margins[:, i]
                rec.friction_margin[rows, i] = _friction_margin(w[:, i], sub, i, mu)
                if not split_failed:
                    rec.yaw_margin[rows, i] = contact_violations(model, i + 1, rows, w[:, i], pos, sub, cop, fri_margin,
                                                                 report, yaw=True)
            # standing feet on one plane: one support polygon (the hull of both soles) per stance
            level_rows = rows[coplanar]
            if level_rows.size:
                hulls, which = st.support_hulls(np.concatenate([contacts.polygon[0][level_rows],
                                                                contacts.polygon[1][level_rows]], 1))
                for g, hull in enumerate(hulls):
                    members = level_rows[which == g]
                    rec.margin[members] = st.polygon_margin(rec.fri[members], hull)
                    for r_ in members:
                        rec.polygons[r_] = hull
            rec.margin[rows[~coplanar]] = local_margins[~coplanar].min(axis=1)
    return rec


def _friction_margin(wrench: np.ndarray, contacts, i: int, mu: float) -> np.ndarray:
    """(N,) ``mu - |f_t| / f_n`` of foot ``i``'s ground force (N, 6 wrench) in its contact
    frame (NaN without a positive normal load)."""
    force = wrench[:, :3]
    if not contacts.level:
        force = np.einsum("nji,nj->ni", contacts.frame[:, i], force)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(force[:, 2] > 0.0, mu - np.hypot(force[:, 0], force[:, 1]) / force[:, 2], np.nan)


def local_cop(wrench: np.ndarray, contacts, i: int) -> tuple[np.ndarray, np.ndarray]:
    """The FRI of foot ``i`` (0 or 1) from its ground wrench (N, 6) about its origin: world
    x-y (N, 2) [m], and the same point in the coordinates of its contact's polygon (world x-y
    on a level sole, the contact frame's x-y on an inclined one)."""
    if contacts.level:
        loc = st.fri_from_wrench(wrench, contacts.origin[:, i], contacts.sole_height[:, i])
        return loc, loc
    frame, s_pt = contacts.frame[:, i], contacts.sole_point[:, i]
    cop, _ = st.cop_in_contact_frame(wrench, contacts.origin[:, i], s_pt, frame)
    # back to the world: the point of the sole plane with those in-frame coordinates
    depth = np.einsum("nji,nj->ni", frame, s_pt)[:, 2]
    world = np.einsum("nij,nj->ni", frame, np.column_stack([cop, depth]))
    return world[:, :2], cop


def _split_condition(condition: str) -> tuple[str, str]:
    """Limit and platform of the condition a load split could not meet (the labels of
    :func:`planner.stability.load_split.split_qp`)."""
    foot = "foot1" if condition.startswith("foot1") else "foot2" if condition.startswith("foot2") else "feet"
    if "yaw moment" in condition:  # (answered by a slower motion: less inertial yaw moment)
        return "yaw_torque", foot
    # (the retiming and the optimizer answer an FRI margin or a vertical load by moving the
    # FRI inwards; the other conditions are answered the same way)
    return ("vertical_load" if "vertical load" in condition else "fri_margin"), foot


def yaw_torque_bounds(wrench: np.ndarray, half_x: float, half_y: float, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on the yaw moment of a contact wrench on a rectangular sole.

    The contact-wrench cone of a rectangle with point contacts in friction pyramids at its
    corners (Caron, Pham and Nakamura, "Stability of surface contacts for humanoid robots",
    ICRA 2015, Prop. 1): ``tau_min <= tau_z <= tau_max`` with
    ``tau_min = -mu (X + Y) f_z + |Y f_x - mu tau_x| + |X f_y - mu tau_y|`` and
    ``tau_max = mu (X + Y) f_z - |Y f_x + mu tau_x| - |X f_y + mu tau_y|``.

    Parameters
    ----------
    wrench
        (N, 6) ``[f, tau]`` the ground applies, about the rectangle's centre on the sole
        plane, in the sole's axes [N, N m].
    half_x, half_y
        Half side lengths X, Y of the rectangle [m].
    mu
        Friction coefficient of the corner pyramids (``|f_x|, |f_y| <= mu f_z`` each).

    Returns
    -------
    tau_min, tau_max
        (N,) [N m].
    """
    fx, fy, fz, tx, ty = (wrench[:, k] for k in range(5))
    x, y = half_x, half_y
    lo = -mu * (x + y) * fz + np.abs(y * fx - mu * tx) + np.abs(x * fy - mu * ty)
    hi = mu * (x + y) * fz - np.abs(y * fx + mu * tx) - np.abs(x * fy + mu * ty)
    return lo, hi


def contact_violations(model: RobotModel, foot: int, rows: np.ndarray, wrench: np.ndarray,
                       pos: dict[str, np.ndarray], contacts, local_fri: np.ndarray | None, fri_margin: float,
                       report: Report, yaw: bool) -> np.ndarray | None:
    """Report the contact conditions a standing foot's ground wrench (N, 6) ``[f, n about the
    foot origin]`` breaks at the samples ``rows`` (``contacts`` are theirs): normal load,
    friction cone in the sole plane, the local FRI in its sole (when given, in the coordinates
    of ``contacts.polygon``) and, with ``yaw``, the yaw moment inside the contact-wrench cone
    of the sole (its corners in the pyramids inscribed in the friction cone,
    :func:`yaw_torque_bounds`). Returns, with ``yaw``, the yaw moment's distance (N,) inside
    its bounds [N m] (negative outside), else None."""
    name = f"foot{foot}"
    mu = model.limits.friction_mu
    force = wrench[:, :3]
    if not contacts.level:  # (the load and friction in the sole's own plane)
        force = np.einsum("nji,nj->ni", contacts.frame[:, foot - 1], force)
    fz = force[:, 2]
    for k in np.flatnonzero(~(fz >= CONTACT_FZ_MIN))[:20]:
        report("vertical_load", name, rows[k], fz[k], CONTACT_FZ_MIN)
    pressed = fz >= CONTACT_FZ_MIN
    tangential = np.hypot(force[:, 0], force[:, 1])
    # (the split's QP rows hold to its tolerance, about 1e-9 of the load)
    slack = 1e-7 * np.abs(fz) + 1e-9
    for k in np.flatnonzero(pressed & (tangential > mu * fz + slack))[:20]:
        report("friction", name, rows[k], tangential[k] / fz[k], mu)
    if local_fri is not None:
        m_loc = st.polygon_margin(local_fri, contacts.polygon[foot - 1])
        for k in np.flatnonzero(pressed & ~(m_loc >= fri_margin - 1e-6))[:20]:
            report("fri_margin", name, rows[k], m_loc[k], fri_margin)
    if not yaw:
        return None
    leg = model.legs[foot - 1]
    lo_xy, hi_xy = np.min(leg.sole, axis=0), np.max(leg.sole, axis=0)
    centre_xy, (half_x, half_y) = 0.5 * (lo_xy + hi_xy), 0.5 * (hi_xy - lo_xy)
    rot = pos["body_rotation"][rows, foot]
    origin = pos["body_origin"][rows, foot]
    centre = origin + np.einsum("nij,j->ni", rot, np.append(centre_xy, -leg.sole_offset))
    about = st.transport_wrench(wrench, origin, centre)
    local = np.concatenate([np.einsum("nji,nj->ni", rot, about[:, :3]), np.einsum("nji,nj->ni", rot, about[:, 3:])], 1)
    lo, hi = yaw_torque_bounds(local, half_x, half_y, mu / np.sqrt(2.0))
    tz = local[:, 5]
    # (the split's QP rows hold to its tolerance, scaled here by the cone's size)
    slack = 1e-7 * (half_x + half_y) * np.abs(local[:, 2]) + 1e-9
    for k in np.flatnonzero(pressed & ~((tz >= lo - slack) & (tz <= hi + slack)))[:20]:
        report("yaw_torque", name, rows[k], tz[k], hi[k] if tz[k] > hi[k] else lo[k])
    return np.minimum(tz - lo, hi - tz)
