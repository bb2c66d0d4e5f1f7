"""The step planner: phases, transcription, solve, dense verification, in one call.

>>> from planner.checks import DenseChecker
>>> from planner.model import load
>>> planner = StepPlanner(load(), checker=DenseChecker)
>>> result = planner.plan("shift", target={"hip": (np.array([0.05, 0.0, 1.05]), np.zeros(3))}, duration=1.0)
>>> result.verification.ok, result.plan.phases[0].support
(True, 'both')

A result is returned only when the solver converged *and* every limit holds on the dense
output grid; otherwise :class:`Infeasible` names the limit, the limb or platform and the time,
read off the solver's final iterate (its most violated constraint) or the dense check.

The dense check is handed in (``checker``, :class:`planner.checks.DenseChecker` from the
layer above): the optimizer never imports the checks it is judged by.
"""

from __future__ import annotations

import hashlib
import logging
import math
import pickle
import time
from collections.abc import Callable
from dataclasses import astuple, dataclass, replace

import numpy as np
from ruckig import RuckigError

from planner.dynamics import InverseDynamics
from planner.kinematics.robot import RobotKinematics
from planner.model import RobotModel
from planner.optimization.failures import Infeasible, TimeLimitReached, feasible, solver_infeasible
from planner.optimization.footholds import on_terrain
from planner.optimization.phases import Stance, StepPlan, phases_for
from planner.optimization.refine import SLOWER_LIMITS, tighten
from planner.optimization.ruckig_guess import NoRuckigMotion, ruckig_initial_guess
from planner.optimization.solve import SolverResult, check_solver, solve
from planner.optimization.stances import nominal_stance
from planner.optimization.stage import KnotFunctions
from planner.optimization.swing_timing import swings_within_jerk
from planner.optimization.bounded import BoundedDict, keep_recent
from planner.schema import StepKind
from planner.optimization.transcription import (
    OcpOptions,
    StepProblem,
    build,
    grid,
    initial_guess,
    pose_distance,
)
from planner.optimization.step_check import check_solution
from planner.trajectory.dense import DenseTrajectory
from planner.trajectory.verification import DenseCheck, Verification
from planner.terrain import Terrain

__all__ = ["StepPlanner", "StepResult", "Infeasible", "TimeLimitReached", "nominal_stance", "release_shared"]


@dataclass
class StepResult:
    """A planned step, densely verified (``trajectory`` and ``verification`` None when
    :meth:`StepPlanner.plan` was asked not to check it)."""

    plan: StepPlan
    problem: StepProblem
    solver: SolverResult
    trajectory: DenseTrajectory | None
    verification: Verification | None
    final: Verification | None = None  #: level ground: the check at the physical limits


_log = logging.getLogger(__name__)

#: per model content and compilation: kinematics, dynamics, knot functions (planners of
#: equal models share them, and the NLP structures built on them)
_SHARED: dict[tuple[str, bool], tuple[RobotKinematics, InverseDynamics, KnotFunctions]] = {}


def shared_key(model: RobotModel, compiled: bool) -> tuple[str, bool]:
    """The key of ``model``'s shared functions: a hash of its whole content (its file's
    ``sha256`` is not enough: a copy made with ``dataclasses.replace`` keeps it), so that
    every model loaded from one file shares them."""
    return hashlib.sha256(pickle.dumps(model)).hexdigest(), compiled


def release_shared(model: RobotModel, compiled: bool) -> None:
    """Forget the functions (and NLP structures) built for ``model`` on the VM or compiled,
    e.g. once a planner has switched to the other kind; planners still holding them keep
    them."""
    _SHARED.pop(shared_key(model, compiled), None)


# The three tolerances below decide when a step starts from an earlier solution; the
# measurements they were chosen from are in docs/benchmarks.md, "Tuning".

#: a step on another grid than the last of its kind starts from that solution when the two
#: differ in their durations and by at most this in their poses [m, rad]: nearby steps need
#: far fewer iterations from it, while twice this distance some needed twice as many
RETIME_POSE_TOLERANCE = 0.05
#: a step starts from the previous solution of its kind and grid only when their goals and
#: phase-end poses differ by at most this [m, rad] (after moving it to where this step starts):
#: from a far step the solver takes longer than from the guess, or fails; closer steps gain
PREVIOUS_POSE_TOLERANCE = (0.25, 0.4)
#: the previous solution's multipliers go with it when no knot or midpoint time of the two
#: steps differs by more than this [s] (else the solution alone): steps a few millimetres or
#: milliseconds apart (whose grids shift a little) then take about half the iterations
MULTIPLIER_TIME_TOLERANCE = 0.05
#: a previous solution is moved to where a step starts when the two start hips' yaws differ
#: by at most this [rad]: the windows of a walk start with the hip's free yaw, some mrad off 0
MOVE_YAW_TOLERANCE = 0.02

#: warm starts (solution, problem, dense check) kept per planner, by step kind and size: the
#: most recently used (with the model's STRUCTURES_KEPT NLP structures, what bounds a
#: process's memory over any number of distinct requests; docs/service.md, *Memory*)
WARM_KEPT = 4

#: re-solves with tightened margins when the dense check fails between knots
_REFINEMENTS = 3
#: wall-time limit of each such re-solve: this factor times the first solve's, and at least
#: the second number [s] (within any ``time_limit_s`` of the request). The re-solves from the
#: last solution that succeeded took 7 and 23 iterations (one of 35 steps of a sweep needed
#: one); a straight 0.8 m step, beyond the source's 0.7 m, spent 37 s and 39 s in two (132 and
#: 120 iterations) before it was reported infeasible after 77-89 s (now after 33 s)
REFINE_TIME = (2.0, 10.0)
#: wall-time limits cut from what is left of a request's ``time_limit_s`` are rounded down to
#: this step [s] (a solver instance is built and kept per limit: few distinct values)
LIMIT_STEP = 0.25


def _time_left(deadline: float | None, time_limit_s: float | None) -> float | None:
    """What is left until ``deadline`` (a ``time.perf_counter`` time) as a solver's wall-time
    limit [s]: rounded down to :data:`LIMIT_STEP`, and at least the smaller of that step and
    ``time_limit_s`` (a solver needs a positive limit; None: no limit)."""
    if deadline is None or time_limit_s is None:
        return None
    left = LIMIT_STEP * math.floor((deadline - time.perf_counter()) / LIMIT_STEP)
    return max(left, min(time_limit_s, LIMIT_STEP))


#: re-solves after a failed dense check on a terrain, besides :data:`_REFINEMENTS`
TERRAIN_EXTRA_REFINEMENTS = 2
#: the OCP's grid density on a terrain [1/s] (OcpOptions.knots_per_second is 8 by default)
TERRAIN_KNOTS_PER_SECOND = 14.0
def _same(a: StepProblem, b: StepProblem | None) -> bool:
    """Whether two problems of one structure have the same numbers."""
    return b is not None and all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("p", "lbx", "ubx", "lbg", "ubg"))


class StepPlanner:
    """Plans steps for one robot model; the per-knot functions are built once.

    Parameters
    ----------
    model
        Robot description.
    options
        Default OCP options.
    compiled
        Use C-compiled functions cached on disk (the first run compiles them, which takes
        minutes; the uncompiled CasADi virtual machine gives the same results, slower).
    checker
        Builds the dense check from the planner's numeric model, ``checker(kin, idm)``
        (:class:`planner.checks.DenseChecker`). None: plans are returned only unchecked
        (``plan(..., check=False)``), e.g. to build and compile the NLPs.
    """

    def __init__(self, model: RobotModel, options: OcpOptions | None = None, compiled: bool = False,
                 checker: Callable[[RobotKinematics, InverseDynamics], DenseCheck] | None = None) -> None:
        self.model = model
        key = shared_key(model, compiled)
        shared = _SHARED.get(key)
        if shared is None:  # built once per model content
            kin = RobotKinematics(model, compiled=compiled)
            shared = _SHARED[key] = (kin, InverseDynamics(kin, compiled=compiled), KnotFunctions(kin, compiled=compiled))
        self.kin, self.idm, self.knots = shared
        #: the dense check of every plan (None: only unchecked plans)
        self.check: DenseCheck | None = None if checker is None else checker(self.kin, self.idm)
        self.options = options or OcpOptions()
        # (per step kind and size, the most recently used WARM_KEPT: each holds a solution,
        # its problem and its dense check at 1 kHz, and keeps that size's NLP structure alive)
        self._warm: dict[tuple, SolverResult] = BoundedDict(WARM_KEPT)
        self._refined: dict[tuple, OcpOptions] = BoundedDict(64)
        self._warm_problem: dict[tuple, StepProblem] = BoundedDict(WARM_KEPT)
        #: the last solved problem of each kind and its solution (a start on another grid)
        self._last: dict[str, tuple[StepProblem, np.ndarray]] = {}
        #: the dense check of the last solution of each size: (solver result, rate [Hz], FRI
        #: margin [m], samples, verification), reused when the same problem is asked again
        self._checked: dict[tuple, tuple] = BoundedDict(WARM_KEPT)
        #: NLP structures by size, shared by every step of that size
        self.structures: dict = self.knots.structures
        self.turn_segment_max = self._turn_segment_limit()

    def _turn_segment_limit(self) -> float:
        """The model's ``turn_segment_max``, reduced to the largest hip yaw against both feet
        (nominal stance) that the optimizer's smooth joint limits admit, less 1 deg: during a
        turn segment the hip is yawed against the standing feet by the whole segment."""
        x = self.kin.nominal
        lim = self.model.limits.turn_segment_max
        yaws = np.radians(np.arange(0.0, np.degrees(lim) + 0.25, 0.25))
        c = np.zeros((len(yaws), 18))
        c[:, 0:3], c[:, 6:9], c[:, 12:15] = x[0:3], x[7:10], x[14:17]
        c[:, 5] = yaws
        zero = np.zeros((len(yaws), 18))
        from planner.casadi_tools import BatchFunction

        out = BatchFunction(self.knots.kinematic)(c, zero, zero)
        margin = (self.options.angle_margin * self.knots.angle_rows)[None, :]
        best = (-1.0, "limits")
        for name in ("limits", "limits_turn"):  # the two DCJ boxes: keep the one reaching further
            bad = np.flatnonzero(~np.all(out[name] + margin <= 0.0, axis=1))
            feasible = yaws[bad[0] - 1] if bad.size else yaws[-1]
            best = max(best, (float(feasible), name))
        self.options.turn_limits = best[1]
        return float(min(lim, max(np.radians(5.0), best[0] - np.radians(1.0))))

    def shrink(self, keep: int) -> None:
        """Keep what is kept for the ``keep`` most recently used grid sizes only (0: none)."""
        for cache in (self._warm, self._warm_problem, self._checked, self.structures):
            keep_recent(cache, keep)
        alive = {id(s) for s in self.structures.values()} | {id(p.structure) for p in self._warm_problem.values()}
        self._last = {k: v for k, v in self._last.items() if id(v[0].structure) in alive}

    def _previous_solution(self, problem: StepProblem, warm: SolverResult, key: tuple) -> np.ndarray:
        """The previous solution of this kind and size as a start for ``problem``: moved by
        the horizontal offset between the two steps' start hips when their yaws agree."""
        before = self._warm_problem.get(key)
        if before is None:
            return warm.w
        (p0, r0), (p1, r1) = before.plan.start.hip, problem.plan.start.hip
        delta = np.asarray(p1[:2], float) - np.asarray(p0[:2], float)
        if abs(float(r1[2]) - float(r0[2])) > MOVE_YAW_TOLERANCE or not np.any(np.abs(delta) > 1e-9):
            return warm.w
        return before.moved(warm.w, delta)

    def _near_previous(self, problem: StepProblem, key: tuple) -> bool:
        """Whether the previous step of this kind and size lies within
        :data:`PREVIOUS_POSE_TOLERANCE` of ``problem`` (moved as :meth:`_previous_solution`
        moves its solution)."""
        before = self._warm_problem.get(key)
        if before is None:
            return True  # (a result without its problem: only tests make those)
        (p0, r0), (p1, r1) = before.plan.start.hip, problem.plan.start.hip
        delta = None
        if abs(float(r1[2]) - float(r0[2])) <= MOVE_YAW_TOLERANCE:
            delta = np.asarray(p1[:2], float) - np.asarray(p0[:2], float)
        d_pos, d_ang = pose_distance(before.plan, problem.plan, delta)
        return d_pos <= PREVIOUS_POSE_TOLERANCE[0] and d_ang <= PREVIOUS_POSE_TOLERANCE[1]

    def _initial_guess(self, problem: StepProblem, opt: OcpOptions) -> np.ndarray:
        """The solver's start for a problem without a previous solution: the Ruckig guess when
        ``opt.initial_guess`` asks for it and its poses keep every leg limit (checked densely),
        else the default smoothstep guess."""
        if opt.initial_guess not in ("ruckig", "default"):
            raise ValueError(f"OcpOptions.initial_guess: '{opt.initial_guess}' (ruckig, default)")
        default = initial_guess(self.model, problem)
        if opt.initial_guess == "ruckig":
            try:
                guess = ruckig_initial_guess(self.model, self.kin, problem, default=default)
            except (RuckigError, NoRuckigMotion, ArithmeticError) as exc:
                # (phases far too short or targets far out of reach: Ruckig finds no motion,
                # or its time scaling overflows; the solver and the dense check judge the step)
                _log.debug("no Ruckig initial guess (%s: %s): default guess", type(exc).__name__,
                           str(exc).strip().splitlines()[0] if str(exc).strip() else "")
                return default
            if guess.ok:
                return guess.x0
            _log.debug("Ruckig initial guess breaks the leg limits (%s): default guess", guess.violations[0])
        return default

    @staticmethod
    def _size(plan: StepPlan, options: OcpOptions) -> int:
        """Number of intervals of a plan's grid."""
        return len(grid(plan, options)[1])

    def _solve(self, problem: StepProblem, opt: OcpOptions, warm: SolverResult | None, key: tuple,
               solver: str, time_limit_s: float | None, max_iter: int,
               retimed: np.ndarray | None = None) -> SolverResult:
        """Solve ``problem`` from the best start there is, falling back to the next one when a
        solve fails (not converged, or stopped outside a constraint), within ``time_limit_s``:

        1. the previous solution of this kind and size, moved to where this step starts (the
           next step of a walk), with its multipliers, when the two steps' knot times differ by
           at most :data:`MULTIPLIER_TIME_TOLERANCE` (a 5 cm longer straight step 16 -> 10
           iterations, 5 cm shorter 13 -> 9, 10 cm longer 18 -> 15 than from the solution
           alone; with a timing further off they can mislead: in an earlier version a 1.5 s
           shift shortened to 1.46 s reached its iteration cap from them, now it takes 3
           iterations); Ipopt only (fatrop takes no multipliers);
        2. the same without multipliers;
        3. without a solution of this size: ``retimed``, the last solution of this kind on
           another grid when the steps differ in their durations and by at most
           :data:`RETIME_POSE_TOLERANCE` in their poses (:meth:`StepProblem.retimed`;
           straight 0.3 m 4.5 -> 3.5 s 24 -> 14 iterations, 3.5 -> 3.0 s 21 -> 13, 3.5 ->
           4.5 s 21 -> 22; straight 0.3 -> 0.32 m at the default timing 29 -> 12 against the
           guess);
        4. the initial guess.

        ``stats["start"]`` of the result names the start it came from, ``stats["starts"]``
        lists every start tried: ``(name, iterations, seconds, feasible)``.
        """
        starts: list[tuple[str, np.ndarray | None, SolverResult | None]] = [("guess", None, None)]
        if warm is not None and not self._near_previous(problem, key):
            _log.debug("the previous '%s' step lies too far from this one: from the guess", problem.plan.kind)
            warm = None
        if warm is not None:
            moved = np.clip(self._previous_solution(problem, warm, key), problem.lbx, problem.ubx)
            before = self._warm_problem.get(key)
            starts = [("previous", moved, None), ("guess", None, None)]
            if (solver == "ipopt" and before is not None and len(warm.lam_g) == len(problem.lbg)
                    and len(before.point_times) == len(problem.point_times)
                    and np.abs(before.point_times - problem.point_times).max() <= MULTIPLIER_TIME_TOLERANCE):
                starts.insert(0, ("previous with multipliers", moved, replace(warm, w=moved)))
        elif retimed is not None:
            starts.insert(0, ("retimed", retimed, None))
        t0 = time.perf_counter()
        tried = []
        end = None if time_limit_s is None else t0 + time_limit_s  # (for every start together)
        for name, x0, dual in starts:
            t_start = time.perf_counter()
            problem.x0 = self._initial_guess(problem, opt) if x0 is None else x0
            result = solve(problem, solver=solver, warm_start=dual, time_limit_s=_time_left(end, time_limit_s),
                           max_iter=max_iter, from_guess=x0 is None)
            tried.append((name, result.iterations, time.perf_counter() - t_start, feasible(result)))
            result.stats["start"], result.stats["starts"] = name, tried
            if feasible(result) or (time_limit_s is not None and time.perf_counter() - t0 >= time_limit_s):
                break
        return result

    def plan(
        self,
        kind: StepKind,
        start: Stance | None = None,
        *,
        length: float | None = None,
        angle: float | None = None,
        target: dict | None = None,
        duration: float | None = None,
        hip_height: float | None = None,
        lead_foot: int | None = None,
        phase_durations: list[float] | None = None,
        jerk_limits: bool = True,
        solver: str = "ipopt",
        time_limit_s: float | None = None,
        rate_hz: float = 200.0,
        max_iter: int = 300,
        options: OcpOptions | None = None,
        check: bool = True,
        step_plan: StepPlan | None = None,
        terrain: Terrain | None = None,
    ) -> StepResult:
        """Plan one step (fields as in the step request).

        ``phase_durations`` [s], one per phase of the step, replace the phases' own (from
        ``duration`` or the kind's default timing): a time law found for the path, e.g. by
        TOPP-RA, re-solved as the optimizer's own smooth motion. ``jerk_limits`` False
        leaves the jerk unbounded: for a path whose timing a time law replaces.

        ``step_plan`` gives the phases and boundary conditions themselves (``kind`` then only
        keys the warm starts; the request fields are unused): the windows of a walk
        (:mod:`planner.optimization.walk`).

        ``terrain`` puts the kind's footholds on the ground under them and the hip at
        ``hip_height`` above it (:func:`planner.optimization.footholds.on_terrain`); the
        dense check judges the motion against it. None: flat ground at z = 0 (a
        ``step_plan`` brings its own ``terrain``).

        With ``check`` False the solution is returned without its dense check (and so
        without the re-solves that check may ask for): for a caller that retimes the path and
        checks the retimed step densely itself; should it keep this timing after all, the same
        call with ``check`` True reuses the solution and checks it.

        Raises
        ------
        planner.optimization.phases.InvalidStep
            Bad request fields.
        Infeasible
            No plan meets the limits (details: limit, limb/platform, time).
        TimeLimitReached
            ``time_limit_s`` ran out before a plan met every limit (details: the limit, what
            the last iterate or plan still violated).
        planner.optimization.solve.SolverUnavailable
            ``solver`` cannot solve this OCP (fatrop with the ``fri_range`` objective).
        """
        check_solver(solver, (options or self.options).objective)  # at once, before anything is built
        if check and self.check is None:
            raise ValueError("this StepPlanner has no dense check: build it with checker=planner.checks.DenseChecker, "
                             "or plan with check=False for the unchecked solution")
        start = start or nominal_stance(self.kin)
        if step_plan is not None:  # phases built by the caller (a window of a walk)
            plan = step_plan
        else:
            plan = phases_for(self.model, kind, start, length=length, angle=angle, target=target,
                              duration=duration, hip_height=hip_height, lead_foot=lead_foot,
                              turn_segment_max=self.turn_segment_max)
            if terrain is not None:
                plan = on_terrain(self.model, plan, terrain)
        if phase_durations is None and duration is None and jerk_limits:
            plan = swings_within_jerk(plan, self.model, options or self.options)
        if phase_durations is not None:
            if len(phase_durations) != len(plan.phases):
                raise ValueError(f"{len(phase_durations)} phase durations for {len(plan.phases)} phases")
            plan = replace(plan, phases=[replace(ph, duration=float(d))
                                         for ph, d in zip(plan.phases, phase_durations)])
        base = options or self.options
        if not jerk_limits:
            base = replace(base, jerk_limits=False)
        if plan.terrain is not None and not plan.terrain.is_flat:
            # over steps the swinging sole's height bounds change from knot to knot: a finer
            # grid, with the kinematic rows at the midpoints too, leaves the cubics between
            # the knots less room to cut an edge
            base = replace(base, midpoints="all", knots_per_second=max(base.knots_per_second, TERRAIN_KNOTS_PER_SECOND))
        # margins tightened by earlier plans of this kind and size are kept
        opt = replace(self._refined.get((kind, astuple(base), self._size(plan, base)), base))
        warm = None
        ver = None
        # the request's time limit covers this call: building, the first solve (every start
        # it tries) and the re-solves after failed dense checks together
        deadline = None if time_limit_s is None else time.perf_counter() + time_limit_s
        share = None  # the re-solves' own limit (REFINE_TIME), set by the first solve
        limit: float | None = None  # the last solve's wall-time limit
        out_of_time = False  # whether no time was left for a re-solve
        # (over steps a re-solve often meets the next limit the first one's margins uncovered)
        refinements = _REFINEMENTS + (TERRAIN_EXTRA_REFINEMENTS if plan.terrain is not None
                                      and not plan.terrain.is_flat else 0)
        for attempt in range(1 + refinements):
            problem = build(self.model, self.knots, plan, opt, self.structures)
            key = (kind, len(problem.x0), len(problem.lbg))
            if attempt == 0:
                warm = self._warm.get(key)
            if warm is not None and len(warm.w) != len(problem.x0):
                warm = None  # (a stretched plan has another grid)
            last = self._last.get(kind)
            retimed = (None if warm is not None or last is None
                       else problem.retimed(*last, pose_tolerance=RETIME_POSE_TOLERANCE))
            checked = None
            if (warm is not None and warm is self._warm.get(key) and solver == warm.name
                    and _same(problem, self._warm_problem.get(key))):
                result = warm  # the same problem again: its solution (and its dense check)
                checked = self._checked.get(key)
                solve_s = result.solve_time_s
            else:
                left = _time_left(deadline, time_limit_s)
                limit = left if share is None else (share if left is None else min(share, left))
                t_solve = time.perf_counter()
                result = self._solve(problem, opt, warm, key, solver, limit, max_iter, retimed)
                solve_s = time.perf_counter() - t_solve
            if attempt == 0:  # the re-solves get a share of the first solve's time
                share = max(REFINE_TIME[1], REFINE_TIME[0] * solve_s)
            # a converged solve, or one stopped at its iteration/time limit at a feasible point
            # (suboptimal but within every constraint; the dense check below is the arbiter)
            if not feasible(result):
                if ver is None:
                    raise solver_infeasible(kind, problem, result, time_limit_s)
                break  # a tightened re-solve failed: the last plan's dense check is the answer
            self._warm[key] = result
            self._warm_problem[key] = problem
            self._last[kind] = (problem, result.w)
            if not check:
                return StepResult(plan=plan, problem=problem, solver=result, trajectory=None, verification=None)
            # between the knots the FRI may use up to half of the OCP's margin
            fri_margin = self.model.limits.fri_margin if opt.fri_margin is None else opt.fri_margin
            if checked is not None and checked[:3] == (result, rate_hz, fri_margin) and checked[4].ok:
                traj, ver, final = checked[3:]  # the same samples of the same solution, checked before
            else:
                traj, ver, final = check_solution(self.check, plan, problem, result.w, rate_hz, 0.5 * fri_margin,
                                                  plan.terrain)
                self._checked[key] = (result, rate_hz, fri_margin, traj, ver, final)
            slower = duration is None and bool(ver.limits & SLOWER_LIMITS)
            if ver.ok or attempt == refinements or not (tighten(opt, ver, self.model) or slower):
                break
            if deadline is not None and time.perf_counter() >= deadline:
                out_of_time = True
                break
            if slower:
                # the timing is the planner's to choose: slow down a little (a new plan: the
                # solved problem keeps its own, for a retimed start)
                plan = replace(plan, phases=[replace(ph, duration=1.1 * ph.duration) for ph in plan.phases])
            _log.debug("dense check of '%s' failed (%s): re-solving with tighter margins", kind, ver.violations[0])
            self._refined[(kind, astuple(base), self._size(plan, base))] = replace(opt)
            # the knots and midpoints kept every limit but the cubics between them did not:
            # re-solve from this solution with the violated limits tightened
            warm = result
        if not ver.ok:
            limit_name, where, t, value, bound = ver.first
            # cut off by the request's limit (not by a re-solve's own share of time): the
            # answer depends on the machine, not only on the request
            cut = (result.status == "Maximum_WallTime_Exceeded" and deadline is not None
                   and (share is None or limit is None or limit < share))
            if out_of_time or cut:
                raise TimeLimitReached(
                    f"step '{kind}': no plan within the time limit of {time_limit_s:g} s; the last plan "
                    f"fails the dense check: {ver.violations[0]}",
                    time_limit_s=time_limit_s, limit=limit_name, where=where, time=t, value=value, bound=bound)
            raise Infeasible(
                f"step '{kind}': the optimized plan fails the dense check: {ver.violations[0]}",
                limit=limit_name, where=where, time=t, value=value, bound=bound,
            )
        return StepResult(plan=plan, problem=problem, solver=result, trajectory=traj, verification=ver, final=final)
