"""A reachability pre-check: requests that no motion can meet, refused in milliseconds.

The optimizer proves a step infeasible only by failing to solve it, which takes seconds to
minutes (a 3 m straight step: 31 s compiled, over 100 s on CasADi's VM). Some requests are
impossible for reasons that need no optimization: :func:`precheck` builds the step's phases
(:func:`planner.optimization.phases.phases_for`, exactly as the planner does) and tests, at
every phase end (where the OCP fixes the feet, and for some phases the hip), necessary
conditions derived from the model:

- **Reach between the feet** (every phase end; both feet are fixed there): for limbs j, k
  with foot joints at ``c_j``, ``c_k`` (world, from the model's kinematics) and hip joints at
  ``a_j``, ``a_k`` (hip frame), any hip pose ``(h, R)`` meeting ``|h + R a - c| <= length_max``
  for both limbs gives ``|c_j - c_k| <= 2 length_max + |a_j - a_k|`` (triangle inequality,
  for every rotation R). A step longer than that, or a swing target that far from the
  standing foot, is infeasible; named are the two limbs and the foot.
- **Actuator lengths at a fixed hip** (the phase ends where the OCP fixes the hip pose: a
  turn segment's hip, the target of a ``shift``/``stand``, a custom phase's ``hip_pose``,
  the end of a step): the twelve lengths of the model's kinematics
  (:meth:`planner.kinematics.robot.RobotKinematics.positions`) must lie within
  ``[length_min, length_max]``.
- **Sole above ground** at a swing foot's target (every sole corner).
- **Hip yaw rate**: between two phase ends that fix the hip's yaw (or the start, at rest),
  the yaw cannot change by more than ``hip_yaw_rate_max`` times the time between them (mean
  value theorem; with some play for the yaw angle against the world yaw rate the dense check
  bounds, and only for plans sampled at :data:`YAW_RATE_MIN_RATE_HZ` or more): a turn too large
  for the duration given, the share of each segment's hip turn fixed by :func:`phases_for`.

Every test is a bound with a tolerance on the safe side (:data:`LENGTH_TOLERANCE`,
:data:`SOLE_TOLERANCE`, :data:`YAW_RATE_SLACK`): it refuses only what the OCP's own constraints (lengths at the knots,
fixed footholds and hip poses, the yaw-rate bound, the sole heights) make impossible, never a
step the planner could plan. Everything else is left to the optimizer.
"""

from __future__ import annotations

import math

import numpy as np

from planner.kinematics.robot import ACTUATOR_NAMES, RobotKinematics
from planner.optimization.phases import Stance, StepPlan, phases_for
from planner.optimization.planner import Infeasible
from planner.rotations import quat_from_rpy

__all__ = ["precheck", "PrecheckFailed", "LENGTH_TOLERANCE", "SOLE_TOLERANCE", "YAW_RATE_SLACK", "YAW_RATE_MIN_RATE_HZ"]

#: a length or distance bound is exceeded only by more than this [m]
LENGTH_TOLERANCE = 1e-3
#: a swing target's sole corner is below the ground only by more than this [m] (the dense
#: check sees the sole on samples next to the touch-down, where the foot comes to rest)
SOLE_TOLERANCE = 5e-3
#: a mean yaw rate is refused only above this factor times ``hip_yaw_rate_max`` (the OCP
#: bounds the rate of the yaw coordinate at its knots, the dense check the rate on its
#: samples; between them, and between the two measures of a yaw rate, there is some play)
YAW_RATE_SLACK = 1.1
#: the yaw-rate test runs only for plans sampled at least this often [Hz]: the dense check bounds
#: the hip's yaw rate on the output samples (and the OCP at its knots, about 0.11 s apart);
#: between sparse samples a quadratic rate could exceed the bound unseen
YAW_RATE_MIN_RATE_HZ = 50.0
#: body index of the first sleeve (hip joint) and shaft (foot joint) in ``body_origin``
_SLEEVE0, _SHAFT0 = 3, 15


class PrecheckFailed(Infeasible):
    """An ``infeasible`` answer of the pre-check (details also say ``precheck: True``)."""


def _pose_row(stance: Stance) -> np.ndarray:
    """The (21,) pose vector (p, q scalar last; hip, foot 1, foot 2) of a stance."""
    row = []
    for p, rpy in (stance.hip, stance.foot1, stance.foot2):
        row += [*np.asarray(p, float), *quat_from_rpy(*np.asarray(rpy, float))]
    return np.array(row)


def _hip_joints(kin: RobotKinematics) -> np.ndarray:
    """The 12 hip joints in the hip frame (12, 3), read off the kinematics at the nominal pose."""
    pos = kin.positions(kin.nominal[None, :])
    h, r = pos["body_origin"][0, 0], pos["body_rotation"][0, 0]
    return (pos["body_origin"][0, _SLEEVE0:_SLEEVE0 + 12] - h) @ r


def precheck(kin: RobotKinematics, kind: str, start: Stance, *, length: float | None = None,
             angle: float | None = None, target: dict | None = None, duration: float | None = None,
             hip_height: float | None = None, lead_foot: int | None = None,
             turn_segment_max: float | None = None, rate_hz: float = 200.0,
             distance: float | None = None, lateral: float | None = None, step_length: float | None = None,
             step_plan: StepPlan | None = None, terrain=None) -> StepPlan:
    """Raise :class:`PrecheckFailed` (``infeasible``) for a step that no motion can meet.

    Parameters are those of :meth:`planner.optimization.planner.StepPlanner.plan` (pass the
    planner's ``turn_segment_max``, so that the phases are the planner's; ``rate_hz`` the
    request's output rate); ``distance``, ``lateral`` and ``step_length`` those of a ``walk``,
    whose parts (:func:`planner.optimization.walk.walk_parts`) are checked one by one;
    ``step_plan`` phases built by the caller. Returns the step's phases when nothing was found
    (which does not mean the step is feasible).
    """
    model = kin.model
    if kind == "walk" and step_plan is None:
        from planner.optimization.walk import walk_parts  # (walk builds on the step planner)

        parts = walk_parts(model, start, distance=distance or 0.0, lateral=lateral or 0.0, angle=angle or 0.0,
                           step_length=step_length, hip_height=hip_height, lead_foot=lead_foot, duration=duration,
                           turn_segment_max=turn_segment_max, terrain=terrain)
        for part in parts:
            precheck(kin, part.kind, part.start, rate_hz=rate_hz, step_plan=part)
        return StepPlan("walk", [ph for part in parts for ph in part.phases], parts[0].start, parts[-1].goal,
                        parts[0].hip_height)
    act, lim = model.actuator, model.limits
    plan = step_plan if step_plan is not None else phases_for(
        model, kind, start, length=length, angle=angle, target=target, duration=duration, hip_height=hip_height,
        lead_foot=lead_foot, turn_segment_max=turn_segment_max)
    # the platform poses at every phase end (the start first); hip None where the OCP leaves it free
    stance = plan.start.copy()
    moments: list[tuple[str, float, Stance, bool, int | None]] = [("start", 0.0, stance.copy(), True, None)]
    t = 0.0
    for i, ph in enumerate(plan.phases):
        t += ph.duration
        if ph.swing_foot is not None and ph.foot_end is not None:
            stance = stance.with_foot(ph.swing_foot, ph.foot_end)
        fixed = ph.hip_end is not None
        if fixed:
            stance.hip = (np.asarray(ph.hip_end[0], float), np.asarray(ph.hip_end[1], float))
        moments.append((ph.name, t, stance.copy(), fixed, ph.swing_foot))
    rows = np.array([_pose_row(m[2]) for m in moments])
    pos = kin.positions(rows)
    a = _hip_joints(kin)
    da = np.linalg.norm(a[:, None, :] - a[None, :, :], axis=2)  # (12, 12)
    reach = 2.0 * act.length_max + da
    what = _what(kind, length, angle, target)

    def fail(message: str, **details) -> PrecheckFailed:
        return PrecheckFailed(f"infeasible: {what}{message}", precheck=True, **details)

    for n, (name, tm, st, fixed, swing) in enumerate(moments):
        if n == 0:
            continue  # (the start is the caller's; the optimizer judges it)
        # reach between the two feet
        c = pos["body_origin"][n, _SHAFT0:_SHAFT0 + 12]
        dc = np.linalg.norm(c[:6, None, :] - c[None, 6:, :], axis=2)  # leg 1 limbs x leg 2 limbs
        excess = dc - reach[:6, 6:]
        j, k = np.unravel_index(int(np.argmax(excess)), excess.shape)
        if excess[j, k] > LENGTH_TOLERANCE:
            lj, lk = ACTUATOR_NAMES[j], ACTUATOR_NAMES[6 + k]
            foot = f"foot{swing}" if swing is not None else ("foot2" if kind == "swing" else None)
            raise fail(f" beyond the legs' reach: at the end of phase '{name}' (t = {tm:.2f} s) the foot "
                       f"joints of limbs {lj} and {lk} are {dc[j, k]:.3f} m apart, at most {reach[j, 6 + k]:.3f} m "
                       f"(2 x actuator length_max {act.length_max:g} m + {da[j, 6 + k]:.3f} m between their "
                       f"hip joints){f' ({foot})' if foot else ''}",
                       limit="length", limb=lj, limbs=[lj, lk], **({"platform": foot} if foot else {}),
                       time=round(tm, 6), phase=name, value=float(dc[j, k]), bound=float(reach[j, 6 + k]))
        # the swing foot's sole above the ground at its target
        if swing is not None:
            leg = model.legs[swing - 1]
            r = pos["body_rotation"][n, swing]
            p = pos["body_origin"][n, swing]
            corners = np.column_stack([leg.sole, np.full(len(leg.sole), -leg.sole_offset)])
            z = p[2] + corners @ r[2]
            if plan.terrain is not None:  # (the ground under each corner)
                z = plan.terrain.clearance(p + corners @ r.T)
            if z.min() < -SOLE_TOLERANCE:
                raise fail(f": the target of foot {swing} puts its sole {-z.min():.3f} m below the ground "
                           f"(sole_above_ground, end of phase '{name}')", limit="sole_above_ground",
                           platform=f"foot{swing}", time=round(tm, 6), phase=name, value=float(z.min()), bound=0.0)
        # the twelve lengths where the OCP fixes the hip too
        if fixed:
            ln = pos["length"][n]
            over, under = ln - act.length_max, act.length_min - ln
            j = int(np.argmax(np.maximum(over, under)))
            if max(over[j], under[j]) > LENGTH_TOLERANCE:
                side = ("length_max", act.length_max) if over[j] > under[j] else ("length_min", act.length_min)
                raise fail(f": actuator {ACTUATOR_NAMES[j]} would be {ln[j]:.3f} m long at the end of phase "
                           f"'{name}' (t = {tm:.2f} s), where the hip pose is fixed (actuator {side[0]} "
                           f"{side[1]:g} m)", limit="length", limb=ACTUATOR_NAMES[j], time=round(tm, 6),
                           phase=name, value=float(ln[j]), bound=float(side[1]))
    # the hip yaw rate between the phase ends that fix the hip's yaw (the start at rest included)
    # (the dense check bounds the world yaw rate, the change of the yaw angle differs from its
    # integral by at most sin(tilt) times the roll's travel: one swing over the tilt range allowed)
    yaw_max = lim.hip_yaw_rate_max
    play = 2.0 * lim.hip_tilt_max * math.sin(lim.hip_tilt_max)
    last_t, last_yaw = 0.0, float(moments[0][2].hip[1][2])
    for name, tm, st, fixed, _ in moments[1:] if rate_hz >= YAW_RATE_MIN_RATE_HZ else []:
        if not fixed:
            continue
        yaw = float(st.hip[1][2])
        dt = tm - last_t
        need = abs(yaw - last_yaw)
        if need > YAW_RATE_SLACK * yaw_max * dt + play + 1e-9:
            raise fail(f": the hip turns {math.degrees(need):.1f} deg in {dt:.3f} s by the end of phase '{name}', "
                       f"a mean yaw rate of {need / dt if dt > 0 else math.inf:.3f} rad/s beyond hip_yaw_rate_max "
                       f"{yaw_max:g} rad/s (at least {need / yaw_max:.2f} s needed)",
                       limit="hip_yaw_rate", platform="hip", time=round(tm, 6), phase=name,
                       value=float(need / dt) if dt > 0 else math.inf, bound=float(yaw_max))
        last_t, last_yaw = tm, yaw
    return plan


def _what(kind: str, length: float | None, angle: float | None, target: dict | None) -> str:
    """The request in a few words, for the message."""
    if kind in ("straight", "side") and length is not None:
        return f"{kind} step of length {length:.3f} m"
    if kind == "turn" and angle is not None:
        return f"turn of {math.degrees(angle):.1f} deg"
    if kind == "swing" and target:
        p = np.asarray(target["pose"][0], float)
        return f"swing of foot {int(target['foot'])} to [{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] m"
    if kind in ("shift", "stand") and target:
        p = np.asarray(target["hip"][0], float)
        return f"{kind} of the hip to [{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] m"
    return f"'{kind}' step"
