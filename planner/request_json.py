"""Reading a JSON payload field by field: every error names the field it is about.

:func:`parse_payload` turns a payload (a mapping, JSON text or bytes) into one JSON object,
naming a key given twice by its whole path; the readers (:func:`number`, :func:`choice`,
:func:`string`, :func:`json_object`, :func:`vector`, :func:`pose`) each check one value and
raise :class:`InvalidRequest` with its dotted field path. :mod:`planner.requests` builds the
step-request and gait validation on them.
"""

from __future__ import annotations

import json
import math
import unicodedata
from collections.abc import Mapping
from typing import Any

from planner.errors import ErrorCode, PlannerError

__all__ = ["InvalidRequest", "parse_payload", "json_type", "number", "choice", "string", "clean_text", "key_name",
           "json_object", "vector", "pose", "MAX_PAYLOAD_BYTES", "MAX_ABS_POSITION", "QUAT_TOLERANCE"]

#: largest accepted payload [bytes]
MAX_PAYLOAD_BYTES = 1 << 20
MAX_ABS_POSITION = 1000.0  # m, any pose coordinate
QUAT_TOLERANCE = 1e-2  # |‖q‖ - 1| accepted (and normalised)


class InvalidRequest(PlannerError):
    """A step request or gait payload that breaks the contract.

    ``details["field"]`` names the offending field (dotted path, ``payload`` for the whole
    payload); ``message`` says what is wrong with it.
    """

    code = ErrorCode.INVALID_REQUEST

    def __init__(self, field: str, problem: str, **details: Any) -> None:
        super().__init__(f"field '{field}': {problem}", field=field, **details)
        self.field = field


# --------------------------------------------------------------------------------------
# payload


class _Duplicated(dict):
    """A JSON object with a key given twice (``duplicate``; the last value kept), marked while
    parsing so that the key's whole path can be named afterwards."""

    duplicate: str = ""


class _PairsHook:
    """``object_pairs_hook`` of one parse: objects with a key given twice become
    :class:`_Duplicated`, and ``duplicated`` says whether there was one (so that only such a
    payload is walked for its path)."""

    def __init__(self) -> None:
        self.duplicated = False

    def __call__(self, pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in pairs:
            if key in out:
                self.duplicated = True
                marked = _Duplicated(pairs)
                marked.duplicate = key
                return marked
            out[key] = value
        return out


def _duplicate_path(value: Any, path: str = "") -> str | None:
    """Field path of a key given twice in a parsed payload (the first one met depth first), or None."""
    if isinstance(value, dict):
        for key, item in value.items():
            found = _duplicate_path(item, f"{path}.{key_name(key)}" if path else key_name(key))
            if found is not None:
                return found
        if isinstance(value, _Duplicated):
            return f"{path}.{key_name(value.duplicate)}" if path else key_name(value.duplicate)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            found = _duplicate_path(item, f"{path}[{i}]")
            if found is not None:
                return found
    return None


def parse_payload(payload: Mapping[str, Any] | str | bytes | bytearray | memoryview) -> dict[str, Any]:
    """The JSON object of a payload.

    Parameters
    ----------
    payload
        A mapping (returned as a shallow dict copy), or JSON text (``str``) or UTF-8 bytes of
        at most :data:`MAX_PAYLOAD_BYTES`.

    Raises
    ------
    InvalidRequest
        ``field='payload'``: too large, not UTF-8, not JSON, or not a JSON object; or the
        name of a key that appears twice in one object.
    """
    if isinstance(payload, Mapping):
        return dict(payload)
    if isinstance(payload, (bytes, bytearray, memoryview)):
        raw = bytes(payload)
        if len(raw) > MAX_PAYLOAD_BYTES:
            raise InvalidRequest("payload", f"{len(raw)} bytes, more than the {MAX_PAYLOAD_BYTES} accepted")
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise InvalidRequest("payload", f"not UTF-8 ({exc.reason} at byte {exc.start})") from None
    elif isinstance(payload, str):
        text = payload
        if len(text) > MAX_PAYLOAD_BYTES or len(text.encode("utf-8", "surrogatepass")) > MAX_PAYLOAD_BYTES:
            raise InvalidRequest("payload", f"more than the {MAX_PAYLOAD_BYTES} bytes accepted")
    else:
        raise InvalidRequest("payload", f"expected a JSON object, got {type(payload).__name__}")
    hook = _PairsHook()
    try:
        obj = json.loads(text, object_pairs_hook=hook)
    except json.JSONDecodeError as exc:
        raise InvalidRequest("payload", f"not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})",
                             line=exc.lineno, column=exc.colno) from None
    except RecursionError:
        raise InvalidRequest("payload", "nested too deeply") from None
    except ValueError as exc:  # e.g. an integer literal beyond Python's 4300 digits
        raise InvalidRequest("payload", f"not accepted as JSON: {str(exc).split(':')[0]}") from None
    if not isinstance(obj, dict):
        raise InvalidRequest("payload", f"expected a JSON object, got {json_type(obj)}")
    if hook.duplicated:
        try:
            duplicate = _duplicate_path(obj)
        except RecursionError:
            duplicate = None
        raise InvalidRequest(duplicate or "payload", "a key appears twice in the same object")
    return obj


# --------------------------------------------------------------------------------------
# scalar readers


def json_type(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        return "an array"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def number(value: Any, field: str, lo: float | None = None, hi: float | None = None, *,
            lo_open: bool = False, unit: str = "") -> float:
    """A finite number within ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidRequest(field, f"expected a number, got {json_type(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise InvalidRequest(field, "number too large") from None
    if not math.isfinite(x):
        raise InvalidRequest(field, f"must be finite, got {x}")
    u = f" {unit}" if unit else ""
    if lo is not None and (x < lo or (lo_open and x == lo)):
        rel = ">" if lo_open else ">="
        raise InvalidRequest(field, f"must be {rel} {lo:g}{u}, got {x:g}", value=x, bound=lo)
    if hi is not None and x > hi:
        raise InvalidRequest(field, f"must be <= {hi:g}{u}, got {x:g}", value=x, bound=hi)
    return x


def choice(value: Any, field: str, choices: tuple[Any, ...]) -> Any:
    if isinstance(value, bool) and not any(isinstance(c, bool) for c in choices):
        raise InvalidRequest(field, f"expected one of {list(choices)}, got {json_type(value)}")
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if not isinstance(value, (str, int)) or value not in choices:
        shown = value if isinstance(value, (str, int)) else json_type(value)
        raise InvalidRequest(field, f"expected one of {list(choices)}, got {shown!r}")
    return value


def string(value: Any, field: str, max_len: int) -> str:
    if not isinstance(value, str):
        raise InvalidRequest(field, f"expected a string, got {json_type(value)}")
    if len(value) > max_len:
        raise InvalidRequest(field, f"longer than {max_len} characters")
    if not clean_text(value):
        raise InvalidRequest(field, "contains control characters, line separators or lone surrogates")
    return value


def clean_text(value: str) -> bool:
    """Whether a string (an id, a phase name) has no control characters (C0, DEL, C1), lone
    surrogates, or line and paragraph separators."""
    return not any(unicodedata.category(c) in ("Cc", "Cs", "Zl", "Zp") for c in value)


def key_name(key: Any) -> str:
    """A key as it appears in a field path: quoted when empty or not a plain name."""
    key = str(key)
    plain = key and len(key) <= 64 and all(c.isalnum() or c in "_-" for c in key)
    return key if plain else json.dumps(key[:64])


def json_object(value: Any, field: str, allowed: tuple[str, ...] | frozenset[str]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InvalidRequest(field, f"expected an object, got {json_type(value)}")
    for key in value:
        if key not in allowed:
            name = f"{field}.{key_name(key)}" if field else key_name(key)
            raise InvalidRequest(name, f"unknown field (expected one of {sorted(allowed)})")
    return value


def vector(value: Any, field: str, n: int, bound: float, unit: str) -> list[float]:
    if not isinstance(value, (list, tuple)):
        raise InvalidRequest(field, f"expected an array of {n} numbers, got {json_type(value)}")
    if len(value) != n:
        raise InvalidRequest(field, f"expected {n} numbers, got {len(value)}")
    out = []
    for i, v in enumerate(value):
        try:
            out.append(number(v, field, -bound, bound, unit=unit))
        except InvalidRequest as exc:
            raise InvalidRequest(field, f"element {i}: {exc.message.split(': ', 1)[1]}", index=i) from None
    return out


def pose(value: Any, field: str) -> dict[str, list[float]]:
    """A pose ``{"p": [3], "q": [4]}``; q is normalised if within :data:`QUAT_TOLERANCE` of unit."""
    obj = json_object(value, field, ("p", "q"))
    for key in ("p", "q"):
        if key not in obj:
            raise InvalidRequest(f"{field}.{key}", "missing")
    p = vector(obj["p"], f"{field}.p", 3, MAX_ABS_POSITION, "m")
    q = vector(obj["q"], f"{field}.q", 4, 1.0 + QUAT_TOLERANCE, "")
    norm = math.sqrt(sum(c * c for c in q))
    if norm < 1e-9:
        raise InvalidRequest(f"{field}.q", "is zero, not a rotation")
    if abs(norm - 1.0) > QUAT_TOLERANCE:
        raise InvalidRequest(f"{field}.q", f"not a unit quaternion (norm {norm:.6g}, tolerance {QUAT_TOLERANCE:g})")
    if abs(norm - 1.0) > 1e-12:
        q = [c / norm for c in q]
    return {"p": p, "q": q}
