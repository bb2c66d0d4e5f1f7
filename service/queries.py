"""The service's bookkeeping of queries: who waits for which job, and how an answer is addressed."""

from __future__ import annotations

import json
import time
import uuid
from dataclasses import dataclass, field
from typing import Any

from planner.requests import MAX_ID_LENGTH, MAX_PAYLOAD_BYTES, clean_text

__all__ = ["Waiter", "Pending", "default_instance_id", "reply_key", "id_and_kind"]


@dataclass
class Waiter:
    query: Any
    request_id: str | None
    arrived: float


@dataclass
class Pending:
    """A job and every query waiting for it."""

    key: str
    kind: str
    waiters: list[Waiter] = field(default_factory=list)


def default_instance_id() -> str:
    """A fresh instance id: the start time in milliseconds (hex), then 4 random hex digits.
    Ids that sort by start time make the oldest instance the leader, so that one joining
    later never takes the shared keys over (:mod:`service.election`)."""
    return f"{int(time.time() * 1000):011x}{uuid.uuid4().hex[:4]}"


def reply_key(query: Any, default: str) -> str:
    """The key to answer ``query`` on: its own key, or ``default`` when it holds wildcards
    (a reply's key must be a concrete key that the query's key matches)."""
    key = str(query.key_expr)
    return default if "*" in key or "$" in key else key


def id_and_kind(raw: bytes) -> tuple[str | None, str]:
    """The id and kind of a payload that failed validation, where they can be read (for the
    error's id and the log line)."""
    if len(raw) > MAX_PAYLOAD_BYTES:
        return None, "?"
    try:
        obj = json.loads(raw)
    except (ValueError, RecursionError):
        return None, "?"
    if not isinstance(obj, dict):
        return None, "?"
    rid, kind = obj.get("id"), obj.get("kind")
    rid = rid if isinstance(rid, str) and len(rid) <= MAX_ID_LENGTH and clean_text(rid) else None
    kind = kind if isinstance(kind, str) and len(kind) <= 16 and kind.isprintable() else "?"
    return rid, kind
