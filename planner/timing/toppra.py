"""Time-optimal retiming of an optimized path with TOPP-RA.

The optimizer returns a geometric path together with a timing. Keeping the path and
re-choosing only the timing ``s(t)`` is a one-dimensional problem: every rate-dependent limit
is linear in ``(s'', s'^2)`` along the path (:mod:`planner.timing.constraints`), so TOPP-RA
(reachability analysis, one small LP per grid point) finds the fastest traversal. Position
limits (lengths, joint ranges, singularity, hip tilt, sole clearance) depend on the path
alone and stay as the optimizer left them.

Steps of :func:`retime`:

1. grid on the path (``grid_step`` of the path's own clock, plus every phase boundary; a
   boundary instant is constrained as single support, the optimizer's convention);
2. the rows at the grid, the viscous-friction tangent at the velocity-limit curve; TOPP-RA
   (``seidel``, interpolation discretisation applied here, rest to rest);
3. the rows again with the tangent at the first solution, TOPP-RA again (friction is then
   bounded tightly where it matters);
4. the time law: TOPP-RA's piecewise-constant ``s''`` (:class:`PiecewiseLaw`), and a version
   smoothed in the phase plane (:func:`planner.timing.timelaw.smooth_profile`) whose
   accelerations have no switching jumps;
5. dense check at ``rate_hz`` with the numeric model
   (the dense check handed in, :class:`planner.trajectory.verification.DenseCheck`). The smoothed law is preferred: if it fails,
   what it broke is tightened and steps 2-5 repeated (up to ``attempts`` times): after an
   FRI or load-split failure the FRI margin of the rows grows by :data:`FRI_MARGIN_STEP`,
   after an actuator or hip acceleration the acceleration rows' factor is lowered by 4 %,
   after any other the safety factor of every rate, acceleration and force row. When TOPP-RA
   finds no law at the larger margin, the margin goes back and what TOPP-RA's own law broke
   is tightened instead; when it finds none at the first margin, the margin is halved once.
   Fewer attempts when TOPP-RA's own law has passed and two smoothed laws in a row failed on
   the same limit at the same place (the adjustment did not help). Only if no smoothed law
   passes is TOPP-RA's own law returned (the fastest that passed);
6. if nothing passed, steps 1-5 once more on a grid of ``finer_grid_step``.

The limits TOPP-RA does not model exactly are the reason for step 5: the load split in double
support (local FRIs in their own soles: TOPP-RA bounds the global FRI and a least-norm split)
and the smoothing's small departures from the grid's (u, x) pairs.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from planner.dynamics import InverseDynamics
from planner.kinematics.robot import RobotKinematics
from planner.timing.constraints import path_terms
from planner.timing.parametrize import Parametrization, RetimeFailed, parametrize, path_grid, preload
from planner.timing.timelaw import EndRampedLaw, smooth_profile
from planner.trajectory.segments import RetimedSegment, Segment, Timeline
from planner.trajectory.verification import DenseCheck, Verification

__all__ = ["RetimeFailed", "Retiming", "Parametrization", "retime", "parametrize", "path_grid", "preload", "TIME_LAWS"]


@dataclass
class Retiming:
    """Result of :func:`retime`.

    Attributes
    ----------
    segment
        The retimed segment (smoothed law), densely verified.
    raw
        The same path under TOPP-RA's own law (piecewise-constant ``s''``), not smoothed.
    verification
        Dense check of ``segment`` (None only inside :func:`retime`, before the check).
    toppra
        The TOPP-RA solution behind ``raw`` (grid, rows, speeds, controllable sets).
    safety
        Safety factor of the accepted attempt.
    original_duration, duration
        Path's own duration and the retimed one [s].
    compute_time_s
        Wall time of the whole retiming [s].
    attempts
        TOPP-RA runs (with lower safety factors or larger FRI margins).
    fri_margin
        FRI margin of the accepted attempt's TOPP-RA rows [m].
    grid_step
        Its TOPP-RA grid step [s of the path's clock].
    jerk_safety
        Fraction of the jerk bounds the jerk-limited law imposed at its nodes (None for the
        other laws).
    time_law
        ``smoothed`` (this module) or ``jerk_limited`` (:mod:`planner.timing.jerk_retime`).
    acceleration_safety
        Safety factor of its acceleration rows (``safety`` or below).
    smoothed
        Whether ``segment`` uses the smoothed law (else TOPP-RA's own law passed the check
        and the smoothed one did not).
    """

    segment: RetimedSegment
    raw: RetimedSegment
    verification: Verification | None
    toppra: Parametrization
    safety: float
    original_duration: float
    duration: float
    compute_time_s: float
    attempts: int
    smoothed: bool = True
    fri_margin: float = 0.0
    acceleration_safety: float = 0.0
    grid_step: float = 0.0
    jerk_safety: float | None = None
    time_law: str = "smoothed"


_log = logging.getLogger(__name__)

#: the time laws :func:`retime` can deliver
TIME_LAWS = ("smoothed", "jerk_limited")

#: dense-check limits about the FRI and the feet's loads (:func:`retime` raises the FRI
#: margin of the TOPP-RA rows after a smoothed law broke one of them)
_FRI_LIMITS = {"fri_margin", "vertical_load"}
#: that raise [m] (straight 0.3 m at its default duration: the smoothed law passes at a 40 mm
#: margin, fails at 20 and 30 mm; 0.45 m passes at 30 mm)
FRI_MARGIN_STEP = 0.02
#: limits whose TOPP-RA rows alone are tightened after a smoothed law broke one of them
_ACCELERATION_LIMITS = {"acceleration", "hip_acceleration"}


def _same_failure(failures: list[tuple], grid_step: float) -> bool:
    """Whether the last two failed smoothed laws ``(limit, where, s)`` broke the same limit at
    the same place, at path positions ``s`` within one TOPP-RA grid step of each other."""
    if len(failures) < 2:
        return False
    (l1, w1, t1), (l2, w2, t2) = failures[-2:]
    return l1 == l2 and w1 == w2 and abs(t1 - t2) <= grid_step + 1e-9


def retime(
    kin: RobotKinematics,
    idm: InverseDynamics,
    path: Segment,
    *,
    check: DenseCheck,
    rate_hz: float = 200.0,
    safety: float = 0.97,
    grid_step: float = 0.02,
    finer_grid_step: float | None = 0.01,
    smoothing: float = 0.05,
    fri_margin: float | None = None,
    attempts: int = 5,
    max_path_speed: float = 4.0,
    time_law: str = "smoothed",
) -> Retiming:
    """Shortest timing of a path that passes the dense check (see the module docstring).

    Parameters
    ----------
    kin, idm
        The numeric model.
    path
        A segment at rest at both ends whose own time is the path parameter (an
        :class:`planner.optimization.segment.OptimizedSegment`).
    check
        The dense check of each attempt (:class:`planner.checks.DenseChecker`).
    rate_hz
        Rate of the dense check [Hz].
    safety
        Initial fraction of the rate, acceleration and force limits imposed; lowered by 4 %
        after each attempt whose smoothed law failed the check on another limit than the FRI,
        the feet's loads or an acceleration (after an actuator or hip acceleration only the
        acceleration rows' factor is lowered).
    grid_step
        TOPP-RA grid step on the path's clock [s].
    finer_grid_step
        Grid step of a second round when no law passed on ``grid_step`` (None: no second
        round). Between grid points the rows are not imposed, and a path that needs its
        speed to keep the FRI in (a turn, a long side step) leaves no room to tighten them:
        a 30 deg turn and a 0.5 m side step found no law at 0.02 s and pass TOPP-RA's own law
        at 0.01 s (9.80 -> 6.59 s and 6.40 -> 4.66 s), for about twice the compute.
    smoothing
        Width of the phase-plane smoothing along the path [s of the path's clock] (0: keep
        TOPP-RA's law).
    fri_margin
        FRI margin of the TOPP-RA rows [m] (model's ``fri_margin`` when None), raised by
        :data:`FRI_MARGIN_STEP` after each attempt whose smoothed law failed the check on the
        FRI or the feet's loads (and back, with the safety factor lowered instead, when
        TOPP-RA finds no law at the raised margin); the dense check demands the physical
        limit (margin 0).
    attempts
        Largest number of TOPP-RA runs on each grid (a run that finds no law counts).
    max_path_speed
        Largest ``s'``: at most this many times faster than the path's own timing anywhere
        (near the path's rest points the platforms barely move, and an unbounded ``s'``
        there would make the time law jump).
    time_law
        ``smoothed``: steps 1-6 of the module docstring (the dense check at ``rate_hz``);
        ``jerk_limited``: the jerk-limited law of :mod:`planner.timing.jerk_retime`
        (continuous accelerations, the model's jerk bounds, checked on a grid of at least
        1 kHz whatever ``rate_hz``; ``smoothing`` and ``finer_grid_step`` unused).

    Raises
    ------
    RetimeFailed
        TOPP-RA found no parametrization, or no attempt passed the dense check.
    """
    if time_law not in TIME_LAWS:
        raise ValueError(f"time_law '{time_law}' ({', '.join(TIME_LAWS)})")
    t_start = time.perf_counter()
    steps = [grid_step] + ([finer_grid_step] if finer_grid_step and finer_grid_step < grid_step else [])
    if time_law == "jerk_limited":
        # one grid: it holds the path's knots, and a jerk-limited law that the NLP does not
        # find on it (the path needs more jerk than the bounds allow) it does not find on a
        # finer one either, at twice the cost
        steps = steps[:1]
    for i, step in enumerate(steps):
        try:
            if time_law == "jerk_limited":
                from planner.timing.jerk_retime import retime_jerk_limited_on_grid

                found = retime_jerk_limited_on_grid(kin, idm, path, check=check, rate_hz=rate_hz, safety=safety, grid_step=step,
                                                    fri_margin=fri_margin, attempts=attempts,
                                                    max_path_speed=max_path_speed)
            else:
                found = _retime_on_grid(kin, idm, path, check=check, rate_hz=rate_hz, safety=safety, grid_step=step,
                                        smoothing=smoothing, fri_margin=fri_margin, attempts=attempts,
                                        max_path_speed=max_path_speed)
        except RetimeFailed:
            if i == len(steps) - 1:
                raise
            _log.debug("retime: no law on a %.3f s grid, trying %.3f s", step, steps[i + 1])
            continue
        found.compute_time_s = time.perf_counter() - t_start
        found.grid_step = step
        return found
    raise AssertionError("unreachable")


def _retime_on_grid(
    kin: RobotKinematics,
    idm: InverseDynamics,
    path: Segment,
    *,
    check: DenseCheck,
    rate_hz: float,
    safety: float,
    grid_step: float,
    smoothing: float,
    fri_margin: float | None,
    attempts: int,
    max_path_speed: float,
) -> Retiming:
    """:func:`retime` on one TOPP-RA grid (its caller sets ``compute_time_s``)."""
    last: Verification | None = None  # the last failed check
    raw_failed: str | None = None  # the limit TOPP-RA's own law broke last
    fallback: Retiming | None = None  # the fastest TOPP-RA law that passed, should no smoothed one pass
    pending: list[Retiming] = []  # TOPP-RA's own laws not checked yet, in attempt order
    smoothed_failures: list[tuple] = []  # (limit, where, path position) of each failed smoothed law
    margin = kin.model.limits.fri_margin if fri_margin is None else fri_margin
    lowered = 0  # how often the safety factor was lowered
    acc_lowered = 0  # how often the acceleration rows' factor was lowered on its own
    raised = False  # whether the last adjustment raised the FRI margin
    halved = False  # whether the margin was halved because TOPP-RA found no law at the first
    terms = path_terms(kin, idm, path, *path_grid(path, grid_step))  # (the model, once per grid)

    def passes(found: Retiming) -> bool:
        nonlocal last
        seg = found.segment
        samples = Timeline([seg], [""]).sample(rate_hz)
        ver = check(samples, screen=5)  # (a failing attempt: known from a fifth of the samples)
        seg.checked = (samples, ver)
        found.verification = ver
        _log.debug("retime attempt %d (safety %.3f, acceleration %.3f, FRI margin %.3f m), %s law %.3f s: %s",
                   found.attempts, found.safety, found.acceleration_safety, found.fri_margin,
                   "smoothed" if found.smoothed else "TOPP-RA's", seg.duration,
                   "passed" if ver.ok else ver.violations[0])
        if not ver.ok:
            last = ver
        return ver.ok

    def have_fallback() -> bool:
        """Whether one of TOPP-RA's own laws passes (checked only when the answer matters: the
        smoothed law of a later attempt usually passes, and each check costs a dense check)."""
        nonlocal fallback, raw_failed
        while fallback is None and pending:
            found = pending.pop(0)
            if passes(found):
                fallback = found
                pending.clear()  # (the later laws are slower)
            else:
                raw_failed = found.verification.first[0]
        return fallback is not None

    for k in range(attempts):
        if _same_failure(smoothed_failures, grid_step) and have_fallback():
            break  # the last adjustment did not move the smoothed law's violation: it won't
        fac = safety * 0.96**lowered
        fac_acc = fac * 0.96**acc_lowered
        try:
            par = parametrize(kin, idm, path, safety=fac, acceleration_safety=fac_acc, grid_step=grid_step,
                              fri_margin=margin, max_path_speed=max_path_speed, terms=terms)
        except RetimeFailed:
            _log.debug("retime attempt %d (safety %.3f, acceleration %.3f, FRI margin %.3f m): no TOPP-RA law",
                       k + 1, fac, fac_acc, margin)
            if have_fallback():
                break  # (a larger FRI margin left TOPP-RA without a law: keep the one that passed)
            if raised:
                # the larger FRI margin left TOPP-RA without a law (a path that needs its speed
                # to keep the FRI in, e.g. a turn): go back, and tighten what TOPP-RA's own law
                # broke instead
                margin -= FRI_MARGIN_STEP
                if raw_failed in _ACCELERATION_LIMITS:
                    acc_lowered += 1
                else:
                    lowered += 1
                raised = False
            elif k == 0 and margin > 0.0 and not halved:
                # no law even at the first margin: the optimizer's timing kept the FRI inside
                # by half of it between the knots; so may this one
                margin *= 0.5
                halved = True
            else:
                raise
            continue
        law = par.law
        raw = RetimedSegment(path, law)
        attempt = dict(raw=raw, toppra=par, safety=fac, acceleration_safety=fac_acc, fri_margin=margin,
                       attempts=k + 1, original_duration=path.duration, compute_time_s=0.0, verification=None)
        if fallback is None:
            pending.append(Retiming(segment=raw, duration=raw.duration, smoothed=False, **attempt))
        if smoothing > 0:
            # smoothed, and ramped into and out of rest (no acceleration step at the ends)
            seg = RetimedSegment(path, EndRampedLaw(smooth_profile(law.s, law.sd, smoothing)))
            smoothed = Retiming(segment=seg, duration=seg.duration, smoothed=True, **attempt)
            if passes(smoothed):
                return smoothed
            limit, where, t_fail = smoothed.verification.first[:3]  # where on the path (clocks differ)
            smoothed_failures.append((limit, where, float(smoothed.segment.law(np.array([t_fail]))[0][0])))
        elif have_fallback():
            break  # (no smoothing: TOPP-RA's own law is the answer)
        # the next attempt tightens what the smoothed law broke: the FRI rows' margin after an
        # FRI or load-split failure (the safety factor scales the rate, acceleration and
        # force rows only), else the safety factor
        failed = smoothed_failures[-1][0] if smoothed_failures else None
        raised = failed in _FRI_LIMITS
        if raised:
            margin += FRI_MARGIN_STEP
        elif failed in _ACCELERATION_LIMITS:
            # only the acceleration rows: slower speeds could break the FRI of a path that
            # needs its speed (a turn: TOPP-RA found no law at a 4 % lower factor for all rows)
            acc_lowered += 1
        else:
            lowered += 1
    if have_fallback():
        return fallback
    if last is None:  # (every run found no law)
        raise RetimeFailed("TOPP-RA found no parametrization of the path within the limits",
                           limit="path", where="toppra")
    limit, where, t, value, bound = last.first
    raise RetimeFailed(f"no retiming passed the dense check: {last.violations[0]}", limit=limit,
                       where=where, time=t, value=value, bound=bound)
