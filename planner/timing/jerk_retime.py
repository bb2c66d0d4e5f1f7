"""Retiming with the jerk-limited time law (:func:`planner.timing.toppra.retime` with
``time_law="jerk_limited"``).

On one TOPP-RA grid that also holds the path's own knots (between them the optimizer's jerk is
constant, so the path's third derivative is exact on every interval):

1. TOPP-RA on the grid (:func:`planner.timing.toppra.parametrize`): the fastest law and the
   rows it keeps;
2. the jerk-limited law on the same grid and rows (:func:`planner.timing.jerk_law.jerk_limited_law`),
   warm-started from TOPP-RA's;
3. the dense check on a grid of :func:`planner.trajectory.verification.check_rate` (at least
   1 kHz, a multiple of the output rate): every output sample is a check sample, so the
   answer is the same at any output rate;
4. a failure tightens what failed and repeats from 1 or 2: the jerk rows' factor after a jerk
   failure (10 %), the FRI margin after an FRI or load-split failure, the acceleration rows'
   factor after an acceleration, else the safety factor of every rate, acceleration and force
   row (4 %). When the NLP finds no law the FRI margin is halved once.

TOPP-RA's own law is never returned: its accelerations jump at every grid point.
"""

from __future__ import annotations

import logging

import numpy as np

from planner.dynamics import InverseDynamics
from planner.kinematics.robot import RobotKinematics
from planner.timing.constraints import path_terms
from planner.timing.jerk_law import JerkLawFailed, jerk_limited_law
from planner.trajectory.segments import RetimedSegment, Segment, Timeline
from planner.trajectory.verification import DenseCheck, check_rate

__all__ = ["retime_jerk_limited_on_grid", "JERK_LIMITS", "at_rest_ends"]

_log = logging.getLogger(__name__)

#: dense-check limits whose failure lowers the jerk rows' factor
JERK_LIMITS = {"jerk", "hip_jerk"}
_FRI_LIMITS = {"fri_margin", "vertical_load"}
_ACCELERATION_LIMITS = {"acceleration", "hip_acceleration"}


def at_rest_ends(path: Segment, tol: float = 1e-9) -> bool:
    """Whether the path's platforms have zero rates and accelerations at both ends (then the
    law may leave and reach its ends at any ``s'``: the robot stands still there)."""
    row = path.coords(np.array([0.0, path.duration]))
    return bool(np.abs(row[:, 18:]).max() <= tol)


def _jerk_law(model, par, terms, jerk_safety: float, moving_ends: bool):
    """The jerk-limited law of a TOPP-RA solution: rest to rest first (the law leaves and
    reaches rest with zero path acceleration), and only if there is none, with free end
    speeds (``moving_ends``: a path at rest at its ends). Free ends start the law at the
    path's own jerk times the end speed cubed at once, which the node rows bound less
    tightly (the first samples' jerk exceeded them)."""
    try:
        return jerk_limited_law(model, par.rows, terms, par.law, jerk_safety=jerk_safety,
                                x_max=par.controllable[:, 1])
    except JerkLawFailed:
        if not moving_ends:
            raise
    return jerk_limited_law(model, par.rows, terms, par.law, jerk_safety=jerk_safety, moving_ends=True,
                            x_max=par.controllable[:, 1])


def retime_jerk_limited_on_grid(
    kin: RobotKinematics,
    idm: InverseDynamics,
    path: Segment,
    *,
    check: DenseCheck,
    rate_hz: float,
    safety: float,
    grid_step: float,
    fri_margin: float | None,
    attempts: int,
    max_path_speed: float,
    jerk_safety: float = 0.9,
):
    """The shortest jerk-limited law of ``path`` that passes the dense check on one grid
    (steps 1-4 of the module docstring; arguments as :func:`planner.timing.toppra.retime`).

    Returns
    -------
    planner.timing.toppra.Retiming
        ``segment`` under the jerk-limited law (``raw``: TOPP-RA's own law of that attempt,
        unchecked), ``compute_time_s`` set by the caller.

    Raises
    ------
    planner.timing.toppra.RetimeFailed
        No attempt passed.
    """
    from planner.timing.toppra import RetimeFailed, Retiming, parametrize, path_grid

    model = kin.model
    if model.actuator.jerk_max is None and model.limits.hip_jerk_max is None:
        raise ValueError("time_law='jerk_limited' needs actuator.jerk_max or limits.hip_jerk_max in the model")
    grid = path_grid(path, grid_step, extra=getattr(path, "knot_times", None))
    terms = path_terms(kin, idm, path, *grid)
    moving_ends = at_rest_ends(path)
    check_hz = check_rate(rate_hz)
    margin = model.limits.fri_margin if fri_margin is None else fri_margin
    lowered = acc_lowered = jerk_lowered = 0
    halved = False
    last = None
    for k in range(attempts):
        fac = safety * 0.96**lowered
        fac_acc = fac * 0.96**acc_lowered
        fac_jerk = jerk_safety * 0.9**jerk_lowered
        try:
            par = parametrize(kin, idm, path, safety=fac, acceleration_safety=fac_acc, grid_step=grid_step,
                              fri_margin=margin, max_path_speed=max_path_speed, terms=terms, grid=grid)
            found = _jerk_law(model, par, terms, fac_jerk, moving_ends)
        except (RetimeFailed, JerkLawFailed) as exc:
            _log.debug("jerk-limited retime attempt %d (FRI margin %.3f m): %s", k + 1, margin, exc)
            if margin > 0.0 and not halved:
                margin *= 0.5
                halved = True
                continue
            raise RetimeFailed(f"no jerk-limited time law within the limits: {exc}", limit="jerk",
                               where="time law") from exc
        seg = RetimedSegment(path, found.law)
        samples = Timeline([seg], [""]).sample(check_hz)
        ver = check(samples)
        _log.debug("jerk-limited retime attempt %d (safety %.3f, acceleration %.3f, jerk %.3f, FRI margin %.3f m),"
                   " law %.3f s: %s", k + 1, fac, fac_acc, fac_jerk, margin, seg.duration,
                   "passed" if ver.ok else ver.violations[0])
        if ver.ok:
            seg.checked = (samples, ver)
            return Retiming(segment=seg, raw=RetimedSegment(path, par.law), verification=ver, toppra=par,
                            safety=fac, original_duration=path.duration, duration=seg.duration,
                            compute_time_s=0.0, attempts=k + 1, smoothed=True, fri_margin=margin,
                            acceleration_safety=fac_acc, jerk_safety=fac_jerk, time_law="jerk_limited")
        last = ver
        failed = ver.first[0]
        if failed in JERK_LIMITS:
            jerk_lowered += 1
        elif failed in _FRI_LIMITS:
            margin += 0.02
        elif failed in _ACCELERATION_LIMITS:
            acc_lowered += 1
        else:
            lowered += 1
    limit, where, t, value, bound = last.first
    raise RetimeFailed(f"no jerk-limited retiming passed the dense check: {last.violations[0]}", limit=limit,
                       where=where, time=t, value=value, bound=bound)
