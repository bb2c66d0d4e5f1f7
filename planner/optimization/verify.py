"""Dense verification of a planned motion on a time grid: every limit on every sample.

The optimizer imposes its constraints at knots (and kinematic ones at midpoints); this module
samples the exact piecewise-cubic platform trajectories (:func:`sample`) and measures every
limit with the numeric model. Nothing the motion's labels say is taken for granted: a foot
labelled standing is shown to be standing before the forces are computed with it at rest.

Measured on every sample (the limit names of :class:`CheckViolation`):

- the legs' workspace (5.2): ``length``, ``cardan_sum``, ``cardan_af_curve`` (5.1),
  ``dcj_section`` (Table 5.1), ``flare``, and ``singularity_indicator`` against the model's
  ``singularity_min`` (5.4.1);
- actuator ``velocity``, ``acceleration``, ``jerk`` (when the model bounds it) and ``force``
  with friction (6.55); the hip's ``hip_tilt``, ``hip_yaw_rate``, ``hip_acceleration`` and
  ``hip_jerk`` (7.4.5);
- standing feet (a foot of the sample's support): ``foot_height`` (sole plane on the ground
  z = 0), ``foot_tilt`` (flat), ``foot_velocity`` (twist and acceleration zero) and
  ``foot_slip`` (the pose of the first sample of its stance kept);
- contacts (7.3)-(7.9), from the ground wrench on each standing foot (single support: the
  whole gravito-inertial wrench; double support: the ``qp`` or ``source`` split):
  ``vertical_load`` (at least :data:`CONTACT_FZ_MIN`), ``friction`` (inside the cone of
  ``friction_mu``), ``fri_margin`` (the FRI in its support polygon, and in double support
  each foot's local FRI in its own sole, named by its foot) and, in single support,
  ``yaw_torque`` (the contact-wrench cone of the rectangular sole, :func:`yaw_torque_bounds`);
- collisions (:mod:`planner.kinematics.clearance`): ``leg_collision`` (limbs of the two
  legs), ``limb_collision`` (limbs of one leg that share no joint), ``foot_collision`` (the
  feet's boxes), ``limb_foot_collision`` (a limb against the other leg's foot),
  ``limb_ground`` (limbs above the ground), ``sole_above_ground`` (the swinging sole's
  corners) and ``swing_clearance`` (the swinging sole reaches the model's ``swing_clearance``
  in the middle half of a swing from ground to ground, within :data:`SWING_CLEARANCE_TOL`).

Jerk is measured from the delivered motion: the actuators' and the hip's accelerations at
consecutive samples, differenced over the sample interval (:func:`sample_jerk`). On a grid of
at least :data:`MIN_CHECK_HZ` this is the jerk of the motion between the samples to within
its variation over one interval; on a coarse grid it is an average, so callers that check a
plan for delivery sample it at :func:`check_rate` (a multiple of the output rate, at least
:data:`MIN_CHECK_HZ`), where every output sample is a check sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from planner import stability as st
from planner.casadi_tools import BatchFunction
from planner.dynamics import InverseDynamics
from planner.dynamics.inverse import RCOND_MIN, DoubleSupportSystem, platform_columns
from planner.errors import SingularConfigurationError
from planner.kinematics import limits
from planner.kinematics import clearance
from planner.kinematics.clearance import LIMB_CLEARANCE
from planner.kinematics.robot import ACTUATOR_NAMES, RobotKinematics
from planner.optimization.transcription import StepProblem, state_at
from planner.stability.load_split import LoadSplitInfeasible
from planner.terrain import FLAT, Terrain, sample_points
from planner.trajectory.coordinates import platform_map
from planner.trajectory.dense import DenseTrajectory

__all__ = ["DenseTrajectory", "Verification", "CheckViolation", "sample", "verify", "sample_jerk", "check_rate",
           "standing_feet", "yaw_torque_bounds", "merge_checks", "JERK_CHECKS", "MIN_CHECK_HZ", "CONTACT_FZ_MIN", "STANDING_TOL",
           "SWING_CLEARANCE_TOL"]

_PLATFORM_MAP = BatchFunction(platform_map())

#: least rate of a dense check for delivery [Hz]: its jerk is that of the motion, not an
#: average over a coarse output interval (issue 18: a plan's safety must not depend on its
#: output rate)
MIN_CHECK_HZ = 1000.0

#: smallest vertical load of a standing foot [N]: a foot the ground does not press is not a
#: contact (the double-support split of the check imposes the same)
CONTACT_FZ_MIN = 1.0

#: how far a standing foot may be from standing exactly: ``height`` of its sole plane above
#: the ground [m], ``tilt`` (sine of the angle of its z axis from the vertical), ``velocity``
#: (largest twist component, m/s or rad/s), ``acceleration`` (m/s^2 or rad/s^2) and ``slip``
#: from the pose of its stance's first sample [m, rad]. A plan file rounds to 1e-9.
STANDING_TOL = {"height": 1e-6, "tilt": 1e-6, "velocity": 1e-6, "acceleration": 1e-5, "slip": 1e-6}

#: how far below the model's ``swing_clearance`` the swinging sole's highest point in the
#: middle half of its swing may stay [m]: the optimizer imposes the clearance at the mid-swing
#: knot only, and a grid of samples may miss the apex by a little
SWING_CLEARANCE_TOL = 1e-3

#: least distance between limbs of one leg that share no joint [m] (as between the legs)
WITHIN_LEG_CLEARANCE = LIMB_CLEARANCE
#: least separation of the two feet's boxes [m] (:func:`planner.kinematics.clearance.foot_box`
#: holds each foot with its sole and platform; they must not touch)
FOOT_CLEARANCE = 0.0
#: least height of a limb's axis above the ground [m]: its housing's radius
LIMB_GROUND_CLEARANCE = clearance.LIMB_RADIUS

#: names that are platforms in :attr:`CheckViolation.where` (the others name a limb, a DCJ, a
#: leg or a pair of limbs)
_PLATFORMS = ("hip", "foot1", "foot2", "feet")


def check_rate(rate_hz: float, least_hz: float = MIN_CHECK_HZ) -> float:
    """The rate of the internal check grid for output rate ``rate_hz`` [Hz]: the smallest
    integer multiple of ``rate_hz`` that is at least ``least_hz``, so that every output
    sample ``k / rate_hz`` is also a check sample."""
    if rate_hz <= 0.0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    return float(rate_hz) * max(1, int(np.ceil(least_hz / float(rate_hz) - 1e-9)))


#: the ``checks`` keys that only a fine grid measures (a difference of accelerations over a
#: coarse interval is their average)
JERK_CHECKS = ("max_abs_jerk", "max_hip_jerk")


def merge_checks(a: dict, b: dict, ok: bool = True) -> dict:
    """The ``checks`` record of two checks of one motion (e.g. the output samples and some
    keys of the internal grid): the smaller ``min_*`` and the larger ``max_*`` of each key
    either has, ``ok`` and ``joint_ranges_ok`` of both, and ``ok`` false unless ``ok``."""
    out = dict(a)
    out["ok"] = bool(out.get("ok", True) and ok)
    for key, value in b.items():
        if key not in out:
            out[key] = value
        elif key.startswith("min_"):
            out[key] = min(out[key], value)
        elif key.startswith("max_"):
            out[key] = max(out[key], value)
        else:
            out[key] = bool(out[key] and value)
    return out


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


class CheckViolation(NamedTuple):
    """One limit broken at one sample.

    Attributes
    ----------
    limit
        The limit's name (see the module docstring).
    where
        The limb (``1A``), DCJ (``1BC``), leg (``leg1``), pair of limbs (``1A-2C``) or the
        platform (``hip``, ``foot1``, ``foot2``, ``feet`` for both standing feet).
    time
        Time of the sample [s].
    value, bound
        The measured value and the bound it breaks (SI units of the limit).
    """

    limit: str
    where: str
    time: float
    value: float
    bound: float

    @property
    def platform(self) -> str | None:
        """The platform concerned, or None when a limb is."""
        return self.where if self.where in _PLATFORMS else None

    @property
    def limb(self) -> str | None:
        """The limb, DCJ, leg or pair of limbs concerned, or None when a platform is."""
        return None if self.where in _PLATFORMS else self.where

    def details(self) -> dict:
        """The ``details`` of an ``infeasible`` error (``centaurob.error/1``): ``limit``,
        ``limb`` or ``platform``, ``time``, ``value``, ``bound``."""
        key = "platform" if self.platform is not None else "limb"
        return {"limit": self.limit, key: self.where, "time": self.time, "value": self.value, "bound": self.bound}

    def __str__(self) -> str:
        return f"{self.limit} ({self.where}) at t = {self.time:.3f} s: {self.value:.6g} vs bound {self.bound:.6g}"


@dataclass
class Verification:
    """Dense check of a trajectory.

    Attributes
    ----------
    ok
        Every limit holds at every sample.
    violations
        Human-readable list (limit, limb or platform, time, value, bound), in time order.
    first
        The first violation (:class:`CheckViolation`, a ``(limit, where, time, value,
        bound)`` tuple), or None.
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
    records
        Every violation as a :class:`CheckViolation`, in time order.
    screened
        The answer of a screening check (``verify(..., screen=k)``): only every k-th sample
        was checked, and one of them failed.
    cop_margin, friction_margin
        (M, 2) per foot, where it stands: its CoP's distance inside its sole [m] (in its sole
        plane), and ``mu - |f_t| / f_n`` of its ground force in its contact frame; NaN where
        the foot does not stand.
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
    records: list[CheckViolation] = field(default_factory=list)
    screened: bool = False
    cop_margin: np.ndarray | None = None
    friction_margin: np.ndarray | None = None


def verify(kin: RobotKinematics, idm: InverseDynamics, traj: DenseTrajectory,
           length_margin: float = 0.0, fri_margin: float = 0.0, load_split: str = "qp",
           singularity_min: float | None = None, screen: int = 1, terrain: Terrain | None = None) -> Verification:
    """Measure every limit on every sample (see the module docstring).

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
        coarse = verify(kin, idm, _take(traj, rows), length_margin=length_margin, fri_margin=fri_margin,
                        load_split=load_split, singularity_min=singularity_min, terrain=terrain)
        if any(r.limit != "swing_clearance" for r in coarse.records):
            coarse.screened = True
            return coarse
    model = kin.model
    act = model.actuator
    lim = model.limits
    terrain = FLAT if terrain is None else terrain
    smin = lim.singularity_min if singularity_min is None else float(singularity_min)
    m = len(traj.t)
    pos = kin.positions(traj.pose)
    # one evaluation of the generalized forces for every sample, the standing feet held at
    # rest (as _standing_violations verifies they are): the actuators' rates and
    # accelerations come with it, and the supports' forces are solved from it below
    held_twist, held_accel = _held(traj)
    gen = idm.generalized(traj.pose, held_twist, held_accel)
    rate, lacc = gen["length_rate"], gen["length_accel"]
    found: list[CheckViolation] = []

    def report(limit, where, idx, value, bound):
        found.append(CheckViolation(limit, where, float(traj.t[idx]), float(value), float(bound)))

    for v in limits.check(model, pos, singularity_min=smin, length_margin=length_margin, first=50):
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
    # the feet the support names must stand: still, flat, on the ground (what the forces
    # below assume when they hold them at rest)
    _standing_violations(model, traj, pos, report, terrain)
    collisions = _collision_violations(model, traj, pos, report, terrain)
    force = np.zeros((m, 12))
    fric = idm.friction(rate)
    fri = np.full((m, 2), np.nan)
    fri_local: list = [[None, None] for _ in range(m)]
    margin = np.full(m, np.nan)
    cop_margin, friction_margin = np.full((m, 2), np.nan), np.full((m, 2), np.nan)
    polygons: list = [None] * m
    contacts = st.foot_contacts(model, pos)
    for sup in ("foot1", "foot2", "both"):
        rows = np.flatnonzero(traj.support == sup)
        if rows.size == 0:
            continue
        if sup == "both":
            ds = _double_support(gen, rows)
            sub = contacts.take(rows)
            split_failed = False
            if load_split == "source":
                tau = st.split_source(ds, sub, model.gravity)
            else:
                try:
                    tau = st.split_qp(ds, sub, model, fri_margin=fri_margin, fz_min=CONTACT_FZ_MIN)
                except LoadSplitInfeasible as exc:
                    # no split keeps the feet's contacts: the condition the QP names (the
                    # stand-in forces below are not checked against the contacts)
                    report(*_split_condition(exc.details.get("condition", "")),
                           rows[exc.details["sample"]], -1.0, fri_margin)
                    tau = np.einsum("nij,nj->ni", np.linalg.pinv(ds.A), ds.b)
                    split_failed = True
            force[rows] = tau
            w = ds.ground_wrenches(tau)
            zero = np.zeros((len(rows), 3))
            w_sum = sum(st.transport_wrench(w[:, i], sub.origin[:, i], zero) for i in range(2))
            # the global FRI (7.20) lives in the plane both soles stand on: level feet at one
            # height; on other contacts each foot's own CoP in its sole is the criterion
            # (the split keeps both inside, which is the Minkowski sum of their cones)
            coplanar = sub.level & (np.ptp(sub.sole_height, axis=1) <= 1e-9)
            fri[rows] = np.where(coplanar[:, None], st.fri_from_wrench(w_sum, zero, sub.sole_height.mean(axis=1)),
                                 np.nan)
            local_margins = np.full((len(rows), 2), np.inf)
            for i in range(2):
                loc, cop = _local_cop(w[:, i], sub, i)
                for r_, p_ in zip(rows, loc):
                    fri_local[r_][i] = p_.tolist()
                local_margins[:, i] = st.polygon_margin(cop, sub.polygon[i])
                cop_margin[rows, i] = local_margins[:, i]
                friction_margin[rows, i] = _friction_margin(w[:, i], sub, i, model.limits.friction_mu)
                if not split_failed:
                    _contact_violations(model, i + 1, rows, w[:, i], pos, sub, cop, fri_margin, report,
                                        yaw=False)
            # standing feet on one plane: one support polygon (the hull of both soles) per stance
            level_rows = rows[coplanar]
            if level_rows.size:
                hulls, which = st.support_hulls(np.concatenate([contacts.polygon[0][level_rows],
                                                                contacts.polygon[1][level_rows]], 1))
                for g, hull in enumerate(hulls):
                    members = level_rows[which == g]
                    margin[members] = st.polygon_margin(fri[members], hull)
                    for r_ in members:
                        polygons[r_] = hull
            margin[rows[~coplanar]] = local_margins[~coplanar].min(axis=1)
        else:
            stance = int(sup[-1])
            ss = _single_support(gen, rows, stance)
            force[rows] = ss.force
            sub = contacts.take(rows)
            fri[rows], cop = _local_cop(ss.ground_wrench, sub, stance - 1)
            poly = sub.polygon[stance - 1]
            margin[rows] = st.polygon_margin(cop, poly)
            cop_margin[rows, stance - 1] = margin[rows]
            friction_margin[rows, stance - 1] = _friction_margin(ss.ground_wrench, sub, stance - 1,
                                                                 model.limits.friction_mu)
            for j, (r_, p_) in enumerate(zip(rows, fri[rows])):
                fri_local[r_][stance - 1] = p_.tolist()
                polygons[r_] = poly[j]
            # (the FRI in the stance sole is the support polygon's margin below)
            _contact_violations(model, stance, rows, ss.ground_wrench, pos, sub, None, fri_margin, report,
                                yaw=True)
    force_friction = force + fric
    for s_, c_ in np.argwhere(np.abs(force_friction) > act.force_max * (1 + 1e-6))[:50]:
        report("force", ACTUATOR_NAMES[c_], s_, force_friction[s_, c_], act.force_max)
    for s_ in np.flatnonzero(~(margin >= fri_margin - 1e-9))[:50]:
        report("fri_margin", "feet" if traj.support[s_] == "both" else str(traj.support[s_]), s_, margin[s_],
               fri_margin)
    masses = np.array([b[0] for b in kin.body_mass_data()])
    gc = st.gcom(pos["body_com"], masses)
    mg = limits.margins(model, pos, smin)
    joint_ok = all(np.all(mg[k] >= 0) for k in ("cardan_sum", "dcj_section", "flare")) and (
        "cardan_af_curve" not in mg or np.all(mg["cardan_af_curve"] >= 0))
    found.sort(key=lambda f: f.time)
    checks = {
        "ok": not found,
        "min_length_margin": float(min(mg["length_min"].min(), mg["length_max"].min())),
        "max_abs_velocity": float(np.abs(rate).max()),
        "max_abs_force": float(np.abs(force_friction).max()),
        "min_singularity_indicator": float(limits.singularity_distance(pos).min()),
        "min_flare_angle": float(pos["flare"].min()),
        "min_fri_margin": float(np.nanmin(margin)),
        "joint_ranges_ok": bool(joint_ok),
        "min_leg_distance": float(collisions["leg"].min()),
        "max_abs_acceleration": float(np.abs(lacc).max()),
        "max_hip_acceleration": float(a_hip.max()),
        "max_abs_jerk": float(np.abs(ljerk).max()),
        "max_hip_jerk": float(hip_jerk.max()),
        "min_foot_distance": float(collisions["foot"].min()),
    }
    return Verification(ok=not found, violations=[str(f) for f in found], first=found[0] if found else None,
                        checks=checks, force=force, force_friction=force_friction, fri=fri,
                        fri_local=fri_local, gcom=gc, margin=margin, polygons=polygons,
                        positions=pos, length_rate=rate, length_accel=lacc, length_jerk=ljerk,
                        hip_jerk=hip_jerk, records=found, cop_margin=cop_margin, friction_margin=friction_margin)


def _take(traj: DenseTrajectory, rows: np.ndarray) -> DenseTrajectory:
    """The samples ``rows`` of a trajectory."""
    return DenseTrajectory(t=traj.t[rows], coords=traj.coords[rows], pose=traj.pose[rows], twist=traj.twist[rows],
                           accel=traj.accel[rows], support=traj.support[rows], phase=traj.phase[rows])


def _held(traj: DenseTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """Twists and accelerations with the feet each sample's support names standing held at
    rest exactly (:func:`_standing_violations` checks that they are, to :data:`STANDING_TOL`)."""
    twist, accel = traj.twist.copy(), traj.accel.copy()
    for f in (1, 2):
        on = (traj.support == "both") | (traj.support == f"foot{f}")
        twist[on, 6 * f : 6 * f + 6] = 0.0
        accel[on, 6 * f : 6 * f + 6] = 0.0
    return twist, accel


@dataclass
class _Stance:
    """Single-support forces (N, 12) [N] and the stance foot's ground wrench (N, 6)."""

    force: np.ndarray
    ground_wrench: np.ndarray


def _single_support(gen: dict[str, np.ndarray], rows: np.ndarray, stance: int) -> _Stance:
    """(6.46) in single support from the generalized forces ``Q`` and the inverse Jacobian
    ``J`` of the samples ``rows``: the 12 forces that drive the hip and the swinging foot,
    ``J_free^T tau = Q_free``, and the ground wrench ``Q_st - J_st^T tau`` on the stance foot
    (as :meth:`planner.dynamics.InverseDynamics.single_support`, phase ``swing_both``)."""
    q, jac = gen["Q"][rows], gen["J"][rows]
    hip, swing, st_cols = platform_columns(0), platform_columns(3 - stance), platform_columns(stance)
    cols = np.r_[np.arange(18)[hip], np.arange(18)[swing]]
    mat = np.swapaxes(jac[:, :, cols], 1, 2)
    sv = np.linalg.svd(mat, compute_uv=False)
    rcond = sv[:, -1] / sv[:, 0]
    bad = np.flatnonzero(~(rcond > RCOND_MIN))
    if bad.size:
        raise SingularConfigurationError(
            f"the 12 x 12 inverse Jacobian of hip and swing foot is singular at sample {int(rows[bad[0]])} "
            f"(reciprocal condition {rcond[bad[0]]:.2e})", sample=int(rows[bad[0]]), quantity="jacobian",
            rcond=float(rcond[bad[0]]))
    tau = np.linalg.solve(mat, q[:, cols][..., None])[..., 0]
    wrench = q[:, st_cols] - np.einsum("nji,nj->ni", jac[:, :, st_cols], tau)
    return _Stance(force=tau, ground_wrench=wrench)


def _double_support(gen: dict[str, np.ndarray], rows: np.ndarray) -> DoubleSupportSystem:
    """The affine system of double support (6.53)-(6.54) of the samples ``rows`` (as
    :meth:`planner.dynamics.InverseDynamics.double_support`)."""
    q, jac = gen["Q"][rows], gen["J"][rows]
    a = np.swapaxes(jac[:, :, platform_columns(0)], 1, 2)
    b_mats = np.stack([np.swapaxes(jac[:, :, platform_columns(p)], 1, 2) for p in (1, 2)], 1)
    c = np.stack([q[:, platform_columns(p)] for p in (1, 2)], 1)
    return DoubleSupportSystem(A=a, b=q[:, platform_columns(0)], B=b_mats, c=c, length_rate=gen["length_rate"][rows])


def _friction_margin(wrench: np.ndarray, contacts, i: int, mu: float) -> np.ndarray:
    """(N,) ``mu - |f_t| / f_n`` of foot ``i``'s ground force (N, 6 wrench) in its contact
    frame (NaN without a positive normal load)."""
    force = wrench[:, :3]
    if not contacts.level:
        force = np.einsum("nji,nj->ni", contacts.frame[:, i], force)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(force[:, 2] > 0.0, mu - np.hypot(force[:, 0], force[:, 1]) / force[:, 2], np.nan)


def _local_cop(wrench: np.ndarray, contacts, i: int) -> tuple[np.ndarray, np.ndarray]:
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
    # (the retiming and the optimizer answer an FRI margin or a vertical load by moving the
    # FRI inwards; the other conditions are answered the same way, as they were before)
    return ("vertical_load" if "vertical load" in condition else "fri_margin"), foot


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index ranges where ``mask`` is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def standing_feet(model, traj: DenseTrajectory, positions: dict[str, np.ndarray],
                  terrain: Terrain | None = None) -> np.ndarray:
    """(M, 2) whether each foot stands at each sample, from the motion alone: its sole plane
    on the ground and flat, its twist and acceleration zero (:data:`STANDING_TOL`).

    Parameters
    ----------
    model
        Robot description (the sole offsets).
    traj
        The sampled motion (its ``support`` labels are not read).
    positions
        :meth:`planner.kinematics.robot.RobotKinematics.positions` of ``traj.pose``.
    terrain
        The ground (flat at z = 0 when None).
    """
    out = np.zeros((len(traj.t), 2), bool)
    for f in (1, 2):
        height, tilt = _sole_plane(model, positions, f, terrain)
        still = (np.abs(traj.twist[:, 6 * f : 6 * f + 6]).max(axis=1) <= STANDING_TOL["velocity"]) & (
            np.abs(traj.accel[:, 6 * f : 6 * f + 6]).max(axis=1) <= STANDING_TOL["acceleration"])
        out[:, f - 1] = still & (np.abs(height) <= STANDING_TOL["height"]) & (tilt <= STANDING_TOL["tilt"])
    return out


def _sole_plane(model, positions: dict[str, np.ndarray], foot: int,
                terrain: Terrain | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(M,) height of the sole plane above the ground, at the sole point under the foot origin
    (along the foot's z axis) [m], and (M,) sine of the angle between the foot's z axis and
    the ground's normal there."""
    rot = positions["body_rotation"][:, foot]
    z_axis = rot[:, :, 2]
    point = positions["body_origin"][:, foot] - model.legs[foot - 1].sole_offset * z_axis
    if terrain is None or terrain.is_flat:
        return point[:, 2], np.hypot(rot[:, 2, 0], rot[:, 2, 1])
    ground = terrain.height_at(point[:, :2])
    normal = terrain.normal_at(point[:, :2])
    height = np.where(np.isnan(ground), np.inf, point[:, 2] - ground)
    return height, np.linalg.norm(np.cross(z_axis, normal), axis=1)


def _standing_violations(model, traj: DenseTrajectory, pos: dict[str, np.ndarray], report,
                         terrain: Terrain | None = None) -> None:
    """Every foot the support names standing: on the ground, flat on it, still, not slipping."""
    for f in (1, 2):
        name = f"foot{f}"
        on = (traj.support == "both") | (traj.support == name)
        if not on.any():
            continue
        height, tilt = _sole_plane(model, pos, f, terrain)
        speed = np.abs(traj.twist[:, 6 * f : 6 * f + 6]).max(axis=1)
        accel = np.abs(traj.accel[:, 6 * f : 6 * f + 6]).max(axis=1)
        tests = (("foot_height", height, STANDING_TOL["height"], True),
                 ("foot_tilt", tilt, STANDING_TOL["tilt"], False),
                 ("foot_velocity", speed, STANDING_TOL["velocity"], False),
                 ("foot_velocity", accel, STANDING_TOL["acceleration"], False))
        for limit, value, bound, signed in tests:
            for s_ in np.flatnonzero(on & ~(np.abs(value) <= bound))[:20]:
                report(limit, name, s_, value[s_], bound if not signed or value[s_] > 0 else -bound)
        # no slip: the pose of the stance's first sample kept (horizontal position and yaw)
        origin = pos["body_origin"][:, f, :2]
        heading = pos["body_rotation"][:, f, :2, 0]
        for a, b in _runs(on):
            shift = np.linalg.norm(origin[a:b] - origin[a], axis=1)
            turn = np.abs(np.arctan2(heading[a:b, 1], heading[a:b, 0]) - np.arctan2(heading[a, 1], heading[a, 0]))
            turn = np.minimum(turn, 2 * np.pi - turn)
            drift = np.maximum(shift, turn)
            for k in np.flatnonzero(~(drift <= STANDING_TOL["slip"]))[:20]:
                report("foot_slip", name, a + k, drift[k], STANDING_TOL["slip"])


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


def _contact_violations(model, foot: int, rows: np.ndarray, wrench: np.ndarray, pos: dict[str, np.ndarray],
                        contacts, local_fri: np.ndarray | None, fri_margin: float, report, yaw: bool) -> None:
    """The ground wrench (N, 6) ``[f, n about the foot origin]`` on a standing foot at the
    samples ``rows`` (``contacts`` are theirs): normal load, friction cone in the sole plane,
    the local FRI in its sole (when given, in the coordinates of ``contacts.polygon``) and,
    with ``yaw``, the yaw moment inside the contact-wrench cone of the sole (its corners in
    the pyramids inscribed in the friction cone, :func:`yaw_torque_bounds`)."""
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
        return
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
    for k in np.flatnonzero(pressed & ~((tz >= lo - 1e-9) & (tz <= hi + 1e-9)))[:20]:
        report("yaw_torque", name, rows[k], tz[k], hi[k] if tz[k] > hi[k] else lo[k])


def _collision_violations(model, traj: DenseTrajectory, pos: dict[str, np.ndarray], report,
                          terrain: Terrain | None = None) -> dict[str, np.ndarray]:
    """Limbs, feet and the ground apart; the swinging sole above the ground and high enough in
    mid swing. Returns the per-sample distances ``leg`` and ``foot`` [m]."""
    leg_gap, pair = clearance.leg_pair_distance(pos)
    for s_ in np.flatnonzero(leg_gap < LIMB_CLEARANCE)[:20]:
        a, b = divmod(int(pair[s_]), 6)
        report("leg_collision", f"{ACTUATOR_NAMES[a]}-{ACTUATOR_NAMES[6 + b]}", s_, leg_gap[s_], LIMB_CLEARANCE)
    within = clearance.within_leg_distance(pos)
    for s_, g, k in np.argwhere(within < WITHIN_LEG_CLEARANCE)[:20]:
        a, b = clearance.WITHIN_LEG_PAIRS[k]
        report("limb_collision", f"{ACTUATOR_NAMES[6 * g + a]}-{ACTUATOR_NAMES[6 * g + b]}", s_, within[s_, g, k],
               WITHIN_LEG_CLEARANCE)
    foot_gap = clearance.foot_distance(model, pos)
    for s_ in np.flatnonzero(~(foot_gap > FOOT_CLEARANCE))[:20]:
        report("foot_collision", "feet", s_, foot_gap[s_], FOOT_CLEARANCE)
    for s_, c_ in np.argwhere(clearance.limb_foot_hits(model, pos))[:20]:
        report("limb_foot_collision", ACTUATOR_NAMES[c_], s_, 0.0, clearance.LIMB_RADIUS)
    height = clearance.limb_heights(pos) if terrain is None or terrain.is_flat else _limb_clearance(pos, terrain)
    for s_, c_ in np.argwhere(height < LIMB_GROUND_CLEARANCE)[:20]:
        report("limb_ground", ACTUATOR_NAMES[c_], s_, height[s_, c_], LIMB_GROUND_CLEARANCE)
    clearance_z = model.limits.swing_clearance
    for f in (1, 2):
        swinging = traj.support == f"foot{3 - f}"
        if not swinging.any():
            continue
        sole_z = _sole_lowest(model, pos, np.arange(len(traj.t)), f, terrain)
        for s_ in np.flatnonzero(swinging & (sole_z < -1e-6))[:20]:
            report("sole_above_ground", f"foot{f}", s_, sole_z[s_], 0.0)
        # each swing from the ground to the ground reaches the clearance in its middle half
        # (a whole swing: the samples before and after it belong to other phases, the foot
        # leaves the ground at its start and is on it again at the next phase's first sample;
        # a plan cut inside a swing, or a swing that ends in the air, is not judged here)
        m_ = len(traj.t)
        for a, b in _runs(swinging):
            for lo_, hi_ in _phase_runs(traj.phase, a, b):
                if (lo_ == 0 or hi_ >= m_ or hi_ - lo_ < 3 or sole_z[lo_] > SWING_CLEARANCE_TOL
                        or sole_z[hi_] > SWING_CLEARANCE_TOL):
                    continue
                t0, t1 = traj.t[lo_], traj.t[hi_ - 1]
                mid = np.flatnonzero((traj.t >= t0 + 0.25 * (t1 - t0)) & (traj.t <= t1 - 0.25 * (t1 - t0)))
                mid = mid[(mid >= lo_) & (mid < hi_)]
                if mid.size == 0:
                    continue
                top = mid[np.argmax(sole_z[mid])]
                if sole_z[top] < clearance_z - SWING_CLEARANCE_TOL:
                    centre = mid[np.argmin(np.abs(traj.t[mid] - 0.5 * (t0 + t1)))]
                    report("swing_clearance", f"foot{f}", centre, sole_z[top], clearance_z)
    return {"leg": leg_gap, "foot": foot_gap}


def _phase_runs(phase: np.ndarray, a: int, b: int) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges of one phase index each inside ``[a, b)``."""
    cut = a + 1 + np.flatnonzero(phase[a + 1 : b] != phase[a : b - 1])
    bounds = np.concatenate([[a], cut, [b]])
    return list(zip(bounds[:-1], bounds[1:]))


def _sole_lowest(model, pos: dict, rows: np.ndarray, foot: int, terrain: Terrain | None = None) -> np.ndarray:
    """Height of the lowest point of a foot's sole above the ground under it [m], from the
    kinematics' body frames: on flat ground its lowest corner; on a terrain the points of the
    sole (corners, edges and inside, every :data:`SOLE_SPACING`) against the ground under each,
    so that a sole over a step's edge is judged where the edge is."""
    leg = model.legs[foot - 1]
    origin = pos["body_origin"][rows, foot]
    rot = pos["body_rotation"][rows, foot]
    if terrain is None or terrain.is_flat:
        local = np.column_stack([leg.sole, np.full(len(leg.sole), -leg.sole_offset)])
        return (origin[:, 2][:, None] + np.einsum("nj,kj->nk", rot[:, 2, :], local)).min(axis=1)
    pts = _sole_samples(leg)
    world = origin[:, None, :] + np.einsum("nij,kj->nki", rot, pts)
    return terrain.clearance(world.reshape(-1, 3)).reshape(len(rows), -1).min(axis=1)


#: spacing of the points of a sole checked against a terrain [m]
SOLE_SPACING = 0.02


def _sole_samples(leg) -> np.ndarray:
    """(k, 3) points of a sole in its foot frame: its corners, along its edges and a grid."""
    xy = sample_points(np.asarray(leg.sole, float), spacing=SOLE_SPACING)
    return np.column_stack([xy, np.full(len(xy), -leg.sole_offset)])


#: points along each limb axis checked against a terrain
LIMB_SAMPLES = 6


def _limb_clearance(pos: dict, terrain: Terrain) -> np.ndarray:
    """(N, 12) height of each limb axis above the ground under it, the least of
    :data:`LIMB_SAMPLES` points along it [m]."""
    origin = pos["body_origin"]
    hip, foot = origin[:, 3:15], origin[:, 15:27]
    s = np.linspace(0.0, 1.0, LIMB_SAMPLES)
    pts = hip[:, :, None, :] + s[None, None, :, None] * (foot - hip)[:, :, None, :]
    return terrain.clearance(pts.reshape(-1, 3)).reshape(len(origin), 12, LIMB_SAMPLES).min(axis=2)
