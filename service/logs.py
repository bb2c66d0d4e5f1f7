"""Structured logging: one JSON object per line.

Every answered step or gait request gives one ``request`` line (id, kind, status, solve
time, time in the queue, whether the cache answered); the service's life gives
``start``/``ready``/``worker``/``stop`` lines.

>>> import json, os, tempfile
>>> path = os.path.join(tempfile.mkdtemp(), "service.log")
>>> log = JsonLog(path)
>>> log.event("request", id="a1", kind="straight", status="ok", solve_s=0.41)
>>> log.close()
>>> line = json.loads(open(path).read())
>>> line["event"], line["id"], sorted(line)
('request', 'a1', ['event', 'id', 'kind', 'solve_s', 'status', 'ts'])
"""

from __future__ import annotations

import json
import sys
import threading
import time
from typing import IO, Any

__all__ = ["JsonLog"]


class JsonLog:
    """Thread-safe writer of JSON log lines.

    Parameters
    ----------
    path
        File to append to; stderr when None.
    """

    def __init__(self, path: str | None = None) -> None:
        self._own = path is not None
        self._stream: IO[str] = open(path, "a", encoding="utf-8") if path is not None else sys.stderr
        self._lock = threading.Lock()

    def event(self, event: str, **fields: Any) -> None:
        """Write one line ``{"ts", "event", **fields}``; values that are not JSON become strings."""
        now = time.time()
        ts = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(now)) + f".{int(now % 1 * 1000):03d}Z"
        line = json.dumps({"ts": ts, "event": event, **fields}, default=str, separators=(", ", ": "))
        with self._lock:
            try:
                self._stream.write(line + "\n")
                self._stream.flush()
            except (OSError, ValueError):  # a closed stream must not take the service down
                pass

    def close(self) -> None:
        if self._own:
            with self._lock:
                self._stream.close()
