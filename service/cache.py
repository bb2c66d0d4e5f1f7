"""The plan cache: answers to normalised requests, least recently used first out.

Keys are the normalised request without its ``id`` (as canonical JSON) and the queryable it
came on; values are plan templates (:func:`service.protocol.make_template`) or error replies
that depend only on the request (``infeasible``, ``invalid_request``). Bounded both in entries
and in bytes, so memory stays bounded whatever the clients send.
"""

from __future__ import annotations

import json
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

__all__ = ["CachedAnswer", "PlanCache", "cache_key"]


def cache_key(op: str, request: dict[str, Any]) -> str:
    """Canonical key of a normalised request (its id left out)."""
    body = {k: v for k, v in request.items() if k != "id"}
    return op + ":" + json.dumps(body, sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class CachedAnswer:
    """A cached answer: a plan template (``ok``) or an error (``code``, ``message``, ``details``)."""

    ok: bool
    template: bytes = b""
    code: str = ""
    message: str = ""
    details: dict[str, Any] | None = None

    @property
    def size(self) -> int:
        return len(self.template) + len(self.message) + 256


class PlanCache:
    """Thread-safe LRU cache bounded by ``max_entries`` and ``max_bytes``.

    Parameters
    ----------
    max_entries
        Most answers kept (0 disables the cache).
    max_bytes
        Most bytes of answers kept; an answer larger than a quarter of it is not kept.
    """

    def __init__(self, max_entries: int = 256, max_bytes: int = 512 << 20) -> None:
        self.max_entries = max_entries
        self.max_bytes = max_bytes
        self._items: OrderedDict[str, CachedAnswer] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: str) -> CachedAnswer | None:
        with self._lock:
            answer = self._items.get(key)
            if answer is None:
                self.misses += 1
                return None
            self._items.move_to_end(key)
            self.hits += 1
            return answer

    def put(self, key: str, answer: CachedAnswer) -> None:
        size = answer.size + len(key)
        if self.max_entries <= 0 or size > self.max_bytes // 4:
            return
        with self._lock:
            old = self._items.pop(key, None)
            if old is not None:
                self._bytes -= old.size + len(key)
            self._items[key] = answer
            self._bytes += size
            while self._items and (len(self._items) > self.max_entries or self._bytes > self.max_bytes):
                k, v = self._items.popitem(last=False)
                self._bytes -= v.size + len(k)

    @property
    def nbytes(self) -> int:
        return self._bytes

    def __contains__(self, key: str) -> bool:
        """Whether ``key`` is cached (not counted as a hit or a miss)."""
        with self._lock:
            return key in self._items

    def __len__(self) -> int:
        return len(self._items)
