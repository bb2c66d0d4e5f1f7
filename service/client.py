"""A client of the planner service (what ``centaurob request`` uses).

>>> with PlannerClient(connect=["tcp/127.0.0.1:7447"]) as client:      # doctest: +SKIP
...     plan = client.step({"kind": "straight", "length": 0.5, "id": "s1"}, timeout=120)
...     client.health()["status"]
'ok'

An error reply raises :class:`ServiceError` carrying the ``centaurob.error/1`` fields; no
reply within the timeout (or no service at all) raises :class:`NoReply`.
"""

from __future__ import annotations

import json
from typing import Any

from service.config import DEFAULT_PREFIX, client_session_config
from service.protocol import Keys

__all__ = ["PlannerClient", "ServiceError", "NoReply"]


class ServiceError(Exception):
    """An error reply (``centaurob.error/1``): ``code``, ``message``, ``details``, ``id``."""

    def __init__(self, code: str, message: str, details: dict[str, Any] | None = None,
                 request_id: str | None = None) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message
        self.details = details or {}
        self.id = request_id

    @classmethod
    def from_payload(cls, payload: bytes) -> ServiceError:
        try:
            err = json.loads(payload)
        except ValueError:
            err = None
        if not isinstance(err, dict) or "code" not in err:
            text = payload.decode("utf-8", "replace")[:200]
            if text.strip().lower() == "timeout":
                return NoReply("no reply within the timeout")
            return cls("internal", f"unreadable error reply: {text!r}")
        return cls(str(err["code"]), str(err.get("message", "")), err.get("details") or {}, err.get("id"))


class NoReply(ServiceError):
    """No reply: nobody serves the key, the service is unreachable, or it did not answer in time."""

    def __init__(self, message: str) -> None:
        super().__init__("no_reply", message)


class ClientConfigError(ValueError):
    """The client's zenoh configuration (``--connect``, ``--zenoh-config``) is not valid."""


class PlannerClient:
    """A zenoh session to one planner service.

    Parameters
    ----------
    connect
        Endpoints of the service (default ``tcp/127.0.0.1:7447``).
    config
        A zenoh JSON5 configuration file for the client (e.g. with credentials).
    prefix
        The service's key prefix.
    user, password
        zenoh user/password credentials, overriding the file's.
    open_timeout_s
        Longest wait for the connection's handshake [s] (None: zenoh's 10 s).
    """

    def __init__(self, connect: list[str] | None = None, config: str | None = None, prefix: str = DEFAULT_PREFIX,
                 user: str | None = None, password: str | None = None, open_timeout_s: float | None = None) -> None:
        import zenoh

        zenoh.init_log_from_env_or("off")
        self.keys = Keys(prefix)
        try:
            conf = client_session_config(connect, config, user, password, open_timeout_s)
        except FileNotFoundError:
            raise ClientConfigError(f"zenoh configuration {config}: no such file") from None
        except Exception as exc:  # zenoh.ZError: a malformed endpoint or configuration file
            what = f"configuration {config}" if config else f"endpoints {', '.join(connect or [])}"
            raise ClientConfigError(f"zenoh {what}: {str(exc).strip()}") from None
        try:
            self.session = zenoh.open(conf)
        except Exception as exc:  # zenoh.ZError: nothing listening, or authentication refused
            where = ", ".join(connect or []) or "the configured endpoints"
            raise NoReply(f"cannot connect to {where}: {str(exc).strip()}") from None

    def __enter__(self) -> PlannerClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.session.close()

    def call(self, key: str, payload: bytes | str | None, timeout: float) -> bytes:
        """Send one query; the first reply's payload, or raise ServiceError / NoReply."""
        import zenoh

        data = payload.encode() if isinstance(payload, str) else payload
        replies = self.session.get(key, payload=data, encoding=zenoh.Encoding.APPLICATION_JSON, timeout=timeout)
        for reply in replies:
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
            raise ServiceError.from_payload(reply.err.payload.to_bytes())
        raise NoReply(f"no reply on {key} (no service there, or it was refused access)")

    def step(self, request: dict[str, Any] | str | bytes, timeout: float = 300.0) -> dict[str, Any]:
        """Plan one step; the plan (``centaurob.plan/1``)."""
        return json.loads(self.call(self.keys.step, _payload(request), timeout))

    def gait(self, gait: dict[str, Any] | str | bytes, timeout: float = 600.0) -> dict[str, Any]:
        """Plan a gait ``{"steps": [...], ...}``; one plan for the whole sequence."""
        return json.loads(self.call(self.keys.gait, _payload(gait), timeout))

    def health(self, timeout: float = 5.0) -> dict[str, Any]:
        """The service's health report."""
        return json.loads(self.call(self.keys.health, None, timeout))

    def alive(self, timeout: float = 2.0) -> list[str]:
        """Instance ids of the services whose liveliness token is present."""
        out = []
        for reply in self.session.liveliness().get(self.keys.alive_all, timeout=timeout):
            if reply.ok is not None:
                out.append(str(reply.ok.key_expr).rsplit("/", 1)[-1])
        return out


def _payload(obj: dict[str, Any] | str | bytes) -> bytes:
    if isinstance(obj, bytes):
        return obj
    if isinstance(obj, str):
        return obj.encode()
    return json.dumps(obj).encode()
