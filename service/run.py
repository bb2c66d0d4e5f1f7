"""Running a service instance in the foreground until it is told to stop (``centaurob serve``)."""

from __future__ import annotations

import signal
import threading
from typing import Any

from service.config import ServiceConfig
from service.server import PlannerService

__all__ = ["serve"]


def serve(config: ServiceConfig) -> int:
    """Run a service until SIGINT or SIGTERM (a second one stops at once); returns 0."""
    service = PlannerService(config)
    stop = threading.Event()
    hits = [0]

    def on_signal(signum: int, _frame: Any) -> None:
        hits[0] += 1
        if hits[0] > 1:
            service.pool.abandon.set()  # second signal: do not wait for running solves
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        service.start()
        while not stop.wait(0.5):
            pass
        service.stop()
    finally:
        service.stop_compile()  # (also when start() failed half-way)
        for s, handler in previous.items():
            signal.signal(s, handler)
        service.log.close()
    return 0
