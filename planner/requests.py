"""Validation and normalisation of step requests and gait payloads.

The step request is the contract ``centaurob.step-request/1`` (see ``docs/service.md``); a
gait is ``{"steps": [step request...], "rate_hz"?, "options"?, "start"?, "id"?}``. Both the
zenoh service and the offline gait command line go through here, so a request means the same
thing whichever way it arrives.

:func:`normalize_step` returns a new dict with every default filled in, in a canonical form
(floats for numbers, unit quaternions, start twists present): the form echoed as ``request``
in a plan. Normalising a normalised request returns it unchanged, so callers may normalise
again without harm. Anything wrong raises :class:`InvalidRequest`, whose
``details["field"]`` names the offending field as a dotted path, e.g. ``start.hip.q``,
``target.phases[1].duration`` or ``steps[2].length`` (``payload`` for the payload as a whole:
not JSON, not an object, too large).

Defaults (consistent with :func:`planner.optimization.phases.phases_for`):

- ``start``: the nominal stance at rest at the origin (:func:`planner.kinematics.robot.nominal_pose`);
  missing twists are zero;
- ``hip_height``: the start hip's height, i.e. the model's nominal hip height for the default
  start; for ``shift``/``stand`` the target hip's height;
- ``lead_foot``: 1 for ``straight``; for ``side`` the foot on the moving side (2, the left
  foot, for ``length > 0``, else 1); 2 for ``turn`` (hip, foot 2, foot 1 per segment);
- ``rate_hz`` 200; ``options`` ``{"solver": "ipopt", "load_split": "qp", "retime": False,
  "time_limit_s": None}``; ``duration`` stays None (the shortest duration that meets every
  limit).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from planner.model import RobotModel
from planner.request_json import (MAX_PAYLOAD_BYTES, InvalidRequest, choice, clean_text, json_object, json_type,
                                   key_name, number, parse_payload, pose, string, vector)
from planner.schema import STEP_KINDS, check_fields, kind_fields
from planner.terrain import Terrain, TerrainError
from planner.trajectory.platforms import PLATFORMS as _PLATFORMS

__all__ = [
    "InvalidRequest",
    "normalize_step",
    "normalize_gait",
    "parse_payload",
    "clean_text",
    "hip_height_range",
    "STEP_KINDS",
    "MAX_PAYLOAD_BYTES",
]


#: bounds of the plausible (not the feasible: the optimizer decides that)
MAX_ABS_LENGTH = 5.0  # m
MAX_ABS_ANGLE = 4.0 * math.pi  # rad
MAX_WALK_DISTANCE = 50.0  # m, a walk's distance or lateral
MAX_DURATION = 120.0  # s
#: shortest step or phase duration accepted [s]: far below any feasible step (a 0.1 m hip
#: shift needs about 0.9 s), and above the durations whose knot intervals overflow the
#: optimizer's scaled rates (from about 1e-12 s its solver stops on invalid numbers)
MIN_DURATION = 1e-3  # s
MAX_ABS_TWIST = 10.0  # m/s, rad/s
MAX_TIME_LIMIT = 3600.0  # s
RATE_RANGE = (1.0, 2000.0)  # Hz
MAX_ID_LENGTH = 256
MAX_STEPS = 200
MAX_PHASES = 100

_SOLVERS = ("ipopt", "fatrop")
_LOAD_SPLITS = ("qp", "source")
_FRI_TARGETS = ("centre", "foot1", "foot2")
_SUPPORTS = ("both", "foot1", "foot2")

#: the envelope's fields, common to every kind (each kind's own are in planner.schema)
_COMMON = ("id", "kind", "start", "rate_hz", "options", "terrain")
_ALL_FIELDS = frozenset(_COMMON) | frozenset(f for k in STEP_KINDS for f in kind_fields(k))
_OPTION_DEFAULTS: dict[str, Any] = {"solver": "ipopt", "load_split": "qp", "retime": False,
                                    "time_limit_s": None}


# --------------------------------------------------------------------------------------
# model-dependent facts


_HIP_RANGE: dict[tuple[str, str], tuple[float, float]] = {}


def hip_height_range(model: RobotModel) -> tuple[float, float]:
    """Heights of the {H} origin above ground [m] at which a level hip above the nominal
    footholds (feet flat on the ground) keeps every actuator length within its range.

    A necessary condition for any stance at that height; a ``hip_height`` outside it is
    rejected as a request error rather than left to the optimizer.
    """
    key = (model.name, model.sha256)
    if key in _HIP_RANGE:
        return _HIP_RANGE[key]
    heights = np.arange(0.0, 3.0, 0.0005)
    ok = np.ones_like(heights, dtype=bool)
    # limbs A..F end at the foot joints FA, BC, BC, DE, DE, FA
    ends = (2, 0, 0, 1, 1, 2)
    for leg in model.legs:
        o = leg.origin_in_hip
        foot_origin = np.array([o[0], o[1], leg.sole_offset])
        for j, e in enumerate(ends):
            a = leg.hip_joints_in_hip[j]
            b = foot_origin + leg.foot_joints_in_foot[e]
            horizontal = float(np.hypot(*(a[:2] - b[:2])))
            vertical = heights + a[2] - b[2]
            length = np.hypot(horizontal, vertical)
            ok &= (length >= model.actuator.length_min) & (length <= model.actuator.length_max)
    idx = np.flatnonzero(ok)
    if idx.size == 0:  # a model file that validates always has a reachable nominal height
        lo = hi = model.nominal_hip_height
    else:
        lo, hi = float(heights[idx[0]]), float(heights[idx[-1]])
    _HIP_RANGE[key] = (lo, hi)
    return lo, hi


def _nominal_start(model: RobotModel) -> dict[str, Any]:
    from planner.kinematics.robot import nominal_pose  # lazy: pulls in casadi

    x = nominal_pose(model)
    start: dict[str, Any] = {}
    for b, name in enumerate(_PLATFORMS):
        start[name] = {"p": [float(v) for v in x[7 * b : 7 * b + 3]],
                       "q": [float(v) for v in x[7 * b + 3 : 7 * b + 7]]}
    for name in _PLATFORMS:
        start[f"{name}_v"] = [0.0] * 6
    return start


def _hip_height(value: Any, field: str, model: RobotModel) -> float:
    lo, hi = hip_height_range(model)
    return number(value, field, lo, hi, unit="m (the heights the legs can reach)")


# --------------------------------------------------------------------------------------
# parts of a request


def _start(value: Any, field: str, model: RobotModel) -> dict[str, Any]:
    allowed = _PLATFORMS + tuple(f"{p}_v" for p in _PLATFORMS)
    obj = json_object(value, field, allowed)
    out: dict[str, Any] = {}
    for name in _PLATFORMS:
        if name not in obj:
            raise InvalidRequest(f"{field}.{name}", "missing (a start gives all three poses)")
        out[name] = pose(obj[name], f"{field}.{name}")
    for name in _PLATFORMS:
        twist = obj.get(f"{name}_v")
        out[f"{name}_v"] = [0.0] * 6 if twist is None else vector(twist, f"{field}.{name}_v", 6, MAX_ABS_TWIST, "m/s or rad/s")
    return out


def _options(value: Any, field: str, defaults: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(defaults)
    if value is None:
        return out
    obj = json_object(value, field, tuple(_OPTION_DEFAULTS))
    for key, v in obj.items():
        name = f"{field}.{key}"
        if v is None and key != "time_limit_s":
            out[key] = _OPTION_DEFAULTS[key]
        elif key == "solver":
            out[key] = choice(v, name, _SOLVERS)
        elif key == "load_split":
            out[key] = choice(v, name, _LOAD_SPLITS)
        elif key == "retime":
            if not isinstance(v, bool):
                raise InvalidRequest(name, f"expected true or false, got {json_type(v)}")
            out[key] = v
        else:  # time_limit_s
            out[key] = None if v is None else number(v, name, 0.0, MAX_TIME_LIMIT, lo_open=True, unit="s")
    return out


def _target(kind: str, value: Any, field: str, model: RobotModel) -> dict[str, Any]:
    if kind == "swing":
        obj = json_object(value, field, ("foot", "pose"))
        for key in ("foot", "pose"):
            if key not in obj:
                raise InvalidRequest(f"{field}.{key}", "missing ('swing' needs target {foot, pose})")
        return {"foot": choice(obj["foot"], f"{field}.foot", (1, 2)), "pose": pose(obj["pose"], f"{field}.pose")}
    if kind in ("shift", "stand"):
        obj = json_object(value, field, ("hip",))
        if "hip" not in obj:
            raise InvalidRequest(f"{field}.hip", f"missing ('{kind}' needs target {{hip}})")
        hip = pose(obj["hip"], f"{field}.hip")
        lo, hi = hip_height_range(model)
        z = hip["p"][2]
        if not lo <= z <= hi:
            raise InvalidRequest(f"{field}.hip.p", f"hip height {z:g} m outside [{lo:g}, {hi:g}] m, the heights the legs can reach",
                                 value=z, bound=lo if z < lo else hi)
        return {"hip": hip}
    # custom
    obj = json_object(value, field, ("phases",))
    if "phases" not in obj:
        raise InvalidRequest(f"{field}.phases", "missing ('custom' needs target {phases})")
    phases = obj["phases"]
    if not isinstance(phases, list):
        raise InvalidRequest(f"{field}.phases", f"expected an array, got {json_type(phases)}")
    if not phases:
        raise InvalidRequest(f"{field}.phases", "needs at least one phase")
    if len(phases) > MAX_PHASES:
        raise InvalidRequest(f"{field}.phases", f"more than {MAX_PHASES} phases")
    out = []
    for n, ph in enumerate(phases):
        name = f"{field}.phases[{n}]"
        ph = json_object(ph, name, ("name", "support", "duration", "foot_pose", "hip_pose", "fri_target"))
        for key in ("support", "duration"):
            if key not in ph:
                raise InvalidRequest(f"{name}.{key}", "missing (a custom phase needs support and duration)")
        item: dict[str, Any] = {
            "name": string(ph.get("name", f"phase{n}"), f"{name}.name", 64),
            "support": choice(ph["support"], f"{name}.support", _SUPPORTS),
            "duration": number(ph["duration"], f"{name}.duration", MIN_DURATION, MAX_DURATION, unit="s"),
            "fri_target": choice(ph.get("fri_target", "centre"), f"{name}.fri_target", _FRI_TARGETS),
        }
        if ph.get("foot_pose") is not None:
            if item["support"] == "both":
                raise InvalidRequest(f"{name}.foot_pose", "only a single-support phase moves a foot")
            item["foot_pose"] = pose(ph["foot_pose"], f"{name}.foot_pose")
        if ph.get("hip_pose") is not None:
            item["hip_pose"] = pose(ph["hip_pose"], f"{name}.hip_pose")
        out.append(item)
    if sum(p["duration"] for p in out) > MAX_DURATION:
        raise InvalidRequest(f"{field}.phases", f"total duration more than {MAX_DURATION:g} s")
    return {"phases": out}


# --------------------------------------------------------------------------------------
# step and gait


def _walk_fields(given: dict[str, Any], f: Callable[[str], str], model: RobotModel) -> dict[str, Any]:
    """The ``walk`` kind's own fields: ``distance``, ``lateral`` [m] and ``angle`` [rad]
    (0 when omitted, at least one of them non-zero) and ``step_length`` [m] (> 0; omitted:
    the model's default for the walk's direction, :func:`planner.optimization.walk.
    default_step_length`, or None for a turn alone)."""
    out: dict[str, Any] = {}
    for name, bound, unit in (("distance", MAX_WALK_DISTANCE, "m"), ("lateral", MAX_WALK_DISTANCE, "m"),
                              ("angle", MAX_ABS_ANGLE, "rad")):
        out[name] = number(given[name], f(name), -bound, bound, unit=unit) if name in given else 0.0
    if out["distance"] == 0.0 and out["lateral"] == 0.0 and out["angle"] == 0.0:
        raise InvalidRequest(f("distance"), "a walk needs a non-zero 'distance', 'lateral' or 'angle'")
    if "step_length" in given:
        out["step_length"] = number(given["step_length"], f("step_length"), 0.0, MAX_ABS_LENGTH, lo_open=True,
                                     unit="m")
    elif out["distance"] != 0.0 or out["lateral"] != 0.0:
        from planner.optimization.walk import default_step_length  # lazy: the planner's modules

        hip = given.get("hip_height")
        defaults = default_step_length(model, hip if isinstance(hip, (int, float)) and not isinstance(hip, bool)
                                       and math.isfinite(hip) else None)
        # the default of the walk's direction; a walk both ways keeps None: each of its
        # parts takes its own direction's default
        if out["distance"] == 0.0 or out["lateral"] == 0.0:
            out["step_length"] = defaults["x"] if out["distance"] != 0.0 else defaults["y"]
        else:
            out["step_length"] = None
    else:
        out["step_length"] = None
    return out


def _step(obj: dict[str, Any], model: RobotModel, prefix: str, *, rate_hz: float | None,
          options: Mapping[str, Any], start: dict[str, Any] | None, start_allowed: bool,
          hip_height_default: float | None, terrain: dict[str, Any] | None = None,
          terrain_allowed: bool = True) -> dict[str, Any]:
    """Normalise one step object (already parsed). ``prefix`` is prepended to field names;
    ``terrain`` is the gait's (normalised), where a step of a gait may give none of its own."""
    f: Callable[[str], str] = lambda name: f"{prefix}{name}"
    for key in obj:
        if key not in _ALL_FIELDS:
            raise InvalidRequest(f(key_name(key)), f"unknown field (expected one of {sorted(_ALL_FIELDS)})")
    if "kind" not in obj or obj["kind"] is None:
        raise InvalidRequest(f("kind"), f"missing (one of {list(STEP_KINDS)})")
    kind = obj["kind"]
    if not isinstance(kind, str):
        raise InvalidRequest(f("kind"), f"expected a string, one of {list(STEP_KINDS)}, got {json_type(kind)}")
    if kind not in STEP_KINDS:
        raise InvalidRequest(f("kind"), f"unknown step kind {kind[:40]!r} (expected one of {list(STEP_KINDS)})")
    allowed = kind_fields(kind)
    given = {k: v for k, v in obj.items() if v is not None}
    wrong = check_fields(kind, given)
    if wrong is not None:
        raise InvalidRequest(f(wrong[0]), wrong[1])

    out: dict[str, Any] = {}
    if "id" in given:
        out["id"] = string(given["id"], f("id"), MAX_ID_LENGTH)
    out["kind"] = kind
    if "length" in allowed:
        out["length"] = number(given["length"], f("length"), -MAX_ABS_LENGTH, MAX_ABS_LENGTH, unit="m")
    if kind == "walk":
        out.update(_walk_fields(given, f, model))
    elif "angle" in allowed:
        out["angle"] = number(given["angle"], f("angle"), -MAX_ABS_ANGLE, MAX_ABS_ANGLE, unit="rad")
    if "target" in allowed:
        out["target"] = _target(kind, given["target"], f("target"), model)
    if "duration" in allowed:
        d = given.get("duration")
        out["duration"] = None if d is None else number(d, f("duration"), MIN_DURATION, MAX_DURATION, unit="s")

    if "terrain" in given:
        own = _terrain(given["terrain"], f("terrain"))
        if not terrain_allowed and own != terrain:
            raise InvalidRequest(f("terrain"), "differs from the gait's terrain (a gait gives its terrain once, "
                                               "at the gait's level or on its first step: all its steps walk on it)")
        terrain = own
    if terrain is not None:
        out["terrain"] = terrain
    if "start" in given:
        if not start_allowed:
            raise InvalidRequest(f("start"), "only the first step of a gait may give a start "
                                             "(a step starts where the previous one ends)")
        start = _start(given["start"], f("start"), model)
    elif start_allowed and start is None:
        start = _nominal_start(model)

    if kind in ("shift", "stand"):
        z = out["target"]["hip"]["p"][2]
        if "hip_height" in given:
            h = _hip_height(given["hip_height"], f("hip_height"), model)
            if abs(h - z) > 1e-9:
                raise InvalidRequest(f("hip_height"), f"{h:g} m conflicts with target.hip.p[2] = {z:g} m "
                                                      f"('{kind}' takes its height from the target)")
        out["hip_height"] = z
    elif "hip_height" in given:
        out["hip_height"] = _hip_height(given["hip_height"], f("hip_height"), model)
    elif start is not None:
        z = start["hip"]["p"][2]
        if terrain is not None:  # (the hip's height is measured above the feet's ground)
            z -= _ground_under_start(model, start, terrain)
        lo, hi = hip_height_range(model)
        if not lo <= z <= hi:
            raise InvalidRequest(f("start.hip.p"), f"hip height {z:g} m outside [{lo:g}, {hi:g}] m, the heights "
                                                   "the legs can reach", value=z, bound=lo if z < lo else hi)
        out["hip_height"] = z
    else:
        out["hip_height"] = float(model.nominal_hip_height if hip_height_default is None else hip_height_default)

    if "lead_foot" in allowed:
        if "lead_foot" in given:
            out["lead_foot"] = choice(given["lead_foot"], f("lead_foot"), (1, 2))
        elif kind == "straight" or (kind == "walk" and out["distance"] != 0.0):
            out["lead_foot"] = 1  # the small foot leads (7.5.1)
        elif kind == "walk" and out["lateral"] != 0.0:
            out["lead_foot"] = 2 if out["lateral"] > 0 else 1  # the foot on the moving side
        elif kind == "side":
            out["lead_foot"] = 2 if out["length"] > 0 else 1  # the foot on the moving side
        else:  # turn: hip, foot 2, foot 1 per segment (7.5.3)
            out["lead_foot"] = 2
    if start is not None and start_allowed:
        out["start"] = start
    if "rate_hz" in given:
        out["rate_hz"] = number(given["rate_hz"], f("rate_hz"), *RATE_RANGE, unit="Hz")
    else:
        out["rate_hz"] = 200.0 if rate_hz is None else rate_hz
    out["options"] = _options(given.get("options"), f("options"), options)
    return out


def _terrain(value: Any, field: str) -> dict[str, Any]:
    """The normalised terrain (:meth:`planner.terrain.Terrain.to_dict`), its errors as
    :class:`InvalidRequest` naming the field."""
    try:
        return Terrain.from_dict(value, field=field).to_dict()
    except TerrainError as exc:
        raise InvalidRequest(exc.field, exc.message.split("': ", 1)[-1], **{k: v for k, v in exc.details.items()
                                                                           if k != "field"}) from None


def _ground_under_start(model: RobotModel, start: dict[str, Any], terrain: dict[str, Any]) -> float:
    """Mean ground height under the start's feet [m] (their sole points)."""
    ground = Terrain.from_dict(terrain)
    heights = []
    for name, leg in zip(("foot1", "foot2"), model.legs):
        p = np.asarray(start[name]["p"], float)
        h = ground.height_at(p[None, :2])[0]
        heights.append(0.0 if np.isnan(h) else float(h))
    return float(np.mean(heights))


def normalize_step(payload: Mapping[str, Any] | str | bytes, model: RobotModel) -> dict[str, Any]:
    """Validate a step request and fill in its defaults.

    Parameters
    ----------
    payload
        The request: a dict, or JSON text or bytes (at most 1 MiB).
    model
        Robot description (nominal stance, reachable hip heights).

    Returns
    -------
    dict
        A new dict: ``id`` (if given), ``kind``, the kind's own fields (``length``, ``angle``
        or ``target``), ``duration`` (None = shortest feasible; absent for ``custom``),
        ``hip_height``, ``lead_foot`` (straight/side/turn), ``start`` (three poses and three
        twists), ``rate_hz``, ``options``.

    Raises
    ------
    InvalidRequest
        ``details["field"]`` names the offending field.
    """
    obj = parse_payload(payload)
    return _step(obj, model, "", rate_hz=None, options=_OPTION_DEFAULTS, start=None,
                 start_allowed=True, hip_height_default=None)


def normalize_gait(payload: Mapping[str, Any] | str | bytes, model: RobotModel) -> dict[str, Any]:
    """Validate a gait payload and normalise each of its steps.

    Parameters
    ----------
    payload
        ``{"steps": [step request...], "rate_hz"?, "options"?, "start"?, "id"?}`` as a dict or
        JSON (at most 1 MiB). The gait's ``rate_hz`` and ``options`` are the defaults of its
        steps (a step's options override the gait's key by key); one plan covers the gait, so
        a step may not ask for another rate. The ``start`` (or the first step's) is where the
        gait begins; each later step starts where the previous one ends and gives no start.

    Returns
    -------
    dict
        ``{"id"? , "rate_hz", "options", "steps": [...]}``: steps normalised as by
        :func:`normalize_step`, the first one with the ``start``, the others without; a
        later step's default ``hip_height`` is the previous step's.

    Raises
    ------
    InvalidRequest
        ``details["field"]`` names the offending field, e.g. ``steps[2].length``.
    """
    obj = parse_payload(payload)
    json_object(obj, "", ("id", "steps", "rate_hz", "options", "start", "terrain"))
    out: dict[str, Any] = {}
    if obj.get("id") is not None:
        out["id"] = string(obj["id"], "id", MAX_ID_LENGTH)
    rate = 200.0 if obj.get("rate_hz") is None else number(obj["rate_hz"], "rate_hz", *RATE_RANGE, unit="Hz")
    options = _options(obj.get("options"), "options", _OPTION_DEFAULTS)
    start = None if obj.get("start") is None else _start(obj["start"], "start", model)
    terrain = None if obj.get("terrain") is None else _terrain(obj["terrain"], "terrain")
    steps = obj.get("steps")
    if steps is None:
        raise InvalidRequest("steps", "missing (a gait lists its steps)")
    if not isinstance(steps, list):
        raise InvalidRequest("steps", f"expected an array of step requests, got {json_type(steps)}")
    if not steps:
        raise InvalidRequest("steps", "needs at least one step")
    if len(steps) > MAX_STEPS:
        raise InvalidRequest("steps", f"more than {MAX_STEPS} steps")
    normalised = []
    height: float | None = None
    for i, step in enumerate(steps):
        name = f"steps[{i}]"
        if not isinstance(step, dict):
            raise InvalidRequest(name, f"expected a step request object, got {json_type(step)}")
        if i == 0 and start is not None and step.get("start") is not None:
            raise InvalidRequest(f"{name}.start", "the gait already gives a start")
        s = _step(step, model, f"{name}.", rate_hz=rate, options=options, start=start if i == 0 else None,
                  start_allowed=i == 0, hip_height_default=height, terrain=terrain,
                  terrain_allowed=terrain is None and i == 0)
        if i == 0 and terrain is None:
            terrain = s.get("terrain")
        if s["rate_hz"] != rate:
            raise InvalidRequest(f"{name}.rate_hz", f"{s['rate_hz']:g} Hz differs from the gait's {rate:g} Hz "
                                                    "(one plan covers the whole gait)")
        height = s["hip_height"]
        normalised.append(s)
    out["rate_hz"] = rate
    out["options"] = options
    if terrain is not None:
        out["terrain"] = terrain
    out["steps"] = normalised
    return out
