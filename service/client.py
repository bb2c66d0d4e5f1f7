"""A client of the planner service (what ``centaurob request`` uses).

With a service running (``centaurob serve``)::

    with PlannerClient(connect=["tcp/127.0.0.1:7447"]) as client:
        plan = client.step({"kind": "straight", "length": 0.5, "id": "s1"}, timeout=120)
        client.health()["status"]  # 'ok'

An error reply raises :class:`ServiceError` carrying the ``centaurob.error/1`` fields; no
reply within the timeout (or no service at all) raises :class:`NoReply`.

With several instances on one prefix, step and gait requests go to the shared keys, where the
elected leader sends each to one instance (:mod:`service.forwarder`). Should a query on them
end without any reply while instances are alive (the leader died in the middle of it, or the
shared keys were being handed over), the client sends the same request again, with the same
id, once the liveliness tokens show the change (at most ``retries`` times), marked as a retry
(:data:`service.protocol.RETRY_ATTACHMENT`): the new leader sends it to the instance that
already plans it, if one does. Planning is a function of the request, so the retry is
idempotent, and the caller gets one answer.
"""

from __future__ import annotations

import json
import time
from typing import Any

from planner.errors import ErrorCode
from service.config import DEFAULT_PREFIX, client_session_config
from service.protocol import RETRY_ATTACHMENT, Keys

__all__ = ["PlannerClient", "ServiceError", "NoReply"]


class ServiceError(Exception):
    """An error reply (``centaurob.error/1``): ``code``, ``message``, ``details``, ``id``."""

    def __init__(self, code: ErrorCode | str, message: str, details: dict[str, Any] | None = None,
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
            return cls(ErrorCode.INTERNAL, f"unreadable error reply: {text!r}")
        return cls(str(err["code"]), str(err.get("message", "")), err.get("details") or {}, err.get("id"))


class NoReply(ServiceError):
    """No reply: nobody serves the key, the service is unreachable, or it did not answer in time."""

    def __init__(self, message: str) -> None:
        super().__init__(ErrorCode.NO_REPLY, message)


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
        self._directory: Any = None
        self.retried = 0  #: requests sent again after a query ended without a reply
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
        if self._directory is not None:
            self._directory.close()
        self.session.close()

    @property
    def directory(self) -> Any:
        """The live instances (:class:`service.routing.InstanceDirectory`, made on first use)."""
        if self._directory is None:
            from service.routing import InstanceDirectory

            self._directory = InstanceDirectory(self.session, self.keys)
        return self._directory

    def _call_once(self, key: str, data: bytes | None, timeout: float, attachment: bytes | None = None) -> bytes | None:
        import zenoh

        replies = self.session.get(key, payload=data, encoding=zenoh.Encoding.APPLICATION_JSON, timeout=timeout,
                                   attachment=attachment)
        for reply in replies:
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
            raise ServiceError.from_payload(reply.err.payload.to_bytes())
        return None

    def call(self, key: str, payload: bytes | str | None, timeout: float, retries: int = 4) -> bytes:
        """Send one query; the first reply's payload, or raise ServiceError / NoReply.

        On the shared ``step`` and ``gait`` keys, a query that ends without a reply while
        instances are alive is sent again (module docstring), within ``timeout`` overall."""
        data = payload.encode() if isinstance(payload, str) else payload
        end = time.monotonic() + timeout
        shared = key in (self.keys.step, self.keys.gait)
        changes = self._directory.changes if self._directory is not None else 0
        for attempt in range(retries + 1):
            body = self._call_once(key, data, max(0.001, end - time.monotonic()),
                                   RETRY_ATTACHMENT if attempt > 0 else None)
            if body is not None:
                return body
            left = end - time.monotonic()
            if not shared or attempt == retries or left < 0.2:
                break
            # the leader gone mid-request, or the shared keys changing hands: wait for the
            # tokens to show it (the next leader declares them as soon as it sees them)
            if not self.directory.wait_alive(min(0.3, left)):
                break
            self.directory.wait_alive(min(1.0, left / 2), changes_after=changes)
            changes = self.directory.changes
            time.sleep(min(0.1, left / 4))
            self.retried += 1
        raise NoReply(f"no reply on {key} (no service there, or it was refused access)")

    def step(self, request: dict[str, Any] | str | bytes, timeout: float = 300.0) -> dict[str, Any]:
        """Plan one step; the plan (``centaurob.plan/1``)."""
        return json.loads(self.call(self.keys.step, _payload(request), timeout))

    def gait(self, gait: dict[str, Any] | str | bytes, timeout: float = 600.0) -> dict[str, Any]:
        """Plan a gait ``{"steps": [...], ...}``; one plan for the whole sequence."""
        return json.loads(self.call(self.keys.gait, _payload(gait), timeout))

    def health(self, timeout: float = 5.0, instance: str | None = None) -> dict[str, Any]:
        """The service's health report (of one instance, with ``instance``)."""
        key = self.keys.health if instance is None else self.keys.instance(instance).health
        return json.loads(self.call(key, None, timeout))

    def instances(self, timeout: float = 2.0) -> dict[str, dict[str, Any]]:
        """Every live instance's health report, by instance id (an instance that does not
        answer within ``timeout`` is left out)."""
        out: dict[str, dict[str, Any]] = {}
        pending = [(i, self.session.get(self.keys.instance(i).health, timeout=timeout)) for i in self.alive(timeout)]
        for instance, replies in pending:
            for reply in replies:
                if reply.ok is not None:
                    out[instance] = json.loads(reply.ok.payload.to_bytes())
        return out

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
