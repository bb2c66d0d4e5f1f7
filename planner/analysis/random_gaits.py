"""Seeded random gaits within the documented request envelope, and how they plan (issue 19).

:func:`random_gait` draws a ``centaurob.gait`` request of 1-5 steps of the kinds a user sends
(``straight``, ``side``, ``turn``, ``walk``, ``swing``, ``shift``, ``stand``), with lengths,
angles, swing targets and hip heights across their ranges and an output rate from 50 to
1000 Hz. It keeps the stance the steps reach (hip position and yaw, the feet), so that a swing
target or a hip target is placed relative to where the robot stands when that step starts.

:func:`plan_random_gaits` plans them and sorts each outcome: ``ok`` (planned and passed the
dense check), ``infeasible`` (the planner names the limit the request breaks), or anything
else, which is a defect: an ``internal`` error, or an infeasible answer that blames the dense
check rather than a limit of the request.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.errors import PlannerError

__all__ = ["random_gait", "plan_random_gaits", "GaitOutcome", "KINDS"]

#: the kinds drawn, with their weights
KINDS = {"straight": 3, "side": 2, "turn": 2, "walk": 2, "swing": 1, "shift": 1, "stand": 1}
#: ranges [m, rad] the draws span (the envelope of docs/optimization.md and docs/walking.md)
RANGES = {"straight": (0.05, 0.6), "side": (0.05, 0.4), "turn": (0.1, 1.2), "walk_distance": (0.4, 1.5),
          "walk_lateral": (0.3, 0.8), "hip_height": (1.0, 1.08), "swing_dx": (-0.15, 0.25),
          "swing_dy": (-0.05, 0.05), "swing_dz": (0.0, 0.08), "shift_xy": 0.08, "rate_hz": (50, 1000)}
_RATES = (50, 100, 200, 250, 500, 1000)


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


@dataclass
class _Stance:
    """Where the robot stands: hip (x, y) [m] and yaw [rad], the feet (x, y) [m]."""

    hip: np.ndarray
    yaw: float
    feet: dict[int, np.ndarray]

    def moved(self, d_hip_frame: np.ndarray) -> _Stance:
        d = _rot(self.yaw) @ d_hip_frame
        return _Stance(self.hip + d, self.yaw, {f: p + d for f, p in self.feet.items()})

    def turned(self, angle: float) -> _Stance:
        r = _rot(angle)
        return _Stance(self.hip.copy(), self.yaw + angle, {f: self.hip + r @ (p - self.hip) for f, p in self.feet.items()})


def _quat_z(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


def random_gait(rng: np.random.Generator, feet_y: float = 0.211, foot_z: float = 0.07,
                nominal_hip_height: float = 1.07) -> dict[str, Any]:
    """One random gait request (see the module docstring).

    Parameters
    ----------
    rng
        The random source (seeded by the caller).
    feet_y
        Lateral distance of each foot origin from the hip at the nominal stance [m].
    foot_z
        Height of a foot origin standing on the ground [m].
    nominal_hip_height
        The model's hip height [m] (the default when a step gives none).
    """
    stance = _Stance(np.zeros(2), 0.0, {1: np.array([0.0, -feet_y]), 2: np.array([0.0, feet_y])})
    kinds, weights = list(KINDS), np.array(list(KINDS.values()), float)
    steps: list[dict[str, Any]] = []
    n = int(rng.integers(1, 6))
    for i in range(n):
        kind = str(rng.choice(kinds, p=weights / weights.sum()))
        if kind in ("swing",) and i != n - 1:
            kind = "straight"  # (a raised swing ends in single support: only as the last step)
        step: dict[str, Any] = {"kind": kind}
        if rng.random() < 0.3 and kind not in ("shift", "stand"):
            step["hip_height"] = round(float(rng.uniform(*RANGES["hip_height"])), 3)
        sign = 1.0 if rng.random() < 0.7 else -1.0
        if kind == "straight":
            step["length"] = round(sign * float(rng.uniform(*RANGES["straight"])), 3)
            stance = stance.moved(np.array([step["length"], 0.0]))
        elif kind == "side":
            step["length"] = round(sign * float(rng.uniform(*RANGES["side"])), 3)
            stance = stance.moved(np.array([0.0, step["length"]]))
        elif kind == "turn":
            step["angle"] = round(sign * float(rng.uniform(*RANGES["turn"])), 3)
            stance = stance.turned(step["angle"])
        elif kind == "walk":
            if rng.random() < 0.6:
                step["distance"] = round(sign * float(rng.uniform(*RANGES["walk_distance"])), 3)
                stance = stance.moved(np.array([step["distance"], 0.0]))
            else:
                step["lateral"] = round(sign * float(rng.uniform(*RANGES["walk_lateral"])), 3)
                stance = stance.moved(np.array([0.0, step["lateral"]]))
        elif kind == "swing":
            foot = int(rng.integers(1, 3))
            side = -1.0 if foot == 1 else 1.0
            d = np.array([rng.uniform(*RANGES["swing_dx"]), side * abs(rng.uniform(*RANGES["swing_dy"]))])
            p = stance.feet[foot] + _rot(stance.yaw) @ d
            z = foot_z + (float(rng.uniform(*RANGES["swing_dz"])) if rng.random() < 0.5 else 0.0)
            step["target"] = {"foot": foot, "pose": {"p": [round(float(p[0]), 4), round(float(p[1]), 4), round(z, 4)],
                                                    "q": _quat_z(stance.yaw)}}
            if z == foot_z:
                stance.feet[foot] = p
        else:  # shift, stand: the hip to a pose over the feet
            centre = 0.5 * (stance.feet[1] + stance.feet[2])
            off = rng.uniform(-RANGES["shift_xy"], RANGES["shift_xy"], 2) if kind == "shift" else np.zeros(2)
            z = float(rng.uniform(*RANGES["hip_height"])) if kind == "stand" else nominal_hip_height
            p = centre + off
            step["target"] = {"hip": {"p": [round(float(p[0]), 4), round(float(p[1]), 4), round(z, 4)],
                                      "q": _quat_z(stance.yaw)}}
            stance = _Stance(p, stance.yaw, stance.feet)
        steps.append(step)
    return {"steps": steps, "rate_hz": float(rng.choice(_RATES))}


@dataclass
class GaitOutcome:
    """How one random gait planned: ``ok``, ``infeasible`` (with the limit named) or
    ``defect`` (anything else), the error code and message, and the wall time [s]."""

    gait: dict[str, Any]
    verdict: str
    code: str | None = None
    message: str = ""
    details: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0


def plan_random_gaits(planner, n: int, seed: int = 0) -> list[GaitOutcome]:
    """Plan ``n`` random gaits of ``seed`` with ``planner`` (a :class:`planner.api.Planner`)."""
    rng = np.random.default_rng(seed)
    kin = planner.kin
    feet_y = float(abs(kin.nominal[8]))
    foot_z = float(kin.nominal[9])
    out: list[GaitOutcome] = []
    for _ in range(n):
        gait = random_gait(rng, feet_y=feet_y, foot_z=foot_z, nominal_hip_height=float(kin.nominal[2]))
        t0 = time.perf_counter()
        try:
            plan = planner.plan_gait(gait)
            ok = plan.get("status") == "ok" and plan["checks"]["ok"]
            outcome = GaitOutcome(gait, "ok" if ok else "defect", message="" if ok else "returned without ok")
        except PlannerError as exc:
            details = dict(getattr(exc, "details", {}) or {})
            named = exc.code in ("infeasible", "invalid_request", "timeout") and "dense check" not in str(exc)
            outcome = GaitOutcome(gait, exc.code if named else "defect", exc.code, str(exc), details)
        except Exception as exc:  # (a defect: reported, not raised, so that the sweep goes on)
            outcome = GaitOutcome(gait, "defect", "internal", f"{type(exc).__name__}: {exc}")
        outcome.wall_s = time.perf_counter() - t0
        out.append(outcome)
    return out
