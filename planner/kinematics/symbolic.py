"""The kinematics of CENTAUROB, written once, symbolically, in CasADi (Ch. 4 of the source).

Everything the planner knows about positions and orientations of the 27 bodies comes from
:func:`robot_expressions`; velocities, accelerations and Jacobians are obtained from it by
algorithmic differentiation (see :mod:`planner.kinematics.robot`), never by a second
hand-written formula.

Conventions (model specification sections 1-3)
------------------------------------------------
- World {E}: z up; platform poses are (position of the frame origin, rotation matrix) in {E}.
- Limb j of leg i runs from its hip Cardan centre ``h_j`` to the centre ``f_k`` of the
  double-Cardan joint (DCJ) k of its pair: ``l_j = f_k - h_j``, ``e_j = l_j / |l_j|`` (4.9),
  (4.69).
- Cardan joint j: base frame ``C_j = R_H Rz(psi_j)``; sleeve ``R_sleeve = C_j Rx(alpha)
  Ry(beta)`` with ``e = R_sleeve [0, 0, -1]`` (4.32)-(4.36).
- DCJ k with ordered limb pair (p, s): common axis ``x_k = normalize(e_s x e_p)`` (4.17);
  shaft frame ``[x_k, x_k x e, -e]``. Equation (4.18) prints the middle column as
  ``e x x_k``, which makes a left-handed frame; we use the right-handed one. The two differ
  by the sign of y only, to which the shaft's mass data (c_y = 0, I_xy = I_yz = 0) is blind.
- DCJ angles in the base frame ``D_k`` (z = foot z, x = horizontal projection of the common
  axis at the nominal stance): gamma_z = asin(x_y), gamma_y = -atan(x_z / x_x) for the
  common axis (axes 2 and 1), and per shaft gamma_x (axis 3) with ``Ry(gamma_y) Rz(gamma_z)
  Rx(gamma_x) [0, 0, -1] = e`` (4.19)-(4.20); gamma_x is 0 for a limb along -z_D. (The
  source's (4.20) and (5.3) differ in the sign of gamma_x; this is (5.3)'s. The limits use
  |gamma_x| only.)
- Passive rotation (4.82)-(4.84): angle about e from the sleeve x axis to the shaft x axis,
  ``atan2(e . (x_sleeve x x_shaft), x_sleeve . x_shaft)``, minus its value at the nominal
  stance. A positive angle is taken to lengthen the actuator by ``angle * lead / (2 pi)``
  (right-handed screw), so the motor command is ``length_cmd = length - angle * lead / (2 pi)``.
- Screw singularity indicator I_s (5.4.1): signed distance from the common point of the three
  planes (hip joint p, hip joint s, foot joint k) to the plane of the foot joints, positive on
  the foot's +z side here; :class:`planner.kinematics.robot.RobotKinematics` flips the sign
  so that it is positive at the nominal stance (the safe side).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.model import DCJ_LIMBS, LIMB_DCJ, Leg, RobotModel

__all__ = [
    "skew",
    "quat_to_rotation",
    "perturbed_rotation",
    "limb_vectors",
    "LegExpressions",
    "RobotExpressions",
    "robot_expressions",
    "leg_expressions",
]

Expr = ca.SX


def skew(v: Expr) -> Expr:
    """Cross-product matrix of a 3-vector, ``skew(a) @ b == a x b``."""
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


def quat_to_rotation(q: Expr) -> Expr:
    """Rotation matrix of a quaternion ``[qx, qy, qz, qw]`` (scalar last), normalised first."""
    n = ca.sqrt(ca.sumsqr(q))
    x, y, z, w = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        ca.horzcat(2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        ca.horzcat(2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )


def perturbed_rotation(rotation: Expr, phi: Expr) -> Expr:
    """``exp(skew(phi)) @ rotation`` to second order in phi (world-frame perturbation).

    At ``phi = 0`` its value and its first and second derivatives equal those of the exact
    exponential, so with ``phi(t)`` such that ``phi = 0``, ``phi' = omega``, ``phi'' =
    omega_dot`` at the instant of interest, derivatives of anything built on it are exact
    velocities and accelerations (``omega`` world angular velocity).
    """
    s = skew(phi)
    return (ca.SX.eye(3) + s + 0.5 * (s @ s)) @ rotation


def _unit(v: Expr) -> Expr:
    return v / ca.sqrt(ca.sumsqr(v))


def limb_vectors(
    hip_p: Expr, hip_r: Expr, foot_p: Expr, foot_r: Expr, hip_joints: Expr, foot_joints: Expr
) -> tuple[list[Expr], list[Expr], list[Expr], list[Expr]]:
    """Hip joints, foot joints and limb vectors of one 6-3 leg (4.9)-(4.10).

    Parameters
    ----------
    hip_p, hip_r
        Hip frame origin (3,) and rotation (3, 3) in the reference frame.
    foot_p, foot_r
        Foot frame origin and rotation in the same reference frame.
    hip_joints
        Cardan centres of limbs A..F in the hip frame, (6, 3) [m].
    foot_joints
        DCJ centres BC, DE, FA in the foot frame, (3, 3) [m].

    Returns
    -------
    hip_points, foot_points, limbs, lengths
        Lists of 6 hip points, 3 foot points, 6 limb vectors (3-vectors, reference frame)
        and 6 lengths [m].
    """
    hip_points = [hip_p + hip_r @ hip_joints[j, :].T for j in range(6)]
    foot_points = [foot_p + foot_r @ foot_joints[k, :].T for k in range(3)]
    limbs = [foot_points[LIMB_DCJ[j]] - hip_points[j] for j in range(6)]
    lengths = [ca.sqrt(ca.sumsqr(l)) for l in limbs]
    return hip_points, foot_points, limbs, lengths


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class LegExpressions:
    """Symbolic kinematic quantities of one leg (world frame unless stated).

    Vectors are 3x1 SX; lists are per limb A..F (6) or per DCJ BC, DE, FA (3).
    """

    hip_points: list[Expr]
    foot_points: list[Expr]
    lengths: list[Expr]
    units: list[Expr]
    cardan_alpha: list[Expr]
    cardan_beta: list[Expr]
    sleeve_rotation: list[Expr]
    shaft_rotation: list[Expr]
    common_axes: list[Expr]
    dcj_gamma_y: list[Expr]
    dcj_gamma_z: list[Expr]
    shaft_gamma_x: list[Expr]
    flare: list[Expr]
    passive_raw: list[Expr]
    singularity_indicator: Expr
    singularity_numerator: Expr
    singularity_denominator: Expr
    foot_normal: Expr


def leg_expressions(
    model: RobotModel,
    leg: Leg,
    hip: tuple[Expr, Expr],
    foot: tuple[Expr, Expr],
    dcj_frames_in_foot: np.ndarray | None,
) -> LegExpressions:
    """Every position-level quantity of one leg for given hip and foot poses.

    Parameters
    ----------
    model
        Robot description (actuator data are not used here, only geometry).
    leg
        The leg.
    hip, foot
        ``(position (3,), rotation (3, 3))`` of {H} and {Fi} in {E}.
    dcj_frames_in_foot
        Base frames D_k of the three DCJs in {Fi}, (3, 3, 3) (columns x, y, z); None
        before they are known (then the DCJ angles are left out).

    Returns
    -------
    LegExpressions
    """
    hip_p, hip_r = hip
    foot_p, foot_r = foot
    hj = ca.DM(leg.hip_joints_in_hip)
    fj = ca.DM(leg.foot_joints_in_foot)
    hip_points, foot_points, limbs, lengths = limb_vectors(hip_p, hip_r, foot_p, foot_r, hj, fj)
    units = [limbs[j] / lengths[j] for j in range(6)]

    alpha, beta, sleeve_r = [], [], []
    for j in range(6):
        base = hip_r @ ca.DM(_rz(float(leg.cardan_yaw[j])))  # C_j in {E}
        ec = base.T @ units[j]  # e in the Cardan base frame
        cb = ca.sqrt(ec[1] ** 2 + ec[2] ** 2)  # cos(beta) >= 0   (4.35)
        beta.append(ca.atan2(-ec[0], cb))
        alpha.append(ca.atan2(ec[1], -ec[2]))
        # (4.36): columns of Rx(alpha) Ry(beta) from e, no trigonometry
        local = ca.vertcat(
            ca.horzcat(cb, 0, -ec[0]),
            ca.horzcat(-ec[1] * ec[0] / cb, -ec[2] / cb, -ec[1]),
            ca.horzcat(-ec[2] * ec[0] / cb, ec[1] / cb, -ec[2]),
        )
        sleeve_r.append(base @ local)

    common = []
    for p, s in DCJ_LIMBS:
        common.append(_unit(ca.cross(units[s], units[p])))  # (4.17)
    shaft_r = []
    for j in range(6):
        x = common[LIMB_DCJ[j]]
        e = units[j]
        shaft_r.append(ca.horzcat(x, ca.cross(x, e), -e))

    flare = []
    for p, s in DCJ_LIMBS:
        flare.append(ca.atan2(ca.norm_2(ca.cross(units[p], units[s])), ca.dot(units[p], units[s])))

    gamma_y, gamma_z, gamma_x = [], [], [None] * 6
    if dcj_frames_in_foot is not None:
        for k, (p, s) in enumerate(DCJ_LIMBS):
            dk = foot_r @ ca.DM(dcj_frames_in_foot[k])  # D_k in {E}
            u = dk.T @ common[k]  # common axis in D_k
            gamma_z.append(ca.asin(u[1]))
            gamma_y.append(ca.atan2(-u[2], u[0]))
            cz = ca.sqrt(u[0] ** 2 + u[2] ** 2)
            mz = ca.vertcat(-u[2] / cz, 0, u[0] / cz)  # Ry(gy) z
            my = ca.cross(mz, u)  # Ry(gy) Rz(gz) y
            for j in (p, s):
                ed = dk.T @ units[j]
                gamma_x[j] = ca.atan2(ca.dot(my, ed), -ca.dot(mz, ed))

    passive = []
    for j in range(6):
        xs = sleeve_r[j][:, 0]
        xt = shaft_r[j][:, 0]
        passive.append(ca.atan2(ca.dot(units[j], ca.cross(xs, xt)), ca.dot(xs, xt)))

    # screw singularity indicator (5.4.1)
    normals, offsets = [], []
    for k, (p, s) in enumerate(DCJ_LIMBS):
        n = ca.cross(hip_points[p] - foot_points[k], hip_points[s] - foot_points[k])
        normals.append(n)
        offsets.append(ca.dot(n, foot_points[k]))
    n1, n2, n3 = normals
    c23, c31, c12 = ca.cross(n2, n3), ca.cross(n3, n1), ca.cross(n1, n2)
    det = ca.dot(n1, c23)
    tri_local = np.cross(
        leg.foot_joints_in_foot[1] - leg.foot_joints_in_foot[0],
        leg.foot_joints_in_foot[2] - leg.foot_joints_in_foot[0],
    )
    orient = 1.0 if tri_local[2] >= 0 else -1.0
    nf = _unit(ca.cross(foot_points[1] - foot_points[0], foot_points[2] - foot_points[0])) * orient
    numerator = ca.dot(nf, offsets[0] * c23 + offsets[1] * c31 + offsets[2] * c12) - ca.dot(
        nf, foot_points[0]
    ) * det
    indicator = numerator / det

    return LegExpressions(
        hip_points=hip_points,
        foot_points=foot_points,
        lengths=lengths,
        units=units,
        cardan_alpha=alpha,
        cardan_beta=beta,
        sleeve_rotation=sleeve_r,
        shaft_rotation=shaft_r,
        common_axes=common,
        dcj_gamma_y=gamma_y,
        dcj_gamma_z=gamma_z,
        shaft_gamma_x=gamma_x,
        flare=flare,
        passive_raw=passive,
        singularity_indicator=indicator,
        singularity_numerator=numerator,
        singularity_denominator=det,
        foot_normal=nf,
    )


@dataclass
class RobotExpressions:
    """Symbolic kinematics of the whole robot: the two legs plus the platforms."""

    hip: tuple[Expr, Expr]
    feet: tuple[tuple[Expr, Expr], tuple[Expr, Expr]]
    legs: tuple[LegExpressions, LegExpressions]


def robot_expressions(
    model: RobotModel,
    hip: tuple[Expr, Expr],
    feet: tuple[tuple[Expr, Expr], tuple[Expr, Expr]],
    dcj_frames_in_foot: tuple[np.ndarray, np.ndarray] | None = None,
) -> RobotExpressions:
    """Kinematics of both legs for given platform poses (all in {E}).

    Parameters
    ----------
    model
        Robot description.
    hip
        ``(p, R)`` of {H}.
    feet
        ``((p1, R1), (p2, R2))`` of {F1} and {F2}.
    dcj_frames_in_foot
        DCJ base frames of each foot, (3, 3, 3) per leg, or None.

    Returns
    -------
    RobotExpressions
    """
    legs = tuple(
        leg_expressions(
            model, leg, hip, feet[i], None if dcj_frames_in_foot is None else dcj_frames_in_foot[i]
        )
        for i, leg in enumerate(model.legs)
    )
    return RobotExpressions(hip=hip, feet=feet, legs=legs)  # type: ignore[arg-type]
