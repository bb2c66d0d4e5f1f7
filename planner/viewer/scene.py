"""The 3-D replay of a plan as meshcat viewer commands: the bodies, their motion and colours.

What is drawn, all in the world frame {E} [m]:

- the hip platform (the hull of its 12 Cardan centres), the two feet (the soles, at the sole
  plane, and the plate through the three double-Cardan centres), the joint centres;
- the 12 actuators as their two bodies, the sleeve (from its Cardan centre towards the foot)
  and the shaft (from its DCJ centre towards the hip), placed by the kinematics of every shown
  sample (:meth:`planner.kinematics.robot.RobotKinematics.positions`, ``body_origin`` and
  ``body_rotation``); radii of the solid cylinders with each body's axial inertia in the model,
  lengths from the actuator's stroke (they overlap at full extension);
- each sleeve coloured by its actuator's margin to the nearest of its limits
  (:func:`actuator_margins`): green with the whole range left, yellow at half, red at the limit;
- the support polygons (each shown while it supports), the FRI and GCoM traces with a marker
  at the current sample, the platform paths, and the terrain patches of the plan's request
  (CONTRACT.md *Terrain*) when it has any, on flat ground with a 0.1 m grid.

Motion is a meshcat animation (three.js keyframe tracks, times in seconds) sampled at
``fps``: three.js interpolates between the samples (positions linearly, rotations by slerp).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from planner.kinematics.robot import ACTUATOR_NAMES, RobotKinematics
from planner.model import RobotModel
from planner.profiles.readback import array, trajectory_of
from planner.viewer import threejs
from planner.viewer.threejs import Color

__all__ = ["ViewerScene", "build_scene", "actuator_margins", "actuator_shapes", "margin_color", "LIMIT_NAMES",
           "ROOT"]

#: the limits of an actuator, in the order of :func:`actuator_margins`'s ``which``
LIMIT_NAMES: tuple[str, ...] = ("length", "velocity", "acceleration", "force")
#: path of everything the plan adds to the meshcat scene
ROOT = "/centaurob"

_HIP: Color = (0.55, 0.57, 0.62)
_FEET: tuple[Color, Color] = ((0.80, 0.32, 0.30), (0.30, 0.45, 0.80))
_JOINT: Color = (0.25, 0.25, 0.28)
_SHAFT: Color = (0.78, 0.78, 0.80)
_FRI: Color = (0.85, 0.10, 0.10)
_GCOM: Color = (0.10, 0.60, 0.20)
_SUPPORT: Color = (0.10, 0.25, 0.85)
_TERRAIN: Color = (0.55, 0.50, 0.42)
_GROUND: Color = (0.86, 0.87, 0.84)
_GRID: Color = (0.45, 0.47, 0.50)
#: colour stops of the margin scale: (margin, colour), margin from 0 (at a limit) to 1
MARGIN_STOPS: tuple[tuple[float, Color], ...] = (
    (0.0, (0.85, 0.08, 0.08)), (0.25, (0.95, 0.50, 0.10)), (0.5, (0.95, 0.85, 0.15)), (1.0, (0.15, 0.70, 0.25)))
#: lift of the drawn traces and polygons above the ground they lie on [m] (not hidden by it)
_LIFT = 0.003


@dataclass
class ViewerScene:
    """What the page needs: meshcat commands and the figures its controls show.

    Attributes
    ----------
    commands
        meshcat commands (``set_object``, ``set_animation``) as JSON-ready dicts.
    duration
        Length of the motion [s].
    times
        Times of the shown samples [s].
    info
        Per shown sample and for the page's text: ``phases`` ({name, t0, t1, support}),
        ``worst`` (actuator name, margin, limit of the actuator closest to a limit),
        ``camera`` (target and distance [m]), the plan's id, model and check.
    """

    commands: list[dict[str, Any]]
    duration: float
    times: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)


def margin_color(margin: np.ndarray) -> np.ndarray:
    """Colours (..., 3) of margins (...) on the scale of :data:`MARGIN_STOPS` (clipped to 0..1)."""
    m = np.clip(np.asarray(margin, float), 0.0, 1.0)
    xs = np.array([s for s, _ in MARGIN_STOPS])
    cs = np.array([c for _, c in MARGIN_STOPS])
    return np.stack([np.interp(m, xs, cs[:, k]) for k in range(3)], axis=-1)


def actuator_margins(plan: dict, model: RobotModel, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Each actuator's margin to the nearest of its limits, as a fraction of the limit.

    The fractions left of: the length range (distance to the nearer end over half the range),
    the speed, the acceleration and the force with friction (one minus the value over its
    bound). 1 is an actuator at mid-stroke and at rest, 0 is one at a limit.

    Parameters
    ----------
    plan
        A plan record (``centaurob.plan/1``).
    model
        The robot it was planned for (the limits).
    rows
        Sample indices (default: all).

    Returns
    -------
    (margin, which)
        Both (k, 12): the smallest fraction, and the index in :data:`LIMIT_NAMES` of its limit.
    """
    m = len(array(plan, "t", (None,)))
    idx = np.arange(m) if rows is None else np.asarray(rows)
    act = model.actuator
    values = {k: array(plan, f"actuators.{k}", (m, 12))[idx] for k in ("length", "velocity", "acceleration",
                                                                      "force_friction")}
    half = 0.5 * (act.length_max - act.length_min)
    length = values["length"]
    fractions = np.stack([
        np.minimum(length - act.length_min, act.length_max - length) / half,
        1.0 - np.abs(values["velocity"]) / act.velocity_max,
        1.0 - np.abs(values["acceleration"]) / act.acceleration_max,
        1.0 - np.abs(values["force_friction"]) / act.force_max,
    ])
    fractions = np.where(np.isfinite(fractions), fractions, -np.inf)  # (a missing value: no margin known)
    return fractions.min(axis=0), fractions.argmin(axis=0)


def actuator_shapes(model: RobotModel) -> dict[str, float]:
    """Drawn sleeve and shaft cylinders [m]: ``sleeve_radius``, ``shaft_radius`` (the solid
    cylinder of the body's mass with its axial inertia, ``r = sqrt(2 I_zz / m)``),
    ``sleeve_length``, ``shaft_length`` (each half the longest length plus a quarter of the
    stroke, so that the two overlap at full extension, and never longer than the shortest)."""
    act = model.actuator
    stroke = act.length_max - act.length_min
    length = min(0.95 * act.length_min, 0.5 * (act.length_max + 0.25 * stroke))

    def radius(body) -> float:
        return float(np.clip(math.sqrt(2.0 * body.inertia[2, 2] / body.mass), 0.008, 0.1))

    sleeve, shaft = radius(model.sleeve), radius(model.shaft)
    return {"sleeve_radius": max(sleeve, 1.3 * shaft), "shaft_radius": shaft,
            "sleeve_length": length, "shaft_length": length}


def _rows(t: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the samples shown: one per ``1/fps`` s, the last one always."""
    step = max(1, int(round(1.0 / (fps * max(float(t[1] - t[0]), 1e-9))))) if len(t) > 1 else 1
    rows = np.arange(0, len(t), step)
    return rows if rows[-1] == len(t) - 1 else np.append(rows, len(t) - 1)


def _continuous(q: np.ndarray) -> np.ndarray:
    """Quaternions (k, 4) with the signs flipped where needed so that neighbours agree."""
    q = q.copy()
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0.0:
            q[i] = -q[i]
    return q


def _round(a: np.ndarray, digits: int = 5) -> list[float]:
    return [round(float(v), digits) for v in np.asarray(a, float).ravel()]


class _Builder:
    """Collects the objects and the animation tracks of one scene."""

    def __init__(self, times: np.ndarray) -> None:
        self.times = _round(times, 6)
        self.objects: list[dict[str, Any]] = []
        self.clips: dict[str, list[dict[str, Any]]] = {}

    def add(self, path: str, obj: dict) -> None:
        self.objects.append({"type": "set_object", "path": path, "object": obj})

    def track(self, path: str, prop: str, kind: str, values: list, times: list[float] | None = None) -> None:
        self.clips.setdefault(path, []).append({"name": f".{prop}", "type": kind,
                                                "times": self.times if times is None else times,
                                                "values": values})

    def pose(self, path: str, p: np.ndarray, q: np.ndarray) -> None:
        self.track(path, "position", "vector3", _round(p))
        self.track(path, "quaternion", "quaternion", _round(_continuous(q)))

    def commands(self) -> list[dict[str, Any]]:
        animation = {"type": "set_animation", "path": "",
                     # LoopOnce (2200), held at the end; the page's own controls play it
                     "options": {"play": False, "loopMode": 2200, "repetitions": 1, "clampWhenFinished": True},
                     "animations": [{"path": path, "clip": {"fps": 1, "name": "default", "tracks": tracks}}
                                    for path, tracks in self.clips.items()]}
        return self.objects + [animation]


def _hull(points: np.ndarray) -> np.ndarray:
    pts = np.asarray(points, float)[:, :2]
    return pts[ConvexHull(pts).vertices]


def _robot(b: _Builder, model: RobotModel, pos: dict[str, np.ndarray], pose: np.ndarray, colors: np.ndarray) -> None:
    """The 27 bodies and their motion."""
    robot = f"{ROOT}/robot"
    hip_joints = np.vstack([leg.hip_joints_in_hip for leg in model.legs])
    b.add(f"{robot}/hip", threejs.mesh_object("hip", threejs.prism_geometry(_hull(hip_joints), -0.015, 0.015), _HIP,
                                              flat=True))
    for j, p in enumerate(hip_joints):
        b.add(f"{robot}/hip/cardan{ACTUATOR_NAMES[j]}",
              threejs.mesh_object(f"cardan{ACTUATOR_NAMES[j]}", threejs.sphere_geometry(0.022), _JOINT,
                                  matrix=threejs.translation(*p)))
    b.pose(f"{robot}/hip", pose[:, 0:3], pose[:, 3:7])
    for k, leg in enumerate(model.legs):
        name = f"foot{leg.id}"
        color = _FEET[k]
        sole = threejs.prism_geometry(leg.sole, -leg.sole_offset, -leg.sole_offset + 0.012)
        b.add(f"{robot}/{name}", threejs.mesh_object(name, sole, color, flat=True))
        plate = threejs.prism_geometry(leg.foot_joints_in_foot[:, :2], -0.01, 0.01)
        b.add(f"{robot}/{name}/plate", threejs.mesh_object(f"{name}-plate", plate, color, opacity=0.85, flat=True))
        centre = leg.foot_joints_in_foot.mean(axis=0)
        post, local = threejs.cylinder_geometry(0.03, -leg.sole_offset + 0.012, -0.01)
        local[:2, 3] = centre[:2]
        b.add(f"{robot}/{name}/post", threejs.mesh_object(f"{name}-post", post, color, matrix=local))
        for d, p in enumerate(leg.foot_joints_in_foot):
            b.add(f"{robot}/{name}/dcj{d}", threejs.mesh_object(f"{name}-dcj{d}", threejs.sphere_geometry(0.022),
                                                                _JOINT, matrix=threejs.translation(*p)))
        b.pose(f"{robot}/{name}", pose[:, 7 * (k + 1) : 7 * (k + 1) + 3], pose[:, 7 * (k + 1) + 3 : 7 * (k + 2)])
    shapes = actuator_shapes(model)
    origin, rotation = pos["body_origin"], pos["body_rotation"]
    sleeve_geo, sleeve_local = threejs.cylinder_geometry(shapes["sleeve_radius"], -shapes["sleeve_length"], 0.0)
    shaft_geo, shaft_local = threejs.cylinder_geometry(shapes["shaft_radius"], 0.0, shapes["shaft_length"])
    for a, name in enumerate(ACTUATOR_NAMES):
        for part, body, geo, local in (("sleeve", 3 + a, sleeve_geo, sleeve_local),
                                       ("shaft", 15 + a, shaft_geo, shaft_local)):
            path = f"{robot}/{part}s/{name}"
            start = colors[0, a] if part == "sleeve" else _SHAFT
            b.add(path, threejs.mesh_object(f"{part}{name}", geo, tuple(start), matrix=local))
            b.pose(path, origin[:, body], Rotation.from_matrix(rotation[:, body]).as_quat())
        b.track(f"{robot}/sleeves/{name}/<object>", "material.color", "color", _round(colors[:, a], 3))


def _ground_height(plan: dict, model: RobotModel, t: np.ndarray) -> np.ndarray:
    """Height of the lower sole plane at each sample [m]: where the FRI and GCoM are drawn."""
    soles = [array(plan, f"platforms.foot{leg.id}.p", (len(t), 3))[:, 2] - leg.sole_offset for leg in model.legs]
    return np.minimum(*soles)


def _stability(b: _Builder, plan: dict, model: RobotModel, rows: np.ndarray) -> None:
    """Support polygons, FRI and GCoM: traces over the whole plan, markers at the sample."""
    t = array(plan, "t", (None,))
    z = _ground_height(plan, model, t) + _LIFT
    for name, color in (("fri", _FRI), ("gcom", _GCOM)):
        xy = array(plan, f"stability.{name}", (len(t), 2))
        points = np.column_stack([xy, z])
        ok = np.isfinite(points).all(axis=1)
        # one polyline per run of known points (the FRI has none where it is not defined)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
        for r, (i0, i1) in enumerate(zip(edges[::2], edges[1::2])):
            if i1 - i0 >= 2:
                b.add(f"{ROOT}/traces/{name}/run{r}", threejs.line_object(f"{name}-trace{r}", points[i0:i1], color))
        marker = threejs.mesh_object(f"{name}-marker", threejs.sphere_geometry(0.02), color)
        b.add(f"{ROOT}/markers/{name}", marker)
        shown = points[rows].copy()
        for i in range(len(shown)):  # hold the marker at its last known point (out of sight before one)
            if not np.isfinite(shown[i]).all():
                shown[i] = shown[i - 1] if i else (0.0, 0.0, -10.0)
        b.track(f"{ROOT}/markers/{name}", "position", "vector3", _round(shown))
    polygons = (plan.get("stability") or {}).get("support_polygon") or []
    keys: dict[tuple, int] = {}
    which = np.full(len(t), -1)
    shapes: list[np.ndarray] = []
    for i, poly in enumerate(polygons):
        if poly is None:
            continue
        p = np.asarray(poly, float)
        key = tuple(np.round(p, 4).ravel())
        if key not in keys:
            keys[key] = len(shapes)
            shapes.append(np.column_stack([p, np.full(len(p), z[i])]))
        which[i] = keys[key]
    for k, shape in enumerate(shapes):
        path = f"{ROOT}/support/polygon{k}"
        b.add(path, threejs.line_object(f"support{k}", shape, _SUPPORT, closed=True))
        shown = which == k
        change = np.flatnonzero(np.diff(shown.astype(int))) + 1
        at = np.unique(np.concatenate([[0], change, [len(t) - 1]]))  # (a key at the end: each clip lasts the plan)
        b.track(path, "visible", "bool", [bool(shown[i]) for i in at], times=_round(t[at], 6))
    for name, color in (("hip", (0.2, 0.2, 0.2)), ("foot1", _FEET[0]), ("foot2", _FEET[1])):
        p = array(plan, f"platforms.{name}.p", (len(t), 3))
        b.add(f"{ROOT}/traces/{name}", threejs.line_object(f"{name}-path", p, color, opacity=0.6))


def _ground(b: _Builder, lo: np.ndarray, hi: np.ndarray, terrain: Any) -> None:
    """Flat ground at z = 0 around the motion, with a 0.1 m grid (meshcat's own 20 m grid is
    hidden: its lines are too sparse to judge a step by), unless the terrain says there is
    no default ground (``"default": null``)."""
    if isinstance(terrain, dict) and "default" in terrain and terrain["default"] is None:
        return
    x0, y0 = np.floor(lo[:2] * 2.0) / 2.0 - 1.0  # whole half metres, a metre beyond the motion
    x1, y1 = np.ceil(hi[:2] * 2.0) / 2.0 + 1.0
    outline = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    b.add(f"{ROOT}/ground/plane", threejs.mesh_object("ground", threejs.prism_geometry(outline, -0.02, -0.001),
                                                      _GROUND))
    xs, ys = np.arange(x0, x1 + 1e-9, 0.1), np.arange(y0, y1 + 1e-9, 0.1)
    pairs = [((x, y0, 0.0), (x, y1, 0.0)) for x in xs] + [((x0, y, 0.0), (x1, y, 0.0)) for y in ys]
    b.add(f"{ROOT}/ground/grid", threejs.line_object("ground-grid", np.array(pairs), _GRID, segments=True,
                                                     opacity=0.5))
    b.objects.append({"type": "set_property", "path": "/Grid", "property": "visible", "value": False})


def _terrain(b: _Builder, plan: dict) -> int:
    """The request's terrain patches (CONTRACT.md *Terrain*); how many were drawn."""
    terrain = (plan.get("request") or {}).get("terrain")
    patches = terrain.get("patches") if isinstance(terrain, dict) else None
    count = 0
    for k, patch in enumerate(patches or []):
        try:
            outline = np.asarray(patch["polygon"], float).reshape(-1, 2)
            normal = np.asarray(patch.get("normal") or (0.0, 0.0, 1.0), float)
            z0 = float(patch["z"])
        except (KeyError, TypeError, ValueError):
            continue  # (a plan is checked elsewhere; the replay draws what it can read)
        if len(outline) < 3 or not normal[2] > 0.0:
            continue
        heights = z0 - (normal[0] * (outline[:, 0] - outline[0, 0]) + normal[1] * (outline[:, 1] - outline[0, 1])) / normal[2]
        vertices = np.column_stack([outline, heights - 0.002])
        b.add(f"{ROOT}/terrain/patch{k}", threejs.mesh_object(f"terrain{k}", threejs.surface_geometry(vertices, outline),
                                                             _TERRAIN, opacity=0.9))
        count += 1
    return count


def build_scene(plan: dict, model: RobotModel, *, kin: RobotKinematics | None = None, fps: float = 50.0) -> ViewerScene:
    """The replay of ``plan`` (see the module docstring).

    Parameters
    ----------
    plan
        A plan record (``centaurob.plan/1``).
    model
        The robot it was planned for.
    kin
        Its kinematics (made when None).
    fps
        Samples shown per second of motion (three.js interpolates between them).

    Raises
    ------
    planner.profiles.readback.PlanFormatError
        A field the replay needs is missing or malformed.
    """
    traj = trajectory_of(plan)
    t = traj.t
    rows = _rows(t, fps)
    kin = kin or RobotKinematics(model)
    pose = traj.pose[rows]
    pos = kin.positions(pose)
    margin, which = actuator_margins(plan, model, rows)
    b = _Builder(t[rows])
    _robot(b, model, pos, pose, margin_color(margin))
    _stability(b, plan, model, rows)
    span = np.vstack([traj.pose[:, 0:3], traj.pose[:, 7:10], traj.pose[:, 14:17]])
    lo, hi = span.min(axis=0), span.max(axis=0)
    _ground(b, lo, hi, (plan.get("request") or {}).get("terrain"))
    patches = _terrain(b, plan)
    worst = np.argmin(margin, axis=1)
    info = {
        "id": plan.get("id"), "model": (plan.get("model") or {}).get("name"),
        "checks_ok": bool((plan.get("checks") or {}).get("ok")), "rate_hz": plan.get("rate_hz"),
        "samples": int(len(t)), "shown": int(len(rows)), "terrain_patches": patches,
        "phases": [{"name": ph.get("name"), "t0": ph.get("t0"), "t1": ph.get("t1"),
                    "support": ph.get("support")} for ph in plan.get("phases", [])],
        "times": _round(t[rows], 6),
        "worst": {"actuator": [ACTUATOR_NAMES[a] for a in worst],
                  "margin": _round(margin[np.arange(len(rows)), worst], 3),
                  "limit": [LIMIT_NAMES[which[i, a]] for i, a in enumerate(worst)]},
        "camera": {"target": _round([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.55], 3),
                   "distance": round(float(max(1.9, 1.2 * np.max(hi[:2] - lo[:2]))), 3)},
        "margin_stops": [[s, list(c)] for s, c in MARGIN_STOPS],
    }
    return ViewerScene(commands=b.commands(), duration=float(t[-1]), times=t[rows], info=info)
