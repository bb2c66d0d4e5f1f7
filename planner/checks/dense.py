"""The dense check: every limit on every sample of a motion (:func:`verify`).

One batched evaluation of the kinematics and of the generalized forces serves every
sample; the limits are measured by :mod:`planner.checks.motion`,
:mod:`~planner.checks.standing`, :mod:`~planner.checks.collisions` and
:mod:`~planner.checks.contacts`, and the leg workspace by :func:`planner.kinematics.limits.check`.
"""

from __future__ import annotations

import numpy as np

from planner import stability as st
from planner.checks.collisions import collision_violations
from planner.checks.contacts import support_record
from planner.checks.findings import Findings
from planner.checks.motion import RELATIVE_TOL, motion_violations
from planner.checks.standing import held, standing_violations
from planner.dynamics import InverseDynamics
from planner.kinematics import limits
from planner.kinematics.robot import ACTUATOR_NAMES, RobotKinematics
from planner.terrain import FLAT, Terrain
from planner.trajectory.dense import DenseTrajectory
from planner.trajectory.verification import Verification, fri_margin_short

__all__ = ["verify", "DenseChecker", "take"]


def verify(kin: RobotKinematics, idm: InverseDynamics, traj: DenseTrajectory,
           length_margin: float = 0.0, fri_margin: float = 0.0, load_split: str = "qp",
           singularity_min: float | None = None, screen: int = 1, terrain: Terrain | None = None) -> Verification:
    """Measure every limit on every sample (:mod:`planner.checks` lists them).

    Parameters
    ----------
    kin, idm
        Numeric model.
    traj
        Sampled trajectory; its ``support`` names the standing feet of each sample, which the
        check verifies (still, flat, on the ground) before it computes their loads.
    length_margin, fri_margin
        Margins the check demands [m] (0: the physical limits).
    load_split
        The double-support split of the actuator forces: ``qp`` (both local FRIs inside their
        soles by ``fri_margin``, friction pyramids, least effort) or ``source`` (the source's
        rule (7.21)-(7.23), :func:`planner.stability.split_source`; it imposes no contact
        condition, so its feet's loads, friction and local FRIs are checked like any other).
    singularity_min
        Least I_s [m] (5.4.1); the model's ``limits.singularity_min`` when None.
    screen
        With ``screen > 1``, every ``screen``-th sample (and the last) is checked first; if
        they break a limit, that check is the answer (a failing motion is judged at a fraction
        of the cost: a retiming's rejected attempts), else every sample is checked. The
        verdict is the same either way; a failing screened answer's arrays, ``checks`` and
        violations are those of the screening samples (``Verification.screened``). The
        clearance of a swing is left to the full check (its apex may fall between the
        screening samples).
    terrain
        The ground (flat at z = 0 when None): standing soles lie flat on it, swinging soles
        and the limbs stay above it, and each standing foot's contact is judged in its own
        sole plane (:func:`planner.stability.foot_contacts`).
    """
    if load_split not in ("qp", "source"):
        raise ValueError(f"load_split '{load_split}' (qp, source)")
    if screen > 1 and len(traj.t) > 2 * screen:
        rows = np.unique(np.r_[np.arange(0, len(traj.t), screen), len(traj.t) - 1])
        coarse = verify(kin, idm, take(traj, rows), length_margin=length_margin, fri_margin=fri_margin,
                        load_split=load_split, singularity_min=singularity_min, terrain=terrain)
        if any(r.limit != "swing_clearance" for r in coarse.records):
            coarse.screened = True
            return coarse
    model = kin.model
    act = model.actuator
    terrain = FLAT if terrain is None else terrain
    smin = model.limits.singularity_min if singularity_min is None else float(singularity_min)
    pos = kin.positions(traj.pose)
    # one evaluation of the generalized forces for every sample, the standing feet held at
    # rest (as standing_violations verifies they are): the actuators' rates and accelerations
    # come with it, and the supports' forces are solved from it
    held_twist, held_accel = held(traj)
    gen = idm.generalized(traj.pose, held_twist, held_accel)
    rate, lacc = gen["length_rate"], gen["length_accel"]
    report = Findings(traj.t)
    for v in limits.check(model, pos, singularity_min=smin, length_margin=length_margin, first=50):
        report(v.quantity, v.limb, v.sample, v.value, v.bound)
    motion = motion_violations(model, traj, rate, lacc, report)
    # the feet the support names must stand: still, flat, on the ground (what the forces
    # below assume when they hold them at rest)
    standing_violations(model, traj, pos, report, terrain)
    collisions = collision_violations(model, traj, pos, report, terrain)
    sup = support_record(model, gen, traj, pos, report, load_split=load_split, fri_margin=fri_margin)
    force_friction = sup.force + idm.friction(rate)
    for s_, c_ in np.argwhere(np.abs(force_friction) > act.force_max * (1 + RELATIVE_TOL))[:50]:
        report("force", ACTUATOR_NAMES[c_], s_, force_friction[s_, c_], act.force_max)
    for s_, where in fri_margin_short(sup.margin, traj.support, fri_margin):
        report("fri_margin", where, s_, sup.margin[s_], fri_margin)
    masses = np.array([b[0] for b in kin.body_mass_data()])
    gc = st.gcom(pos["body_com"], masses)
    mg = limits.margins(model, pos, smin)
    joint_ok = all(np.all(mg[k] >= 0) for k in ("cardan_sum", "dcj_section", "flare")) and (
        "cardan_af_curve" not in mg or np.all(mg["cardan_af_curve"] >= 0))
    found = report.in_time_order()
    checks = {
        "ok": not found,
        "min_length_margin": float(min(mg["length_min"].min(), mg["length_max"].min())),
        "max_abs_velocity": float(np.abs(rate).max()),
        "max_abs_force": float(np.abs(force_friction).max()),
        "min_singularity_indicator": float(limits.singularity_distance(pos).min()),
        "min_flare_angle": float(pos["flare"].min()),
        "min_fri_margin": float(np.nanmin(sup.margin)),
        "joint_ranges_ok": bool(joint_ok),
        "min_leg_distance": float(collisions["leg"].min()),
        "max_abs_acceleration": float(np.abs(lacc).max()),
        "max_hip_acceleration": float(motion.hip_acceleration.max()),
        "max_abs_jerk": float(np.abs(motion.length_jerk).max()),
        "max_hip_jerk": float(motion.hip_jerk.max()),
        "min_foot_distance": float(collisions["foot"].min()),
    }
    return Verification(ok=not found, violations=[str(f) for f in found], first=found[0] if found else None,
                        checks=checks, force=sup.force, force_friction=force_friction, fri=sup.fri,
                        fri_local=sup.fri_local, gcom=gc, margin=sup.margin, polygons=sup.polygons,
                        positions=pos, length_rate=rate, length_accel=lacc, length_jerk=motion.length_jerk,
                        hip_jerk=motion.hip_jerk, records=found, cop_margin=sup.cop_margin,
                        friction_margin=sup.friction_margin, yaw_margin=sup.yaw_margin)


def take(traj: DenseTrajectory, rows: np.ndarray) -> DenseTrajectory:
    """The samples ``rows`` of a trajectory."""
    return DenseTrajectory(t=traj.t[rows], coords=traj.coords[rows], pose=traj.pose[rows], twist=traj.twist[rows],
                           accel=traj.accel[rows], support=traj.support[rows], phase=traj.phase[rows])


class DenseChecker:
    """:func:`verify` bound to one numeric model: the
    :class:`planner.trajectory.verification.DenseCheck` the layer above hands to the step
    planner and the time laws, which never import this package.

    Parameters
    ----------
    kin, idm
        Numeric model (:class:`planner.kinematics.robot.RobotKinematics`,
        :class:`planner.dynamics.InverseDynamics`).
    """

    def __init__(self, kin: RobotKinematics, idm: InverseDynamics) -> None:
        self.kin, self.idm = kin, idm

    def __call__(self, traj: DenseTrajectory, *, length_margin: float = 0.0, fri_margin: float = 0.0,
                 load_split: str = "qp", singularity_min: float | None = None, screen: int = 1,
                 terrain: Terrain | None = None) -> Verification:
        """:func:`verify` of ``traj`` on this checker's model."""
        return verify(self.kin, self.idm, traj, length_margin=length_margin, fri_margin=fri_margin,
                      load_split=load_split, singularity_min=singularity_min, screen=screen, terrain=terrain)
