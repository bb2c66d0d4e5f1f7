"""Walking: the ``walk`` step kind as receding windows of a few swings, stitched while moving.

A walk (contract ``walk``: ``distance``, ``lateral``, ``angle``, ``step_length``) is made of
*parts*, each from rest to rest (:func:`walk_parts`): a straight part (7.5.1, Table 7.2: the
feet pass each other), a sideways part (7.5.2, Table 7.3) and a turn (7.5.3, segments of at
most the planner's turn segment), in that order. Within a part the hip never stops: only the
part's start and end are at rest.

A straight or sideways part of any length is planned in windows
(:func:`plan_walk_part`), so that the time per metre does not grow with the distance:

1. a window is the part's phases from its start (a lift-off, the hip moving) through
   :data:`WINDOW_SWINGS` swings, closed by a double-support ``hold`` that brings the robot to
   rest (a terminal state the optimizer can always reach, as in receding-horizon control);
   the first window, from rest, is smaller (:data:`FIRST_WINDOW`);
2. of its solution the phases up to the lift-off of swing :data:`COMMIT_SWINGS` + 1 are kept;
   at that knot both feet stand and the hip moves on;
3. the next window starts at that knot's state (pose, rate and acceleration of the hip:
   :attr:`planner.optimization.phases.StepPlan.start_rates`), so the kept pieces meet in
   pose, rate and acceleration; the last window runs to the part's end (its centring).

Every window of the steady middle of a walk has the same phases, translated by the distance
one window commits: the optimizer's structure of that size is built once, and each window
starts from the previous window's solution moved there, with its multipliers
(:meth:`planner.optimization.planner.StepPlanner.plan`), which takes a few iterations.

The kept pieces are one continuous path from rest to rest (an
:class:`planner.optimization.segment.OptimizedSegment`), which the planner retimes and checks
densely like any other step's path (:class:`planner.api.Planner`).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import replace

import numpy as np

from planner.model import RobotModel
from planner.optimization.footholds import on_terrain
from planner.optimization.phases import InvalidStep, Phase, Stance, StepPlan, phases_for, walk_phases
from planner.optimization.options import OcpOptions
from planner.optimization.planner import StepPlanner
from planner.optimization.refine import SLOWER_LIMITS, tighten
from planner.optimization.segment import OptimizedSegment
from planner.optimization.stances import stance_of
from planner.trajectory.segments import PhaseSpan, Timeline, moving_list
from planner.terrain import Terrain

__all__ = ["WINDOW_SWINGS", "COMMIT_SWINGS", "FIRST_WINDOW", "HOLD_TIME", "walk_reach", "default_step_length",
           "walk_parts", "windows", "plan_walk_part", "plan_walk"]

#: swings planned in one window
WINDOW_SWINGS = 3
#: swings of a window kept before the next window starts (at the next lift-off)
COMMIT_SWINGS = 2
#: re-plans of a walk part whose stitched path fails its dense check, margins tightened
WALK_REFINEMENTS = 2
#: how much longer a walk part's phases get when its check breaks a limit of
#: :data:`planner.optimization.refine.SLOWER_LIMITS` and its timing is the planner's
WALK_STRETCH = 1.15

_log = logging.getLogger(__name__)
#: the first window (from rest: a weight shift first) plans this many swings and keeps one:
#: it is solved from the initial guess, and a smaller window solves sooner
FIRST_WINDOW = (2, 1)
#: duration of the double-support phase that ends a window at rest [s]
HOLD_TIME = 0.6
#: share of the geometric reach (:func:`walk_reach`) a default step uses: the reach holds
#: for a level hip over a level foot at the actuators' length limits; the walk needs room
#: for the hip's lean over the stance foot and for the joint-angle limits
REACH_SHARE = {"x": 0.7, "y": 0.6}


def walk_reach(model: RobotModel, hip_height: float | None = None) -> dict[str, float]:
    """How far a foot reaches from its nominal place under a level hip, along the hip's x
    and y [m].

    For a foot displaced by ``d`` along an axis (level, flat on the ground) under a level
    hip at ``hip_height``, every limb's length ``|a - (o + d + b)|`` (hip joint ``a``, foot
    joint ``b`` in the foot frame at the leg's nominal foot origin ``o``) must lie within
    the actuator's range less ``length_margin``. The reach along an axis is the smallest,
    over both legs and both directions, of the largest such ``|d|`` (for y, only outward:
    inward the other foot is in the way).

    Returns
    -------
    dict
        ``{"x": ..., "y": ...}`` [m].
    """
    h = float(model.nominal_hip_height if hip_height is None else hip_height)
    lo = model.actuator.length_min + model.limits.length_margin
    hi = model.actuator.length_max - model.limits.length_margin
    ends = (2, 0, 0, 1, 1, 2)  # limbs A..F end at the foot joints FA, BC, BC, DE, DE, FA
    steps = np.arange(0.0, 2.0, 0.002)
    reach = {}
    for name, axis in (("x", 0), ("y", 1)):
        best = np.inf
        for leg in model.legs:
            # the foot origin in the hip frame, the hip level at height h above the ground
            o = np.array([leg.origin_in_hip[0], leg.origin_in_hip[1], leg.sole_offset - h])
            signs = (1.0, -1.0) if name == "x" else (float(np.sign(leg.origin_in_hip[1])) or 1.0,)
            for sign in signs:
                ok = np.ones_like(steps, dtype=bool)
                for j, e in enumerate(ends):
                    b = o + leg.foot_joints_in_foot[e]
                    d = np.zeros((len(steps), 3))
                    d[:, axis] = sign * steps
                    length = np.linalg.norm(leg.hip_joints_in_hip[j] - (b + d), axis=1)
                    ok &= (length >= lo) & (length <= hi)
                first_bad = np.flatnonzero(~ok)
                best = min(best, float(steps[first_bad[0] - 1]) if first_bad.size and first_bad[0] > 0 else 0.0)
        reach[name] = best
    return reach


def default_step_length(model: RobotModel, hip_height: float | None = None) -> dict[str, float]:
    """The default ``step_length`` of a walk [m], ``{"x": straight, "y": sideways}``.

    Straight: a passing swing moves its foot from about ``u`` behind the stance foot to
    ``u`` ahead, the hip over the stance foot, so a swing spans twice the leg's reach along x.
    Sideways: the swing foot moves outward from beside the stance foot, within the outward
    reach along y. Each is :data:`REACH_SHARE` of that geometric bound, rounded down to 5 cm
    (see docs/walking.md for how the shares were chosen); below the nominal hip height the
    sideways default is at most the nominal height's.
    """
    reach = walk_reach(model, hip_height)
    x = 2.0 * REACH_SHARE["x"] * reach["x"]
    y = REACH_SHARE["y"] * reach["y"]
    if hip_height is not None and hip_height < model.nominal_hip_height:
        # below the nominal height the lengths alone let a foot go further sideways, but the
        # forces and joint ranges of the bent legs do not: the sideways default stays the
        # nominal height's (docs/walking.md)
        y = min(y, REACH_SHARE["y"] * walk_reach(model)["y"])
    return {"x": max(0.05, math.floor(x / 0.05) * 0.05), "y": max(0.05, math.floor(y / 0.05) * 0.05)}


def walk_parts(model: RobotModel, start: Stance, *, distance: float = 0.0, lateral: float = 0.0,
               angle: float = 0.0, step_length: float | None = None, hip_height: float | None = None,
               lead_foot: int | None = None, duration: float | None = None,
               turn_segment_max: float | None = None, terrain: Terrain | None = None) -> list[StepPlan]:
    """The parts of a walk, each from rest to rest: straight (``distance``), sideways
    (``lateral``), turn (``angle``), in this order, those that are non-zero.

    ``distance`` and ``lateral`` are along the start hip's x and y (the turn comes last, so
    they are also the hip's axes while it walks them); ``angle`` turns about the vertical
    through the hip (the ``turn`` kind's segments, 7.5.3). ``step_length`` None: the
    default of each direction (:func:`default_step_length`). ``lead_foot`` is the first
    part's (a later sideways part leads with the foot on its moving side, the turn with foot
    2 as the ``turn`` kind). ``duration`` is shared by the
    parts in proportion to their nominal durations.

    Raises
    ------
    InvalidStep
        Nothing to walk (field ``distance``), or a bad ``step_length``.
    """
    if distance == 0.0 and lateral == 0.0 and angle == 0.0:
        raise InvalidStep("a walk needs a non-zero 'distance', 'lateral' or 'angle'", field="distance")
    if step_length is not None and not step_length > 0.0:
        raise InvalidStep("'step_length' must be > 0", field="step_length")
    hip_h = float(hip_height if hip_height is not None else start.hip[0][2])
    defaults = default_step_length(model, hip_h)
    parts: list[StepPlan] = []
    stance = start.copy()
    for value, key in ((distance, "x"), (lateral, "y")):
        if value == 0.0:
            continue
        d = step_length if step_length is not None else defaults[key]
        kw = {"distance": value} if key == "x" else {"lateral": value}
        # lead_foot is the first part's: the sideways part of a walk both ways leads with the
        # foot on its moving side (the other one would swing into it)
        lead = lead_foot if not parts else None
        part = walk_phases(model, stance, step_length=d, hip_height=hip_h, lead_foot=lead, **kw)
        if terrain is not None:
            part = on_terrain(model, part, terrain)
        parts.append(part)
        stance = part.goal.copy()
    if angle != 0.0:
        part = phases_for(model, "turn", stance, angle=angle, hip_height=hip_h, turn_segment_max=turn_segment_max)
        if terrain is not None:
            part = on_terrain(model, part, terrain)
        parts.append(part)
    if duration is not None:
        total = sum(p.duration for p in parts)
        parts = [replace(p, phases=[replace(ph, duration=ph.duration * duration / total) for ph in p.phases])
                 for p in parts]
    return parts


def _swing_indices(plan: StepPlan) -> list[int]:
    return [i for i, ph in enumerate(plan.phases) if ph.support != "both"]


def windows(plan: StepPlan, window_swings: int = WINDOW_SWINGS, commit_swings: int = COMMIT_SWINGS,
            first_window: tuple[int, int] = FIRST_WINDOW) -> list[tuple[int, int, int]]:
    """How a walk part is cut into windows: ``(first, last, keep)`` phase indices per window,
    the window holding phases ``first..last`` (inclusive; ``last`` the part's final phase for
    the last window, else a swing, after which the window adds its ``hold``) and keeping
    phases ``first..keep - 1``. The first window plans ``first_window[0]`` swings and keeps
    ``first_window[1]``, every other one ``window_swings`` and ``commit_swings``."""
    for w, c in ((window_swings, commit_swings), first_window):
        if not 1 <= c < w:
            raise ValueError("a window keeps at least one of its swings and plans at least one more")
    swings = _swing_indices(plan)
    out = []
    first, s = 0, 0  # first phase of the window, index into swings of its first swing
    size, keeps = first_window
    while True:
        if len(swings) - s <= size:
            out.append((first, len(plan.phases) - 1, len(plan.phases)))
            return out
        keep = swings[s + keeps]  # the lift-off of the first swing not kept
        out.append((first, swings[s + size - 1], keep))
        first, s = keep, s + keeps
        size, keeps = window_swings, commit_swings


def _window_plan(part: StepPlan, first: int, last: int, start: Stance, rates: np.ndarray | None) -> StepPlan:
    """The StepPlan of a window: phases ``first..last`` of ``part`` from ``start`` (hip moving
    at ``rates``), closed by a ``hold`` at rest unless it reaches the part's end."""
    phases = [replace(ph) for ph in part.phases[first:last + 1]]
    feet = {1: start.foot1, 2: start.foot2}
    for ph in phases:
        if ph.swing_foot is not None:
            feet[ph.swing_foot] = ph.foot_end
    goal = start.with_foot(1, feet[1]).with_foot(2, feet[2])
    if last == len(part.phases) - 1:
        goal.hip = part.goal.hip
    else:
        mid = 0.5 * (np.asarray(feet[1][0]) + np.asarray(feet[2][0]))
        goal.hip = (np.array([mid[0], mid[1], part.hip_height]), np.array([0.0, 0.0, float(part.start.hip[1][2])]))
        phases.append(Phase("hold", "both", HOLD_TIME, fri_target="centre"))
    return StepPlan("walk", phases, start, goal, part.hip_height, list(part.notes), start_rates=rates,
                    terrain=part.terrain)


def _solver_record(results: list) -> dict:
    """The schema's ``solver`` record of a part's windows together."""
    names = {r.name for r in results}
    bad = [r.status for r in results if not r.success]
    return {"name": names.pop() if len(names) == 1 else "+".join(sorted(names)),
            "status": bad[-1] if bad else results[-1].status,
            "iterations": int(sum(r.iterations for r in results)),
            "solve_time_s": float(sum(r.solve_time_s for r in results)),
            "objective": float(sum(r.objective for r in results)),
            "windows": len(results)}


def plan_walk_part(steps: StepPlanner, part: StepPlan, *, solver: str = "ipopt",
                   time_limit_s: float | None = None, rate_hz: float = 200.0,
                   window_swings: int = WINDOW_SWINGS, commit_swings: int = COMMIT_SWINGS,
                   jerk_limits: bool = True, timed: bool = False, check_hz: float | None = None) -> OptimizedSegment:
    """One part of a walk as one continuous path from rest to rest (see the module docstring),
    checked densely as a whole and re-planned with tightened margins when the check fails.

    The windows are planned unchecked (a window's motion is cut where the next one starts);
    with ``check_hz``, the stitched path is checked on that grid by the step planner's dense
    check (the physical limits), and when it breaks a limit the OCP has a margin for, the
    whole part is planned again with that margin tightened (:func:`planner.optimization.
    refine.tighten`, at most :data:`WALK_REFINEMENTS` times, within ``time_limit_s``). The
    last path is returned with its check (``checked``, reused by the plan's final check); a
    path that still fails is the final check's to report.

    Parameters
    ----------
    steps
        The step planner (its warm starts carry from one window to the next).
    part
        A ``walk`` phase sequence (:func:`planner.optimization.phases.walk_phases`) or a
        ``turn`` (planned in one window).
    solver, time_limit_s, rate_hz, jerk_limits
        As for :meth:`StepPlanner.plan`; ``time_limit_s`` covers the whole part;
        ``jerk_limits`` False for a path whose timing a time law replaces.
    timed
        The part's phase durations come from the request's ``duration``: kept as they are
        (else the optimizer may lengthen swings to the jerk bound).
    check_hz
        Rate of the part's dense check [Hz] (None: unchecked, for a path a time law replaces).

    Raises
    ------
    planner.optimization.planner.Infeasible, TimeLimitReached
        A window finds no solution (details add ``window``).
    """
    t_end = None if time_limit_s is None else time.perf_counter() + time_limit_s
    opt = replace(steps.options)
    seg = None
    for attempt in range(1 + WALK_REFINEMENTS):
        left = None if t_end is None else max(0.25, t_end - time.perf_counter())
        try:
            planned = _plan_part(steps, part, opt, solver=solver, time_limit_s=left, rate_hz=rate_hz,
                                 window_swings=window_swings, commit_swings=commit_swings,
                                 jerk_limits=jerk_limits, timed=timed)
        except Exception:
            if seg is None:
                raise
            break  # a re-plan with tightened margins failed: the last path's check is the answer
        seg = planned
        if check_hz is None or steps.check is None:
            break
        samples = Timeline([seg], [""]).sample(check_hz)
        ver = steps.check(samples, terrain=part.terrain)
        seg.checked = (samples, ver)
        if ver.ok or attempt == WALK_REFINEMENTS or (t_end is not None and time.perf_counter() >= t_end):
            break
        if not timed and ver.limits & SLOWER_LIMITS:
            # the timing is the planner's: a slower part needs less of the rates, the jerk and
            # of the inertial yaw moment on the stance sole
            part = replace(part, phases=[replace(ph, duration=WALK_STRETCH * ph.duration) for ph in part.phases])
        elif not tighten(opt, ver, steps.model):
            break
        _log.debug("dense check of a walk part failed (%s): re-planning it with tighter margins", ver.violations[0])
    return seg


def _plan_part(steps: StepPlanner, part: StepPlan, opt: OcpOptions, *, solver: str, time_limit_s: float | None,
               rate_hz: float, window_swings: int, commit_swings: int, jerk_limits: bool,
               timed: bool) -> OptimizedSegment:
    """:func:`plan_walk_part`'s windows under the options ``opt``, stitched (unchecked)."""
    t_end = None if time_limit_s is None else time.perf_counter() + time_limit_s
    if part.kind == "turn":
        result = steps.plan("turn", step_plan=part, duration=part.duration if timed else None, solver=solver,
                            time_limit_s=time_limit_s, rate_hz=rate_hz, check=False, jerk_limits=jerk_limits,
                            options=opt)
        return OptimizedSegment.from_result(result)
    cuts = windows(part, window_swings, commit_swings)
    times, xs, js, spans, solved = [0.0], [], [], [], []
    start, rates = part.start.copy(), part.start_rates
    x_start = None
    for w, (first, last, keep) in enumerate(cuts):
        plan = _window_plan(part, first, last, start, rates)
        left = None if t_end is None else max(0.25, t_end - time.perf_counter())
        try:
            result = steps.plan("walk", step_plan=plan, duration=plan.duration if timed else None, solver=solver,
                                time_limit_s=left, rate_hz=rate_hz, check=False, jerk_limits=jerk_limits,
                                options=opt)
        except Exception as exc:
            if hasattr(exc, "details"):
                exc.details.setdefault("window", w)
            raise
        problem = result.problem
        x, _, j = problem.unpack(result.solver.w)
        n_keep = keep - first
        k_cut = problem.index["phase_knots"][n_keep - 1][1]
        t0 = times[-1]
        if x_start is None:
            xs.append(x[0:1])
        # the window starts exactly where the last one was cut (its first knot is fixed to it)
        xs.append(x[1:k_cut + 1])
        js.append(j[:k_cut])
        times.extend(t0 + problem.times[1:k_cut + 1])
        x_start = x[k_cut]
        for i in range(n_keep):
            k0, k1 = problem.index["phase_knots"][i]
            ph = plan.phases[i]
            spans.append(PhaseSpan(ph.name, ph.support, moving_list(ph.support), t0 + problem.times[k0],
                                   t0 + problem.times[k1]))
        solved.append(result.solver)
        start = stance_of(x_start)
        rates = np.concatenate([x_start[18:24], x_start[36:42]])
    # a double-support phase cut between two windows is one phase of the part
    merged: list[PhaseSpan] = []
    for sp in spans:
        if merged and merged[-1].name == sp.name:
            merged[-1].t1 = sp.t1
        else:
            merged.append(sp)
    return OptimizedSegment(np.array(times), np.concatenate(xs), np.concatenate(js), merged, _solver_record(solved))


def plan_walk(steps: StepPlanner, start: Stance, *, distance: float = 0.0, lateral: float = 0.0,
              angle: float = 0.0, step_length: float | None = None, hip_height: float | None = None,
              lead_foot: int | None = None, duration: float | None = None, solver: str = "ipopt",
              time_limit_s: float | None = None, rate_hz: float = 200.0,
              jerk_limits: bool = True, terrain: Terrain | None = None,
              check_hz: float | None = None) -> list[OptimizedSegment]:
    """The paths of a walk's parts (:func:`walk_parts`), each from rest to rest; each part
    starts where the previous one ends (on ``terrain``, its footholds on the ground), and is
    checked densely at ``check_hz`` (:func:`plan_walk_part`)."""
    parts = walk_parts(steps.model, start, distance=distance, lateral=lateral, angle=angle, step_length=step_length,
                       hip_height=hip_height, lead_foot=lead_foot, duration=duration,
                       turn_segment_max=steps.turn_segment_max, terrain=terrain)
    # each part ends exactly at its goal (footholds and the final hip pose are fixed in the
    # optimizer), where the next part starts; the time limit covers the parts together
    end = None if time_limit_s is None else time.perf_counter() + time_limit_s
    out = []
    for part in parts:
        left = None if end is None else max(0.25, end - time.perf_counter())
        out.append(plan_walk_part(steps, part, solver=solver, time_limit_s=left, rate_hz=rate_hz,
                                  jerk_limits=jerk_limits, timed=duration is not None, check_hz=check_hz))
    return out
