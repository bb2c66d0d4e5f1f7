"""Jerk-limited transitions with Ruckig, checked against the leg limits before use.

Ruckig computes time-optimal trajectories with bounded velocity, acceleration and jerk per
degree of freedom from any state to any state (in this edition state to state only: its
intermediate waypoints need the vendor's cloud service). Its degrees of freedom here are the
optimizer's platform coordinates ``c = [p, rpy]`` (hip, foot 1, foot 2). The robot's limits
are not per coordinate (actuator rates, accelerations and forces, the FRI, the workspace), so
every transition is searched over one scale ``k`` of a base set of coordinate limits: the
largest ``k`` (the fastest motion) whose trajectory passes the dense check
(the :class:`planner.trajectory.verification.DenseCheck` handed in, with the planner's FRI margin) at the plan's
rate, found by halving from a fast start and then bisecting. Nothing is returned that has not
passed the check.

- :func:`stop`: from any state (platforms moving, accelerations given) to rest, each platform
  braking along its own velocity (phase-synchronised where Ruckig can), standing feet fixed.
- :func:`jog`: the hip to a pose (height, attitude, position) in double support, from any hip
  state; :func:`join` is a jog to a moving target state (velocity and acceleration too), for
  joining two motions that meet with the feet in the same place.
- :func:`initial_guess`: jerk-limited platform motions between an optimizer problem's phase
  keyframes, as a starting point for the optimizer.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Synchronization, Trajectory

from planner.dynamics import InverseDynamics
from planner.errors import ErrorCode, PlannerError
from planner.kinematics.robot import RobotKinematics
from planner.trajectory.dense import to_dense
from planner.trajectory.platforms import PLATFORMS
from planner.trajectory.poses import State
from planner.trajectory.segments import PhaseSpan, SampledSegment, Timeline
from planner.trajectory.verification import DenseCheck, Verification

__all__ = ["TransitionFailed", "Transition", "stop", "jog", "join", "standing_feet", "BASE_LIMITS"]

#: base coordinate limits per platform coordinate ``[x, y, z, roll, pitch, yaw]``: velocity
#: [m/s, rad/s], acceleration [m/s^2, rad/s^2], jerk [m/s^3, rad/s^3]; scaled by ``k``
BASE_LIMITS = {
    "velocity": np.array([0.2, 0.2, 0.2, 0.4, 0.4, 0.4]),
    "acceleration": np.array([1.0, 1.0, 1.0, 2.0, 2.0, 2.0]),
    "jerk": np.array([10.0, 10.0, 10.0, 20.0, 20.0, 20.0]),
}
_SCALES = (8.0, 4.0, 2.0, 1.0, 0.5, 0.25, 0.125, 0.0625)


class TransitionFailed(PlannerError):
    """No scale of the coordinate limits gave a transition within the robot's limits;
    ``details`` name the limit, where and when (of the slowest try)."""

    code = ErrorCode.INFEASIBLE


@dataclass
class Transition:
    """A checked Ruckig transition.

    Attributes
    ----------
    segment
        The motion as a segment (one phase).
    verification
        Its dense check.
    scale
        Scale ``k`` of :data:`BASE_LIMITS` used.
    tries
        Ruckig calculations (each one densely checked).
    compute_time_s
        Wall time [s].
    """

    segment: SampledSegment
    verification: Verification
    scale: float
    tries: int
    compute_time_s: float


def standing_feet(kin: RobotKinematics, state: State, tol: float = 1e-3, terrain=None) -> list[int]:
    """Feet on the ground and at rest: lowest sole corner within ``tol`` of the ground [m]
    (flat at z = 0, or ``terrain``, a :class:`planner.terrain.Terrain`) and no rate."""
    pos = kin.positions(_pose(state))
    out = []
    for f, leg in ((1, kin.model.legs[0]), (2, kin.model.legs[1])):
        origin = pos["body_origin"][0, f]
        rot = pos["body_rotation"][0, f]
        local = np.column_stack([leg.sole, np.full(len(leg.sole), -leg.sole_offset)])
        corners = origin + local @ rot.T
        z = corners[:, 2].min() if terrain is None else terrain.clearance(corners).min()
        still = np.abs(state.cd[6 * f : 6 * f + 6]).max() < 1e-9 and np.abs(state.cdd[6 * f : 6 * f + 6]).max() < 1e-9
        if abs(z) <= tol and still:
            out.append(f)
    return out


def _pose(state: State) -> np.ndarray:
    return to_dense([0.0], state.row[None], np.array(["both"]), np.array([0])).pose


def _support_label(feet: list[int]) -> str:
    if feet == [1, 2]:
        return "both"
    if len(feet) == 1:
        return f"foot{feet[0]}"
    raise TransitionFailed("no foot stands on the ground at rest: the robot cannot be supported",
                           limit="support", where="start")


def _calculate(dofs: np.ndarray, state: State, scale: float, *, target: State | None,
               duration: float | None) -> Trajectory:
    n = len(dofs)
    inp = InputParameter(n)
    base = {k: np.tile(v, 3)[dofs] for k, v in BASE_LIMITS.items()}
    inp.current_position = state.c[dofs]
    inp.current_velocity = state.cd[dofs]
    inp.current_acceleration = state.cdd[dofs]
    v0 = np.abs(state.cd[dofs])
    inp.max_velocity = np.maximum(scale * base["velocity"], 1.01 * v0 + 1e-6)
    inp.max_acceleration = np.maximum(scale * base["acceleration"], 1.01 * np.abs(state.cdd[dofs]) + 1e-6)
    inp.max_jerk = scale * base["jerk"]
    if target is None:
        inp.control_interface = ControlInterface.Velocity
        inp.target_velocity = np.zeros(n)
        inp.target_acceleration = np.zeros(n)
    else:
        inp.target_position = target.c[dofs]
        inp.target_velocity = target.cd[dofs]
        inp.target_acceleration = target.cdd[dofs]
    inp.synchronization = Synchronization.Phase
    if duration is not None:
        inp.minimum_duration = float(duration)
    traj = Trajectory(n)
    result = Ruckig(n).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        inp.synchronization = Synchronization.Time  # phase synchronisation is not always possible
        result = Ruckig(n).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise TransitionFailed(f"Ruckig could not compute the transition ({result})", limit="ruckig",
                               where=str(result))
    return traj


def _segment(traj: Trajectory, dofs: np.ndarray, state: State, name: str, support: str) -> SampledSegment:
    fixed = state.row.copy()
    duration = float(traj.duration)

    def fn(t: np.ndarray) -> np.ndarray:
        out = np.repeat(fixed[None], len(t), 0)
        if duration <= 0.0:
            return out
        cols = np.stack([np.concatenate(traj.at_time(float(ti))) for ti in t]).reshape(len(t), 3, len(dofs))
        for o in range(3):
            out[:, 18 * o + dofs] = cols[:, o]
        # the far end of the motion: at rest (rates of the fixed coordinates stay zero)
        return out

    moving = sorted({PLATFORMS[d // 6] for d in dofs}, key=PLATFORMS.index)
    phase = PhaseSpan(name, support, moving, 0.0, duration)
    return SampledSegment(fn, duration, [phase], {"name": "ruckig", "status": "Finished", "iterations": 0,
                                                   "solve_time_s": 0.0, "objective": duration})


def _search(kin: RobotKinematics, check: DenseCheck, make, rate_hz: float) -> Transition:
    """The largest scale whose transition passes the dense check (see the module docstring).

    The check demands the planner's FRI margin (``limits.fri_margin``), so that the motion
    also holds between the samples; if no scale achieves it (a start already close to the
    edge), the physical limit (margin 0) is demanded instead.
    """
    t0 = time.perf_counter()
    tries = 0

    def attempt(k: float, margin: float):
        nonlocal tries
        tries += 1
        seg = make(k)
        return seg, check(Timeline([seg], [""]).sample(rate_hz), fri_margin=margin, screen=5)

    last_fail: Verification | None = None
    hopeless: set[float] = set()  # scales that broke more than the FRI margin: no margin saves them
    for margin in (kin.model.limits.fri_margin, 0.0):
        best: tuple[float, SampledSegment, Verification] | None = None
        failed_above: float | None = None
        for k in _SCALES:
            if k in hopeless:
                failed_above = k
                continue
            seg, ver = attempt(k, margin)
            if not ver.ok and not _margin_only(ver):
                hopeless.add(k)
            if ver.ok:
                best = (k, seg, ver)
                break
            failed_above, last_fail = k, ver
        if best is None:
            continue
        if failed_above is not None:
            lo, hi = best[0], failed_above
            for _ in range(4):
                mid = float(np.sqrt(lo * hi))
                seg, ver = attempt(mid, margin)
                if ver.ok:
                    best, lo = (mid, seg, ver), mid
                else:
                    hi = mid
        k, seg, ver = best
        seg.solver.update(iterations=tries, solve_time_s=time.perf_counter() - t0)
        return Transition(segment=seg, verification=ver, scale=k, tries=tries,
                          compute_time_s=time.perf_counter() - t0)
    assert last_fail is not None
    limit, where, t, value, bound = last_fail.first
    raise TransitionFailed(f"no jerk-limited transition within the limits: {last_fail.violations[0]}",
                           limit=limit, where=where, time=t, value=value, bound=bound)


def _margin_only(ver: Verification) -> bool:
    """Whether a failed check broke only the FRI margin, the FRI itself staying in its
    polygon (a smaller margin may then pass)."""
    return all(r.limit == "fri_margin" and r.value >= 0.0 for r in ver.records)


def stop(kin: RobotKinematics, idm: InverseDynamics, state: State, *, check: DenseCheck, rate_hz: float = 200.0,
         duration: float | None = None, name: str = "stop") -> Transition:
    """Bring every platform to rest as fast as the limits allow.

    Parameters
    ----------
    kin, idm
        The numeric model.
    state
        Current state; the feet on the ground at rest stand (:func:`standing_feet`), every
        other coordinate brakes.
    check
        The dense check of each candidate (:class:`planner.checks.DenseChecker`).
    rate_hz
        Rate of the dense check [Hz].
    duration
        Smallest duration [s] (the fastest when None).

    Raises
    ------
    TransitionFailed
        No foot stands, or no braking within the limits.
    """
    feet = standing_feet(kin, state)
    support = _support_label(feet)
    moving_platforms = [0] + [f for f in (1, 2) if f not in feet]
    dofs = np.array([6 * b + i for b in moving_platforms for i in range(6)])
    if state.at_rest():
        seg = SampledSegment(lambda t: np.repeat(state.row[None], len(t), 0), 0.0,
                             [PhaseSpan(name, support, [], 0.0, 0.0)],
                             {"name": "ruckig", "status": "Finished", "iterations": 0, "solve_time_s": 0.0,
                              "objective": 0.0})
        ver = check(Timeline([seg], [""]).sample(rate_hz))
        return Transition(seg, ver, 0.0, 0, 0.0)

    def make(k: float) -> SampledSegment:
        return _segment(_calculate(dofs, state, k, target=None, duration=duration), dofs, state, name, support)

    return _search(kin, check, make, rate_hz)


def join(kin: RobotKinematics, idm: InverseDynamics, state: State, target: State, *, check: DenseCheck,
         rate_hz: float = 200.0, duration: float | None = None, name: str = "join") -> Transition:
    """Move the hip from ``state`` to ``target`` (pose, rate, acceleration) in double support
    (``check`` and the rest as :func:`stop`).

    Raises
    ------
    TransitionFailed
        The feet differ between the two states or stand not both, or no motion within the
        limits.
    """
    if np.abs(state.c[6:] - target.c[6:]).max() > 1e-6 or np.abs(target.cd[6:]).max() > 0 or \
            np.abs(target.cdd[6:]).max() > 0:
        raise TransitionFailed("a join moves the hip only: both states need the same standing feet",
                               limit="support", where="feet")
    if standing_feet(kin, state) != [1, 2]:
        raise TransitionFailed("a join needs both feet standing", limit="support", where="feet")
    dofs = np.arange(6)

    def make(k: float) -> SampledSegment:
        return _segment(_calculate(dofs, state, k, target=target, duration=duration), dofs, state, name, "both")

    return _search(kin, check, make, rate_hz)


def jog(kin: RobotKinematics, idm: InverseDynamics, state: State, hip: np.ndarray, *, check: DenseCheck,
        rate_hz: float = 200.0, duration: float | None = None, name: str = "jog") -> Transition:
    """Move the hip to the coordinates ``hip = [p, rpy]`` (6,) and stop there, in double
    support, as fast as the limits allow (or in at least ``duration`` seconds)."""
    target = State(state.c.copy(), np.zeros(18), np.zeros(18))
    target.c[:6] = hip
    return join(kin, idm, state, target, check=check, rate_hz=rate_hz, duration=duration, name=name)
