"""``centaurob router``: a zenoh router for planner instances and clients on several hosts.

A zenoh session opened in router mode (zenoh-python has no plugins: no REST, no storage; the
router only routes). Instances (``centaurob serve --connect tcp/ROUTER:7447``) and clients
(``centaurob request ... --connect tcp/ROUTER:7447``) connect to it; multicast scouting is
off unless a configuration file turns it on. Several routers are joined with ``--connect``
(routers do not find each other on their own).
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import Any

from service.config import router_session_config
from service.logs import JsonLog

__all__ = ["run_router"]


def run_router(listen: list[str] | None = None, connect: list[str] | None = None, config: str | None = None,
               log: JsonLog | None = None, ready: threading.Event | None = None,
               stop: threading.Event | None = None) -> int:
    """Run a router until SIGINT or SIGTERM (or ``stop`` is set); 0, or 2 if it cannot start.

    Parameters
    ----------
    listen, connect
        Endpoints to listen on (default ``tcp/127.0.0.1:7447``) and other routers to join.
    config
        A zenoh JSON5 configuration file (its mode is set to ``router``).
    log
        Where the ``router`` events go (stderr when None).
    ready, stop
        Set once the router listens / set to stop it (for running it in a thread).
    """
    import zenoh

    zenoh.init_log_from_env_or("error")
    log = log or JsonLog(None)
    stop = stop or threading.Event()
    try:
        conf = router_session_config(config, listen, connect)
        session = zenoh.open(conf)
    except Exception as exc:  # zenoh.ZError: endpoint taken or malformed, bad configuration
        print(f"error: the router could not start: {str(exc).strip()}", file=sys.stderr)
        return 2
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        endpoints = [str(loc) for loc in session.info.locators()] if hasattr(session.info, "locators") else []
        log.event("router", state="ready", zid=str(session.info.zid()), listen=listen or endpoints,
                  connect=connect or [])
        if ready is not None:
            ready.set()
        while not stop.wait(0.5):
            pass
        log.event("router", state="stopped")
    finally:
        session.close()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 0
