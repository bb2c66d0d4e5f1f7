"""The planned windows of a fanned-out gait as bytes that are safe to receive from another host.

A window's worker sends back, per step, the continuous segments it planned
(:func:`service.fanout.plan_window`); the instance that joins the gait rebuilds them and
samples and checks the whole gait (:func:`service.fanout.join_windows`). Between the processes
of one instance a pickle would do, but windows also cross hosts (:mod:`service.fanout_instances`),
and unpickling what a network peer sent runs whatever it names. This format is JSON: each
segment is a tagged object of its type's defining arrays, stored bit for bit (float64,
little-endian, base64), so the rebuilt segment evaluates to exactly the same numbers:

- ``optimized``: :class:`planner.optimization.segment.OptimizedSegment` (knot times, knot
  states, jerks: exact cubics between knots);
- ``retimed``: :class:`planner.trajectory.segments.RetimedSegment`, its path (a segment) and
  its time law: ``piecewise``, ``hermite`` (:mod:`planner.timing.timelaw`), ``cubic``
  (:class:`planner.timing.jerk_law.CubicLaw`) or ``end_ramped`` (a law and its ramp time);
- ``value``: plain JSON data (the stand-in planners of :mod:`service.testing`).

Any other segment (a Ruckig stop is a closure over its trajectory) raises
:class:`UnsupportedSegment` when encoded: the gait is then planned the sequential way. Decoding
checks every field's type and shape and raises :class:`WireError` naming the bad one.

>>> blob = encode_windows([(3, [{"step": 3}])])
>>> decode_windows(blob)
[(3, [{'step': 3}])]
>>> decode_windows(blob.replace(b"windows/1", b"windows/9"))
Traceback (most recent call last):
...
service.wire.WireError: format: expected 'centaurob.windows/1', got 'centaurob.windows/9'
"""

from __future__ import annotations

import base64
import json
import math
from typing import Any

import numpy as np

__all__ = ["FORMAT", "UnsupportedSegment", "WireError", "encode_windows", "decode_windows"]

#: the ``format`` member of an encoded list of windows
FORMAT = "centaurob.windows/1"


class UnsupportedSegment(TypeError):
    """A segment (or time law) of a type this format does not carry."""


class WireError(ValueError):
    """Encoded windows that do not decode: ``field`` names where, as a path."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


# ------------------------------------------------------------------------------------ encoding
def _array(a: np.ndarray) -> dict[str, Any]:
    a = np.ascontiguousarray(a, dtype="<f8")
    return {"shape": list(a.shape), "f8": base64.b64encode(a.tobytes()).decode("ascii")}


def _law(law: Any) -> dict[str, Any]:
    from planner.timing.jerk_law import CubicLaw
    from planner.timing.timelaw import EndRampedLaw, HermiteLaw, PiecewiseLaw

    if type(law) is EndRampedLaw:
        return {"type": "end_ramped", "law": _law(law.law), "ramp_s": float(law.ramp)}
    if type(law) in (PiecewiseLaw, HermiteLaw):
        tag = "piecewise" if type(law) is PiecewiseLaw else "hermite"
        return {"type": tag, **{k: _array(getattr(law, k)) for k in ("t", "s", "sd", "sdd")}}
    if type(law) is CubicLaw:
        return {"type": "cubic", **{k: _array(getattr(law, k)) for k in ("t", "s", "sd", "sdd", "jerk")}}
    raise UnsupportedSegment(f"a time law of type {type(law).__name__} cannot be sent")


def _phases(phases: list[Any]) -> list[dict[str, Any]]:
    return [{"name": p.name, "support": p.support, "moving": list(p.moving), "t0": float(p.t0), "t1": float(p.t1)}
            for p in phases]


def _segment(seg: Any) -> dict[str, Any]:
    from planner.optimization.segment import OptimizedSegment
    from planner.trajectory.segments import RetimedSegment

    if type(seg) is OptimizedSegment:
        return {"type": "optimized", "times": _array(seg._times), "x": _array(seg._x), "jerk": _array(seg._j),
                "phases": _phases(seg.phases), "solver": seg.solver}
    if type(seg) is RetimedSegment:
        return {"type": "retimed", "path": _segment(seg.path), "law": _law(seg.law), "solver": seg.solver}
    if seg is None or isinstance(seg, (dict, list, str, int, float, bool)):
        return {"type": "value", "value": seg}
    raise UnsupportedSegment(f"a segment of type {type(seg).__name__} cannot be sent")


def encode_windows(windows: list[tuple[int, list[Any]]]) -> bytes:
    """``[(step index, [segments])]`` (what :func:`service.fanout.plan_window` returns) as JSON
    bytes; raises :class:`UnsupportedSegment` for a segment of another type."""
    body = {"format": FORMAT, "windows": [[int(i), [_segment(s) for s in segments]] for i, segments in windows]}
    try:
        return json.dumps(body, allow_nan=False, separators=(",", ":")).encode()
    except (TypeError, ValueError) as exc:  # (a solver record that is not plain JSON)
        raise UnsupportedSegment(f"the segments cannot be written as JSON: {exc}") from exc


# ------------------------------------------------------------------------------------ decoding
def _need(cond: bool, field: str, message: str) -> None:
    if not cond:
        raise WireError(field, message)


def _obj(value: Any, field: str, keys: tuple[str, ...]) -> dict[str, Any]:
    _need(isinstance(value, dict), field, f"expected an object, got {type(value).__name__}")
    missing = [k for k in keys if k not in value]
    _need(not missing, field, f"missing {', '.join(missing)}")
    return value


def _read_array(value: Any, field: str, ndim: int) -> np.ndarray:
    value = _obj(value, field, ("shape", "f8"))
    shape = value["shape"]
    _need(isinstance(shape, list) and len(shape) == ndim and all(type(n) is int and 0 <= n <= 10_000_000 for n in shape),
          f"{field}.shape", f"expected {ndim} sizes, got {shape!r}")
    _need(isinstance(value["f8"], str), f"{field}.f8", "expected base64 text")
    try:
        raw = base64.b64decode(value["f8"], validate=True)
    except ValueError as exc:
        raise WireError(f"{field}.f8", f"not base64: {exc}") from exc
    _need(len(raw) == 8 * math.prod(shape), f"{field}.f8", f"{len(raw)} bytes for shape {shape}")
    a = np.frombuffer(raw, dtype="<f8").reshape(shape).astype(float)
    _need(bool(np.all(np.isfinite(a))), field, "holds a value that is not finite")
    return a


def _read_knots(value: dict[str, Any], field: str, names: tuple[str, ...],
                per_interval: tuple[str, ...] = ("jerk",)) -> list[np.ndarray]:
    """The arrays ``names`` of a law: ``t`` first, one value a knot, or one an interval for
    those in ``per_interval``."""
    arrays = [_read_array(value[k], f"{field}.{k}", 1) for k in names]
    n = len(arrays[0])
    _need(n >= 2, f"{field}.t", "fewer than 2 knots")
    _need(bool(np.all(np.diff(arrays[0]) >= 0.0)) and arrays[0][0] == 0.0, f"{field}.t",
          "knot times must rise from 0")
    for k, a in zip(names[1:], arrays[1:]):
        want = n - 1 if k in per_interval else n
        _need(len(a) == want, f"{field}.{k}", f"{len(a)} values for {n} knots")
    return arrays


def _read_law(value: Any, field: str) -> Any:
    from planner.timing.jerk_law import CubicLaw
    from planner.timing.timelaw import EndRampedLaw, HermiteLaw, PiecewiseLaw

    value = _obj(value, field, ("type",))
    tag = value["type"]
    if tag == "end_ramped":
        value = _obj(value, field, ("law", "ramp_s"))
        ramp = value["ramp_s"]
        _need(isinstance(ramp, (int, float)) and math.isfinite(ramp) and ramp >= 0.0, f"{field}.ramp_s",
              f"expected a length of time >= 0, got {ramp!r}")
        return EndRampedLaw(_read_law(value["law"], f"{field}.law"), ramp_time=float(ramp))
    if tag in ("piecewise", "hermite"):
        names = ("t", "s", "sd", "sdd")
        knots = _read_knots(_obj(value, field, names), field, names,
                            per_interval=("sdd",) if tag == "piecewise" else ())
        return (PiecewiseLaw if tag == "piecewise" else HermiteLaw)(*knots)
    if tag == "cubic":
        names = ("t", "s", "sd", "sdd", "jerk")
        return CubicLaw(*_read_knots(_obj(value, field, names), field, names))
    raise WireError(f"{field}.type", f"unknown time law {tag!r}")


def _read_phases(value: Any, field: str) -> list[Any]:
    from planner.trajectory.segments import PhaseSpan

    _need(isinstance(value, list) and value, field, "expected a non-empty list")
    out = []
    for k, p in enumerate(value):
        f = f"{field}[{k}]"
        p = _obj(p, f, ("name", "support", "moving", "t0", "t1"))
        _need(isinstance(p["name"], str), f"{f}.name", "expected text")
        _need(p["support"] in ("both", "foot1", "foot2"), f"{f}.support", f"unknown support {p['support']!r}")
        _need(isinstance(p["moving"], list) and all(m in ("hip", "foot1", "foot2") for m in p["moving"]),
              f"{f}.moving", "expected a list of platforms")
        for end in ("t0", "t1"):
            _need(isinstance(p[end], (int, float)) and math.isfinite(p[end]), f"{f}.{end}", "expected a time [s]")
        out.append(PhaseSpan(p["name"], p["support"], list(p["moving"]), float(p["t0"]), float(p["t1"])))
    return out


def _read_segment(value: Any, field: str) -> Any:
    from planner.optimization.segment import OptimizedSegment
    from planner.trajectory.segments import RetimedSegment

    value = _obj(value, field, ("type",))
    tag = value["type"]
    if tag == "value":
        return _obj(value, field, ("value",))["value"]
    if tag == "optimized":
        value = _obj(value, field, ("times", "x", "jerk", "phases", "solver"))
        times = _read_array(value["times"], f"{field}.times", 1)
        x = _read_array(value["x"], f"{field}.x", 2)
        jerk = _read_array(value["jerk"], f"{field}.jerk", 2)
        n = len(times)
        _need(n >= 2 and times[0] == 0.0 and bool(np.all(np.diff(times) > 0.0)), f"{field}.times",
              "expected rising knot times from 0")
        _need(x.shape == (n, 54), f"{field}.x", f"shape {list(x.shape)}, expected [{n}, 54]")
        _need(jerk.shape == (n - 1, 18), f"{field}.jerk", f"shape {list(jerk.shape)}, expected [{n - 1}, 18]")
        _need(isinstance(value["solver"], dict), f"{field}.solver", "expected an object")
        return OptimizedSegment(times, x, jerk, _read_phases(value["phases"], f"{field}.phases"), value["solver"])
    if tag == "retimed":
        value = _obj(value, field, ("path", "law", "solver"))
        _need(isinstance(value["solver"], dict), f"{field}.solver", "expected an object")
        return RetimedSegment(_read_segment(value["path"], f"{field}.path"), _read_law(value["law"], f"{field}.law"),
                              value["solver"])
    raise WireError(f"{field}.type", f"unknown segment type {tag!r}")


def decode_windows(blob: bytes) -> list[tuple[int, list[Any]]]:
    """The ``[(step index, [segments])]`` of :func:`encode_windows`'s bytes; raises
    :class:`WireError` (naming the field) for anything else."""
    try:
        body = json.loads(blob)
    except (ValueError, RecursionError) as exc:
        raise WireError("windows", f"not JSON: {exc}") from exc
    body = _obj(body, "windows", ("format", "windows"))
    _need(body["format"] == FORMAT, "format", f"expected {FORMAT!r}, got {body['format']!r}")
    _need(isinstance(body["windows"], list), "windows", "expected a list")
    out = []
    for k, item in enumerate(body["windows"]):
        f = f"windows[{k}]"
        _need(isinstance(item, list) and len(item) == 2 and type(item[0]) is int and isinstance(item[1], list), f,
              "expected [step index, [segments]]")
        out.append((item[0], [_read_segment(s, f"{f}[1][{j}]") for j, s in enumerate(item[1])]))
    return out
