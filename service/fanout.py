"""Gait fan-out (issue 23): a gait's steps planned in parallel on the service's workers, then
joined and checked whole.

:meth:`planner.api.Planner.plan_gait` plans a gait's steps one after the other, each from the
state the previous one ended in. Most steps end at a state the request already fixes: a
``straight``, ``side``, ``turn``, ``shift``, ``stand`` or ``walk`` step ends at rest, both feet
on their footholds (the step's footholds, :func:`planner.optimization.phases.phases_for`) and
the hip at the pose of its last phase (``hip_end``), which the optimizer imposes as equality
constraints (to its tolerance, 1e-6). The state a step starts from is then known without
planning the step before it, and the steps can be planned at once.

:func:`windows` cuts a gait after each step whose end state is fixed this way; a window is
one or more steps planned in order in one worker, from the known state of its start:

- a ``swing`` to a target on the ground ends with the hip wherever the optimizer left it (its
  last phase gives no hip pose), and one to a raised target in single support: the next step
  needs that end state, so it stays in the swing's window;
- a ``custom`` step is cut after only when its last phase is in double support and gives the
  hip pose;
- a ``stop`` (or a gait whose start moves: the Ruckig stop comes first) ends where the stop
  brings the robot to rest, which is known only once planned: in the same window as what
  follows;
- a ``walk`` is one window: its windows of a few swings run on without rest (each starts from
  the previous one's moving state, :mod:`planner.optimization.walk`) and are planned in order
  by the one worker; its parts (straight, sideways, turn) meet at rest, but a walk is planned
  as one path.

Each window is a job of the :class:`service.workers.WorkerPool` (``op`` ``window``): the worker
plans its steps (:meth:`planner.api.Planner.gait_step`, as ``plan_gait`` does) and returns
their continuous segments in the wire format of :mod:`service.wire` (JSON, exact: windows
may also go to other instances, :mod:`service.fanout_instances`). Once every window is in, a ``join`` job (put at the front of
the queue) puts the segments end to end on one clock and builds the plan with
:meth:`planner.api.Planner.record`: sampled at the request's rate and checked on every sample
of the internal grid of at least 1 kHz by the planner's verifier, the whole gait at once, as
the sequential gait is. A failed window answers the gait with the error of the first failing
step in the gait's order (what the sequential gait would have said first); a window whose
segments the wire format cannot carry (a Ruckig stop's) makes the gait fall back to one sequential job.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from service.wire import decode_windows

__all__ = ["Window", "end_state", "windows", "plan_window", "join_windows", "GaitFanout", "FANOUT_UNSUPPORTED",
           "preload"]

#: the error code a worker answers a window with when its segments cannot be sent back
FANOUT_UNSUPPORTED = "fanout_unsupported"


@dataclass
class Window:
    """Steps ``first .. last`` (inclusive) of a gait, planned in order from ``start``: the 18
    coordinates at rest (None: the gait's own start)."""

    first: int
    last: int
    start: np.ndarray | None

    def payload(self, gait: dict[str, Any]) -> dict[str, Any]:
        """The ``window`` job of a normalised gait (without its id)."""
        return {"first": self.first, "steps": gait["steps"][self.first : self.last + 1], "rate_hz": gait["rate_hz"],
                "start": None if self.start is None else [float(v) for v in self.start]}


def _stance_coords(stance: Any) -> np.ndarray:
    return np.concatenate([np.r_[np.asarray(p, float), np.asarray(r, float)] for p, r in
                           (stance.hip, stance.foot1, stance.foot2)])


def end_state(step: dict[str, Any], start: np.ndarray, model: Any) -> np.ndarray | None:
    """The 18 coordinates a normalised step from ``start`` (at rest, both feet down) ends in,
    when the request fixes them (at rest, both feet on the ground, the hip at its last
    phase's pose); None when only planning the step tells (module docstring)."""
    from planner.api import step_fields
    from planner.optimization.footholds import on_terrain
    from planner.optimization.phases import InvalidStep, Stance, phases_for
    from planner.optimization.walk import walk_parts
    from planner.terrain import Terrain

    kind = step["kind"]
    c = np.asarray(start, float)
    stance = Stance((c[0:3].copy(), c[3:6].copy()), (c[6:9].copy(), c[9:12].copy()), (c[12:15].copy(), c[15:18].copy()))
    try:
        # (on a terrain the footholds are put on the ground as the planner puts them)
        terrain = Terrain.from_dict(step["terrain"]) if step.get("terrain") is not None else None
        if kind == "walk":
            plan = walk_parts(model, stance, distance=step.get("distance", 0.0), lateral=step.get("lateral", 0.0),
                              angle=step.get("angle", 0.0), step_length=step.get("step_length"),
                              hip_height=step.get("hip_height"), lead_foot=step.get("lead_foot"),
                              duration=step.get("duration"), terrain=terrain)[-1]
        elif kind in ("straight", "side", "turn", "shift", "stand", "custom"):
            plan = phases_for(model, kind, stance, **step_fields(step))
            if terrain is not None:
                plan = on_terrain(model, plan, terrain)
        else:  # swing (the hip ends where the optimizer leaves it), stop (where the stop ends)
            return None
    except (InvalidStep, KeyError, TypeError, ValueError):
        return None  # (the worker that plans it says what is wrong)
    last = plan.phases[-1]
    if last.support != "both" or last.hip_end is None:
        return None
    return _stance_coords(plan.goal)


def preload() -> None:
    """Import what :func:`end_state` needs (the planner's phases and walks, CasADi under
    them: about 2 s and 25 MB in the service process), so that the first gait does not wait
    for it on a receiving thread."""
    import planner.api  # noqa: F401
    import planner.optimization.phases  # noqa: F401
    import planner.optimization.walk  # noqa: F401


def windows(gait: dict[str, Any], model: Any) -> list[Window]:
    """The windows of a normalised gait: cut after every step whose end state is fixed
    (:func:`end_state`), from a start at rest."""
    from planner.trajectory.poses import state_from_request

    steps = gait["steps"]
    state = state_from_request(steps[0]["start"])
    known: np.ndarray | None = state.c.copy() if state.at_rest() else None
    out: list[Window] = []
    first, start = 0, None
    for i, step in enumerate(steps):
        known = None if known is None else end_state(step, known, model)
        if known is not None or i == len(steps) - 1:
            out.append(Window(first, i, start))
            first, start = i + 1, known
    return out


# ---------------------------------------------------------------------------------- in a worker
def plan_window(planner: Any, request: dict[str, Any]) -> list[tuple[int, list[Any]]]:
    """In a worker: the steps of a ``window`` job planned in order; returns ``(step index in
    the gait, [segments])`` per step (the worker encodes them, :func:`service.wire.encode_windows`;
    should that fail, it answers
    :data:`FANOUT_UNSUPPORTED`). Raises as ``plan_gait`` does: a PlannerError with
    ``details["step"]``, other exceptions with a note naming the step."""
    own = getattr(planner, "plan_window", None)  # (a stand-in planner's own: service.testing)
    if own is not None:
        return own(request)
    from planner.trajectory.poses import State, state_from_request

    steps, first, rate = request["steps"], int(request["first"]), float(request["rate_hz"])
    if request.get("start") is None:
        state = state_from_request(steps[0]["start"])
    else:
        c = np.asarray(request["start"], float)
        state = State(c, np.zeros(18), np.zeros(18))
    out = []
    for j, step in enumerate(steps):
        i = first + j
        segments = planner.gait_step(step, state, rate, i)
        for seg in segments:
            seg.checked = None  # (its own check: not sent back; the join checks the whole)
        out.append((i, segments))
        if segments:
            state = State.from_row(segments[-1].end_row())
    return out


def join_windows(planner: Any, request: dict[str, Any]) -> dict[str, Any]:
    """In a worker: the plan of a ``join`` job ``{"gait": normalised gait, "windows": [encoded
    windows (:mod:`service.wire`), in order]}``: the segments end to end, named ``step<i>.`` as ``plan_gait`` names
    them, sampled and checked whole (:meth:`planner.api.Planner.record`)."""
    own = getattr(planner, "join_windows", None)
    if own is not None:
        return own(request["gait"], [decode_windows(b) for b in request["windows"]])
    from planner.trajectory.segments import Timeline
    from planner.requests import normalize_gait

    g = normalize_gait(request["gait"], planner.model)
    n = len(g["steps"])
    timeline = Timeline()
    for blob in request["windows"]:
        for i, segments in decode_windows(blob):
            for seg in segments:
                timeline.append(seg, prefix=f"step{i + 1}." if n > 1 else "")
    return planner.record(timeline, g)


# ---------------------------------------------------------------------------------- in the service
@dataclass
class _State:
    outcomes: dict[int, Any] = field(default_factory=dict)
    started: float = field(default_factory=time.monotonic)
    windows_done: float | None = None


class GaitFanout:
    """One gait planned as windows on a pool's workers, then joined.

    Parameters
    ----------
    pool
        The :class:`service.workers.WorkerPool` (the gait holds one admission of it; its
        window and join jobs are not counted again).
    gait
        The normalised gait, without its id.
    parts
        Its windows (:func:`windows`), at least two.
    on_done
        ``on_done(outcome)`` with the plan's (the join's) outcome, or the first failing
        step's.
    log
        Where the ``fanout`` event goes (windows, their instances, workers and times, the
        join's).
    remote
        The other instances (:class:`service.fanout_instances.RemoteWindows`), or None: the
        windows are then planned on ``pool`` only.
    instance_id
        This instance's id (in the ``fanout`` event).
    """

    def __init__(self, pool: Any, gait: dict[str, Any], parts: list[Window], on_done: Callable[[Any], None],
                 log: Any, remote: Any = None, instance_id: str = "") -> None:
        self.pool, self.gait, self.parts, self.on_done, self.log = pool, gait, parts, on_done, log
        self.remote, self.instance_id = remote, instance_id
        self._lock = threading.Lock()
        self._state = _State()
        self.started: float | None = None  #: when the first window was sent to a worker
        #: the instance each window was planned on (None: this one), once sent
        self.targets: list[str | None] = [None] * len(parts)

    def start(self) -> None:
        """Send the windows: to this pool's queue, or (other instances alive) over the
        instances by load, from a thread of its own (asking their health takes a round trip)."""
        if self.remote is not None and self.remote.others():
            threading.Thread(target=self._spread, name="fanout", daemon=True).start()
        else:
            for k in range(len(self.parts)):
                self._plan_here(k)

    def _spread(self) -> None:
        from service.fanout_instances import Capacity, assign

        try:
            capacities = self.remote.capacities()
        except Exception as exc:  # (plan them all here)
            self.log.event("error", where="fanout capacities", error=f"{type(exc).__name__}: {exc}")
            capacities = {}
        local = Capacity(self.pool.in_flight + self.pool.queued, self.pool.size)
        self.targets = assign(len(self.parts), local, capacities) if capacities else [None] * len(self.parts)
        for k, target in enumerate(self.targets):
            if target is None:
                self._plan_here(k)
            else:
                sent = time.monotonic()
                self.remote.send(target, self.parts[k].payload(self.gait),
                                 lambda result, k=k, sent=sent: self._remote_done(k, sent, result))

    def _plan_here(self, k: int) -> None:
        from service.workers import Job

        self.pool.submit_internal(Job("window", self.parts[k].payload(self.gait), self._window_done, context=k))

    def _remote_done(self, k: int, sent: float, result: Any) -> None:
        """A window's answer from another instance; planned here instead when that one is
        gone or could not take it (:class:`service.fanout_instances.RemoteResult`)."""
        from service.workers import Job, Outcome

        if result.lost:
            self.log.event("fanout", state="window rerouted", window=[self.parts[k].first, self.parts[k].last],
                           instance=result.instance, why=result.code or result.message)
            self.targets[k] = None
            self._plan_here(k)
            return
        job = Job("window", {}, self._window_done, submitted=sent, started=sent, context=k)
        if result.blob is not None:
            outcome = Outcome(True, template=result.blob, solve_s=result.wall_s)
        else:
            outcome = Outcome(False, code=result.code, message=result.message, details=result.details or {},
                              solve_s=result.wall_s)
        self._window_done(job, outcome)

    def _window_done(self, job: Any, outcome: Any) -> None:
        from service.workers import Job, Outcome

        if job.started is not None:
            self.started = job.started if self.started is None else min(self.started, job.started)
        with self._lock:
            self._state.outcomes[job.context] = (outcome, job)
            if len(self._state.outcomes) < len(self.parts):
                return
            self._state.windows_done = time.monotonic()
        results = [self._state.outcomes[k][0] for k in range(len(self.parts))]
        failed = [o for o in results if not o.ok]
        if any(o.code == FANOUT_UNSUPPORTED for o in failed):  # one sequential job instead
            self._event("fallback", results)
            self.pool.submit_internal(Job("gait", self.gait, lambda _j, o: self.on_done(o)), front=True)
            return
        if failed:  # the first failing step in the gait's order, as plan_gait would stop at it
            self._event("failed", results)
            self.on_done(failed[0])
            return
        request = {"gait": self.gait, "windows": [o.template for o in results]}
        self.pool.submit_internal(Job("join", request, lambda j, o: self._joined(j, o, results)), front=True)

    def _joined(self, job: Any, outcome: Any, results: list[Any]) -> None:
        self._event("joined" if outcome.ok else "join failed", results, outcome)
        if outcome.solve_s is not None:  # the workers' time on the gait: its windows and the join
            outcome.solve_s += sum(o.solve_s or 0.0 for o in results)
        self.on_done(outcome)

    def _event(self, state: str, results: list[Any], join: Any = None) -> None:
        windows_s = [None if o.solve_s is None else round(o.solve_s, 3) for o in results]
        fields = {"state": state, "steps": len(self.gait["steps"]), "windows": [[w.first, w.last] for w in self.parts],
                  "window_instances": [t or self.instance_id for t in self.targets],
                  "window_workers": [o.worker for o in results], "window_solve_s": windows_s,
                  "wall_s": round(time.monotonic() - self._state.started, 3)}
        if join is not None:
            fields.update(join_worker=join.worker, join_s=None if join.solve_s is None else round(join.solve_s, 3))
        self.log.event("fanout", **fields)
