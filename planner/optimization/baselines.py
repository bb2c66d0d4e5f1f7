"""The source's heuristic searches, reimplemented as baselines for the optimizer.

- :func:`fold_line_search` (7.4.5): the double-support hip shift with a fold-line
  acceleration profile (7.25), peak at ``t_p``, zero at ``t_0``, valley at ``t_v``, chosen by a
  grid search that minimises the "FRI range" (largest distance of the global FRI from the
  centre of the two feet), with the peak acceleration limited to ``g / 2``;
  :func:`fold_line_min_period` bisects on the motion time for the shortest T at which some
  profile keeps the FRI inside the support polygon.
- :func:`sinusoid_profile` (7.24): the reference profile ``amp (t/T - sin(2 pi t/T)/(2 pi))``.
- :func:`planner.optimization.baselines_swing.hip_compensation_search` (7.3.2): the swing's
  hip compensation, in its own module; :func:`table_6_7_case3` is its swing motion.
- :func:`plan_stance_fri_metric`, :func:`plan_fri_range`: the same metrics measured on an
  optimized plan's dense check, for the comparison.

All evaluate the exact FRI with the batched inverse dynamics, every candidate of a search
step in one call (the global FRI of double support does not depend on the load split).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from planner import stability as st
from planner.dynamics import InverseDynamics
from planner.kinematics import limits
from planner.kinematics.robot import RobotKinematics

__all__ = [
    "HipShiftSetup", "BaselineResult", "PeriodScan", "fold_line_profile", "sinusoid_profile", "fri_range",
    "fold_line_search", "fold_line_min_period", "support_polygon", "kinematic_limits_ok",
    "table_6_7_case3", "plan_stance_fri_metric", "plan_fri_range",
]


@dataclass(frozen=True)
class HipShiftSetup:
    """The 7.4.4 scene: foot 2 ahead of foot 1 by ``amp`` along x, the hip moving from over
    foot 1 to over foot 2 at ``hip_height``."""

    amp: float = 0.5
    hip_height: float = 1.0

    def base_pose(self, kin: RobotKinematics) -> np.ndarray:
        pose = kin.nominal.copy()
        pose[2] = self.hip_height
        pose[14] += self.amp
        return pose


def fold_line_profile(t: np.ndarray, period: float, tp: float, t0: float, tv: float, amp: float):
    """Fold-line acceleration (7.25) scaled so that the hip travels ``amp`` and stops.

    Returns
    -------
    (x, v, a)
        Arrays like ``t`` [m, m/s, m/s^2].
    """
    ap = 1.0
    av = -t0 * ap / (period - t0)  # (7.25): equal areas, so the hip stops at T
    a = np.interp(t, [0.0, tp, t0, tv, period], [0.0, ap, 0.0, av, 0.0])
    v = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(t))])
    x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    scale = amp / x[-1]
    return x * scale, v * scale, a * scale


def sinusoid_profile(t: np.ndarray, period: float, amp: float):
    """The source's (7.24) hip profile and its derivatives."""
    w = 2 * np.pi / period
    return (amp * (t / period - np.sin(w * t) / (2 * np.pi)),
            amp / period * (1 - np.cos(w * t)),
            amp / period * w * np.sin(w * t))


def _shift_states(base: np.ndarray, x: np.ndarray, v: np.ndarray,
                  a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States (N, 21), (N, 18), (N, 18) of the hip moving along x from ``base``."""
    n = len(x)
    pose = np.repeat(base[None], n, 0)
    pose[:, 0] += x
    twist = np.zeros((n, 18))
    accel = np.zeros((n, 18))
    twist[:, 0] = v
    accel[:, 0] = a
    return pose, twist, accel


def kinematic_limits_ok(kin: RobotKinematics, pose: np.ndarray, twist: np.ndarray,
                        accel: np.ndarray) -> np.ndarray:
    """Per state (N,) bool: actuator lengths, length rates and accelerations within the
    actuator's limits and every joint range, flare angle and I_s > 0 holding (Ch. 5, the
    exact limits of the dense check)."""
    act = kin.model.actuator
    mg = limits.margins(kin.model, kin.positions(pose))
    ok = np.ones(len(pose), bool)
    for value in mg.values():
        ok &= np.all(np.asarray(value).reshape(len(pose), -1) >= 0.0, axis=1)
    mot = kin.motion(pose, twist, accel)
    ok &= np.all(np.abs(mot["length_rate"]) <= act.velocity_max, axis=1)
    ok &= np.all(np.abs(mot["length_accel"]) <= act.acceleration_max, axis=1)
    return ok


def fri_range(kin: RobotKinematics, idm: InverseDynamics, setup: HipShiftSetup, t: np.ndarray,
              x: np.ndarray, v: np.ndarray, a: np.ndarray) -> tuple[float, np.ndarray]:
    """Largest distance of the global FRI from the centre of the two feet's targets [m], and
    the FRI trajectory (len(t), 2), for hip profiles along x (one or many stacked rows)."""
    model = kin.model
    base = setup.base_pose(kin)
    n = len(x)
    pose, twist, accel = _shift_states(base, x, v, a)
    ds = idm.double_support(pose, twist, accel)
    contacts = st.foot_contacts(model, kin.positions(base))
    tau = np.einsum("nij,nj->ni", np.linalg.pinv(ds.A), ds.b)
    w = ds.ground_wrenches(tau)
    zero = np.zeros((n, 3))
    origin = np.repeat(contacts.origin, n, 0)
    w_sum = sum(st.transport_wrench(w[:, i], origin[:, i], zero) for i in range(2))
    fri = st.fri_from_wrench(w_sum, zero, np.full(n, contacts.sole_height[0].mean()))
    centre = contacts.target[0].mean(axis=0)
    return float(np.nanmax(np.linalg.norm(fri - centre, axis=1))), fri


@dataclass(frozen=True)
class BaselineResult:
    """Outcome of a fold-line search.

    Attributes
    ----------
    fri_range
        Smallest FRI range over the admissible profiles [m] (the source's criterion).
    params
        ``(t_p, t_0, t_v)`` of that profile [s].
    wall_time_s, evaluated
        Search time [s] and number of admissible profiles.
    fri
        (samples, 2) global FRI of that profile [m].
    margin
        Smallest signed distance of that profile's FRI to the support polygon (the convex hull
        of both soles), positive inside [m].
    best_margin
        The largest such margin over all admissible profiles [m]: ``>= 0`` when some profile
        with peak acceleration within the bound keeps the FRI inside the polygon.
    """

    fri_range: float
    params: tuple[float, ...]
    wall_time_s: float
    evaluated: int
    fri: np.ndarray
    margin: float = float("nan")
    best_margin: float = float("nan")

    @property
    def feasible(self) -> bool:
        """Some admissible profile keeps the global FRI inside the support polygon."""
        return bool(self.best_margin >= 0.0)


def support_polygon(kin: RobotKinematics, setup: HipShiftSetup) -> np.ndarray:
    """Support polygon of the double stance of ``setup``: convex hull of both soles, (K, 2) [m]."""
    contacts = st.foot_contacts(kin.model, kin.positions(setup.base_pose(kin)))
    return st.convex_hull(np.vstack([contacts.polygon[0][0], contacts.polygon[1][0]]))


def fold_line_search(kin: RobotKinematics, idm: InverseDynamics, period: float,
                     setup: HipShiftSetup = HipShiftSetup(), grid: int = 9, samples: int = 61,
                     a_max: float | None = None, actuator_limits: bool = False) -> BaselineResult:
    """Grid search of (t_p, t_0, t_v) of the fold-line profile (7.4.5), minimising the FRI range.

    Parameters
    ----------
    kin, idm
        Numeric model.
    period
        Motion time T [s].
    setup
        Scene (amplitude, hip height).
    grid
        Grid points per parameter.
    samples
        Time samples per profile.
    a_max
        Peak acceleration bound [m/s^2] (g/2 when None, passenger comfort).
    actuator_limits
        Also discard profiles that break an actuator or joint limit at a sample
        (:func:`kinematic_limits_ok`); the source checks only the acceleration.
    """
    a_max = kin.model.gravity / 2 if a_max is None else a_max
    t0_wall = time.perf_counter()
    t = np.linspace(0.0, period, samples)
    frac = np.linspace(0.05, 0.95, grid)
    best = (np.inf, (), None)
    count = 0
    margin = best_margin = -np.inf
    profiles, params = [], []
    for tp in frac * period:
        for t0 in frac * period:
            for tv in frac * period:
                if not tp < t0 < tv:
                    continue
                x, v, a = fold_line_profile(t, period, tp, t0, tv, setup.amp)
                if np.abs(a).max() > a_max:
                    continue
                profiles.append((x, v, a))
                params.append((tp, t0, tv))
    if profiles:
        xs = np.concatenate([p[0] for p in profiles])
        vs = np.concatenate([p[1] for p in profiles])
        as_ = np.concatenate([p[2] for p in profiles])
        _, fri_all = fri_range(kin, idm, setup, np.tile(t, len(profiles)), xs, vs, as_)
        base = setup.base_pose(kin)
        centre = st.foot_contacts(kin.model, kin.positions(base)).target[0].mean(axis=0)
        dist = np.linalg.norm(fri_all - centre, axis=1).reshape(len(profiles), samples)
        ranges = np.nanmax(dist, axis=1)
        if actuator_limits:
            ok = kinematic_limits_ok(kin, *_shift_states(base, xs, vs, as_))
            ranges[~ok.reshape(len(profiles), samples).all(axis=1)] = np.nan
        if np.isfinite(ranges).any():
            i = int(np.nanargmin(ranges))
            count = int(np.isfinite(ranges).sum())
            best = (float(ranges[i]), params[i], fri_all.reshape(len(profiles), samples, 2)[i])
            hull = support_polygon(kin, setup)
            margins = st.polygon_margin(fri_all, hull)
            margins = np.where(np.isnan(margins), -np.inf, margins).reshape(len(profiles), samples).min(axis=1)
            margins[~np.isfinite(ranges)] = -np.inf
            margin, best_margin = float(margins[i]), float(margins.max())
    return BaselineResult(fri_range=best[0], params=best[1], wall_time_s=time.perf_counter() - t0_wall,
                          evaluated=count, fri=best[2], margin=margin, best_margin=best_margin)


@dataclass(frozen=True)
class PeriodScan:
    """Shortest motion time T for which the fold-line search finds a feasible profile.

    Attributes
    ----------
    best_period
        Shortest feasible T found [s] (``nan`` if none).
    lower
        Longest T known infeasible [s].
    results
        Search result per T tried.
    wall_time_s
        Total time [s].
    """

    best_period: float
    lower: float
    results: dict
    wall_time_s: float


def fold_line_min_period(kin: RobotKinematics, idm: InverseDynamics, setup: HipShiftSetup = HipShiftSetup(),
                         *, t_lo: float = 1.0, t_hi: float = 2.0, tol: float = 0.05,
                         a_max: float | None = None, **search) -> PeriodScan:
    """Bisection on T of :func:`fold_line_search` for the shortest feasible hip shift (7.4.5).

    Feasible means that some fold-line profile (7.25) with peak acceleration within ``a_max``
    (g/2 by default) keeps the global FRI inside the support polygon at every sample
    (:attr:`BaselineResult.feasible`); the source surveyed T = 1, 1.25 and 1.5 s and found
    1.5 s. Both ends of the bracket are searched (``t_lo`` must be infeasible and ``t_hi``
    feasible, else the scan reports what it found); the answer is within ``tol`` if
    feasibility is monotone in T.

    Parameters
    ----------
    t_lo, t_hi
        Bracket [s].
    tol
        Bracket width to stop at [s].
    **search
        ``grid``, ``samples`` of :func:`fold_line_search`.
    """
    wall = time.perf_counter()
    results = {}

    def run(period: float) -> bool:
        results[period] = fold_line_search(kin, idm, period, setup, a_max=a_max, **search)
        return results[period].feasible

    if not run(t_hi):
        return PeriodScan(float("nan"), t_hi, results, time.perf_counter() - wall)
    if run(t_lo):
        return PeriodScan(t_lo, float("nan"), results, time.perf_counter() - wall)
    while t_hi - t_lo > tol:
        mid = 0.5 * (t_lo + t_hi)
        if run(mid):
            t_hi = mid
        else:
            t_lo = mid
    return PeriodScan(t_hi, t_lo, results, time.perf_counter() - wall)


# ------------------------------------------------------------------ 7.3.2: hip compensation


def table_6_7_case3(t: np.ndarray, period: float = 4.0, amp: float = 0.5,
                    out_and_back: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Displacement of the swing foot along x in Table 6.7's case 3 (source 6.4, used in 7.3.2).

    The table prescribes a sine-bump velocity along x; the text says the foot goes forward
    and comes back. We take the smooth out-and-back displacement
    ``amp (1 - cos(2 pi t / T)) / 2`` (peak ``amp`` at ``T / 2``); with ``out_and_back=False``
    only its forward half, ``amp (1 - cos(pi t / T)) / 2``, which moves the foot by ``amp``
    and stops (a step of length ``amp``).

    Parameters
    ----------
    t
        Times in ``[0, period]`` [s].
    period
        Motion time T [s] (4 s in Table 6.7).
    amp
        Largest displacement [m] (0.5 m).
    out_and_back
        Forward and back (the source's case) or forward only.

    Returns
    -------
    (x, v, a)
        Arrays like ``t`` [m, m/s, m/s^2].
    """
    w = (2.0 if out_and_back else 1.0) * np.pi / period
    t = np.asarray(t, float)
    return (amp * (1 - np.cos(w * t)) / 2, amp * w * np.sin(w * t) / 2, amp * w * w * np.cos(w * t) / 2)


def plan_stance_fri_metric(kin: RobotKinematics, verification, support: np.ndarray) -> float:
    """The 7.3.2 metric (7.10) of an optimized step: largest distance [m] of the standing
    foot's FRI from its target (the sole centroid) over the single-support samples.

    Parameters
    ----------
    verification
        :class:`planner.trajectory.verification.Verification` of the plan (its ``fri`` is the
        stance FRI in single support, ``positions`` the kinematics per sample).
    support
        (M,) support per sample (``DenseTrajectory.support``).
    """
    targets = st.foot_targets(kin.model, verification.positions)
    dist = []
    for foot in (1, 2):
        rows = np.flatnonzero(support == f"foot{foot}")
        dist.append(np.linalg.norm(verification.fri[rows] - targets[rows, foot - 1], axis=1))
    d = np.concatenate(dist)
    if d.size == 0:
        raise ValueError("the plan has no single-support sample")
    return float(np.max(d))


def plan_fri_range(kin: RobotKinematics, verification, support: np.ndarray) -> float:
    """The 7.4.5 "FRI range" of an optimized step: largest distance [m] of the global FRI from
    the centre of the two feet's targets over the double-support samples."""
    rows = np.flatnonzero(support == "both")
    if rows.size == 0:
        raise ValueError("the plan has no double-support sample")
    centre = st.foot_targets(kin.model, verification.positions)[rows].mean(axis=1)
    return float(np.max(np.linalg.norm(verification.fri[rows] - centre, axis=1)))
