"""The leader's handling of the shared ``step`` and ``gait`` keys: one instance plans each query.

The elected instance (:mod:`service.election`) receives every query on ``<prefix>/step`` and
``<prefix>/gait`` and sends it to one instance, itself included, on that instance's own key
(``<prefix>/@<instance>/step``), then relays the answer to the caller on the shared key. The
choice:

1. *affinity*: a request identical to one forwarded before (the payload without its id) goes
   to the instance it was sent to, if that is alive and, unless the earlier one is still being
   planned there (joining it costs nothing), not much busier than the least loaded one: there
   it joins the solve already running, or the plan cache answers;
2. otherwise the least loaded instance: requests outstanding per worker, counting the
   forwards this leader has outstanding there and the instance's own health report (refreshed
   every ``refresh_s``: it sees requests sent to the instance's key directly); ties at random.

Should the chosen instance's token vanish before it answers (killed, its link cut) or answer
``busy`` because it is shutting down, the request goes to the next instance, the dead one
excluded, up to ``attempts`` times; the caller gets one answer. A plain ``busy`` (its queue
full) tries the other instances once each before it is relayed.
"""

from __future__ import annotations

import json
import random
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from planner.errors import ErrorCode
from service.logs import JsonLog
from service.protocol import RETRY_ATTACHMENT, Keys, error_payload
from service.routing import Answer, InstanceDirectory, ask_instance

__all__ = ["Forwarder", "affinity_key"]


def affinity_key(op: str, raw: bytes) -> str | None:
    """The payload without its ``id`` as canonical JSON (None if it is not a JSON object:
    the instance it goes to will say what is wrong with it)."""
    try:
        obj = json.loads(raw)
    except (ValueError, RecursionError):
        return None
    if not isinstance(obj, dict):
        return None
    obj.pop("id", None)
    try:
        return op + ":" + json.dumps(obj, sort_keys=True, separators=(",", ":"))
    except (TypeError, ValueError):
        return None


class Forwarder:
    """Sends shared-key queries to instances and relays their answers.

    Parameters
    ----------
    session
        The leader's zenoh session.
    keys
        The service's keys.
    directory
        The live instances.
    instance_id
        The leader's own id.
    handle_local
        ``handle_local(op, query)``: plan the query here (the service's own handling).
    local_load
        This instance's requests per worker (running and waiting).
    local_holds
        ``local_holds(op, raw)``: whether this instance holds the request (``"pending"``,
        ``"cached"`` or None; :meth:`service.server.PlannerService.holds`).
    log
        Where ``reroute`` and ``instance`` events go.
    timeout_s
        Longest wait for an instance's answer [s].
    attempts
        Tries of a request beyond one per live instance (when instances vanish meanwhile).
    refresh_s
        How often the leader asks the other instances for their health [s].
    max_threads
        Forwards waiting for their answers at once (one thread each; more wait their turn).
    """

    def __init__(self, session: Any, keys: Keys, directory: InstanceDirectory, instance_id: str,
                 handle_local: Callable[[str, Any], None], local_load: Callable[[], float],
                 local_holds: Callable[[str, bytes], str | None], log: JsonLog,
                 timeout_s: float, attempts: int = 4, refresh_s: float = 0.5, max_threads: int = 256) -> None:
        self.session = session
        self.keys = keys
        self.directory = directory
        self.id = instance_id
        self.handle_local = handle_local
        self.local_load = local_load
        self.local_holds = local_holds
        self.log = log
        self.timeout_s = timeout_s
        self.attempts = attempts
        self.refresh_s = refresh_s
        self._lock = threading.Lock()
        self._outstanding: dict[str, int] = {}
        self._reports: dict[str, dict[str, Any]] = {}  # instance -> its last health report
        self._affinity: OrderedDict[str, str] = OrderedDict()
        self._in_flight: dict[tuple[str, str], int] = {}  # (affinity, instance) -> forwards there
        self._pool = ThreadPoolExecutor(max_threads, thread_name_prefix="forward")
        self._stopping = threading.Event()
        self._refresher = threading.Thread(target=self._refresh, name="forward-health", daemon=True)
        self.forwarded = 0
        self.rerouted = 0
        #: whether this instance leads (the server sets it): only the leader asks for the
        #: others' health, so that N instances do not ask each other N x N times a second
        self.active = False

    def start(self) -> None:
        self._refresher.start()

    # ------------------------------------------------------------------ choice
    def _load(self, instance: str) -> float:
        if instance == self.id:
            return self.local_load()
        report = self._reports.get(instance) or {}
        load = report.get("load") or {}
        workers = max(1, int(load.get("workers") or 1))
        reported = int(load.get("busy_workers") or 0) + int(load.get("queued") or 0)
        return max(self._outstanding.get(instance, 0), reported) / workers

    def _usable(self, instance: str) -> bool:
        status = (self._reports.get(instance) or {}).get("status", "ok")
        return instance == self.id or status in ("ok", "busy")

    def pick(self, affinity: str | None, exclude: set[str] | frozenset[str] = frozenset(),
             prefer: str | None = None) -> str | None:
        """The instance for a request (None when none is alive), recorded for the request's
        affinity and, when not this one, counted as outstanding there (the forward that uses
        it counts it down)."""
        alive = [i for i in self.directory.alive() if i not in exclude]
        if self.id not in exclude and self.id not in alive:
            alive.append(self.id)  # (its own token may trail its own view)
        candidates = [i for i in alive if self._usable(i)] or alive
        if not candidates:
            return None
        with self._lock:  # (choice and its record at once: identical requests racing agree)
            loads = {i: self._load(i) for i in candidates}
            best = min(loads.values())
            sticky = self._affinity.get(affinity) if affinity is not None else None
            # joining a solve in flight costs nothing, whatever the instance's load
            joining = sticky is not None and self._in_flight.get((affinity, sticky), 0) > 0
            if prefer in loads:
                chosen = prefer
            elif sticky in loads and (joining or loads[sticky] <= best + 1.0):
                chosen = sticky
            else:
                chosen = random.choice([i for i, v in loads.items() if v == best])
            self._remember(affinity, chosen)
            if chosen != self.id:
                self._outstanding[chosen] = self._outstanding.get(chosen, 0) + 1
                if affinity is not None:
                    self._in_flight[(affinity, chosen)] = self._in_flight.get((affinity, chosen), 0) + 1
            return chosen

    def _remember(self, affinity: str | None, instance: str) -> None:
        """(Under the lock.)"""
        if affinity is None:
            return
        self._affinity[affinity] = instance
        self._affinity.move_to_end(affinity)
        while len(self._affinity) > 4096:
            self._affinity.popitem(last=False)

    def _refresh(self) -> None:
        """Every ``refresh_s``: each other instance's health report (in parallel)."""
        while not self._stopping.wait(self.refresh_s):
            if not self.active:
                continue
            others = [i for i in self.directory.alive() if i != self.id]
            for instance in list(self._reports):
                if instance not in others:
                    self._reports.pop(instance, None)
            for instance in others:
                def on_reply(reply: Any, instance: str = instance) -> None:
                    if reply.ok is not None:
                        try:
                            self._reports[instance] = json.loads(reply.ok.payload.to_bytes())
                        except ValueError:
                            pass
                try:
                    self.session.get(self.keys.instance(instance).health, on_reply, timeout=self.refresh_s)
                except Exception:  # the session is closing
                    return

    # ------------------------------------------------------------------ forwarding
    def dispatch(self, op: str, query: Any) -> None:
        """Handle one query of the shared ``op`` key (from its receiver thread: quick)."""
        raw = query.payload.to_bytes() if query.payload is not None else b""
        affinity = affinity_key(op, raw)
        attachment = query.attachment.to_bytes() if query.attachment is not None else b""
        if attachment == RETRY_ATTACHMENT:  # (the probe takes a round trip: not on this thread)
            self._pool.submit(self._retry, op, query, raw, affinity)
            return
        target = self.pick(affinity)
        if target is None or target == self.id:
            self.handle_local(op, query)
            return
        self._pool.submit(self._forward, op, query, raw, affinity, target)

    def _retry(self, op: str, query: Any, raw: bytes, affinity: str | None) -> None:
        """A request sent again (its first query ended without a reply, e.g. the leader before
        this one died after forwarding it): to the instance that already plans it, if any,
        so that it is not planned twice."""
        try:
            holder = self.holder(op, raw)
            target = self.pick(affinity, prefer=holder)
            if holder is not None:
                self.log.event("retry", instance=self.id, holder=holder)
            if target is None or target == self.id:
                self.handle_local(op, query)
                return
        except Exception as exc:
            self.log.event("error", where="retry", error=f"{type(exc).__name__}: {exc}")
            self.handle_local(op, query)
            return
        self._forward(op, query, raw, affinity, target)

    def holder(self, op: str, raw: bytes, timeout: float = 0.5) -> str | None:
        """The instance that holds the request (planning it first, then having its answer
        cached; asked all at once, ``timeout`` [s] at most), or None."""
        found: dict[str, str] = {}
        local = self.local_holds(op, raw)
        if local is not None:
            found[self.id] = local
        asks = [(i, self.session.get(self.keys.instance(i).has(op), payload=raw, timeout=timeout))
                for i in self.directory.alive() if i != self.id]
        for instance, replies in asks:
            for reply in replies:
                if reply.ok is not None:
                    try:
                        holds = json.loads(reply.ok.payload.to_bytes()).get("holds")
                    except (ValueError, AttributeError):
                        holds = None
                    if holds in ("pending", "cached"):
                        found[instance] = holds
        for kind in ("pending", "cached"):
            for instance, holds in sorted(found.items()):
                if holds == kind:
                    return instance
        return None

    def _forward(self, op: str, query: Any, raw: bytes, affinity: str | None, target: str) -> None:
        tried: set[str] = set()
        busy: Answer | None = None
        try:
            for attempt in range(self.attempts + len(self.directory.alive())):
                try:  # (pick counted it as outstanding there)
                    result = ask_instance(self.session, self.directory, target, self.keys.instance(target).op(op),
                                          raw, self.timeout_s)
                finally:
                    with self._lock:
                        self._outstanding[target] = self._outstanding.get(target, 1) - 1
                        if affinity is not None:
                            left = self._in_flight.pop((affinity, target), 1) - 1
                            if left > 0:
                                self._in_flight[(affinity, target)] = left
                tried.add(target)
                if isinstance(result, Answer):
                    code = None if result.ok else _error_code(result.payload)
                    if code == ErrorCode.BUSY:
                        busy = result
                        reason = _error_reason(result.payload)
                        if reason == "shutdown":
                            self._note_reroute(target, "shutdown", attempt)
                        nxt = self.pick(affinity, exclude=tried)
                        if nxt is None:
                            self._relay(op, query, result)
                            return
                        target = nxt
                        if target == self.id:
                            self.handle_local(op, query)
                            return
                        continue
                    self._relay(op, query, result)
                    return
                if result is None:
                    self._relay(op, query, Answer(False, error_payload(
                        ErrorCode.TIMEOUT, f"instance {target} did not answer within {self.timeout_s:g} s", None,
                        {"instance": target})))
                    return
                self._note_reroute(target, "lost", attempt)  # LOST: its token vanished
                nxt = self.pick(affinity, exclude=tried)
                if nxt is None:
                    break
                target = nxt
                if target == self.id:
                    self.handle_local(op, query)
                    return
            if busy is not None:
                self._relay(op, query, busy)
            else:
                self._relay(op, query, Answer(False, error_payload(
                    ErrorCode.BUSY, "every planner instance that was given the request went away; try again", None,
                    {"reason": "no instance", "tried": sorted(tried)})))
        except Exception as exc:  # a bug here must not leave the caller without an answer
            self.log.event("error", where="forward", error=f"{type(exc).__name__}: {exc}")
            self._relay(op, query, Answer(False, error_payload(
                ErrorCode.INTERNAL, f"forwarding failed: {type(exc).__name__}: {exc}")))

    def _note_reroute(self, target: str, why: str, attempt: int) -> None:
        with self._lock:
            self.rerouted += 1
        self.log.event("reroute", instance=self.id, lost=target, reason=why, attempt=attempt + 1)

    def _relay(self, op: str, query: Any, answer: Answer) -> None:
        import zenoh

        try:
            if answer.ok:
                query.reply(self.keys.step if op == "step" else self.keys.gait, answer.payload, encoding=zenoh.Encoding.APPLICATION_JSON)
                with self._lock:
                    self.forwarded += 1
            else:
                query.reply_err(answer.payload, encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception as exc:  # the caller went away
            self.log.event("reply_failed", where="forward", error=f"{type(exc).__name__}: {exc}")
        finally:
            query.drop()

    def stop(self, grace_s: float) -> None:
        """Let forwards in flight finish for up to ``grace_s`` [s]."""
        self._stopping.set()
        end = time.monotonic() + grace_s
        self._pool.shutdown(wait=False)
        while time.monotonic() < end and any(self._outstanding.values()):
            time.sleep(0.05)


def _error_code(payload: bytes) -> str | None:
    try:
        return str(json.loads(payload).get("code"))
    except (ValueError, AttributeError):
        return None


def _error_reason(payload: bytes) -> str | None:
    try:
        return (json.loads(payload).get("details") or {}).get("reason")
    except (ValueError, AttributeError):
        return None
