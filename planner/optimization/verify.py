"""Dense verification of an optimized step on the output time grid.

The optimizer imposes its constraints at knots (and kinematic ones at midpoints); this module
samples the exact piecewise-cubic platform trajectories at ``rate_hz`` and measures every
limit with the numeric model: actuator lengths, rates, accelerations, joint ranges, flare,
singularity indicator, the distance between the two legs' limbs, actuator forces with
friction (single support: the unique forces; double support: the ``qp`` load split at every
sample), the FRI against its support polygon and the swing sole above the ground. A plan
passes only if every sample does.

Jerk is measured from the delivered motion: the actuators' and the hip's accelerations at
consecutive samples, differenced over the sample interval (:func:`sample_jerk`). On a grid of
at least :data:`MIN_CHECK_HZ` this is the jerk of the motion between the samples to within
its variation over one interval; on a coarse grid it is an average, so callers that check a
plan for delivery sample it at :func:`check_rate` (a multiple of the output rate, at least
:data:`MIN_CHECK_HZ`), where every output sample is a check sample. The jerk bounds
(``actuator.jerk_max``, ``limits.hip_jerk_max``) are enforced when the model gives them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner import stability as st
from planner.casadi_tools import BatchFunction
from planner.dynamics import InverseDynamics
from planner.kinematics import limits
from planner.kinematics.clearance import LIMB_CLEARANCE, leg_distance
from planner.kinematics.robot import ACTUATOR_NAMES, RobotKinematics
from planner.optimization.stage import platform_map
from planner.optimization.transcription import StepProblem, state_at
from planner.stability.load_split import LoadSplitInfeasible

__all__ = ["DenseTrajectory", "Verification", "sample", "verify", "sample_jerk", "check_rate", "MIN_CHECK_HZ"]

_PLATFORM_MAP = BatchFunction(platform_map())

#: least rate of a dense check for delivery [Hz]: its jerk is that of the motion, not an
#: average over a coarse output interval (issue 18: a plan's safety must not depend on its
#: output rate)
MIN_CHECK_HZ = 1000.0


def check_rate(rate_hz: float, least_hz: float = MIN_CHECK_HZ) -> float:
    """The rate of the internal check grid for output rate ``rate_hz`` [Hz]: the smallest
    integer multiple of ``rate_hz`` that is at least ``least_hz``, so that every output
    sample ``k / rate_hz`` is also a check sample."""
    if rate_hz <= 0.0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    return float(rate_hz) * max(1, int(np.ceil(least_hz / float(rate_hz) - 1e-9)))


def sample_jerk(t: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """Jerk on each sample interval from accelerations at the samples.

    Parameters
    ----------
    t
        (M,) sample times [s], increasing.
    accel
        (M, ...) accelerations at the samples [m/s^2].

    Returns
    -------
    np.ndarray
        (M, ...): ``(a[i+1] - a[i]) / (t[i+1] - t[i])`` [m/s^3] at sample ``i`` (the last
        sample takes the last interval's); zero for a single sample.
    """
    t = np.asarray(t, float)
    accel = np.asarray(accel, float)
    if len(t) < 2:
        return np.zeros_like(accel)
    dt = np.diff(t).reshape((-1,) + (1,) * (accel.ndim - 1))
    j = np.diff(accel, axis=0) / np.maximum(dt, 1e-12)
    return np.concatenate([j, j[-1:]], axis=0)


@dataclass
class DenseTrajectory:
    """Platform trajectories sampled on a uniform grid.

    Attributes
    ----------
    t
        (M,) times [s].
    coords
        (M, 54) optimizer coordinates (``[p, rpy]`` per platform and derivatives).
    pose, twist, accel
        (M, 21), (M, 18), (M, 18) in the layout of :mod:`planner.kinematics.robot`.
    support
        (M,) ``both``, ``foot1`` or ``foot2``.
    phase
        (M,) phase index.
    """

    t: np.ndarray
    coords: np.ndarray
    pose: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    support: np.ndarray
    phase: np.ndarray


def sample(problem: StepProblem, w: np.ndarray, rate_hz: float) -> DenseTrajectory:
    """Sample a solution at ``rate_hz`` (the last sample is the final knot)."""
    x, _, j = problem.unpack(w)
    times = problem.times
    total = times[-1]
    t = np.arange(0.0, total + 1e-9, 1.0 / rate_hz)
    if total - t[-1] > 1e-9:
        t = np.append(t, total)
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    coords = state_at(x[k], j[k], t - times[k])
    out = _PLATFORM_MAP(coords[:, :18], coords[:, 18:36], coords[:, 36:54])
    phase_of = np.asarray(problem.index["phase_of"])[k]
    support = np.array([problem.plan.phases[p].support for p in phase_of])
    # the instants of lift-off and touch-down belong to the single-support phase
    return DenseTrajectory(t=t, coords=coords, pose=out["pose"], twist=out["twist"],
                           accel=out["accel"], support=support, phase=phase_of)


@dataclass
class Verification:
    """Dense check of a trajectory.

    Attributes
    ----------
    ok
        Every limit holds at every sample.
    violations
        Human-readable list (limit, limb or platform, time, value, bound).
    first
        ``(limit, where, time, value, bound)`` of the first violation, or None.
    checks
        The plan schema's ``checks`` record.
    force, force_friction
        (M, 12) [N].
    fri, fri_local, gcom, margin, polygons
        Stability record per sample.
    positions
        Kinematic outputs per sample.
    length_rate, length_accel
        (M, 12).
    length_jerk
        (M, 12) actuator jerk [m/s^3] (:func:`sample_jerk`).
    hip_jerk
        (M,) norm of the hip's linear jerk [m/s^3].
    """

    ok: bool
    violations: list[str]
    first: tuple | None
    checks: dict
    force: np.ndarray
    force_friction: np.ndarray
    fri: np.ndarray
    fri_local: list
    gcom: np.ndarray
    margin: np.ndarray
    polygons: list
    positions: dict = field(repr=False, default_factory=dict)
    length_rate: np.ndarray | None = None
    length_accel: np.ndarray | None = None
    length_jerk: np.ndarray | None = None
    hip_jerk: np.ndarray | None = None


def verify(kin: RobotKinematics, idm: InverseDynamics, traj: DenseTrajectory,
           length_margin: float = 0.0, fri_margin: float = 0.0, load_split: str = "qp") -> Verification:
    """Measure every limit on every sample (see the module docstring).

    Parameters
    ----------
    kin, idm
        Numeric model.
    traj
        Sampled trajectory.
    length_margin, fri_margin
        Margins the check demands [m] (0: the physical limits).
    load_split
        The double-support split of the actuator forces: ``qp`` (both local FRIs inside their
        soles by ``fri_margin``, friction pyramids, least effort) or ``source`` (the source's
        rule (7.21)-(7.23), :func:`planner.stability.split_source`; it imposes no contact
        condition, so a foot it would have to pull on the ground is reported as
        ``vertical_load``).
    """
    if load_split not in ("qp", "source"):
        raise ValueError(f"load_split '{load_split}' (qp, source)")
    model = kin.model
    act = model.actuator
    lim = model.limits
    m = len(traj.t)
    pos = kin.positions(traj.pose)
    mot = kin.motion(traj.pose, traj.twist, traj.accel)
    rate, lacc = mot["length_rate"], mot["length_accel"]
    found: list[tuple] = []

    def report(limit, where, idx, value, bound):
        found.append((limit, where, float(traj.t[idx]), float(value), float(bound)))

    for v in limits.check(model, pos, length_margin=length_margin):
        report(v.quantity, v.limb, v.sample, v.value, v.bound)
    for name, arr, bound in (("velocity", rate, act.velocity_max), ("acceleration", lacc, act.acceleration_max)):
        bad = np.argwhere(np.abs(arr) > bound * (1 + 1e-6))
        for s_, c_ in bad[:50]:
            report(name, ACTUATOR_NAMES[c_], s_, arr[s_, c_], bound)
    # the hip: passengers' comfort bounds
    hip = traj.coords
    tol = 1 + 1e-6
    for s_ in np.flatnonzero(np.abs(hip[:, 3:5]).max(axis=1) > lim.hip_tilt_max * tol)[:20]:
        report("hip_tilt", "hip", s_, np.abs(hip[s_, 3:5]).max(), lim.hip_tilt_max)
    for s_ in np.flatnonzero(np.abs(traj.twist[:, 5]) > lim.hip_yaw_rate_max * tol)[:20]:
        report("hip_yaw_rate", "hip", s_, traj.twist[s_, 5], lim.hip_yaw_rate_max)
    a_hip = np.linalg.norm(traj.accel[:, 0:3], axis=1)
    for s_ in np.flatnonzero(a_hip > lim.hip_acceleration_max * tol)[:20]:
        report("hip_acceleration", "hip", s_, a_hip[s_], lim.hip_acceleration_max)
    # jerk from the delivered accelerations (the passenger: no drastic changes, 7.4.5)
    ljerk = sample_jerk(traj.t, lacc)
    hip_jerk = np.linalg.norm(sample_jerk(traj.t, traj.accel[:, 0:3]), axis=1)
    jerk_max = getattr(act, "jerk_max", None)
    if jerk_max is not None:
        for s_, c_ in np.argwhere(np.abs(ljerk) > jerk_max * tol)[:50]:
            report("jerk", ACTUATOR_NAMES[c_], s_, ljerk[s_, c_], jerk_max)
    hip_jerk_max = getattr(lim, "hip_jerk_max", None)
    if hip_jerk_max is not None:
        for s_ in np.flatnonzero(hip_jerk > hip_jerk_max * tol)[:20]:
            report("hip_jerk", "hip", s_, hip_jerk[s_], hip_jerk_max)
    # the two legs apart
    leg_gap = leg_distance(pos)
    for s_ in np.flatnonzero(leg_gap < LIMB_CLEARANCE)[:20]:
        report("leg_collision", "limbs", s_, leg_gap[s_], LIMB_CLEARANCE)
    force = np.zeros((m, 12))
    fric = idm.friction(rate)
    fri = np.full((m, 2), np.nan)
    fri_local: list = [[None, None] for _ in range(m)]
    margin = np.full(m, np.nan)
    polygons: list = [None] * m
    contacts = st.foot_contacts(model, pos)
    for sup in ("foot1", "foot2", "both"):
        rows = np.flatnonzero(traj.support == sup)
        if rows.size == 0:
            continue
        zero_feet = traj.twist.copy()[rows], traj.accel.copy()[rows]
        if sup == "both":
            for f in (1, 2):
                zero_feet[0][:, 6 * f : 6 * f + 6] = 0.0
                zero_feet[1][:, 6 * f : 6 * f + 6] = 0.0
            ds = idm.double_support(traj.pose[rows], *zero_feet)
            sub = st.FootContacts(contacts.origin[rows], contacts.sole_height[rows],
                                  (contacts.polygon[0][rows], contacts.polygon[1][rows]),
                                  contacts.target[rows], contacts.foot_mass, contacts.foot_com[rows])
            if load_split == "source":
                tau = st.split_source(ds, sub, model.gravity)
            else:
                try:
                    tau = st.split_qp(ds, sub, model, fri_margin=fri_margin, fz_min=1.0)
                except LoadSplitInfeasible as exc:
                    report("fri_margin", "double support", rows[exc.details["sample"]], -1.0, fri_margin)
                    tau = np.einsum("nij,nj->ni", np.linalg.pinv(ds.A), ds.b)
            force[rows] = tau
            w = ds.ground_wrenches(tau)
            if load_split == "source":
                for i in range(2):
                    for k_ in np.flatnonzero(w[:, i, 2] < 0.0)[:20]:
                        report("vertical_load", f"foot{i + 1}", rows[k_], w[k_, i, 2], 0.0)
            zero = np.zeros((len(rows), 3))
            w_sum = sum(st.transport_wrench(w[:, i], sub.origin[:, i], zero) for i in range(2))
            fri[rows] = st.fri_from_wrench(w_sum, zero, sub.sole_height.mean(axis=1))
            for i in range(2):
                loc = st.fri_from_wrench(w[:, i], sub.origin[:, i], sub.sole_height[:, i])
                for r_, p_ in zip(rows, loc):
                    fri_local[r_][i] = p_.tolist()
            # standing feet: one support polygon (the hull of both soles) per stance
            hulls, which = st.support_hulls(np.concatenate([contacts.polygon[0][rows], contacts.polygon[1][rows]], 1))
            for g, hull in enumerate(hulls):
                members = rows[which == g]
                margin[members] = st.polygon_margin(fri[members], hull)
                for r_ in members:
                    polygons[r_] = hull
        else:
            stance = int(sup[-1])
            ss = idm.single_support(traj.pose[rows], *_zero_stance(traj, rows, stance), stance=stance)
            force[rows] = ss.force
            o = contacts.origin[rows, stance - 1]
            fri[rows] = st.fri_from_wrench(ss.ground_wrench, o, contacts.sole_height[rows, stance - 1])
            poly = contacts.polygon[stance - 1][rows]
            margin[rows] = st.polygon_margin(fri[rows], poly)
            for j, (r_, p_) in enumerate(zip(rows, fri[rows])):
                fri_local[r_][stance - 1] = p_.tolist()
                polygons[r_] = poly[j]
            swing = 3 - stance
            sole_z = _sole_lowest(model, pos, rows, swing)
            for r_, z in zip(rows, sole_z):
                if z < -1e-6:
                    report("sole_above_ground", f"foot{swing}", r_, z, 0.0)
    force_friction = force + fric
    for s_, c_ in np.argwhere(np.abs(force_friction) > act.force_max * (1 + 1e-6))[:50]:
        report("force", ACTUATOR_NAMES[c_], s_, force_friction[s_, c_], act.force_max)
    for s_ in np.flatnonzero(~(margin >= fri_margin - 1e-9))[:50]:
        report("fri_margin", "support polygon", s_, margin[s_], fri_margin)
    masses = np.array([b[0] for b in kin.body_mass_data()])
    gc = st.gcom(pos["body_com"], masses)
    mg = limits.margins(model, pos)
    joint_ok = all(np.all(mg[k] >= 0) for k in ("cardan_sum", "dcj_section", "flare")) and (
        "cardan_af_curve" not in mg or np.all(mg["cardan_af_curve"] >= 0))
    found.sort(key=lambda f: f[2])
    checks = {
        "ok": not found,
        "min_length_margin": float(min(mg["length_min"].min(), mg["length_max"].min())),
        "max_abs_velocity": float(np.abs(rate).max()),
        "max_abs_force": float(np.abs(force_friction).max()),
        "min_singularity_indicator": float(limits.singularity_distance(pos).min()),
        "min_flare_angle": float(pos["flare"].min()),
        "min_fri_margin": float(np.nanmin(margin)),
        "joint_ranges_ok": bool(joint_ok),
        "min_leg_distance": float(leg_gap.min()),
        "max_abs_acceleration": float(np.abs(lacc).max()),
        "max_hip_acceleration": float(a_hip.max()),
        "max_abs_jerk": float(np.abs(ljerk).max()),
        "max_hip_jerk": float(hip_jerk.max()),
    }
    text = [f"{f[0]} ({f[1]}) at t = {f[2]:.3f} s: {f[3]:.6g} vs bound {f[4]:.6g}" for f in found]
    return Verification(ok=not found, violations=text, first=found[0] if found else None,
                        checks=checks, force=force, force_friction=force_friction, fri=fri,
                        fri_local=fri_local, gcom=gc, margin=margin, polygons=polygons,
                        positions=pos, length_rate=rate, length_accel=lacc, length_jerk=ljerk,
                        hip_jerk=hip_jerk)


def _zero_stance(traj: DenseTrajectory, rows: np.ndarray, stance: int):
    twist, accel = traj.twist[rows].copy(), traj.accel[rows].copy()
    twist[:, 6 * stance : 6 * stance + 6] = 0.0
    accel[:, 6 * stance : 6 * stance + 6] = 0.0
    return twist, accel


def _sole_lowest(model, pos: dict, rows: np.ndarray, foot: int) -> np.ndarray:
    """Height of the lowest sole corner of a foot [m], from the kinematics' body frames."""
    leg = model.legs[foot - 1]
    origin = pos["body_origin"][rows, foot]
    rot = pos["body_rotation"][rows, foot]
    local = np.column_stack([leg.sole, np.full(len(leg.sole), -leg.sole_offset)])
    return (origin[:, 2][:, None] + np.einsum("nj,kj->nk", rot[:, 2, :], local)).min(axis=1)
