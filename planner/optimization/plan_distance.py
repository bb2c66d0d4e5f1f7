"""How far apart two step plans lie: whether a solution of one is a start for the other."""

from __future__ import annotations

import numpy as np

from planner.optimization.phases import StepPlan

__all__ = ["pose_distance", "same_timing_free"]


def _same_poses(a, b, tol: float = 0.0) -> bool:
    """Whether two poses, stances or None (nested tuples of arrays) agree to ``tol`` [m, rad]
    in every component (equal when 0)."""
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_same_poses(u, v, tol) for u, v in zip(a, b))
    return np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=0.0, atol=max(tol, 1e-12))


def same_timing_free(a: StepPlan, b: StepPlan, tol: float = 0.0) -> bool:
    """Whether two plans have the same kind, phases (names, supports, FRI targets) and poses
    (start, goal, phase ends; to ``tol`` [m, rad]), so that they may differ in their
    durations only as far as a start for the solver goes (the hip height target is not
    compared: it sets the cost, not a pose)."""
    if a.kind != b.kind or len(a.phases) != len(b.phases):
        return False
    stances = [(s.hip, s.foot1, s.foot2) for s in (a.start, b.start, a.goal, b.goal)]
    if not (_same_poses(stances[0], stances[1], tol) and _same_poses(stances[2], stances[3], tol)):
        return False
    return all(p.name == q.name and p.support == q.support and p.fri_target == q.fri_target
               and _same_poses(p.hip_end, q.hip_end, tol) and _same_poses(p.foot_end, q.foot_end, tol)
               for p, q in zip(a.phases, b.phases))


def pose_distance(a: StepPlan, b: StepPlan, delta_xy: np.ndarray | None = None) -> tuple[float, float]:
    """How far two plans with the same phases lie apart: the largest difference of any
    position [m] and of any angle [rad, wrapped] between their goals and phase-end poses, ``b`` moved
    back by ``delta_xy`` [m] (the offset between the two start hips; None: not moved).
    ``(inf, inf)`` when the plans differ in their phases or in which poses they name."""
    far = (np.inf, np.inf)
    if a.kind != b.kind or len(a.phases) != len(b.phases):
        return far
    shift = np.zeros(3) if delta_xy is None else np.r_[np.asarray(delta_xy, float)[:2], 0.0]
    pairs = list(zip((a.goal.hip, a.goal.foot1, a.goal.foot2), (b.goal.hip, b.goal.foot1, b.goal.foot2)))
    for p, q in zip(a.phases, b.phases):
        for pa, pb in ((p.hip_end, q.hip_end), (p.foot_end, q.foot_end)):
            if (pa is None) != (pb is None):
                return far
            if pa is not None:
                pairs.append((pa, pb))
    d_pos = max(float(np.max(np.abs(np.asarray(pa[0], float) - (np.asarray(pb[0], float) - shift))))
                for pa, pb in pairs)
    d_ang = max(float(np.max(np.abs(_wrapped(np.asarray(pa[1], float) - np.asarray(pb[1], float)))))
                for pa, pb in pairs)
    return d_pos, d_ang


def _wrapped(angle: np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped to [-pi, pi)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi
