"""Minimum-time steps: the shortest duration the optimizer can plan, by bracketing and bisection.

The step OCP has fixed phase durations; the shortest feasible one is found outside it, by
bisection on the duration ``T`` of a request: a trial is *feasible* when
:meth:`StepPlanner.plan` returns a plan (the solver found a point inside every constraint
and the dense check of every limit passed), *infeasible* when it raises
:class:`~planner.optimization.planner.Infeasible`. Every trial uses the same number of
grid intervals (the knot density is scaled with ``1 / T``), so all trials share one NLP
structure and each solve warm-starts from the previous successful one of that size (the
planner does that by itself).

Two lower bounds need no solve (:func:`rest_to_rest_time`): a rest-to-rest motion over ``d``
with ``|v| <= v_max`` and ``|a| <= a_max`` takes at least ``d / v_max + v_max / a_max``
(``2 sqrt(d / a_max)`` when the speed limit is not reached); it applies to the hip's travel
under ``hip_acceleration_max`` and to every actuator's change of length under its velocity
and acceleration limits (:func:`shift_time_lower_bound`).

The result is the shortest *feasible* duration found, within ``tol`` of the infeasible one
below it: the true minimum lies in ``(duration - tol, duration]`` if feasibility is monotone
in ``T``, and if the solver's verdict is right (an iteration-capped solve may call a hard but
feasible duration infeasible, which can only lengthen the answer).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from planner.kinematics.robot import RobotKinematics
from planner.optimization.phases import Stance
from planner.optimization.planner import Infeasible, StepPlanner, StepResult
from planner.optimization.transcription import OcpOptions
from planner.rotations import quat_from_rpy

__all__ = ["Trial", "MinimumTimeResult", "minimum_duration", "minimum_time_shift", "shift_time_lower_bound",
           "rest_to_rest_time"]


@dataclass(frozen=True)
class Trial:
    """One solve of the search: duration [s], verdict, the limit named when infeasible, and
    the wall time of the solve [s]."""

    duration: float
    feasible: bool
    limit: str | None
    wall_time_s: float


@dataclass
class MinimumTimeResult:
    """The shortest feasible duration found.

    Attributes
    ----------
    duration
        Shortest feasible duration [s].
    result
        The plan at that duration.
    lower
        Largest duration known infeasible [s] (``duration - lower <= tol`` on success).
    tolerance
        Requested bracket width [s].
    trials
        Every solve, in order.
    wall_time_s
        Total search time [s].
    """

    duration: float
    result: StepResult
    lower: float
    tolerance: float
    trials: list[Trial] = field(default_factory=list)
    wall_time_s: float = 0.0


def rest_to_rest_time(distance: float, v_max: float, a_max: float) -> float:
    """Shortest time [s] to cover ``distance`` [m] from rest to rest with ``|v| <= v_max``
    [m/s] and ``|a| <= a_max`` [m/s^2] (bang-bang, with a cruise phase if ``v_max`` is reached)."""
    d = abs(distance)
    if d * a_max <= v_max**2:
        return 2.0 * math.sqrt(d / a_max)
    return d / v_max + v_max / a_max


def _pose_vector(stance: Stance, hip: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The (21,) state of a stance (``hip`` replacing its hip pose)."""
    parts = []
    for p, rpy in (hip or stance.hip, stance.foot1, stance.foot2):
        parts += [np.asarray(p, float), quat_from_rpy(*np.asarray(rpy, float))]
    return np.concatenate(parts)


def shift_time_lower_bound(kin: RobotKinematics, start: Stance, hip: tuple[np.ndarray, np.ndarray]) -> float:
    """A duration [s] below which no hip shift from ``start`` to ``hip`` can pass the dense check.

    The larger of the hip's rest-to-rest time over its travel under ``hip_acceleration_max``
    and each actuator's rest-to-rest time over its change of length under the actuator's
    velocity and acceleration limits (both ends at rest, every limit a hard bound).
    """
    model = kin.model
    travel = float(np.linalg.norm(np.asarray(hip[0], float) - np.asarray(start.hip[0], float)))
    bound = rest_to_rest_time(travel, np.inf, model.limits.hip_acceleration_max)
    lengths = kin.positions(np.stack([_pose_vector(start), _pose_vector(start, hip)]))["length"]
    act = model.actuator
    stroke = float(np.abs(lengths[1] - lengths[0]).max())
    return max(bound, rest_to_rest_time(stroke, act.velocity_max, act.acceleration_max))


def _trial(planner: StepPlanner, kind: str, duration: float, intervals: int, options: OcpOptions,
           request: dict, trials: list[Trial], alive: list[OcpOptions]) -> StepResult | None:
    """Plan at ``duration`` on ``intervals`` grid intervals; None when infeasible.

    The trial's options are kept in ``alive`` for the whole search: the planner remembers
    refined options by the identity of the options object, which must not be recycled.
    """
    opts = replace(options, knots_per_second=intervals / duration)
    alive.append(opts)
    start = time.perf_counter()
    try:
        result = planner.plan(kind, duration=duration, options=opts, **request)
    except Infeasible as exc:
        trials.append(Trial(duration, False, str(exc.details.get("limit")), time.perf_counter() - start))
        return None
    trials.append(Trial(duration, True, None, time.perf_counter() - start))
    return result


def minimum_duration(
    planner: StepPlanner,
    kind: str,
    *,
    t_lo: float,
    t_hi: float,
    tol: float = 0.05,
    intervals: int | None = None,
    options: OcpOptions | None = None,
    grow: float = 1.5,
    max_grow: int = 4,
    check_lower: bool = False,
    **request,
) -> MinimumTimeResult:
    """Shortest duration of a step request that the planner can plan (bracketing, bisection).

    Parameters
    ----------
    planner
        The step planner (its warm starts carry over between trials).
    kind
        Step kind, e.g. ``shift``.
    t_lo, t_hi
        Initial bracket [s]: ``t_lo`` is taken as infeasible (a proven bound such as
        :func:`shift_time_lower_bound`) unless ``check_lower``; ``t_hi`` is tried first and
        grown by ``grow`` (at most ``max_grow`` times) until feasible.
    tol
        Stop when the bracket is at most this wide [s].
    intervals
        Grid intervals of every trial (default: ``t_hi`` times the options' knot density).
    options
        OCP options (the knot density is overridden per trial).
    check_lower
        Solve at ``t_lo`` too; if it is feasible, the bracket moves down (by ``1 / grow``).
    **request
        The other fields of :meth:`StepPlanner.plan` (``start``, ``target``, ...).

    Returns
    -------
    MinimumTimeResult

    Raises
    ------
    Infeasible
        No feasible duration up to ``t_hi * grow ** max_grow``.
    """
    if not 0.0 < t_lo < t_hi:
        raise ValueError(f"need 0 < t_lo < t_hi, got {t_lo}, {t_hi}")
    options = options or planner.options
    n = intervals or max(3, int(math.ceil(t_hi * options.knots_per_second)))
    trials: list[Trial] = []
    alive: list[OcpOptions] = []
    wall = time.perf_counter()
    best = _trial(planner, kind, t_hi, n, options, request, trials, alive)
    for _ in range(max_grow):
        if best is not None:
            break
        t_lo, t_hi = t_hi, t_hi * grow
        best = _trial(planner, kind, t_hi, n, options, request, trials, alive)
    if best is None:
        raise Infeasible(f"step '{kind}': no feasible duration up to {t_hi:.3f} s",
                         limit=trials[-1].limit, duration=t_hi)
    while check_lower:
        low = _trial(planner, kind, t_lo, n, options, request, trials, alive)
        if low is None:
            break
        best, t_hi, t_lo = low, t_lo, t_lo / grow
    while t_hi - t_lo > tol:
        mid = 0.5 * (t_lo + t_hi)
        res = _trial(planner, kind, mid, n, options, request, trials, alive)
        if res is None:
            t_lo = mid
        else:
            best, t_hi = res, mid
    return MinimumTimeResult(duration=t_hi, result=best, lower=t_lo, tolerance=tol, trials=trials,
                             wall_time_s=time.perf_counter() - wall)


def minimum_time_shift(
    planner: StepPlanner,
    start: Stance,
    hip: tuple[np.ndarray, np.ndarray],
    *,
    t_hi: float,
    t_lo: float | None = None,
    tol: float = 0.05,
    intervals: int | None = None,
    options: OcpOptions | None = None,
    **kwargs,
) -> MinimumTimeResult:
    """Minimum-time double-support hip shift (7.4.4-7.4.5) from ``start`` to the hip pose ``hip``.

    The hip acceleration bound in force is the model's ``hip_acceleration_max`` (the OCP
    imposes ``rate_safety`` times it at knots and midpoints, the dense check the bound itself);
    ``t_lo`` defaults to :func:`shift_time_lower_bound` (hip acceleration, actuator velocity
    and acceleration), so it needs no solve.

    Parameters
    ----------
    planner
        Step planner.
    start
        Start stance (at rest).
    hip
        Goal hip pose ``(p, rpy)`` [m, rad].
    t_hi
        A duration expected to be feasible [s].
    t_lo, tol, intervals, options, **kwargs
        As in :func:`minimum_duration`.

    Returns
    -------
    MinimumTimeResult
    """
    if t_lo is None:
        t_lo = shift_time_lower_bound(planner.kin, start, hip)
    return minimum_duration(planner, "shift", t_lo=t_lo, t_hi=t_hi, tol=tol, intervals=intervals,
                            options=options, start=start, target={"hip": hip}, **kwargs)
