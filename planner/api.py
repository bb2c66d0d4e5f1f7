"""The planner's entry point for callers outside the package (the zenoh service, the CLI).

>>> planner = Planner()
>>> plan = planner.plan_step({"kind": "stop"})  # (at rest already: one sample, where it stands)
>>> plan["schema"], plan["status"], plan["checks"]["ok"], len(plan["t"])
('centaurob.plan/1', 'ok', True, 1)

A ``straight``, ``side``, ``turn``, ``swing``, ``shift``, ``stand`` or ``custom`` request goes
the same way, through the optimizer (seconds).

:meth:`Planner.plan_step` answers a step request (``centaurob.step-request/1``) and
:meth:`Planner.plan_gait` a gait ``{"steps": [...], "rate_hz"?, "options"?, "start"?}`` with one
plan (``centaurob.plan/1``) on one clock. Requests are validated and normalised by
:mod:`planner.requests`; errors are :class:`planner.errors.PlannerError` subclasses with a
``code`` and ``details`` of the error schema (``invalid_request`` naming the field,
``infeasible`` naming the limit, limb or platform and time).

How a step becomes a plan:

1. a start with rates (twists) is first brought to rest by a Ruckig stop
   (:func:`planner.timing.ruckig.stop`), and the step is planned from that rest state; a
   ``stop`` request is that stop alone. The optimizer's steps start and end at rest, so
   consecutive steps meet in pose, rate and acceleration;
2. a reachability pre-check (:func:`planner.optimization.reachability.precheck`) answers
   ``infeasible`` at once, naming the limit and the limb or foot, for a step that no motion
   can meet (beyond the legs' reach, a fixed hip pose beyond the actuators' lengths, a turn
   too fast for its duration); then
   the step optimizer (:class:`planner.optimization.planner.StepPlanner`) finds the path and a
   timing of the requested length, or of its default length when ``duration`` is omitted;
3. when ``duration`` is omitted, or ``options.retime`` is true, TOPP-RA retimes that path to
   the shortest timing within the limits (:func:`planner.timing.toppra.retime`, densely
   checked); should no retiming pass the check, the optimizer's timing stays, and only then
   is that timing checked densely (with the re-solves its check may ask for);
4. the steps are chained on one clock, sampled at ``rate_hz`` and checked once more on every
   sample (:func:`planner.checks.verify`), and the plan record is built from those
   samples (:mod:`planner.profiles.schema`). A plan whose check fails is never returned.
"""

from __future__ import annotations

import json
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from planner.checks import DenseChecker
from planner.compile_mode import compile_mode, compiler_path
from planner.errors import PlannerError
from planner.model import RobotModel, load
from planner.optimization.bounded import keep_recent
from planner.optimization.compiled import built_step_planner, cached_step_planner, stamp_time
from planner.optimization.footholds import on_terrain
from planner.optimization.phases import phases_for
from planner.optimization.planner import Infeasible, StepPlanner, release_shared
from planner.optimization.reachability import precheck
from planner.optimization.segment import OptimizedSegment
from planner.optimization.solve import SolverResult
from planner.optimization.stances import stance_of
from planner.optimization.walk import plan_walk
from planner.profiles.schema import build_plan, combine_solvers
from planner.requests import InvalidRequest, normalize_gait, normalize_step
from planner.schema import StepRequest
from planner.terrain import Terrain
from planner.timing import ruckig
from planner.timing.toppra import TIME_LAWS, RetimeFailed, retime
from planner.timing.toppra import preload as preload_toppra
from planner.trajectory.poses import State, pose_to_coords, state_from_request
from planner.trajectory.segments import Segment, Timeline
from planner.trajectory.verification import JERK_CHECKS, Verification, check_rate, merge_checks

__all__ = ["Planner", "Progress", "shared_planner"]

#: ``progress(done, total, label)`` called after each step of a gait
Progress = Callable[[int, int, str], None]


def _pose_tuple(pose: dict) -> tuple[np.ndarray, np.ndarray]:
    c = pose_to_coords(pose)
    return c[:3], c[3:]


def request_target(kind: str, target: dict | None) -> dict | None:
    """A normalised request's ``target`` in the optimizer's ``(p, rpy)`` poses."""
    if target is None:
        return None
    if kind == "swing":
        return {"foot": int(target["foot"]), "pose": _pose_tuple(target["pose"])}
    if kind in ("shift", "stand"):
        return {"hip": _pose_tuple(target["hip"])}
    if kind == "custom":
        phases = []
        for ph in target["phases"]:
            item = {k: v for k, v in ph.items() if k not in ("foot_pose", "hip_pose")}
            for key in ("foot_pose", "hip_pose"):
                if ph.get(key) is not None:
                    item[key] = _pose_tuple(ph[key])
            phases.append(item)
        return {"phases": phases}
    return target


def step_fields(req: Mapping[str, Any]) -> dict[str, Any]:
    """The kind's own fields of a normalised request (:mod:`planner.schema`), as the phases and
    the step planner take them: ``target`` in the optimizer's ``(p, rpy)`` poses."""
    typed = StepRequest.from_fields(req)
    out = typed.fields()
    if "target" in out:
        out["target"] = request_target(typed.kind, out["target"])
    return out


class Planner:
    """Plans steps and gaits for one robot model (built once, reused by every request).

    Parameters
    ----------
    model
        Robot description; the default model file when None.
    compiled
        True: compile the functions that are not in the disk cache yet (minutes the first
        time on a machine, see ``centaurob compile``); False: CasADi's virtual machine; None:
        ``$CENTAUROB_COMPILED``, by default the compiled functions when all are in the cache,
        else the virtual machine until :meth:`refresh_compiled` finds them (the service
        compiles them in the background). Both give the same plans; compiled ones solve
        some 3-5x faster.
    """

    #: how many recent gaits are remembered (an unchanged request is not planned again)
    MEMORY = 4

    def __init__(self, model: RobotModel | None = None, compiled: bool | None = None,
                 time_law: str = "smoothed") -> None:
        self.model = model if model is not None else load()
        if time_law not in TIME_LAWS:
            raise ValueError(f"time_law '{time_law}' ({', '.join(TIME_LAWS)})")
        #: the retimed steps' time law (:func:`planner.timing.toppra.retime`); whatever the
        #: law, every plan is also checked on a grid of at least 1 kHz
        #: (:func:`planner.trajectory.verification.check_rate`), whatever its ``rate_hz``
        self.time_law = time_law
        #: "build" (compile what is missing, minutes the first time), "cached" (use the
        #: compiled functions if all are in the disk cache) or "off" (CasADi's VM)
        self.compile_mode = compile_mode(compiled)
        self._stamp_seen = stamp_time()
        steps = None
        if self.compile_mode == "build" and compiler_path() is not None:
            steps = built_step_planner(self.model, log=lambda _msg: None)
        elif self.compile_mode == "cached":
            steps = cached_step_planner(self.model)  # (None without a compiler: the VM)
        self._use(steps or StepPlanner(self.model, checker=DenseChecker))
        self._recent: OrderedDict[str, Timeline] = OrderedDict()
        if not (time_law == "smoothed" and _bounds_jerk(self.model)):
            # (its imports, about a second, here rather than in the first answer; a planner
            # that never retimes by default, the jerk-bounded model's, pays them only when a
            # request asks for a retiming)
            preload_toppra()

    def _use(self, steps: StepPlanner) -> None:
        if steps.check is None:  # (the optimizer is handed its dense check from here)
            steps.check = DenseChecker(steps.kin, steps.idm)
        self.steps = steps
        self.kin = steps.kin
        self.idm = steps.idm
        #: the dense check of every plan and of the retimings' attempts
        self.check = steps.check

    def shrink(self, keep: int = 0) -> None:
        """Keep what is held for the ``keep`` most recently used grid sizes and gaits only
        (0: none; a process over its memory budget, docs/service.md, *Memory*): a step of a
        dropped size is built again and solved from its guess, to the same optimum."""
        self.steps.shrink(keep)
        keep_recent(self._recent, keep)

    @property
    def compiled(self) -> bool:
        """Whether this planner runs on compiled functions (else on CasADi's VM)."""
        return self.steps.knots.compiled

    def refresh_compiled(self, settle_s: float = 0.0) -> bool:
        """Switch to the compiled functions once a build has finished since the last look
        (``compile_mode == "cached"`` only; cheap when nothing changed: one ``stat``).
        Warm starts of the old functions are dropped (and the VM's functions released);
        results do not change. Loading takes seconds, during which this planner is busy.

        Parameters
        ----------
        settle_s
            Switch only once the build has been finished this long [s] (service workers
            wait different times, so that they do not all load at the same moment).

        Returns
        -------
        bool
            True when this call switched.
        """
        if self.compiled or self.compile_mode != "cached":
            return False
        t = stamp_time()
        if t <= self._stamp_seen or time.time() < t + settle_s:
            return False
        self._stamp_seen = t
        steps = cached_step_planner(self.model)
        if steps is None:
            return False
        self._use(steps)
        release_shared(self.model, compiled=False)
        return True

    # ------------------------------------------------------------------ public

    def plan_step(self, request: dict[str, Any]) -> dict[str, Any]:
        """Plan one step request; returns a ``centaurob.plan/1`` record.

        Raises
        ------
        planner.requests.InvalidRequest
            The request breaks the contract (``details["field"]``).
        planner.errors.PlannerError
            ``infeasible`` and others, with ``code`` and ``details``.
        """
        req = normalize_step(request, self.model)
        timeline = Timeline()
        state = state_from_request(req["start"])
        for seg in self._step_segments(req, state, float(req["rate_hz"])):
            timeline.append(seg)
        return self.record(timeline, req)

    def plan_gait(self, gait: dict[str, Any], progress: Progress | None = None) -> dict[str, Any]:
        """Plan a gait (a sequence of steps, each from the previous end state) as one plan.

        Parameters
        ----------
        gait
            ``{"steps": [step request...], "rate_hz"?, "options"?, "start"?, "id"?}``.
        progress
            Called as ``progress(done, total, label)`` after each step.
        """
        timeline, g = self.gait_timeline(gait, progress)
        return self.record(timeline, g)

    def gait_timeline(self, gait: dict[str, Any], progress: Progress | None = None) -> tuple[Timeline, dict]:
        """The continuous segments of a gait on one clock, and the normalised gait; phase
        names carry the step (``step2.swing_foot1``) when there is more than one. The last
        :attr:`MEMORY` gaits are remembered by their normalised request, so an unchanged
        request is answered without planning again."""
        g = normalize_gait(gait, self.model)
        key = json.dumps({k: v for k, v in g.items() if k != "id"}, sort_keys=True)
        if key in self._recent:
            self._recent.move_to_end(key)
            known = self._recent[key]
            if progress is not None:
                progress(len(g["steps"]), len(g["steps"]), "unchanged request")
            return Timeline(list(known.segments), list(known.names)), g
        rate = float(g["rate_hz"])
        steps = g["steps"]
        state = state_from_request(steps[0]["start"])
        timeline = Timeline()
        for i, step in enumerate(steps):
            segments = self.gait_step(step, state, rate, i)
            for seg in segments:
                timeline.append(seg, prefix=f"step{i + 1}." if len(steps) > 1 else "")
            for seg in timeline.segments if len(timeline.segments) > 1 else ():  # (only a one-segment
                seg.checked = None  # plan's check is reused: the others' would only hold memory)
            if timeline.segments:
                state = State.from_row(timeline.segments[-1].end_row())
            if progress is not None:
                progress(i + 1, len(steps), step["kind"])
        self._recent[key] = Timeline(list(timeline.segments), list(timeline.names))
        while len(self._recent) > self.MEMORY:
            self._recent.popitem(last=False)
        return timeline, g

    def gait_step(self, step: dict[str, Any], state: State, rate_hz: float, index: int) -> list[Segment]:
        """The segments of step ``index`` of a normalised gait from ``state`` (errors name
        the step: ``details['step']``, or a note on a bug's exception)."""
        try:
            return self._step_segments(step, state, rate_hz)
        except PlannerError as exc:
            exc.details.setdefault("step", index)
            raise
        except Exception as exc:  # a bug: say where in the gait it struck
            exc.add_note(f"in steps[{index}] of the gait")
            raise

    def record(self, timeline: Timeline, request: dict[str, Any]) -> dict[str, Any]:
        """The plan record of a timeline: sampled at the request's ``rate_hz``, checked on
        every sample (raises :class:`Infeasible` naming the first violation)."""
        rate_hz = float(request["rate_hz"])
        traj = timeline.sample(rate_hz)
        # the forces of double support as the request asks (the QP split unless "source")
        split = (request.get("options") or {}).get("load_split", "qp")
        ver = _earlier_check(timeline, traj) if split == "qp" else None
        terrain = _terrain_of(request)
        if ver is None:
            ver = self.check(traj, load_split=split, terrain=terrain)
        # whatever rate_hz asks (1 Hz included), the plan is judged on a grid of at least 1 kHz
        ver = self._fine_check(timeline, ver, rate_hz, split, terrain)
        for seg in timeline.segments:  # (a check of its own is of no further use: memory)
            seg.checked = None
        if not ver.ok:
            raise Infeasible(f"the plan fails the dense check: {ver.violations[0]}", **ver.first.details())
        solver = combine_solvers([s.solver for s in timeline.segments])
        plan = build_plan(self.model, traj, ver, timeline.phases(rate_hz), request=request, rate_hz=rate_hz,
                          solver=solver, plan_id=request.get("id"))
        if request.get("terrain") is not None:
            plan["terrain"] = request["terrain"]  # (the plan echoes the ground it was planned on)
        return plan

    def _fine_check(self, timeline: Timeline, ver: Verification, rate_hz: float, split: str,
                    terrain: Terrain | None = None) -> Verification:
        """``ver`` (the check of the output samples) with the verdict and the ``checks``
        extrema of the whole timeline on the internal grid of
        :func:`planner.trajectory.verification.check_rate` (at least 1 kHz; every output sample
        is one of its samples): a plan's safety does not depend on its output rate. The
        ``checks`` extrema stay those of the output samples (a reader of the plan can
        recompute them), but for the jerk, which only a fine grid measures (on a coarse one it
        is an average). A check that a segment already passed on exactly those samples is not
        repeated."""
        fine_hz = check_rate(rate_hz)
        if fine_hz == rate_hz:
            return ver
        samples = timeline.sample(fine_hz)
        fine = _earlier_check(timeline, samples) if split == "qp" else None
        if fine is None:
            fine = self.check(samples, load_split=split, terrain=terrain)
        ver.checks = merge_checks(ver.checks, {k: fine.checks[k] for k in JERK_CHECKS}, ok=fine.ok)
        if not fine.ok:
            records = sorted(fine.records + ver.records, key=lambda r: r.time)
            ver.ok, ver.records, ver.first = False, records, records[0]
            ver.violations = [str(r) for r in records]
        return ver

    # ------------------------------------------------------------------ steps

    def _step_segments(self, req: dict, state: State, rate_hz: float) -> list[Segment]:
        """The segments of one normalised step from ``state``."""
        out: list[Segment] = []
        kind = req["kind"]
        terrain = _terrain_of(req)
        # every segment is checked on the plan's internal grid (at least 1 kHz), where the
        # plan's final check judges it: a motion that passes on the output samples alone may
        # break a limit between them (the plan's check then reuses the segment's)
        check_hz = check_rate(rate_hz)
        if not state.at_rest() or kind == "stop":
            duration = req.get("duration") if kind == "stop" else None
            tr = ruckig.stop(self.kin, self.idm, state, check=self.check, rate_hz=check_hz, duration=duration)
            if tr.segment.duration > 0.0 or kind == "stop":
                out.append(tr.segment)
            state = State.from_row(tr.segment.end_row())
            state.cd[:], state.cdd[:] = 0.0, 0.0
            if kind == "stop":
                return out
        feet = ruckig.standing_feet(self.kin, state, terrain=terrain)
        if feet != [1, 2]:
            raise InvalidRequest("start", f"a '{kind}' step starts with both feet on the ground at "
                                          f"rest; foot {({1, 2} - set(feet)).pop()} is not")
        if kind == "walk":
            return out + self._walk_segments(req, state, rate_hz, terrain)
        opts = req.get("options") or {}
        # what no motion can meet (a step beyond the legs' reach, a swing target out of it, a
        # fixed hip pose beyond the actuators' lengths, a turn too fast for its duration) is
        # answered 'infeasible' in milliseconds, before the optimizer is asked
        fields = step_fields(req)
        phases = phases_for(self.model, kind, stance_of(state.c), **fields, turn_segment_max=self.steps.turn_segment_max)
        if terrain is not None:  # (footholds off every patch or across an edge: invalid_request here)
            phases = on_terrain(self.model, phases, terrain)
        precheck(self.kin, kind, stance_of(state.c), rate_hz=rate_hz, step_plan=phases)
        # custom phases carry their own durations: retimed only on request
        retiming = (kind != "custom" and req.get("duration") is None) or bool(opts.get("retime"))
        if retiming and self.time_law == "smoothed" and _bounds_jerk(self.model):
            # TOPP-RA's law, smoothed or not, changes the path speed faster than jerk bounds
            # allow: the delivered motion is the optimizer's own, whose jerk controls are
            # bounded (planner.optimization.transcription.jerk_bounds)
            retiming = False
        if terrain is not None and not terrain.is_flat:
            retiming = False  # (the retiming's contact rows are the flat ground's)

        def optimized(check: bool) -> tuple[OptimizedSegment, SolverResult]:
            result = self.steps.plan(
                kind, stance_of(state.c), **fields,
                solver=opts.get("solver", "ipopt"), time_limit_s=opts.get("time_limit_s"), rate_hz=check_hz,
                check=check, jerk_limits=check,  # (a path to be retimed: its jerk is the law's)
                terrain=terrain)
            seg = OptimizedSegment.from_result(result)
            if result.final is not None and result.final.ok:  # (the plan's check reuses it)
                seg.checked = (result.trajectory, result.final)
            return seg, result.solver

        def retimed(path: OptimizedSegment) -> Segment | None:
            try:
                return retime(self.kin, self.idm, path, check=self.check, rate_hz=check_hz, time_law=self.time_law).segment
            except RetimeFailed:
                return None

        if not retiming:
            out.append(optimized(check=True)[0])
            return out
        # a path to be retimed skips the optimizer's own dense check: the retimed step is
        # checked densely on every limit. Only if no retiming is shorter is the optimizer's
        # timing checked (the same solution; re-solved if its check asks for it, and then the
        # refined path is retimed too); the shortest step that passed its check is kept
        path, solved = optimized(check=False)
        first = retimed(path)
        if first is not None and first.duration < path.duration:
            out.append(first)
            return out
        checked, solved_again = optimized(check=True)
        candidates = [checked] + ([first] if first is not None else [])
        if solved_again is not solved:
            again = retimed(checked)
            if again is not None:
                candidates.append(again)
        out.append(min(candidates, key=lambda seg: seg.duration))  # (the optimizer's on a tie)
        return out

    def _walk_segments(self, req: dict, state: State, rate_hz: float, terrain: Terrain | None = None) -> list[Segment]:
        """The segments of a normalised ``walk`` from ``state`` (at rest, both feet down): one
        path per part of the walk (:func:`planner.optimization.walk.plan_walk`: windows
        stitched while moving), each retimed like a step's path when ``duration`` is omitted
        or ``options.retime`` asks for it (the shorter of the retimed and the optimizer's
        timing is kept; the plan's dense check judges it). As for the other kinds, a model
        with jerk bounds and the ``smoothed`` law deliver the optimizer's own jerk-bounded
        motion, not retimed."""
        opts = req.get("options") or {}
        # (the pre-check of every part's phase ends, as for the other kinds)
        precheck(self.kin, "walk", stance_of(state.c), angle=req.get("angle"), duration=req.get("duration"),
                 hip_height=req.get("hip_height"), lead_foot=req.get("lead_foot"),
                 turn_segment_max=self.steps.turn_segment_max, rate_hz=rate_hz, distance=req.get("distance"),
                 lateral=req.get("lateral"), step_length=req.get("step_length"), terrain=terrain)
        retiming = req.get("duration") is None or bool(opts.get("retime"))
        if terrain is not None and not terrain.is_flat:
            retiming = False  # (the retiming's contact rows are the flat ground's)
        if retiming and self.time_law == "smoothed" and _bounds_jerk(self.model):
            retiming = False  # (TOPP-RA's laws change the path speed faster than jerk bounds allow)
        paths = plan_walk(self.steps, stance_of(state.c), distance=req.get("distance", 0.0),
                          lateral=req.get("lateral", 0.0), angle=req.get("angle", 0.0),
                          step_length=req.get("step_length"), hip_height=req.get("hip_height"),
                          lead_foot=req.get("lead_foot"), duration=req.get("duration"),
                          solver=opts.get("solver", "ipopt"), time_limit_s=opts.get("time_limit_s"),
                          rate_hz=rate_hz, jerk_limits=not retiming, terrain=terrain,
                          # (a part is checked where the plan's final check will judge it, and
                          # re-planned with tighter margins if it fails; a retimed one is
                          # checked by its time law instead)
                          check_hz=None if retiming else check_rate(rate_hz))
        if not retiming:
            return list(paths)
        out: list[Segment] = []
        # retimed and checked on the plan's internal grid (check_rate), where its final check
        # judges it
        check_hz = check_rate(rate_hz)
        for path in paths:
            try:
                seg = retime(self.kin, self.idm, path, check=self.check, rate_hz=check_hz, time_law=self.time_law).segment
            except RetimeFailed:
                seg = path
            out.append(seg if seg.duration < path.duration else path)
        return out


def _terrain_of(request: dict) -> Terrain | None:
    """The terrain of a normalised request or gait, None for flat ground."""
    raw = request.get("terrain")
    if raw is None:
        steps = request.get("steps") or [{}]
        raw = steps[0].get("terrain")
    return None if raw is None else Terrain.from_dict(raw)


def _bounds_jerk(model: RobotModel) -> bool:
    """Whether the model bounds the actuators' or the hip's jerk (MODEL.md section 3)."""
    return model.actuator.jerk_max is not None or model.limits.hip_jerk_max is not None


def _earlier_check(timeline: Timeline, traj) -> Verification | None:
    """The dense check a one-segment timeline's segment already passed on exactly the
    samples ``traj`` (same times, coordinates, supports and phases; physical limits, ``qp``
    split: :attr:`planner.trajectory.segments.Segment.checked`), else None."""
    if len(timeline.segments) != 1 or timeline.segments[0].checked is None:
        return None
    samples, ver = timeline.segments[0].checked
    fields = ("t", "coords", "support", "phase")
    if ver.ok and all(np.array_equal(getattr(samples, f), getattr(traj, f)) for f in fields):
        return ver
    return None


_SHARED: dict[str, Planner] = {}


def shared_planner(model: RobotModel | None = None) -> Planner:
    """One :class:`Planner` per model file content (sha256) in this process, so that callers
    in one process (command line, tests) share its built functions and warm starts."""
    model = model if model is not None else load()
    key = model.sha256
    if key not in _SHARED:
        _SHARED[key] = Planner(model)
    return _SHARED[key]
