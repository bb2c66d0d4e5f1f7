"""What travels over zenoh: key expressions, the error schema, JSON encoding of plans.

A plan is produced once by a worker as a *template*: its JSON with a placeholder where the
request id goes (the plan's ``id`` and its ``request.id``). :func:`render_plan` splices the id
of each request into it, so a cached plan answers an identical request (one that differs only
in its id) without re-encoding megabytes of JSON.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

from planner.errors import REPLY_CODES, ErrorCode

__all__ = [
    "ERROR_SCHEMA",
    "ERROR_CODES",
    "Keys",
    "error_payload",
    "jsonable",
    "dumps",
    "make_template",
    "render_plan",
    "ID_PLACEHOLDER",
    "InstanceKeys",
    "validate_instance_id",
    "RETRY_ATTACHMENT",
]

ERROR_SCHEMA = "centaurob.error/1"
#: the codes of an error reply (:data:`planner.errors.REPLY_CODES`; the vocabulary is
#: :class:`planner.errors.ErrorCode`)
ERROR_CODES = REPLY_CODES

#: placeholder for the request id inside a plan template (never a valid request id: the
#: validation rejects control characters)
ID_PLACEHOLDER = "\x00centaurob-request-id\x00"
_PLACEHOLDER_JSON = json.dumps(ID_PLACEHOLDER).encode()


#: the attachment of a request sent again after its first query ended without a reply (the
#: leader then asks the instances which of them already holds it, :mod:`service.forwarder`)
RETRY_ATTACHMENT = b"centaurob-retry"

#: characters of an instance id: one key chunk, no wildcard, no ``@`` of its own
_INSTANCE_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")


def validate_instance_id(instance_id: str) -> str:
    """``instance_id`` if it is 1-64 characters of ``A-Za-z0-9_.-``; else ``ValueError``
    naming the field ``instance``."""
    if not isinstance(instance_id, str) or not _INSTANCE_ID.fullmatch(instance_id):
        raise ValueError(f"instance {instance_id!r}: expected 1-64 characters of A-Z a-z 0-9 _ . -")
    return instance_id


class InstanceKeys:
    """The keys of one instance: ``<prefix>/@<instance>/step|gait|health|window``.

    ``@<instance>`` is a verbatim chunk (zenoh 1.x): only that very chunk matches it, no
    wildcard does, so ``<prefix>/**`` or ``<prefix>/*/step`` never reaches an instance's own
    queryables: a wildcard query cannot make every instance plan the same request.
    """

    def __init__(self, prefix: str, instance_id: str) -> None:
        self.id = instance_id
        self.base = f"{prefix}/@{instance_id}"
        self.step = f"{self.base}/step"
        self.gait = f"{self.base}/gait"
        self.health = f"{self.base}/health"
        #: a window of a gait fanned out by another instance (:mod:`service.fanout_instances`)
        self.window = f"{self.base}/window"

    def has(self, op: str) -> str:
        """The key that says whether the instance holds a request of ``op`` (planning it, or
        its answer in the cache): ``{"holds": "pending" | "cached" | null}``."""
        return f"{self.base}/has/{op}"

    def op(self, name: str) -> str:
        """The key of ``step``, ``gait``, ``health`` or ``window``."""
        return f"{self.base}/{name}"


class Keys:
    """The key expressions of the service under ``prefix``: the shared ``step``, ``gait``,
    ``health``, the liveliness tokens ``alive/<instance>`` and each instance's own keys."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix.rstrip("/")
        self.step = f"{self.prefix}/step"
        self.gait = f"{self.prefix}/gait"
        self.health = f"{self.prefix}/health"
        self.alive_all = f"{self.prefix}/alive/**"

    def alive(self, instance_id: str) -> str:
        return f"{self.prefix}/alive/{instance_id}"

    def instance(self, instance_id: str) -> InstanceKeys:
        return InstanceKeys(self.prefix, instance_id)

    def instance_of(self, alive_key: str) -> str:
        """The instance id of a liveliness token's key."""
        return str(alive_key).rsplit("/", 1)[-1]


def jsonable(value: Any) -> Any:
    """Numpy scalars and arrays to Python, NaN/inf to None, recursively."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "tolist"):  # numpy array or scalar
        return jsonable(value.tolist())
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    return str(value)


def dumps(obj: Any) -> bytes:
    """Compact JSON bytes; numpy values converted, NaN/inf as null (JSON has neither)."""
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
    except (TypeError, ValueError):
        return json.dumps(jsonable(obj), separators=(",", ":"), allow_nan=False).encode()


def error_payload(code: ErrorCode | str, message: str, request_id: str | None = None,
                  details: dict[str, Any] | None = None) -> bytes:
    """A ``centaurob.error/1`` object as JSON bytes; an unknown code becomes ``internal``."""
    if code not in ERROR_CODES:
        details = {**(details or {}), "original_code": code}
        code = ErrorCode.INTERNAL
    return dumps({"schema": ERROR_SCHEMA, "id": request_id, "code": code, "message": message,
                  "details": details or {}})


def make_template(plan: dict[str, Any]) -> bytes:
    """JSON of a plan with :data:`ID_PLACEHOLDER` as its id and as the first key of its
    ``request``, ready for :func:`render_plan`."""
    body = {k: v for k, v in plan.items() if k != "id"}
    out: dict[str, Any] = {"schema": body.pop("schema", "centaurob.plan/1"), "id": ID_PLACEHOLDER}
    request = body.get("request")
    if isinstance(request, dict):
        body["request"] = {"id": ID_PLACEHOLDER, **{k: v for k, v in request.items() if k != "id"}}
    out.update(body)
    return dumps(out)


def render_plan(template: bytes, request_id: str | None) -> bytes:
    """The plan for a request with ``request_id`` (None: no id; ``request`` then has none)."""
    if request_id is None:
        template = template.replace(b'{"id":' + _PLACEHOLDER_JSON + b",", b"{", 1)
        return template.replace(_PLACEHOLDER_JSON, b"null")
    return template.replace(_PLACEHOLDER_JSON, json.dumps(request_id).encode())
