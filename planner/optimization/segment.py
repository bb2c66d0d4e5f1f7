"""The optimizer's solution of one step as a :class:`planner.trajectory.segments.Segment`, and
sampled on a plan's grid (:func:`sample`, the samples the dense check judges).

The platforms' jerk is constant between knots, so the solution is exact cubics between them
(:func:`planner.optimization.transcription.state_at`); it sits here, not in the trajectory
layer, because it evaluates the optimizer's own interpolation and reads its results.
"""

from __future__ import annotations

import numpy as np

from planner.optimization.transcription import StepProblem, state_at
from planner.trajectory.dense import DenseTrajectory
from planner.trajectory.segments import PhaseSpan, Segment, Timeline, moving_list

__all__ = ["OptimizedSegment", "sample"]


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



def sample(problem: StepProblem, w: np.ndarray, rate_hz: float, plan=None) -> DenseTrajectory:
    """A solution ``w`` of ``problem`` sampled at ``rate_hz`` [Hz] exactly as a plan of this
    one step is (:meth:`planner.trajectory.segments.Timeline.sample`: ``k / rate_hz`` up to
    the first sample at or after the end), each sample labelled with the phase and support of
    ``plan`` (a :class:`planner.optimization.phases.StepPlan`; the problem's by default), so
    that the plan's own check can reuse a check of these samples."""
    seg = OptimizedSegment.of_solution(problem.plan if plan is None else plan, problem, w)
    return Timeline([seg], [""]).sample(rate_hz)
