"""A fanned-out gait's windows sent to other instances on the same prefix (issue 23).

:class:`service.fanout.GaitFanout` plans a gait's windows at once and joins them. With other
instances alive (:class:`service.routing.InstanceDirectory`), the instance that received the
gait spreads the windows over its own workers and theirs:

1. it asks every other live instance for its health (``<prefix>/@<instance>/health``, in
   parallel, :data:`HEALTH_TIMEOUT_S` at most) and takes those that answer ``ok`` and run the
   same model (its ``sha256``);
2. :func:`assign` gives each window, in order, to the instance where it would start soonest
   (the fewest rounds of its workers ahead of it, counting the windows already given to
   it), this one on a tie (nothing to send);
3. a window for another instance is sent to its own key ``<prefix>/@<instance>/window``
   (:func:`window_request`); that instance validates it (:func:`read_window_request`), plans
   it on its pool as any request, with its time limit and admission, and answers the
   segments in the wire format of :mod:`service.wire` (JSON: nothing a peer sends is
   unpickled);
4. the join, and its dense check of the whole gait, runs here.

Each window is planned by exactly one instance. Should the instance a window went to vanish
before it answers (its liveliness token gone, :func:`service.routing.ask_instance`), answer
``busy`` (queue full, shutting down), refuse the window (``invalid_request``: another model),
or not answer at all, the window is planned here instead: the gait still gets one answer, and
nothing is planned twice but a window whose instance died while planning it.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from planner.errors import ErrorCode
from service.protocol import Keys, dumps
from service.routing import LOST, Answer, InstanceDirectory, ask_instance

__all__ = ["Capacity", "assign", "window_request", "read_window_request", "RemoteWindows", "RemoteResult",
           "HEALTH_TIMEOUT_S"]

#: longest wait for the other instances' health before a gait's windows are assigned [s]
HEALTH_TIMEOUT_S = 0.3


@dataclass
class Capacity:
    """An instance's load when a gait is cut: ``busy`` requests (running and queued) on
    ``workers`` workers."""

    busy: int
    workers: int


def assign(n_windows: int, local: Capacity, remote: dict[str, Capacity]) -> list[str | None]:
    """The instance of each of ``n_windows`` windows (None: this one).

    In order, each window goes where it would start soonest: the instance with the fewest
    rounds of its workers ahead of it, ``ceil((busy + given + 1) / workers)`` counting the
    windows given to it so far; on a tie this instance (nothing to send), then the smaller
    load per worker, then the smaller id.

    >>> assign(3, Capacity(busy=0, workers=1), {"b2": Capacity(busy=0, workers=1)})
    [None, 'b2', None]
    """
    given: dict[str | None, int] = {None: 0, **{i: 0 for i in remote}}
    caps: dict[str | None, Capacity] = {None: local, **remote}
    out: list[str | None] = []

    def cost(i: str | None) -> tuple[int, int, float, str]:
        c, n = caps[i], given[i] + 1
        workers = max(1, c.workers)
        return -((c.busy + n) // -workers), 0 if i is None else 1, (c.busy + n) / workers, i or ""

    for _ in range(n_windows):
        best = min(caps, key=cost)
        given[best] += 1
        out.append(best)
    return out


def window_request(window: dict[str, Any], model_sha256: str, sender: str) -> bytes:
    """The payload of a ``window`` query: a window job (:meth:`service.fanout.Window.payload`),
    the sender's model and its instance id."""
    return dumps({"model_sha256": model_sha256, "from": sender, "window": window})


def read_window_request(raw: bytes, model: Any) -> dict[str, Any]:
    """The window job of a ``window`` query, validated: the model is this instance's, the
    steps are step requests (normalised again, :func:`planner.requests.normalize_step`: a peer
    is not trusted to have done it), ``first`` a step index, ``start`` 18 numbers or null.

    Raises
    ------
    planner.requests.InvalidRequest
        Naming the field.
    """
    from planner.requests import InvalidRequest, normalize_step, parse_payload

    obj = parse_payload(raw)
    if not isinstance(obj, dict) or set(obj) != {"model_sha256", "from", "window"}:
        raise InvalidRequest("payload", "expected {model_sha256, from, window}")
    if obj["model_sha256"] != model.sha256:
        raise InvalidRequest("model_sha256", f"the window is for model {str(obj['model_sha256'])[:12]}..., "
                                             f"this instance runs {model.sha256[:12]}...")
    w = obj["window"]
    if not isinstance(w, dict) or set(w) != {"first", "steps", "rate_hz", "start"}:
        raise InvalidRequest("window", "expected {first, steps, rate_hz, start}")
    if type(w["first"]) is not int or not 0 <= w["first"] < 10_000:
        raise InvalidRequest("window.first", f"expected a step index, got {w['first']!r}")
    if not isinstance(w["steps"], list) or not w["steps"]:
        raise InvalidRequest("window.steps", "expected a non-empty list of step requests")
    steps = [normalize_step(step, model) for step in w["steps"]]
    rate = w["rate_hz"]
    if any(s["rate_hz"] != rate for s in steps):
        raise InvalidRequest("window.rate_hz", f"{rate!r} differs from its steps' rate")
    start = w["start"]
    if start is not None and not (isinstance(start, list) and len(start) == 18 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in start)):
        raise InvalidRequest("window.start", "expected 18 coordinates (hip, foot 1, foot 2: p [m], rpy [rad])")
    for k, s in enumerate(steps):
        s.pop("id", None)
        if w["first"] + k > 0:
            s.pop("start", None)  # (only the gait's first step gives one)
    return {"first": w["first"], "steps": steps, "rate_hz": float(rate), "start": start}


@dataclass
class RemoteResult:
    """How a window sent to another instance ended: ``blob`` (its encoded segments), an error
    (``code``, ``message``, ``details``), or ``lost`` (gone, no answer: plan it here);
    ``wall_s`` from the send to the answer [s]."""

    instance: str
    wall_s: float
    blob: bytes | None = None
    code: str = ""
    message: str = ""
    details: dict[str, Any] | None = None
    lost: bool = False


class RemoteWindows:
    """Sends windows to other instances and reports how each ended.

    Parameters
    ----------
    session
        This instance's zenoh session.
    keys
        The service's keys.
    directory
        The live instances.
    instance_id
        This instance's id (never sent to itself).
    model_sha256
        The model the windows are planned on: instances on another one are left out.
    timeout_s
        Longest wait for a window's answer [s] (the service's time limit and queue).
    """

    def __init__(self, session: Any, keys: Keys, directory: InstanceDirectory, instance_id: str, model_sha256: str,
                 timeout_s: float) -> None:
        self.session, self.keys, self.directory = session, keys, directory
        self.id, self.model_sha256, self.timeout_s = instance_id, model_sha256, timeout_s

    def others(self) -> list[str]:
        """The other live instances."""
        return [i for i in self.directory.alive() if i != self.id]

    def capacities(self, timeout: float = HEALTH_TIMEOUT_S) -> dict[str, Capacity]:
        """The other live instances that answer their health within ``timeout``, are ``ok``
        and run this model: their load."""
        import zenoh

        others = self.others()
        if not others:
            return {}
        out: dict[str, Capacity] = {}
        lock, done = threading.Lock(), threading.Semaphore(0)
        for instance in others:
            def on_reply(reply: Any, instance: str = instance) -> None:
                try:
                    report = json.loads(reply.ok.payload.to_bytes()) if reply.ok is not None else {}
                    load = report.get("load") or {}
                    if report.get("status") == "ok" and (report.get("model") or {}).get("sha256") == self.model_sha256:
                        with lock:
                            out[instance] = Capacity(int(load.get("busy_workers") or 0) + int(load.get("queued") or 0),
                                                     max(1, int(load.get("workers") or 1)))
                except (ValueError, TypeError, AttributeError):
                    pass  # (a report of another form: leave the instance out)

            try:
                self.session.get(self.keys.instance(instance).health,
                                 zenoh.handlers.Callback(on_reply, done.release), timeout=timeout)
            except Exception:  # the session is closing
                done.release()
        end = time.monotonic() + timeout + 0.2
        for _ in others:
            if not done.acquire(timeout=max(0.0, end - time.monotonic())):
                break
        with lock:
            return dict(out)

    def send(self, instance: str, window: dict[str, Any], on_done: Callable[[RemoteResult], None]) -> None:
        """Send ``window`` (a window job) to ``instance`` on a thread of its own; ``on_done``
        gets the :class:`RemoteResult`."""
        payload = window_request(window, self.model_sha256, self.id)
        key = self.keys.instance(instance).op("window")

        def run() -> None:
            t0 = time.monotonic()
            try:
                answer = ask_instance(self.session, self.directory, instance, key, payload, self.timeout_s)
            except Exception as exc:  # (the session closing under it)
                answer = None
                message = f"{type(exc).__name__}: {exc}"
            else:
                message = "no answer"
            wall = time.monotonic() - t0
            if answer == LOST or answer is None:
                result = RemoteResult(instance, wall, lost=True, message="gone" if answer == LOST else message)
            elif isinstance(answer, Answer) and answer.ok:
                result = RemoteResult(instance, wall, blob=answer.payload)
            else:
                result = _error_result(instance, wall, answer.payload if isinstance(answer, Answer) else b"")
            on_done(result)

        threading.Thread(target=run, name=f"window-{instance}", daemon=True).start()


def _error_result(instance: str, wall: float, payload: bytes) -> RemoteResult:
    """An error reply as a result; one to plan here when the other instance could not take
    the window (``busy``, ``invalid_request``: another model or version) or it is unreadable."""
    try:
        err = json.loads(payload)
        code, message, details = str(err["code"]), str(err.get("message", "")), err.get("details") or {}
    except (ValueError, KeyError, TypeError):
        return RemoteResult(instance, wall, lost=True, message="an unreadable error reply")
    if code in (ErrorCode.BUSY, ErrorCode.INVALID_REQUEST):
        return RemoteResult(instance, wall, lost=True, code=code, message=message)
    return RemoteResult(instance, wall, code=code, message=message, details=details if isinstance(details, dict) else {})
