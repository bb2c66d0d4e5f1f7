"""A human-readable kinematics report of one robot state (the ``centaurob kinematics`` command).

Lengths, joint angles, margins to every limit, the screw singularity indicator, the scaled
condition number, velocity-ellipsoid axes and the forward-kinematics solutions of both legs.
Angles are printed in degrees and lengths in millimetres for reading; everything is computed
in SI by :class:`planner.kinematics.robot.RobotKinematics`.
"""

from __future__ import annotations

import numpy as np

from planner.kinematics import limits, measures
from planner.kinematics.robot import ACTUATOR_NAMES, RobotKinematics
from planner.model import RobotModel

__all__ = ["kinematics_report"]


def _fk_lines(model: RobotModel, kin: RobotKinematics, pos: dict[str, np.ndarray]) -> list[str]:
    from planner.kinematics.forward import forward_all

    lines = []
    rot_h = pos["body_rotation"][0, 0]
    p_h = pos["body_origin"][0, 0]
    for i, leg in enumerate(model.legs):
        lengths = pos["length"][0, 6 * i : 6 * i + 6]
        sols = forward_all(leg.hip_joints_in_hip, leg.foot_joints_in_foot, lengths)
        true_p = rot_h.T @ (pos["body_origin"][0, 1 + i] - p_h)
        true_r = rot_h.T @ pos["body_rotation"][0, 1 + i]
        errs = [
            max(np.linalg.norm(t[:3, 3] - true_p), np.linalg.norm(t[:3, :3] - true_r)) for t in sols
        ]
        below = sum(1 for t in sols if t[2, 3] < 0)
        lines.append(
            f"  leg {leg.id}: {len(sols)} real assembly modes ({below} below the hip plane); "
            f"the actual pose is solution {int(np.argmin(errs)) + 1} "
            f"(error {min(errs):.1e})" if sols else f"  leg {leg.id}: no assembly"
        )
        for n, t in enumerate(sols, 1):
            lines.append(
                f"    {n:2d}: foot origin in {{H}} [mm] "
                + " ".join(f"{1e3 * c:9.2f}" for c in t[:3, 3])
            )
    return lines


def kinematics_report(model: RobotModel, pose: np.ndarray, kin: RobotKinematics | None = None) -> str:
    """Text report of one state.

    Parameters
    ----------
    model
        Robot description.
    pose
        (21,) state (see :mod:`planner.kinematics.robot`).
    kin
        Kinematics object to reuse (built when None).

    Returns
    -------
    str
    """
    kin = kin or RobotKinematics(model)
    pose = np.asarray(pose, float)[None, :]
    pos = kin.positions(pose)
    mg = limits.margins(model, pos, singularity_min=model.limits.singularity_min)
    jac = kin.leg_jacobian_in_hip(pose)
    _, leg_len = measures.leg_geometry(pos, model)
    kappa = measures.condition_numbers(jac, leg_len)[0]
    ell_t, ell_r = measures.velocity_ellipsoids(jac)
    deg = np.degrees
    af = dict(zip(limits.AF_LABELS, mg.get("cardan_af_curve", np.full((1, 4), np.inf))[0]))
    out = [f"CENTAUROB kinematics report, model '{model.name}' ({model.sha256[:12]})", ""]
    names = ("hip", "foot1", "foot2")
    for b, name in enumerate(names):
        p = pose[0, 7 * b : 7 * b + 3]
        q = pose[0, 7 * b + 3 : 7 * b + 7]
        out.append(f"{name:6s} p = [{p[0]:+.4f} {p[1]:+.4f} {p[2]:+.4f}] m   q = {np.round(q, 5).tolist()}")
    out += ["", "Actuators (length range "
            f"{1e3 * model.actuator.length_min:.0f}-{1e3 * model.actuator.length_max:.0f} mm, "
            "Cardan |alpha|+|beta| <= "
            f"{deg(model.limits.cardan_sum_max):.1f} deg)",
            " limb  length  len_cmd  margin | alpha   beta  sum-margin  A/F-margin | gamma_x  DCJ-margin",
            "        [mm]    [mm]    [mm]   | [deg]  [deg]    [deg]       [deg]    |  [deg]     [deg]"]
    for j, name in enumerate(ACTUATOR_NAMES):
        lm = min(mg["length_min"][0, j], mg["length_max"][0, j])
        afm = af.get(name)
        afs = f"{deg(afm):9.2f}" if afm is not None and np.isfinite(afm) else "        -"
        out.append(
            f"  {name}  {1e3 * pos['length'][0, j]:7.2f} {1e3 * pos['length_cmd'][0, j]:7.2f} "
            f"{1e3 * lm:7.2f}  | {deg(pos['cardan_alpha'][0, j]):6.2f} {deg(pos['cardan_beta'][0, j]):6.2f}"
            f"   {deg(mg['cardan_sum'][0, j]):7.2f}   {afs}  | {deg(pos['shaft_gamma_x'][0, j]):7.2f}"
            f"   {deg(mg['dcj_section'][0, j]):7.2f}"
        )
    out += ["", f"Double-Cardan joints (flare >= {deg(model.limits.flare_min):.2f} deg)",
            "  DCJ   gamma_y  gamma_z   flare  flare-margin  [deg]"]
    for k, name in enumerate(limits.DCJ_LABELS):
        out.append(
            f"  {name:4s} {deg(pos['dcj_gamma_y'][0, k]):8.2f} {deg(pos['dcj_gamma_z'][0, k]):8.2f} "
            f"{deg(pos['flare'][0, k]):7.2f} {deg(mg['flare'][0, k]):10.2f}"
        )
    out += ["", "Legs"]
    for i, leg in enumerate(model.legs):
        out.append(
            f"  leg {leg.id}: I_s = {pos['singularity_indicator'][0, i]:+.3f} m "
            f"(planner bound {model.limits.singularity_min:.2f} m), det J = "
            f"{np.linalg.det(jac[0, i]):+.3e}, condition number {kappa[i]:.2f} "
            f"(rotation columns / {leg_len[0, i]:.3f} m)"
        )
        out.append(
            "         velocity-ellipsoid semi-axes per unit joint-rate norm: translation "
            + " ".join(f"{a:.3f}" for a in ell_t.axes[0, i])
            + " m/s, rotation "
            + " ".join(f"{a:.3f}" for a in ell_r.axes[0, i])
            + " rad/s"
        )
    violations = limits.check(model, pos)
    out += ["", f"Limits: {'all hold' if not violations else f'{len(violations)} violated'}"]
    out += [f"  {v}" for v in violations]
    out += ["", "Forward kinematics (all real assembly modes from the six lengths)"]
    out += _fk_lines(model, kin, pos)
    return "\n".join(out)
