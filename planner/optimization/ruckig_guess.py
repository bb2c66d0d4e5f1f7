"""Jerk-limited initial guesses for the step optimizer, from Ruckig, checked against the leg limits.

:func:`ruckig_initial_guess` builds the same kind of start as
:func:`planner.optimization.transcription.initial_guess` (the same decision vector, so
``problem.x0 = result.x0`` works), but the hip and the swing foot follow time-synchronised,
jerk-limited Ruckig trajectories (offline calculation) between keyframes instead of quintic
smoothsteps, and every guessed platform pose is checked against the exact leg limits
(:func:`planner.kinematics.limits.check`) before it is used.

Keyframes, the ones the default guess interpolates between:

- hip: the start pose, the pose of every phase that fixes its end (``hip_end``), the goal, and
  at the middle of every single-support phase the lean towards the stance foot (the default
  guess leans the hip by ``0.6 sin(pi s)`` of the way to the stance foot; here the keyframe
  is ``lean`` (default :data:`HIP_LEAN` = 0.8) of the way from the hip interpolated between
  the fixed keyframes to the stance sole's FRI target, at the plan's hip height);
- swing foot: its foothold at lift-off and at touch-down, and at mid swing a lift of
  ``swing_clearance + SWING_LIFT_EXTRA_M`` above the footholds' mean height (the default
  guess's parabola reaches the same height).

Every keyframe is a rest state (but for the swing foot's apex: no vertical velocity, a
downward acceleration of :data:`APEX_DECELERATION` of its bound), and every motion between
two keyframes is one Ruckig trajectory that ends exactly at the later keyframe's time: the
hip's six coordinates together, the swing foot's horizontal position and attitude together
over the whole phase, its height up to the apex in the first half and down in the second
(phase synchronisation, i.e. a straight line in coordinate space, where Ruckig can; time
synchronisation otherwise).
The hip at rest at mid swing is what the optimizer's solutions of straight steps do too (the
hip sways over the stance foot and its forward speed is nearly zero there).

Limits, per platform coordinate ``[x, y, z, roll, pitch, yaw]`` (:func:`coordinate_limits`):
the rate of a coordinate alone that drives the most sensitive actuator at ``rate_safety``
times its velocity (acceleration) limit, from the length Jacobian at the plan's start stance;
for the hip also ``rate_safety`` times ``hip_acceleration_max / sqrt(3)`` per axis (so the
acceleration's norm keeps the bound) and ``hip_yaw_rate_max``. These bound each coordinate
alone: when the hip and a swing foot move together an actuator can see more (the straight
0.3 m step's guess reaches 0.39 m/s on limbs 1A and 2F at some knots, the OCP allows 0.24
m/s, and the default guess 0.26 m/s); the guess is a start, not a plan, and only its poses are
checked. The model has no jerk limit:
the jerk bound is the acceleration bound over ``jerk_ramp_time_s`` (default
:data:`JERK_RAMP_TIME_S` = 0.1 s, the time to reach the acceleration bound; the ratio of
:data:`planner.timing.ruckig.BASE_LIMITS`).

Fitting a motion into its time ``T`` (``fit``):

- ``scale`` (default): Ruckig's time-optimal duration ``T_min`` at those limits, then the
  limits time-scaled by ``s = T_min / T`` (velocity ``s``, acceleration ``s^2``, jerk ``s^3``),
  under which the time-optimal motion lasts exactly ``T`` (the time-optimal profile stretched,
  using its whole time);
- ``stretch``: the limits as they are and Ruckig's ``minimum_duration = T`` (time-optimal
  bursts at the limits, a slower cruise between them).

If ``T_min > T`` (the keyframes are too far apart for the time), both scale the limits up by
``s > 1``; the motion still ends at its keyframe time, breaks the model-derived limits, and a
note says so. Each :class:`Motion` records the limits it used.

The knot states are the Ruckig positions, velocities and accelerations at
``problem.times``; the jerk of an interval is the Ruckig trajectory's mean jerk over it,
``(a_k+1 - a_k) / h_k`` (exact for the acceleration gap; as the default guess). Forces are zero;
the ground wrenches (the weight shared by the loaded feet) and the separating plane are those
of the default guess (the wrenches do not depend on the poses; the plane is an initial value
of free variables, from poses a few centimetres away).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

from planner.errors import ErrorCode, PlannerError
from planner.kinematics import limits as leg_limits
from planner.kinematics.robot import RobotKinematics
from planner.model import RobotModel
from planner.optimization.coordinate_limits import JERK_RAMP_TIME_S, CoordinateLimits, coordinate_limits, platform_poses
from planner.optimization.stage import KnotFunctions
from planner.optimization.stances import pose_coords, smoothstep, sole_geometry
from planner.optimization.transcription import NT, StepProblem, initial_guess, state_at
from planner.trajectory.platforms import PLATFORMS

__all__ = ["CoordinateLimits", "Motion", "GuessResult", "NoRuckigMotion", "coordinate_limits", "ruckig_initial_guess",
           "JERK_RAMP_TIME_S", "SWING_LIFT_EXTRA_M", "HIP_LEAN", "APEX_DECELERATION",
           "hip_keyframes", "check_leg_limits"]

#: the swing foot's apex above the footholds' mean height: ``swing_clearance`` plus this [m]
#: (the default guess's lift)
SWING_LIFT_EXTRA_M = 0.03
#: the swing foot's downward acceleration at its apex, as a fraction of its bound (a rounded top:
#: 8 cm up in half of a 1.05 s swing then fit the model-derived limits, with a stop at the apex not)
APEX_DECELERATION = 0.8
#: fraction of the way from the interpolated hip to the stance sole's FRI target at mid swing
#: (the default guess leans 0.6 of the way; the optimizer's straight steps lean further, and
#: 0.8 took slightly fewer Ipopt iterations than 0.6 or 1.0 over the straight, shift and side
#: steps: 88 against 91 and 107 in all, measured before the rounded apex)
HIP_LEAN = 0.8

_RUCKIG_OK = (Result.Working, Result.Finished)


class NoRuckigMotion(PlannerError, RuntimeError):
    """Ruckig found no motion between two keyframes within the coordinate limits and the
    phase's time (e.g. a phase far too short, or a target far out of reach).

    The planner catches it and starts from the default guess; a caller of the guess alone
    sees an infeasible step.
    """

    code = ErrorCode.INFEASIBLE


_HORIZONTAL = np.array([0, 1, 3, 4, 5])  # a swing foot's coordinates but its height


@dataclass
class Motion:
    """One Ruckig trajectory of some coordinates of one platform, without velocity at its ends.

    Attributes
    ----------
    platform
        ``hip``, ``foot1`` or ``foot2``.
    dofs
        Indices of its coordinates among the 18 (hip 0-5, foot 1 6-11, foot 2 12-17).
    t0, t1
        Start and end on the step's clock [s]; the trajectory lasts ``t1 - t0``.
    start, target
        Coordinates at ``t0`` and ``t1`` [m, rad] (no velocity at either).
    trajectory
        The Ruckig trajectory (local time from 0).
    limits
        The velocity, acceleration and jerk bounds it was calculated with, per coordinate.
    scale
        ``s`` of the limits used = model-derived limits time-scaled by ``s``; above 1 the motion
        breaks the model-derived limits (see the module docstring).
    minimum_duration_s
        Ruckig's time-optimal duration at the model-derived limits [s].
    synchronization
        ``phase`` or ``time``.
    accel
        Accelerations at ``t0`` and ``t1`` as fractions of the acceleration bounds used (0:
        at rest; the swing foot's height at its apex: ``-APEX_DECELERATION``).
    """

    platform: str
    dofs: np.ndarray
    t0: float
    t1: float
    start: np.ndarray
    target: np.ndarray
    trajectory: Trajectory
    limits: CoordinateLimits
    scale: float
    minimum_duration_s: float
    synchronization: str
    accel: tuple[float, float] = (0.0, 0.0)

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations (len(t), len(dofs)) at step times ``t`` [s]
        (held at the start before ``t0`` and at the target after ``t1``)."""
        local = np.clip(np.asarray(t, float) - self.t0, 0.0, self.trajectory.duration)
        out = np.array([np.concatenate(self.trajectory.at_time(float(s))) for s in local])
        n = len(self.dofs)
        return out[:, :n], out[:, n : 2 * n], out[:, 2 * n :]


@dataclass
class GuessResult:
    """A Ruckig initial guess and its leg-limit check.

    Attributes
    ----------
    x0
        The decision vector (layout of :meth:`StepProblem.pack`, clipped to the bounds).
    ok
        No leg limit is broken at any checked instant.
    violations
        Each broken limit: ``limit (limb) at t = ... s: value vs bound`` (as
        :func:`planner.checks.verify` words them); empty when ``ok``.
    first
        ``(limit, limb, time, value, bound)`` of the earliest violation, or None.
    min_margin
        Smallest signed margin of each leg limit over the checked instants
        (:func:`planner.kinematics.limits.margins`, m or rad; negative: violated).
    check_times
        Instants checked [s]: the knots, the interval midpoints and a ``check_rate_hz`` grid.
    motions
        The Ruckig trajectories, in time order per platform.
    limits
        The model-derived coordinate limits (before any scaling).
    start
        Coordinates (18,) at ``t = 0`` (the platforms hold them until their first motion).
    notes
        Remarks, e.g. motions whose limits had to be scaled up to fit their time.
    gap_residual
        Largest mismatch of the knot states and the constant-jerk integration of the previous
        knot (position [m, rad] and velocity [m/s, rad/s] rows; the acceleration rows are exact).
    compute_time_s
        Wall time [s].
    """

    x0: np.ndarray
    ok: bool
    violations: list[str]
    first: tuple | None
    min_margin: dict[str, float]
    check_times: np.ndarray = field(repr=False)
    motions: list[Motion] = field(repr=False)
    limits: CoordinateLimits = field(repr=False)
    start: np.ndarray = field(repr=False)
    notes: list[str] = field(default_factory=list)
    gap_residual: float = 0.0
    compute_time_s: float = 0.0

    @property
    def scaled_up(self) -> list[Motion]:
        """Motions that needed more than the model-derived limits to fit their time."""
        return [m for m in self.motions if m.scale > 1.0 + 1e-9]

    def sample(self, t: np.ndarray) -> np.ndarray:
        """The guessed platform states ``[c, cd, cdd]`` (len(t), 54) at step times ``t`` [s]."""
        return _sample(self.start, self.motions, np.asarray(t, float))


# ---------------------------------------------------------------------------- limits


# ---------------------------------------------------------------------------- Ruckig


def _calculate(start: np.ndarray, target: np.ndarray, lim: CoordinateLimits, duration: float | None,
               accel: tuple[float, float] = (0.0, 0.0)) -> tuple[Trajectory, str]:
    """A Ruckig trajectory from ``start`` to ``target`` without velocity, with accelerations
    ``accel`` (start, target) times the acceleration bounds, lasting at least ``duration``
    (phase-synchronised if possible)."""
    n = len(start)
    inp = InputParameter(n)
    inp.current_position, inp.target_position = start, target
    inp.current_velocity = inp.target_velocity = np.zeros(n)
    inp.current_acceleration = accel[0] * lim.acceleration
    inp.target_acceleration = accel[1] * lim.acceleration
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = lim.velocity, lim.acceleration, lim.jerk
    if duration is not None:
        inp.minimum_duration = float(duration)
    for sync, name in ((Synchronization.Phase, "phase"), (Synchronization.Time, "time")):
        inp.synchronization = sync
        traj = Trajectory(n)
        if Ruckig(n).calculate(inp, traj) in _RUCKIG_OK:
            return traj, name
    raise NoRuckigMotion(f"Ruckig found no trajectory from {start} to {target}")


def _motion(platform: str, dofs: np.ndarray, start: np.ndarray, target: np.ndarray, t0: float, t1: float,
            limits: CoordinateLimits, fit: str, notes: list[str], accel: tuple[float, float] = (0.0, 0.0)) -> Motion:
    """The motion of ``dofs`` from ``start`` at ``t0`` to ``target`` at ``t1`` exactly, without
    velocity at either end and with accelerations ``accel`` times the bounds used (which scale
    with the limits, so that the time scaling stays exact)."""
    base = limits.select(dofs)
    span = t1 - t0
    t_min = float(_calculate(start, target, base, None, accel)[0].duration)
    if t_min <= 1e-12:
        scale = 1.0  # nothing moves
    elif fit == "scale" or t_min > span:
        scale = t_min / span
    else:
        scale = 1.0
    used = base.scaled(scale)
    traj, sync = _calculate(start, target, used, span, accel)
    if abs(traj.duration - span) > 1e-6 * max(1.0, span):
        raise NoRuckigMotion(f"{platform} motion {t0:.3f}-{t1:.3f} s: Ruckig gave {traj.duration:.6f} s")
    if scale > 1.0 + 1e-9:
        notes.append(f"{platform} {t0:.3f}-{t1:.3f} s: needs {t_min:.3f} s at the model-derived limits, "
                     f"{span:.3f} s available: limits scaled by {scale:.3f} (velocity), {scale**2:.3f} "
                     f"(acceleration), {scale**3:.3f} (jerk)")
    return Motion(platform, np.asarray(dofs), t0, t1, np.asarray(start, float), np.asarray(target, float),
                  traj, used, scale, t_min, sync, accel)


def _sample(start: np.ndarray, motions: list[Motion], t: np.ndarray) -> np.ndarray:
    """States (len(t), 54): each coordinate at rest at ``start`` until its first motion, then
    each motion from its start on (later motions of the same coordinates overwrite)."""
    out = np.zeros((len(t), 54))
    out[:, :18] = start
    for m in sorted(motions, key=lambda m: m.t0):
        rows = np.flatnonzero(t >= m.t0)
        if rows.size:
            p, v, a = m.at(t[rows])
            out[np.ix_(rows, m.dofs)] = p
            out[np.ix_(rows, 18 + m.dofs)] = v
            out[np.ix_(rows, 36 + m.dofs)] = a
    return out


# ---------------------------------------------------------------------------- keyframes


def _fixed_hip_keys(problem: StepProblem) -> list[tuple[float, np.ndarray]]:
    """(time [s], hip coordinates) of the start, of every phase that fixes the hip's end and of
    the goal: the default guess's hip keyframes."""
    plan = problem.plan
    keys = [(0.0, pose_coords(plan.start.hip))]
    for (_, k1), ph in zip(problem.index["phase_knots"], plan.phases):
        if ph.hip_end is not None:
            keys.append((float(problem.times[k1]), pose_coords(ph.hip_end)))
    if keys[-1][0] < problem.times[-1] - 1e-9:
        keys.append((float(problem.times[-1]), pose_coords(plan.goal.hip)))
    return keys


def _hip_between(keys: list[tuple[float, np.ndarray]], t: float, hip_height: float) -> np.ndarray:
    """The hip between fixed keyframes at ``t``: position by quintic smoothstep (as the default
    guess) at ``hip_height``, attitude held from the previous keyframe (the hip turns in the
    phases that fix its end pose)."""
    times = [k[0] for k in keys]
    i = min(int(np.searchsorted(times, t, side="right")) - 1, len(keys) - 2)
    (ta, a), (tb, b) = keys[i], keys[i + 1]
    s = smoothstep(np.clip((t - ta) / (tb - ta), 0.0, 1.0))
    c = a.copy()
    c[0:3] = a[0:3] + s * (b[0:3] - a[0:3])
    c[2] = hip_height
    return c


def hip_keyframes(model: RobotModel, problem: StepProblem, lean: float = HIP_LEAN) -> list[tuple[float, np.ndarray]]:
    """The hip's keyframes ``(time [s], coordinates (6,))``: the default guess's fixed ones and
    at every mid swing the lean towards the stance sole's FRI target (module docstring)."""
    fixed = _fixed_hip_keys(problem)
    keys = list(fixed)
    fh = problem.index["footholds"]
    for (k0, k1), ph in zip(problem.index["phase_knots"], problem.plan.phases):
        if ph.swing_foot is None:
            continue
        t_mid = 0.5 * float(problem.times[k0] + problem.times[k1])
        c = _hip_between(fixed, t_mid, problem.plan.hip_height)
        stance = 3 - ph.swing_foot
        target = sole_geometry(model, stance, fh[k0][stance])[2]
        c[0:2] += lean * (target - c[0:2])
        keys.append((t_mid, c))
    return sorted(keys, key=lambda k: k[0])


def _hip_motions(keys: list[tuple[float, np.ndarray]], limits: CoordinateLimits, fit: str,
                 notes: list[str]) -> list[Motion]:
    dofs = np.arange(6)
    return [_motion("hip", dofs, a, b, ta, tb, limits, fit, notes) for (ta, a), (tb, b) in zip(keys, keys[1:])]


def _swing_motions(model: RobotModel, problem: StepProblem, limits: CoordinateLimits, fit: str,
                   notes: list[str]) -> list[Motion]:
    """Per swing phase: the foot's horizontal position and attitude over the phase, its height
    up to the apex and back down in the two halves."""
    out = []
    fh = problem.index["footholds"]
    lift = model.limits.swing_clearance + SWING_LIFT_EXTRA_M
    for (k0, k1), ph in zip(problem.index["phase_knots"], problem.plan.phases):
        f = ph.swing_foot
        if f is None:
            continue
        a, b = fh[k0][f], fh[k1][f]
        t0, t1 = float(problem.times[k0]), float(problem.times[k1])
        t_mid = 0.5 * (t0 + t1)
        name = PLATFORMS[f]
        z_dof = np.array([6 * f + 2])
        apex = np.array([0.5 * (a[2] + b[2]) + lift])
        out += [
            _motion(name, 6 * f + _HORIZONTAL, a[_HORIZONTAL], b[_HORIZONTAL], t0, t1, limits, fit, notes),
            _motion(name, z_dof, a[2:3], apex, t0, t_mid, limits, fit, notes, (0.0, -APEX_DECELERATION)),
            _motion(name, z_dof, apex, b[2:3], t_mid, t1, limits, fit, notes, (-APEX_DECELERATION, 0.0)),
        ]
    return out


# ---------------------------------------------------------------------------- the check


def check_leg_limits(model: RobotModel, kin: RobotKinematics, knots: KnotFunctions, t: np.ndarray,
                     coords: np.ndarray, singularity_min: float = 0.0,
                     length_margin: float = 0.0) -> tuple[list[str], tuple | None, dict[str, float]]:
    """The exact leg limits at platform coordinates ``coords`` (M, 18) at times ``t`` (M,) [s].

    Returns
    -------
    violations, first, min_margin
        As in :class:`GuessResult`.
    """
    pos = kin.positions(platform_poses(knots, coords))
    found = leg_limits.check(model, pos, singularity_min=singularity_min, length_margin=length_margin)
    rows = sorted(((v.quantity, v.limb, float(t[v.sample]), v.value, v.bound) for v in found), key=lambda r: r[2])
    text = [f"{r[0]} ({r[1]}) at t = {r[2]:.3f} s: {r[3]:.6g} vs bound {r[4]:.6g}" for r in rows]
    margins = leg_limits.margins(model, pos, singularity_min)
    return text, (rows[0] if rows else None), {k: float(np.min(v)) for k, v in margins.items()}


def _check_times(problem: StepProblem, rate_hz: float) -> np.ndarray:
    end = float(problem.times[-1])
    dense = np.arange(0.0, end, 1.0 / rate_hz)
    return np.unique(np.concatenate([problem.point_times, dense, [end]]))


# ---------------------------------------------------------------------------- the guess


def _knot_jerk(x: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, float]:
    """Mean jerk (N, 18) per interval and the largest position/velocity gap it leaves."""
    jerk = np.diff(x[:, 36:54], axis=0) / steps[:, None]
    gap = state_at(x[:-1], jerk, steps) - x[1:]
    return jerk, float(np.abs(gap[:, :36]).max()) if len(gap) else 0.0


def ruckig_initial_guess(
    model: RobotModel,
    kin: RobotKinematics,
    problem: StepProblem,
    *,
    lean: float = HIP_LEAN,
    fit: Literal["scale", "stretch"] = "scale",
    jerk_ramp_time_s: float = JERK_RAMP_TIME_S,
    check_rate_hz: float = 100.0,
    singularity_min: float = 0.0,
    length_margin: float = 0.0,
    default: np.ndarray | None = None,
) -> GuessResult:
    """A jerk-limited initial guess of a transcribed step, checked against the leg limits.

    Parameters
    ----------
    model
        Robot description.
    kin
        Numeric kinematics of the same model (length Jacobian, positions for the check).
    problem
        The transcribed step (:func:`planner.optimization.transcription.build`).
    lean
        Mid-swing hip lean towards the stance sole's FRI target (fraction of the way).
    fit
        ``scale`` or ``stretch`` (module docstring).
    jerk_ramp_time_s
        Jerk bound = acceleration bound / this [s].
    check_rate_hz
        Rate of the leg-limit check between the knots and midpoints [Hz].
    singularity_min, length_margin
        Bounds of the check (0: the physical limits, as the dense check; the OCP keeps
        ``limits.singularity_min`` and ``limits.length_margin``).
    default
        The default guess of ``problem`` (:func:`initial_guess`) if the caller has it: its
        ground wrenches and separating planes are used (computed here otherwise).

    Returns
    -------
    GuessResult
        ``x0`` has the layout and bounds of ``problem.x0``; ``ok`` and ``violations`` tell
        whether the guessed poses keep the leg limits.
    """
    if fit not in ("scale", "stretch"):
        raise ValueError(f"unknown fit '{fit}' (scale, stretch)")
    t_start = time.perf_counter()
    knots = problem.structure.knots
    plan = problem.plan
    start = np.concatenate([pose_coords(plan.start.hip), pose_coords(plan.start.foot1), pose_coords(plan.start.foot2)])
    limits = coordinate_limits(model, kin, knots, start, problem.options.rate_safety, jerk_ramp_time_s)
    notes: list[str] = []
    motions = _hip_motions(hip_keyframes(model, problem, lean), limits, fit, notes)
    motions += _swing_motions(model, problem, limits, fit, notes)
    x = _sample(start, motions, problem.times)
    jerk, gap = _knot_jerk(x, problem.steps)
    if default is None:  # its ground wrenches and separating plane
        default = initial_guess(model, problem)
    w = problem.pack(x, np.zeros((len(x), NT)), jerk, wrench=problem.ground_wrenches(default),
                     separation=problem.separation(default))
    t_check = _check_times(problem, check_rate_hz)
    violations, first, margins = check_leg_limits(model, kin, knots, t_check, _sample(start, motions, t_check)[:, :18],
                                                  singularity_min, length_margin)
    return GuessResult(
        x0=np.clip(w, problem.lbx, problem.ubx), ok=not violations, violations=violations, first=first,
        min_margin=margins, check_times=t_check, motions=motions, limits=limits, start=start, notes=notes,
        gap_residual=gap, compute_time_s=time.perf_counter() - t_start,
    )
