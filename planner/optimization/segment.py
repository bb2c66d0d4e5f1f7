"""The optimizer's solution of one step as a :class:`planner.trajectory.segments.Segment`, and
sampled on a grid (:func:`sample`, the samples the dense check judges).

The platforms' jerk is constant between knots, so the solution is exact cubics between them
(:func:`planner.optimization.transcription.state_at`); it sits here, not in the trajectory
layer, because it evaluates the optimizer's own interpolation and reads its results.
"""

from __future__ import annotations

import numpy as np

from planner.optimization.transcription import StepProblem, state_at
from planner.trajectory.coordinates import batch_platform_map
from planner.trajectory.dense import DenseTrajectory
from planner.trajectory.segments import PhaseSpan, Segment, Timeline, moving_list

__all__ = ["OptimizedSegment", "sample", "grid_samples"]


def sample(problem: StepProblem, w: np.ndarray, rate_hz: float) -> DenseTrajectory:
    """A solution ``w`` of ``problem`` sampled at ``rate_hz`` [Hz] (the last sample is the
    final knot): the exact cubics between the knots, each sample labelled with its phase and
    support (the instants of lift-off and touch-down belong to the single-support phase)."""
    x, _, j = problem.unpack(w)
    times = problem.times
    total = times[-1]
    t = np.arange(0.0, total + 1e-9, 1.0 / rate_hz)
    if total - t[-1] > 1e-9:
        t = np.append(t, total)
    k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    coords = state_at(x[k], j[k], t - times[k])
    out = batch_platform_map()(coords[:, :18], coords[:, 18:36], coords[:, 36:54])
    phase_of = np.asarray(problem.index["phase_of"])[k]
    support = np.array([problem.plan.phases[p].support for p in phase_of])
    return DenseTrajectory(t=t, coords=coords, pose=out["pose"], twist=out["twist"],
                           accel=out["accel"], support=support, phase=phase_of)


class OptimizedSegment(Segment):
    """The optimizer's solution of one step: exact cubics between knots (constant jerk).

    Parameters
    ----------
    times
        (N+1,) knot times [s].
    x
        (N+1, 54) knot states ``[c, cd, cdd]``.
    jerk
        (N, 18) jerk on each interval.
    phases
        The step's phases.
    solver
        The schema's ``solver`` record.
    """

    def __init__(self, times: np.ndarray, x: np.ndarray, jerk: np.ndarray, phases: list[PhaseSpan],
                 solver: dict) -> None:
        self._times, self._x, self._j = (np.asarray(a, float) for a in (times, x, jerk))
        self.duration = float(self._times[-1])
        self.phases = phases
        self.phases[-1].t1 = self.duration
        self.solver = solver

    @classmethod
    def from_result(cls, result) -> OptimizedSegment:
        """From a :class:`planner.optimization.planner.StepResult`."""
        s = result.solver
        solver = {"name": s.name, "status": s.status, "iterations": int(s.iterations),
                  "solve_time_s": float(s.solve_time_s), "objective": float(s.objective)}
        return cls.of_solution(result.plan, result.problem, s.w, solver)

    @classmethod
    def of_solution(cls, plan, problem: StepProblem, w: np.ndarray, solver: dict | None = None) -> OptimizedSegment:
        """The solution ``w`` of ``problem`` with the phases of ``plan`` (a
        :class:`planner.optimization.phases.StepPlan`)."""
        x, _, j = problem.unpack(w)
        t = 0.0
        phases = []
        for ph in plan.phases:
            phases.append(PhaseSpan(ph.name, ph.support, moving_list(ph.support), t, t + ph.duration))
            t += ph.duration
        return cls(problem.times, x, j, phases, solver or {})

    @property
    def knot_times(self) -> np.ndarray:
        """(N+1,) knot times [s]: the platforms' jerk is constant between them (a time law
        that bounds jerk along the path puts grid points there)."""
        return self._times.copy()

    def coords(self, t: np.ndarray) -> np.ndarray:
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        k = np.clip(np.searchsorted(self._times, t, side="right") - 1, 0, len(self._times) - 2)
        return state_at(self._x[k], self._j[k], t - self._times[k])


def grid_samples(plan, problem: StepProblem, w: np.ndarray, rate_hz: float) -> DenseTrajectory:
    """The solution ``w`` sampled exactly as a plan of this one step is
    (:meth:`planner.trajectory.segments.Timeline.sample`: ``k / rate_hz`` up to the first
    sample at or after the end), so that the plan's own check can reuse a check of them."""
    return Timeline([OptimizedSegment.of_solution(plan, problem, w)], [""]).sample(rate_hz)
