"""Steps as sequences of phases, and the step kinds of the request contract.

A phase has a support set (both feet, or one) and the platforms that move in it; the feet
that stand are fixed. A step kind maps onto phases with boundary conditions:

- ``straight`` / ``side``: shift the weight onto the stance foot (double support), swing the
  lead foot by ``length``, shift the hip over it, swing the other foot alongside, centre the
  hip; every lift-off is preceded by a weight shift, since at rest the FRI is the GCoM,
  between the feet.
- ``turn``: per segment of at most ``turn_segment_max`` (7.5.3): turn the hip, then swing foot
  2 and foot 1 (or foot 1 first with ``lead_foot = 1``) to their turned footholds (each
  preceded by a weight shift).
- ``swing``: weight shift, one foot to a pose, weight back.
- ``shift`` / ``stand``: the hip to a pose in double support.
- ``custom``: phases listed explicitly.
- ``walk`` (:func:`walk_phases`): a straight or sideways walk of many swings as one phase
  sequence without rest between its phases (7.5.1, Table 7.2: the feet pass each other;
  7.5.2, Table 7.3: they do not); its turns are ``turn`` sequences (7.5.3).

Poses here are ``(p (3,), rpy (3,))`` with ``rpy`` = roll, pitch, yaw [rad] of
``Rz(yaw) Ry(pitch) Rx(roll)``; the optimizer's platform coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from planner.errors import ErrorCode, PlannerError
from planner.model import RobotModel
from planner.schema import StepKind, check_fields
from planner.terrain import Terrain

__all__ = ["Phase", "StepPlan", "Stance", "phases_for", "walk_phases", "InvalidStep"]

Support = Literal["both", "foot1", "foot2"]


class InvalidStep(PlannerError):
    """A step request that cannot be turned into phases; ``details['field']`` names the field."""

    code = ErrorCode.INVALID_REQUEST


@dataclass
class Stance:
    """Platform poses, each ``(p, rpy)``: hip, foot 1, foot 2 [m, rad]."""

    hip: tuple[np.ndarray, np.ndarray]
    foot1: tuple[np.ndarray, np.ndarray]
    foot2: tuple[np.ndarray, np.ndarray]

    def foot(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        return self.foot1 if i == 1 else self.foot2

    def copy(self) -> Stance:
        c = lambda x: (np.array(x[0], float), np.array(x[1], float))
        return Stance(c(self.hip), c(self.foot1), c(self.foot2))

    def with_foot(self, i: int, pose) -> Stance:
        s = self.copy()
        if i == 1:
            s.foot1 = (np.asarray(pose[0], float), np.asarray(pose[1], float))
        else:
            s.foot2 = (np.asarray(pose[0], float), np.asarray(pose[1], float))
        return s


@dataclass
class Phase:
    """One phase of a step.

    Attributes
    ----------
    name
        Label, e.g. ``weight_shift``, ``swing_foot1``.
    support
        ``both``, ``foot1`` or ``foot2`` (standing feet).
    duration
        Phase duration [s].
    hip_end
        Required hip pose at the end of the phase, or None (free, but see ``centre``).
    foot_end
        For a swing phase, the swing foot's pose at touch-down.
    fri_target
        Which foot the FRI should be over at the end (``foot1``/``foot2``) or ``centre``;
        drives the weight shifts.
    """

    name: str
    support: Support
    duration: float
    hip_end: tuple[np.ndarray, np.ndarray] | None = None
    foot_end: tuple[np.ndarray, np.ndarray] | None = None
    fri_target: str = "centre"

    @property
    def swing_foot(self) -> int | None:
        return {"foot1": 2, "foot2": 1}.get(self.support)


@dataclass
class StepPlan:
    """The phases of a step and its start and goal stances."""

    kind: str
    phases: list[Phase]
    start: Stance
    goal: Stance
    hip_height: float
    notes: list[str] = field(default_factory=list)
    #: the hip's rates at the start, ``[cd (6), cdd (6)]`` of its ``[p, rpy]`` [m/s, rad/s,
    #: m/s^2, rad/s^2]; None: at rest. A window of a walk starts where the previous one was
    #: cut, with the hip moving (both feet stand there).
    start_rates: np.ndarray | None = None
    #: the ground (:class:`planner.terrain.Terrain`); None: flat at z = 0
    terrain: Terrain | None = None

    @property
    def duration(self) -> float:
        return sum(p.duration for p in self.phases)


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _walk(model: RobotModel, start: Stance, delta_hip: np.ndarray, lead: int, hip_h: float,
          durations: tuple[float, float, float, float, float], kind: str) -> StepPlan:
    other = 3 - lead
    yaw = start.hip[1][2]
    d_world = _rot_z(yaw) @ delta_hip
    lead_end = (start.foot(lead)[0] + d_world, start.foot(lead)[1])
    other_end = (start.foot(other)[0] + d_world, start.foot(other)[1])
    hip_goal = (start.hip[0] + d_world, np.array([0.0, 0.0, yaw]))
    hip_goal[0][2] = hip_h
    goal = start.with_foot(lead, lead_end).with_foot(other, other_end)
    goal.hip = hip_goal
    t = durations
    phases = [
        Phase("weight_shift", "both", t[0], fri_target=f"foot{other}"),
        Phase(f"swing_foot{lead}", f"foot{other}", t[1], foot_end=lead_end, fri_target=f"foot{other}"),
        Phase("hip_shift", "both", t[2], fri_target=f"foot{lead}"),
        Phase(f"swing_foot{other}", f"foot{lead}", t[3], foot_end=other_end, fri_target=f"foot{lead}"),
        Phase("centre", "both", t[4], hip_end=hip_goal, fri_target="centre"),
    ]
    return StepPlan(kind, phases, start, goal, hip_h)  # type: ignore[arg-type]


def _on_the_ground(pose: tuple[np.ndarray, np.ndarray], standing: tuple[np.ndarray, np.ndarray],
                   tol: float = 1e-6) -> bool:
    """Whether a foot pose ``(p, rpy)`` [m, rad] is on the ground a standing foot's pose is on:
    the same height and level (flat ground)."""
    p, rpy = (np.asarray(a, float) for a in pose)
    return abs(p[2] - float(np.asarray(standing[0], float)[2])) <= tol and bool(np.all(np.abs(rpy[:2]) <= tol))


def phases_for(
    model: RobotModel,
    kind: StepKind,
    start: Stance,
    *,
    length: float | None = None,
    angle: float | None = None,
    target: dict | None = None,
    duration: float | None = None,
    hip_height: float | None = None,
    lead_foot: int | None = None,
    turn_segment_max: float | None = None,
) -> StepPlan:
    """Phases and boundary conditions of a step request.

    Parameters
    ----------
    model
        Robot description (limits: turn segments).
    kind
        ``straight``, ``side``, ``turn``, ``swing``, ``shift``, ``stand`` or ``custom``.
    start
        Start stance (at rest).
    length, angle, target, duration, hip_height, lead_foot
        Request fields (contract ``centaurob.step-request/1``; which apply to which kind, and
        which a kind needs, is :mod:`planner.schema`'s); ``duration`` is the total, split
        over the phases in fixed proportions (default per kind when None).
    turn_segment_max
        Largest turn per segment [rad]; the model's ``turn_segment_max`` when None.

    Returns
    -------
    StepPlan

    Raises
    ------
    InvalidStep
        A field is missing or out of range for the kind (``details['field']``).
    """
    if kind in ("walk", "stop"):
        raise InvalidStep(f"'{kind}' has no fixed phases (planner.optimization.walk plans a walk, the api a stop)",
                          field="kind")
    wrong = check_fields(kind, {"length": length, "angle": angle, "target": target, "duration": duration,
                                "hip_height": hip_height, "lead_foot": lead_foot})
    if wrong is not None:
        raise InvalidStep(f"{wrong[0]}: {wrong[1]}", field=wrong[0])
    hip_h = float(hip_height if hip_height is not None else start.hip[0][2])
    if kind in ("straight", "side"):
        if kind == "straight":
            delta = np.array([length, 0.0, 0.0])
            lead = lead_foot or 1
        else:
            delta = np.array([0.0, length, 0.0])
            lead = lead_foot or (2 if length > 0 else 1)  # the foot on the moving side
        if duration is not None:
            share = np.array([0.14, 0.3, 0.14, 0.3, 0.12])
            times = tuple(duration * share)
        else:
            # each swing moves its foot by about half the step relative to the hip (the hip
            # follows), with a peak speed about twice the mean: keep it within the actuators'
            # velocity limit
            swing = max(1.0, 2.2 * 0.5 * abs(length) / model.actuator.velocity_max)
            times = (0.6, swing, 0.8, swing, 0.6)
        return _walk(model, start, delta, lead, hip_h, times, kind)
    if kind == "turn":
        seg_max = model.limits.turn_segment_max if turn_segment_max is None else turn_segment_max
        nseg = max(1, math.ceil(abs(angle) / seg_max - 1e-9))
        seg = angle / nseg
        if duration is not None:
            # shares of a segment, and the closing centring, that add up to ``duration``
            per = duration / (0.9 * nseg + 0.1)
            t_turn, t_pre, t_swing, t_shift, t_centre = 0.15 * per, 0.1 * per, 0.25 * per, 0.15 * per, 0.1 * per
        else:
            # the hip's yaw rate bound sets the turning phase (peak about twice the mean)
            t_turn = max(1.0, 2.0 * abs(seg) / model.limits.hip_yaw_rate_max)
            t_pre, t_swing, t_shift, t_centre = 0.6, 1.4, 0.8, 0.6
        phases: list[Phase] = []
        first = lead_foot or 2  # 7.5.3: hip, foot 2, foot 1 per segment
        if first not in (1, 2):
            raise InvalidStep("lead_foot must be 1 or 2", field="lead_foot")
        stance = start.copy()
        hip_p = start.hip[0].copy()
        hip_p[2] = hip_h
        for k in range(nseg):
            yaw = stance.hip[1][2] + seg
            rot = _rot_z(seg)
            hip_pose = (hip_p.copy(), np.array([0.0, 0.0, yaw]))
            turned = {}
            for i in (1, 2):
                p, r = stance.foot(i)
                turned[i] = (hip_p + rot @ (p - hip_p), np.array([r[0], r[1], r[2] + seg]))
            turned[1][0][2] = stance.foot1[0][2]
            turned[2][0][2] = stance.foot2[0][2]
            a, b = first, 3 - first  # the foot that swings first, the other
            phases += [
                # the hip turns about its vertical, then shifts the weight onto the stance
                # foot from wherever suits it: a hip held at the centre at lift-off would
                # have to throw the FRI over the foot by accelerating, more jerk than a
                # passenger's bound allows
                Phase(f"turn_hip_{k + 1}", "both", t_turn, hip_end=hip_pose, fri_target="centre"),
                Phase(f"weight_shift_{k + 1}", "both", t_pre, fri_target=f"foot{b}"),
                Phase(f"swing_foot{a}_{k + 1}", f"foot{b}", t_swing, foot_end=turned[a], fri_target=f"foot{b}"),
                Phase(f"shift_{k + 1}", "both", t_shift, fri_target=f"foot{a}"),
                Phase(f"swing_foot{b}_{k + 1}", f"foot{a}", t_swing, foot_end=turned[b], fri_target=f"foot{a}"),
            ]
            stance = stance.with_foot(1, turned[1]).with_foot(2, turned[2])
            stance.hip = hip_pose
        phases.append(Phase("centre", "both", t_centre, hip_end=stance.hip, fri_target="centre"))
        return StepPlan(kind, phases, start, stance, hip_h, [f"{nseg} segment(s) of {math.degrees(seg):.2f} deg"])
    if kind == "swing":
        if not target or "foot" not in target or "pose" not in target:
            raise InvalidStep("'swing' needs target {foot, pose}", field="target")
        foot = int(target["foot"])
        if foot not in (1, 2):
            raise InvalidStep("target.foot must be 1 or 2", field="target.foot")
        pose = target["pose"]
        other = 3 - foot
        total = duration if duration is not None else 3.0
        goal = start.with_foot(foot, pose)
        if _on_the_ground(goal.foot(foot), start.foot(foot)):
            phases = [
                Phase("weight_shift", "both", 0.25 * total, fri_target=f"foot{other}"),
                Phase(f"swing_foot{foot}", f"foot{other}", 0.5 * total, foot_end=goal.foot(foot),
                      fri_target=f"foot{other}"),
                Phase("weight_back", "both", 0.25 * total, fri_target="centre"),
            ]
        else:
            # a target off the ground (raised, or tilted): the step ends with the foot held
            # there, at rest, in single support; a double-support phase would have it carry
            # load in the air
            phases = [
                Phase("weight_shift", "both", 0.25 * total, fri_target=f"foot{other}"),
                Phase(f"swing_foot{foot}", f"foot{other}", 0.75 * total, foot_end=goal.foot(foot),
                      fri_target=f"foot{other}"),
            ]
        return StepPlan(kind, phases, start, goal, hip_h)
    if kind in ("shift", "stand"):
        if not target or "hip" not in target:
            raise InvalidStep(f"'{kind}' needs target {{hip}}", field="target.hip")
        hip_pose = (np.asarray(target["hip"][0], float), np.asarray(target["hip"][1], float))
        total = duration if duration is not None else 2.0
        goal = start.copy()
        goal.hip = hip_pose
        phases = [Phase(kind, "both", total, hip_end=hip_pose, fri_target="centre")]
        return StepPlan(kind, phases, start, goal, float(hip_pose[0][2]))
    if kind == "custom":
        if not target or "phases" not in target:
            raise InvalidStep("'custom' needs target {phases}", field="target.phases")
        phases = []
        stance = start.copy()
        for n, ph in enumerate(target["phases"]):
            try:
                support = ph["support"]
                if support not in ("both", "foot1", "foot2"):
                    raise KeyError
                dur = float(ph["duration"])
            except (KeyError, TypeError, ValueError):
                raise InvalidStep(f"custom phase {n}: needs support (both|foot1|foot2) and duration",
                                  field=f"target.phases[{n}]") from None
            foot_end = None
            if support != "both":
                swing = 2 if support == "foot1" else 1
                foot_end = ph.get("foot_pose", stance.foot(swing))
                stance = stance.with_foot(swing, foot_end)
                foot_end = stance.foot(swing)
            hip_end = ph.get("hip_pose")
            if hip_end is not None:
                hip_end = (np.asarray(hip_end[0], float), np.asarray(hip_end[1], float))
                stance.hip = hip_end
            phases.append(Phase(ph.get("name", f"phase{n}"), support, dur, hip_end=hip_end,
                                foot_end=foot_end, fri_target=ph.get("fri_target", "centre")))
        return StepPlan(kind, phases, start, stance, hip_h)
    raise InvalidStep(f"unknown step kind '{kind}'", field="kind")


#: nominal phase durations of a walk before retiming [s]: the first weight shift, each hip
#: shift between two swings (short: the hip moves on during the swings too, and a model with
#: jerk bounds delivers this timing unretimed), the final centring (the swings' own follow
#: from their length); docs/walking.md gives the measured effect
WALK_SHIFT_TIMES = (0.6, 0.3, 0.6)


def _swing_time(model: RobotModel, displacement: float) -> float:
    """Nominal duration of a swing moving its foot by ``displacement`` [m] over the ground:
    the hip moves on meanwhile, so the foot moves about half of it against the hip, with a
    peak rate about twice the mean, within the actuators' velocity limit [s]."""
    return max(1.0, 2.2 * 0.5 * abs(displacement) / model.actuator.velocity_max)


def walk_phases(
    model: RobotModel,
    start: Stance,
    *,
    distance: float = 0.0,
    lateral: float = 0.0,
    step_length: float,
    hip_height: float | None = None,
    lead_foot: int | None = None,
    duration: float | None = None,
) -> StepPlan:
    """The phase sequence of a straight or a sideways walk from rest to rest.

    Straight (``distance``, along the start hip's x; 7.5.1, Table 7.2): with ``m =
    ceil(2 |distance| / step_length)`` units ``u = distance / m``, the lead foot swings
    ``0 -> u``, the other foot ``0 -> 2u`` past it, the lead foot ``u -> 3u``, ... until one
    foot stands at ``m u``; the last swing brings the other foot beside it (``u``). Every
    swing after the first moves its foot by ``2 u <= step_length``.

    Sideways (``lateral``, along the start hip's y; 7.5.2, Table 7.3): ``m =
    ceil(|lateral| / step_length)`` steps of ``u = lateral / m``; in each the foot on the
    moving side swings by ``u``, then the other foot beside it. The feet never pass.

    Between two swings the hip shifts in double support, its FRI target moving onto the foot
    that stands next (no rest: only the start and the end are at rest); the sequence opens
    with a weight shift and closes with a centring onto the goal hip pose.

    Parameters
    ----------
    model
        Robot description (the actuators' velocity limit sets the nominal swing times).
    start
        Start stance (at rest).
    distance, lateral
        Hip displacement along the start hip's x or y [m]; exactly one of them non-zero.
    step_length
        Longest foot displacement of one swing [m].
    hip_height
        Hip height during the walk [m] (the start's when None).
    lead_foot
        The foot that swings first: 1 for straight walking (7.5.1), the foot on the moving
        side for sideways walking (2 for ``lateral > 0``) when None.
    duration
        Total [s]: the nominal phase durations scaled to it (None: nominal, to be retimed).

    Returns
    -------
    StepPlan
        Kind ``walk``; ``notes`` give the number of swings and the foot displacement.

    Raises
    ------
    InvalidStep
        Both or neither of ``distance`` and ``lateral`` given, or ``step_length <= 0``.
    """
    if not step_length > 0.0:
        raise InvalidStep("'step_length' must be > 0", field="step_length")
    if (distance != 0.0) == (lateral != 0.0):
        raise InvalidStep("a walk sequence goes along x ('distance') or y ('lateral'), one at a time",
                          field="lateral")
    hip_h = float(hip_height if hip_height is not None else start.hip[0][2])
    yaw = float(start.hip[1][2])
    straight = distance != 0.0
    axis = _rot_z(yaw) @ (np.array([1.0, 0.0, 0.0]) if straight else np.array([0.0, 1.0, 0.0]))
    total = distance if straight else lateral
    if lead_foot is None:
        lead = 1 if straight else (2 if lateral > 0 else 1)
    elif lead_foot in (1, 2):
        lead = int(lead_foot)
    else:
        raise InvalidStep("lead_foot must be 1 or 2", field="lead_foot")
    other = 3 - lead
    # the swings as (foot, units of u it stands at afterwards)
    if straight:
        m = max(1, math.ceil(2.0 * abs(total) / step_length - 1e-9))
        at = {lead: 0, other: 0}
        swings: list[tuple[int, int]] = [(lead, 1)]
        at[lead] = 1
        while max(at.values()) < m:
            f = 3 - swings[-1][0]
            at[f] = at[3 - f] + 1
            swings.append((f, at[f]))
        f = 3 - swings[-1][0]
        if at[f] != m:
            swings.append((f, m))
    else:
        m = max(1, math.ceil(abs(total) / step_length - 1e-9))
        swings = [pair for k in range(1, m + 1) for pair in ((lead, k), (other, k))]
    u = total / m
    base = {f: np.asarray(start.foot(f)[0], float) for f in (1, 2)}
    feet = {f: (base[f].copy(), np.asarray(start.foot(f)[1], float).copy()) for f in (1, 2)}
    t_first, t_shift, t_centre = WALK_SHIFT_TIMES
    phases = [Phase("weight_shift", "both", t_first, fri_target=f"foot{3 - swings[0][0]}")]
    for i, (f, k) in enumerate(swings):
        pose = (base[f] + k * u * axis, feet[f][1].copy())
        moved = float(np.linalg.norm(pose[0] - feet[f][0]))
        feet[f] = pose
        phases.append(Phase(f"swing_foot{f}_{i + 1}", f"foot{3 - f}", _swing_time(model, moved),
                            foot_end=(pose[0].copy(), pose[1].copy()), fri_target=f"foot{3 - f}"))
        if i + 1 < len(swings):
            phases.append(Phase(f"hip_shift_{i + 1}", "both", t_shift, fri_target=f"foot{f}"))
    hip_goal = (np.asarray(start.hip[0], float) + total * axis, np.array([0.0, 0.0, yaw]))
    hip_goal[0][2] = hip_h
    phases.append(Phase("centre", "both", t_centre, hip_end=hip_goal, fri_target="centre"))
    if duration is not None:
        scale = duration / sum(p.duration for p in phases)
        phases = [Phase(p.name, p.support, p.duration * scale, p.hip_end, p.foot_end, p.fri_target) for p in phases]
    goal = start.with_foot(1, feet[1]).with_foot(2, feet[2])
    goal.hip = hip_goal
    notes = [f"{len(swings)} swings, foot displacement {2 * abs(u) if straight and m > 1 else abs(u):.3f} m "
             f"per swing ({'straight' if straight else 'sideways'}, {m} unit(s) of {abs(u):.3f} m)"]
    return StepPlan("walk", phases, start, goal, hip_h, notes)
