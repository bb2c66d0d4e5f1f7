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

Poses here are ``(p (3,), rpy (3,))`` with ``rpy`` = roll, pitch, yaw [rad] of
``Rz(yaw) Ry(pitch) Rx(roll)``; the optimizer's platform coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from planner.errors import PlannerError
from planner.model import RobotModel

__all__ = ["Phase", "StepPlan", "Stance", "phases_for", "InvalidStep"]

Support = Literal["both", "foot1", "foot2"]


class InvalidStep(PlannerError):
    """A step request that cannot be turned into phases; ``details['field']`` names the field."""

    code = "invalid_request"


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


def phases_for(
    model: RobotModel,
    kind: str,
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
        Request fields (contract ``centaurob.step-request/1``); ``duration`` is the total,
        split over the phases in fixed proportions (default per kind when None).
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
    hip_h = float(hip_height if hip_height is not None else start.hip[0][2])
    if kind in ("straight", "side"):
        if length is None:
            raise InvalidStep(f"'{kind}' needs 'length'", field="length")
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
        if angle is None:
            raise InvalidStep("'turn' needs 'angle'", field="angle")
        seg_max = model.limits.turn_segment_max if turn_segment_max is None else turn_segment_max
        nseg = max(1, math.ceil(abs(angle) / seg_max - 1e-9))
        seg = angle / nseg
        if duration is not None:
            per = duration / nseg
            t_turn, t_swing, t_shift, t_centre = 0.2 * per, 0.3 * per, 0.2 * per, 0.15 * per
        else:
            # the hip's yaw rate bound sets the turning phase (peak about twice the mean)
            t_turn = max(1.0, 2.0 * abs(seg) / model.limits.hip_yaw_rate_max)
            t_swing, t_shift, t_centre = 1.4, 0.8, 0.6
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
                Phase(f"turn_hip_{k + 1}", "both", t_turn, hip_end=hip_pose, fri_target=f"foot{b}"),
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
        phases = [
            Phase("weight_shift", "both", 0.25 * total, fri_target=f"foot{other}"),
            Phase(f"swing_foot{foot}", f"foot{other}", 0.5 * total, foot_end=goal.foot(foot), fri_target=f"foot{other}"),
            Phase("weight_back", "both", 0.25 * total, fri_target="centre"),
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
