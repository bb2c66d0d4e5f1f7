"""Service settings and zenoh session configurations.

The session defaults follow the contract: peer mode, listening on ``tcp/127.0.0.1:7447``,
multicast scouting off (so it works on a machine with no network). ``--config FILE`` replaces
them with a standard zenoh JSON5 configuration (TLS, user/password authentication, access
control come from zenoh itself); a relative ``transport/auth/usrpwd/dictionary_file`` in it is
taken relative to the configuration file, so ``service/zenoh-auth.json5`` works from any
working directory.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "DEFAULT_PREFIX",
    "DEFAULT_ENDPOINT",
    "DEFAULT_PLANNER",
    "DEFAULT_TIME_LIMIT_S",
    "DEFAULT_WORKER_MAX_RSS_MB",
    "DEFAULT_WORKER_MAX_REQUESTS",
    "ServiceConfig",
    "server_session_config",
    "client_session_config",
    "router_session_config",
    "DEFAULT_ROUTER_ENDPOINT",
]

DEFAULT_PREFIX = "centaurob/planner"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: where ``centaurob router`` listens by default (zenoh's own router port; on a host that
#: also runs ``centaurob serve`` the instance then connects to it with ``--connect``)
DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
#: ``module:callable`` building the planner in each worker (called with the RobotModel)
DEFAULT_PLANNER = "planner.api:Planner"
#: the service's default time limit per request [s]: what an operator waits for. Compiled,
#: the slowest shipped requests take 3-9 s (a 0.7 m straight step, a 90 deg turn at their
#: default durations); what no motion can meet is answered ``infeasible`` in milliseconds by
#: the pre-check (planner.optimization.reachability). A request still unanswered after 30 s
#: is answered ``timeout`` rather than kept waiting for minutes (docs/service.md, *Time limit*)
DEFAULT_TIME_LIMIT_S = 30.0
#: a worker whose resident memory is above this after an answer is recycled [MB]: its
#: successor starts at once and takes over between two requests (docs/service.md,
#: *Memory*). A worker starts at about 200 MB on compiled functions and grows with every new
#: grid size it solves (one NLP structure and its solver instances each, kept for warm
#: starts); the issue's target is every worker under 600 MB
DEFAULT_WORKER_MAX_RSS_MB = 450.0
#: recycle a worker after this many requests (0: no request budget, only the memory one)
DEFAULT_WORKER_MAX_REQUESTS = 0


@dataclass
class ServiceConfig:
    """Settings of one service instance.

    Attributes
    ----------
    prefix
        Key prefix of the queryables and the liveliness token.
    workers
        Number of planner processes.
    queue_size
        Requests that may wait for a worker; beyond them a request is answered ``busy`` at
        once (requests identical to one already waiting or running join it and take no slot).
    time_limit_s
        Longest a worker may spend on one request [s]; then the request is answered
        ``timeout`` and the worker replaced. Default :data:`DEFAULT_TIME_LIMIT_S`.
    model
        Robot description file; the shipped model when None.
    zenoh_config
        Standard zenoh JSON5 configuration file; the contract's default session when None.
    listen
        Endpoints to listen on, overriding the configuration's (None: keep them; with
        ``connect`` and no configuration file: listen nowhere, the session is a client of
        the router it connects to).
    connect
        Endpoints to connect to (a ``centaurob router``), added to the configuration's.
    instance
        This instance's id (its keys ``<prefix>/@<instance>/...`` and liveliness token);
        None: a fresh one that sorts by start time.
    cache_entries, cache_mb
        Bounds of the plan cache (entries, total size in MB); 0 entries disables it.
    shutdown_grace_s
        On SIGINT/SIGTERM, how long running solves may finish before they are abandoned
        (their clients are told) [s].
    log_file
        Where the JSON log lines go; stderr when None.
    planner_factory
        ``module:callable`` that builds the planner in a worker from the RobotModel: the real
        :class:`planner.api.Planner` unless a test injects a fake
        (:mod:`service.testing`).
    worker_max_rss_mb
        A worker whose resident memory is above this after an answer is recycled [MB]
        (0: never); default :data:`DEFAULT_WORKER_MAX_RSS_MB`.
    worker_max_requests
        A worker is recycled after this many requests (0: never, the default).
    gait_fanout
        With two workers or more, plan a gait's steps that meet at states the request fixes
        on several workers at once, then join and check the whole (:mod:`service.fanout`).
    fanout_instances
        With ``gait_fanout``: spread a gait's windows over the other live instances on the
        prefix too (:mod:`service.fanout_instances`), not only over this one's workers.
    compile_in_background
        With the real planner, when the compiled functions are missing from the disk cache
        (and ``$CENTAUROB_COMPILED`` is not ``0``): build them in a low-priority child process
        (:mod:`service.compiling`) while the workers already serve on CasADi's VM.
    """

    prefix: str = DEFAULT_PREFIX
    workers: int = 1
    queue_size: int = 8
    time_limit_s: float = DEFAULT_TIME_LIMIT_S
    model: str | None = None
    zenoh_config: str | None = None
    listen: list[str] | None = None
    connect: list[str] | None = None
    instance: str | None = None
    cache_entries: int = 256
    cache_mb: float = 512.0
    shutdown_grace_s: float = 30.0
    log_file: str | None = None
    planner_factory: str = DEFAULT_PLANNER
    compile_in_background: bool = True
    gait_fanout: bool = True
    fanout_instances: bool = True
    worker_max_rss_mb: float = DEFAULT_WORKER_MAX_RSS_MB
    worker_max_requests: int = DEFAULT_WORKER_MAX_REQUESTS
    extra: dict[str, Any] = field(default_factory=dict)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the bad setting."""
        if not self.prefix or self.prefix.startswith("/") or self.prefix.endswith("/") or any(
            c in self.prefix for c in "*$?#"
        ):
            raise ValueError(f"prefix {self.prefix!r}: expected a plain key expression such as {DEFAULT_PREFIX}")
        if not 1 <= self.workers <= 64:
            raise ValueError(f"workers: expected 1..64, got {self.workers}")
        if not 0 <= self.queue_size <= 10_000:
            raise ValueError(f"queue_size: expected 0..10000, got {self.queue_size}")
        if not self.time_limit_s > 0:
            raise ValueError(f"time_limit_s: must be > 0, got {self.time_limit_s}")
        if not 0 <= self.worker_max_rss_mb < float("inf"):
            raise ValueError(f"worker_max_rss_mb: expected >= 0 MB (0: no memory budget), got {self.worker_max_rss_mb}")
        if self.worker_max_requests < 0:
            raise ValueError(f"worker_max_requests: expected >= 0 (0: no request budget), got {self.worker_max_requests}")
        if self.cache_entries < 0 or self.cache_mb < 0:
            raise ValueError("cache_entries and cache_mb must be >= 0")
        if self.instance is not None:
            from service.protocol import validate_instance_id

            validate_instance_id(self.instance)
        if ":" not in self.planner_factory:
            raise ValueError(f"planner_factory {self.planner_factory!r}: expected 'module:callable'")


def _resolve_dictionary_file(conf: Any, base: Path) -> None:
    try:
        raw = conf.get_json("transport/auth/usrpwd/dictionary_file")
    except Exception:  # no such key in this configuration
        return
    value = json.loads(raw) if raw else None
    if isinstance(value, str) and value and not os.path.isabs(value):
        conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str((base / value).resolve())))


def _base_config(path: str | None, mode: str) -> Any:
    import zenoh

    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"zenoh configuration {path}: no such file")
        conf = zenoh.Config.from_file(str(p))
        _resolve_dictionary_file(conf, p.resolve().parent)
        return conf
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def server_session_config(path: str | None = None, listen: list[str] | None = None,
                          connect: list[str] | None = None) -> Any:
    """The zenoh configuration of the service.

    Parameters
    ----------
    path
        A zenoh JSON5 configuration file, or None for the contract's default session (peer,
        listening on ``tcp/127.0.0.1:7447``, multicast scouting off).
    listen
        Listen endpoints that replace the configuration's.
    connect
        Endpoints to connect to (a router), added to the configuration's. Without ``path``
        and ``listen`` the session is then a zenoh *client* of the router: it listens
        nowhere and everything goes through the router. (Peers connected only to a router do
        not see each other: zenoh expects peers to mesh, and the router does not route
        between them; with ``listen`` too, the instance is a peer that meshes with the
        others through the endpoints it listens on.)
    """
    router_client = bool(connect) and listen is None and path is None
    conf = _base_config(path, "client" if router_client else "peer")
    if listen is not None:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    elif path is None and not router_client:
        conf.insert_json5("listen/endpoints", json.dumps([DEFAULT_ENDPOINT]))
    if connect:
        _add_endpoints(conf, "connect/endpoints", connect)
    return conf


def _add_endpoints(conf: Any, key: str, endpoints: list[str]) -> None:
    try:
        present = json.loads(conf.get_json(key)) or []
    except Exception:  # no such key in this configuration
        present = []
    if isinstance(present, dict):  # (per-mode endpoints: keep the file's as they are)
        present = []
    conf.insert_json5(key, json.dumps([*present, *[e for e in endpoints if e not in present]]))


def router_session_config(path: str | None = None, listen: list[str] | None = None,
                          connect: list[str] | None = None) -> Any:
    """The zenoh configuration of ``centaurob router``: router mode, multicast scouting off,
    listening on ``listen`` (default :data:`DEFAULT_ROUTER_ENDPOINT`), connected to the
    other routers in ``connect`` (routers do not find each other by themselves)."""
    conf = _base_config(path, "router")
    if path is not None:
        conf.insert_json5("mode", json.dumps("router"))
    if listen is not None:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    elif path is None:
        conf.insert_json5("listen/endpoints", json.dumps([DEFAULT_ROUTER_ENDPOINT]))
    if connect:
        _add_endpoints(conf, "connect/endpoints", connect)
    return conf


def client_session_config(connect: list[str] | None = None, path: str | None = None,
                          user: str | None = None, password: str | None = None,
                          open_timeout_s: float | None = None) -> Any:
    """The zenoh configuration of a client.

    Parameters
    ----------
    connect
        Endpoints of the service; ``tcp/127.0.0.1:7447`` when None and no file is given.
    path
        A zenoh JSON5 configuration file (e.g. ``service/zenoh-operator.json5`` with the
        operator's credentials); client mode, multicast scouting off when None.
    user, password
        Credentials for zenoh user/password authentication (override the file's).
    open_timeout_s
        Longest wait for a connection's handshake [s] (zenoh's default: 10 s; an endpoint
        that accepts the connection but does not speak zenoh holds the client that long);
        a shorter value in the file is kept.
    """
    conf = _base_config(path, "client")
    if open_timeout_s is not None:  # (only shorter than the file's, or zenoh's default)
        configured = json.loads(conf.get_json("transport/unicast/open_timeout"))
        wanted = max(1, int(1000 * open_timeout_s))
        if not isinstance(configured, int) or wanted < configured:
            conf.insert_json5("transport/unicast/open_timeout", json.dumps(wanted))
    if connect is not None:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    elif path is None:
        conf.insert_json5("connect/endpoints", json.dumps([DEFAULT_ENDPOINT]))
    if user is not None or password is not None:
        conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": user or "", "password": password or ""}))
    return conf
