"""Which planner instances are alive, and one query to one of them that notices its death.

:class:`InstanceDirectory` follows the liveliness tokens ``<prefix>/alive/<instance>``
(a liveliness subscriber with history: the tokens present when it starts, then every
appearance and disappearance as zenoh delivers them, milliseconds after an instance's session
opens or its link closes). :func:`ask_instance` sends one query to an instance's own key and
waits for the first reply, the end of the query without a reply, or the instance's token
vanishing, whichever comes first: a caller that learns the instance is gone re-sends the
request elsewhere (the forwarding leader, :mod:`service.forwarder`; the client,
:mod:`service.client`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from service.protocol import Keys

__all__ = ["InstanceDirectory", "Answer", "ask_instance", "LOST"]


class InstanceDirectory:
    """The instances whose liveliness token is present, kept up to date.

    Parameters
    ----------
    session
        An open zenoh session.
    keys
        The service's keys (the token prefix).
    """

    def __init__(self, session: Any, keys: Keys) -> None:
        self.keys = keys
        self._lock = threading.Condition()
        self._alive: dict[str, float] = {}  # instance -> when its token was seen [monotonic s]
        self._gone: dict[str, float] = {}  # instance -> when its token vanished
        self._listeners: list[Callable[[str, bool], None]] = []
        self.changes = 0
        self._subscriber = session.liveliness().declare_subscriber(keys.alive_all, self._on_sample, history=True)

    def _on_sample(self, sample: Any) -> None:
        import zenoh

        instance = self.keys.instance_of(str(sample.key_expr))
        present = sample.kind == zenoh.SampleKind.PUT
        now = time.monotonic()
        with self._lock:
            if present:
                self._alive[instance] = now
                self._gone.pop(instance, None)
            else:
                self._alive.pop(instance, None)
                self._gone[instance] = now
            self.changes += 1
            listeners = list(self._listeners)
            self._lock.notify_all()
        for listener in listeners:
            try:
                listener(instance, present)
            except Exception:  # a listener's bug must not stop zenoh's callback thread
                pass

    def add_listener(self, listener: Callable[[str, bool], None]) -> None:
        """Call ``listener(instance, present)`` on every appearance and disappearance."""
        with self._lock:
            self._listeners.append(listener)

    def remove_listener(self, listener: Callable[[str, bool], None]) -> None:
        with self._lock:
            if listener in self._listeners:
                self._listeners.remove(listener)

    def alive(self) -> list[str]:
        """The live instances, sorted."""
        with self._lock:
            return sorted(self._alive)

    def is_alive(self, instance: str) -> bool:
        with self._lock:
            return instance in self._alive

    def wait_gone(self, instance: str, timeout: float) -> bool:
        """Wait up to ``timeout`` for ``instance``'s token to vanish; whether it has."""
        end = time.monotonic() + timeout
        with self._lock:
            while instance in self._alive:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._lock.wait(left)
            return True

    def wait_alive(self, timeout: float, changes_after: int | None = None) -> list[str]:
        """Wait up to ``timeout`` until an instance is alive (and, with ``changes_after``,
        until the directory has changed since that count); the live instances."""
        end = time.monotonic() + timeout
        with self._lock:
            while not self._alive or (changes_after is not None and self.changes <= changes_after):
                left = end - time.monotonic()
                if left <= 0:
                    break
                self._lock.wait(left)
            return sorted(self._alive)

    def close(self) -> None:
        try:
            self._subscriber.undeclare()
        except Exception:  # the session is already closed
            pass


@dataclass
class Answer:
    """The first reply to a query: ``ok`` (a plan or report) or not (an error reply), its
    payload and encoding."""

    ok: bool
    payload: bytes


#: :func:`ask_instance`'s result when the instance's token vanished before it answered
LOST = "lost"


def ask_instance(session: Any, directory: InstanceDirectory, instance: str, key: str, payload: bytes | None,
                 timeout: float, attachment: bytes | None = None, settle_s: float = 1.0) -> Answer | str | None:
    """Send one query on ``key`` (an instance's own key) and wait.

    Returns the first reply as an :class:`Answer`, :data:`LOST` when ``instance``'s token
    vanished before a reply came (also when the query ended without a reply and the token
    vanished within ``settle_s`` after: zenoh ends a query whose target's link closed, and the
    token's disappearance may arrive a moment later), or None when the query ended (or timed
    out) without a reply while the instance stayed alive.
    """
    import zenoh

    done = threading.Event()
    box: dict[str, Any] = {}

    def on_reply(reply: Any) -> None:
        if "answer" in box:
            return
        if reply.ok is not None:
            box["answer"] = Answer(True, reply.ok.payload.to_bytes())
        else:
            box["answer"] = Answer(False, reply.err.payload.to_bytes())
        done.set()

    def on_gone(gone: str, present: bool) -> None:
        if gone == instance and not present:
            done.set()

    directory.add_listener(on_gone)
    try:
        if not directory.is_alive(instance):
            return LOST
        session.get(key, zenoh.handlers.Callback(on_reply, done.set), payload=payload,
                    encoding=zenoh.Encoding.APPLICATION_JSON, timeout=timeout, attachment=attachment)
        done.wait(timeout + 1.0)
        if "answer" in box:
            return box["answer"]
        if directory.wait_gone(instance, settle_s):
            return LOST
        return None
    finally:
        directory.remove_listener(on_gone)
