"""The planner service: queryables ``<prefix>/step``, ``/gait``, ``/health``, each instance's own
``<prefix>/@<instance>/step|gait|health`` and a liveliness token ``<prefix>/alive/<instance>``.

Several instances may serve one prefix. Each answers its own keys and the shared ``health``;
the shared ``step`` and ``gait`` are declared by one instance only, the elected leader
(:mod:`service.election`), which sends each of their queries to one instance, itself included,
and relays the answer (:mod:`service.forwarder`): no request is planned by two instances.

zenoh delivers the queries of a queryable on one thread, so each queryable is declared with a
channel (FIFO) handler and read by its own receiver thread, which only validates, looks in the
plan cache and hands the work to the :class:`service.workers.WorkerPool`; the answer is sent
from the runner thread that got it. Identical requests (equal once normalised, ids aside)
share one solve: a request identical to one waiting or running joins it, and a finished plan
answers later ones from the cache.

Answers: a plan with encoding ``application/json``, or a ``centaurob.error/1`` object with
``reply_err``: ``invalid_request`` (the field named, at once), ``busy`` (at once, when the
queue is full or the service stops), ``timeout``, ``infeasible`` or ``internal`` (the
planner raised something it should not have, or its process died; the service keeps serving).
"""

from __future__ import annotations

import json
import threading
import time
from typing import Any

from planner.errors import ErrorCode
from planner.model import RobotModel, load
from planner.requests import InvalidRequest, normalize_gait, normalize_step
from service.cache import CachedAnswer, PlanCache, cache_key
from service.compiling import BackgroundCompile
from service.config import DEFAULT_PLANNER, ServiceConfig, server_session_config
from service.election import Election
from service.fanout import GaitFanout
from service.fanout import preload as fanout_preload
from service.fanout import windows as fanout_windows
from service.fanout_instances import RemoteWindows, read_window_request
from service.health import health_report
from service.forwarder import Forwarder
from service.logs import JsonLog
from service.protocol import Keys, dumps, error_payload, render_plan
from service.queries import Pending, Waiter, default_instance_id, id_and_kind, reply_key
from service.routing import InstanceDirectory
from service.workers import Job, Outcome, WorkerPool

__all__ = ["PlannerService"]


class PlannerService:
    """One service instance.

    Parameters
    ----------
    config
        Settings (prefix, workers, queue, time limit, zenoh configuration, ...).
    log
        Log writer; one is made from ``config.log_file`` when None.
    """

    def __init__(self, config: ServiceConfig, log: JsonLog | None = None) -> None:
        config.validate()
        self.config = config
        self.log = log or JsonLog(config.log_file)
        self.model: RobotModel = load(config.model)
        self.keys = Keys(config.prefix)
        self.instance_id = config.instance or default_instance_id()
        self.own_keys = self.keys.instance(self.instance_id)
        self.cache = PlanCache(config.cache_entries, int(config.cache_mb * (1 << 20)))
        self.pool = WorkerPool(config.workers, config.queue_size, config.time_limit_s, config.model,
                               config.planner_factory, self.log, max_requests=config.worker_max_requests,
                               max_rss_mb=config.worker_max_rss_mb)
        self.state = "starting"
        self.served = 0
        self.errors = 0
        self.started_at = time.monotonic()
        self._lock = threading.Lock()
        self._pending: dict[str, Pending] = {}
        self._session: Any = None
        self._queryables: dict[str, Any] = {}
        self._threads: list[threading.Thread] = []
        self._token: Any = None
        self._stopped = threading.Event()
        self._compile: BackgroundCompile | None = None
        self._shared: dict[str, Any] = {}
        self.directory: InstanceDirectory | None = None
        self.election: Election | None = None
        self.forwarder: Forwarder | None = None
        self.remote_windows: RemoteWindows | None = None

    # ------------------------------------------------------------------ life cycle
    def start(self) -> None:
        """Start the workers, open the session, declare the queryables; the liveliness token
        follows once every worker has built its planner."""
        import zenoh

        zenoh.init_log_from_env_or("error")
        self.pool.start()
        self._session = zenoh.open(server_session_config(self.config.zenoh_config, self.config.listen,
                                                         self.config.connect))
        own = (("step", self.own_keys.step), ("gait", self.own_keys.gait), ("health", self.own_keys.health),
               ("health", self.keys.health),  # (health on the shared key too: answering it plans nothing)
               ("has-step", self.own_keys.has("step")), ("has-gait", self.own_keys.has("gait")),
               ("window", self.own_keys.window))  # (another instance's gait, fanned out)
        for name, key in own:
            self._queryables[key] = self._declare(name, key, self._receive)
        self.directory = InstanceDirectory(self._session, self.keys)
        self.directory.add_listener(self._instance_seen)
        self.forwarder = Forwarder(self._session, self.keys, self.directory, self.instance_id, self._handle,
                                   self._local_load, self.holds, self.log,
                                   timeout_s=self.config.time_limit_s * (self.config.queue_size + 2) + 10.0)
        self.remote_windows = (RemoteWindows(self._session, self.keys, self.directory, self.instance_id,
                                             self.model.sha256, self.forwarder.timeout_s)
                               if self.config.gait_fanout and self.config.fanout_instances else None)
        self.election = Election(self.directory, self.instance_id, self._take_shared_keys, self._drop_shared_keys,
                                 self.log)
        self.log.event("start", instance=self.instance_id, prefix=self.keys.prefix, workers=self.config.workers,
                       queue_size=self.config.queue_size, time_limit_s=self.config.time_limit_s,
                       worker_max_rss_mb=self.config.worker_max_rss_mb,
                       worker_max_requests=self.config.worker_max_requests,
                       model=self.model.name, planner=self.config.planner_factory)
        threading.Thread(target=self._become_ready, name="ready", daemon=True).start()

    def _declare(self, name: str, key: str, receive: Any) -> Any:
        """A queryable on ``key`` with a FIFO channel, read by its own thread ``receive``."""
        import zenoh

        queryable = self._session.declare_queryable(key, zenoh.handlers.FifoChannel(1024))
        thread = threading.Thread(target=receive, args=(name, queryable.handler), name=f"receive-{key}", daemon=True)
        thread.start()
        self._threads.append(thread)
        return queryable

    def _take_shared_keys(self) -> None:
        """Elected: declare the shared ``step`` and ``gait``."""
        for name, key in (("step", self.keys.step), ("gait", self.keys.gait)):
            self._shared[name] = self._declare(name, key, self._receive_shared)
        if self.forwarder is not None:
            self.forwarder.active = True

    def _drop_shared_keys(self) -> None:
        """No longer the leader (or stopping): withdraw the shared ``step`` and ``gait``."""
        shared, self._shared = self._shared, {}
        if self.forwarder is not None:
            self.forwarder.active = False
        for queryable in shared.values():
            try:
                queryable.undeclare()
            except Exception:  # the session is closing
                pass

    def _local_load(self) -> float:
        return (self.pool.in_flight + self.pool.queued) / self.pool.size

    def _instance_seen(self, instance: str, present: bool) -> None:
        if instance != self.instance_id:
            self.log.event("instance", instance=instance, state="joined" if present else "left",
                           seen_by=self.instance_id)

    def _start_compile(self) -> None:
        """The background build of the compiled functions (see :mod:`service.compiling`),
        when a worker is on CasADi's VM for want of them."""
        from planner.compile_mode import compile_mode, compiler_path

        if (self.config.compile_in_background and self.config.planner_factory == DEFAULT_PLANNER
                and compile_mode() == "cached" and compiler_path() is not None and self.pool.on_vm):
            with self._lock:
                if self.state == "stopping":
                    return
                self._compile = BackgroundCompile(self.config.model, self.log)
                self._compile.start()

    def _become_ready(self) -> None:
        while not self.pool.wait_ready(1.0):
            if self.state == "stopping":
                return
        with self._lock:
            if self.state != "starting":
                return
            self._token = self._session.liveliness().declare_token(self.keys.alive(self.instance_id))
        assert self.forwarder is not None and self.election is not None
        self.forwarder.start()
        self.election.start()
        # "ok" once the election has decided: a client that waited for "ok" finds the shared
        # keys served (by this instance or by the leader it saw)
        self.election.settled.wait(self.election.handover_s + 2.0)
        with self._lock:
            if self.state != "starting":
                return
            self.state = "ok"
        self.log.event("ready", instance=self.instance_id, setup_s=round(time.monotonic() - self.started_at, 3),
                       **({"failures": self.pool.failures} if self.pool.failures else {}))
        self._start_compile()
        if self.config.gait_fanout and self.pool.size >= 2:
            try:  # (what cutting a gait into windows needs, before the first gait asks for it)
                fanout_preload()
            except Exception as exc:
                self.log.event("error", where="fanout preload", error=f"{type(exc).__name__}: {exc}")

    def stop(self) -> None:
        """Graceful stop: withdraw the liveliness token, answer waiting requests ``busy``, let
        running ones finish (at most ``shutdown_grace_s``, then tell them ``busy``), close."""
        with self._lock:
            if self.state == "stopping":
                return
            self.state = "stopping"
            token, self._token = self._token, None
        self.log.event("stop", instance=self.instance_id, in_flight=self.pool.in_flight, queued=self.pool.queued)
        if self.election is not None:  # the shared keys first: another instance takes them over
            self.election.stop()
        if token is not None:
            token.undeclare()
        if self._compile is not None:
            self._compile.stop()
        if self.forwarder is not None:  # forwards in flight get their answers relayed
            self.forwarder.stop(self.config.shutdown_grace_s)
        self.pool.stop(self.config.shutdown_grace_s)
        for queryable in self._queryables.values():
            queryable.undeclare()
        for thread in self._threads:
            thread.join(5.0)
        if self.directory is not None:
            self.directory.close()
        self._session.close()
        self.log.event("stopped", instance=self.instance_id, served=self.served, errors=self.errors)
        self._stopped.set()

    # ------------------------------------------------------------------ queries
    def _receive(self, name: str, handler: Any) -> None:
        while True:
            try:
                query = handler.recv()
            except Exception:  # the channel closed: the queryable was undeclared
                return
            try:
                if name == "health":
                    self._reply(query, self.keys.health, dumps(self.health()))
                elif name == "window":
                    self._handle_window(query)
                elif name.startswith("has-"):
                    raw = query.payload.to_bytes() if query.payload is not None else b""
                    self._reply(query, str(query.key_expr), dumps({"holds": self.holds(name[4:], raw)}))
                else:
                    self._handle(name, query)
            except Exception as exc:  # never let one query stop the receiver
                self.log.event("error", where=f"receive-{name}", error=f"{type(exc).__name__}: {exc}")
                self._answer_failure(name, query, exc)

    def _receive_shared(self, name: str, handler: Any) -> None:
        """The leader's receiver of a shared key: each query to the instance that plans it."""
        while True:
            try:
                query = handler.recv()
            except Exception:  # undeclared: no longer the leader
                return
            try:
                if self.state == "stopping" or self.forwarder is None:
                    self._handle(name, query)  # (answers busy: shutting down)
                else:
                    self.forwarder.dispatch(name, query)
            except Exception as exc:
                self.log.event("error", where=f"receive-shared-{name}", error=f"{type(exc).__name__}: {exc}")
                self._answer_failure(name, query, exc)

    def holds(self, op: str, raw: bytes) -> str | None:
        """Whether this instance holds the request ``raw`` of ``op``: ``"pending"`` (being
        planned or waiting), ``"cached"`` (its answer is in the cache) or None."""
        try:
            request = normalize_step(raw, self.model) if op == "step" else normalize_gait(raw, self.model)
        except InvalidRequest:
            return None
        request.pop("id", None)
        key = cache_key(op, request)
        with self._lock:
            if key in self._pending:
                return "pending"
        return "cached" if key in self.cache else None

    def _answer_failure(self, name: str, query: Any, exc: Exception) -> None:
        """Answer a query whose handling raised: ``internal``, counted and logged as any other
        answer (a bare error reply should that fail too)."""
        message = f"service error: {type(exc).__name__}: {exc}"
        if name != "health":
            try:
                raw = query.payload.to_bytes() if query.payload is not None else b""
                rid, kind = id_and_kind(raw)
                outcome = Outcome(False, code=ErrorCode.INTERNAL, message=message,
                                  details={"exception": type(exc).__name__})
                self._finish(query, rid, kind if name == "step" else "gait", time.monotonic(), None, outcome)
                return
            except Exception:
                pass
        self._reply_error(query, ErrorCode.INTERNAL, message, None)

    def _handle(self, op: str, query: Any) -> None:
        arrived = time.monotonic()
        payload = query.payload
        raw = payload.to_bytes() if payload is not None else b""
        try:
            if not raw:
                raise InvalidRequest("payload", f"empty: expected a JSON {'step request' if op == 'step' else 'gait'}")
            request = normalize_step(raw, self.model) if op == "step" else normalize_gait(raw, self.model)
        except InvalidRequest as exc:
            rid, kind = id_and_kind(raw)
            self._finish(query, rid, kind if op == "step" else "gait", arrived, None,
                         Outcome(False, code=exc.code, message=exc.message, details=exc.details))
            return
        rid = request.pop("id", None)
        kind = request["kind"] if op == "step" else "gait"
        waiter = Waiter(query, rid, arrived)
        if self.state == "stopping":
            self._finish(query, rid, kind, arrived, None, Outcome(False, code=ErrorCode.BUSY,
                                                                  message="the service is shutting down",
                                                                  details={"reason": "shutdown"}))
            return
        key = cache_key(op, request)
        cached = self.cache.get(key)
        if cached is not None:
            self._answer_cached(waiter, kind, cached)
            return
        parts = self._fanout_windows(op, request)
        with self._lock:
            pending = self._pending.get(key)
            if pending is not None:  # the same request is being planned: wait for it
                pending.waiters.append(waiter)
                return
            pending = Pending(key, kind, [waiter])
            job = Job(op, request, self._job_done, context=pending)
            fan: GaitFanout | None = None
            if parts is not None:  # a gait planned as windows on several workers, then joined
                admitted = self.pool.reserve()
                if admitted:
                    fan = GaitFanout(self.pool, request, parts, lambda o: self._fanout_done(job, fan, o), self.log,
                                     remote=self.remote_windows, instance_id=self.instance_id)
            else:
                admitted = self.pool.submit(job)
            if admitted:
                self._pending[key] = pending
            else:
                outcome = Outcome(False, code=ErrorCode.BUSY, details={"queue_size": self.config.queue_size,
                                                               "in_flight": self.pool.in_flight},
                                  message=f"all {self.config.workers} workers are busy and the queue "
                                          f"({self.config.queue_size}) is full; try again later")
        if admitted:
            if fan is not None:
                fan.start()
            return
        self._finish(query, rid, kind, arrived, None, outcome)

    def _fanout_windows(self, op: str, request: dict[str, Any]) -> list | None:
        """The windows of a gait to plan on several workers (:mod:`service.fanout`), or None
        to plan it as one job: fan-out off, one worker, or a gait that is one window."""
        if op != "gait" or not self.config.gait_fanout or len(request["steps"]) < 2:
            return None
        if self.pool.size < 2 and (self.remote_windows is None or not self.remote_windows.others()):
            return None
        try:
            parts = fanout_windows(request, self.model)
        except Exception as exc:  # (a bug here: plan it the sequential way)
            self.log.event("error", where="fanout windows", error=f"{type(exc).__name__}: {exc}")
            return None
        return parts if len(parts) >= 2 else None

    def _handle_window(self, query: Any) -> None:
        """A window of a gait another instance fanned out (:mod:`service.fanout_instances`):
        planned on the pool as any request (its admission and time limit), answered with its
        segments in the wire format, or an error."""
        raw = query.payload.to_bytes() if query.payload is not None else b""
        try:
            window = read_window_request(raw, self.model)
        except InvalidRequest as exc:
            self.log.event("window", state="refused", error=exc.message, field=exc.details.get("field"))
            self._reply_error(query, exc.code, exc.message, None, exc.details)
            return
        sender = json.loads(raw).get("from")
        steps = [window["first"], window["first"] + len(window["steps"]) - 1]
        if self.state != "ok":
            self._reply_error(query, ErrorCode.BUSY, f"the instance is {self.state}", None, {"reason": self.state})
            return

        def done(job: Job, outcome: Outcome) -> None:
            self.log.event("window", state="planned" if outcome.ok else "failed", sender=sender, steps=steps,
                           worker=outcome.worker, solve_s=None if outcome.solve_s is None else round(outcome.solve_s, 3),
                           **({} if outcome.ok else {"code": str(outcome.code)}))
            if outcome.ok:
                self._reply(query, str(query.key_expr), outcome.template)
            else:
                self._reply_error(query, outcome.code, outcome.message, None, outcome.details)

        if not self.pool.submit(Job("window", window, done)):
            self._reply_error(query, ErrorCode.BUSY, "all workers are busy and the queue is full", None,
                              {"queue_size": self.config.queue_size})

    def _fanout_done(self, job: Job, fan: GaitFanout, outcome: Outcome) -> None:
        self.pool.release()
        job.started = fan.started
        self._job_done(job, outcome)

    def _job_done(self, job: Job, outcome: Outcome) -> None:
        pending: Pending = job.context
        if outcome.cacheable:
            self.cache.put(pending.key, CachedAnswer(outcome.ok, outcome.template, outcome.code, outcome.message,
                                                     outcome.details))
        with self._lock:
            self._pending.pop(pending.key, None)
            waiters = list(pending.waiters)
        queue_s = None if job.started is None else job.started - job.submitted
        for n, w in enumerate(waiters):
            self._finish(w.query, w.request_id, pending.kind, w.arrived, queue_s, outcome, shared=n > 0)

    def _answer_cached(self, waiter: Waiter, kind: str, cached: CachedAnswer) -> None:
        outcome = Outcome(cached.ok, template=cached.template, code=cached.code, message=cached.message,
                          details=dict(cached.details or {}))
        self._finish(waiter.query, waiter.request_id, kind, waiter.arrived, None, outcome, cached=True)

    def _finish(self, query: Any, rid: str | None, kind: str, arrived: float, queue_s: float | None,
                outcome: Outcome, cached: bool = False, shared: bool = False) -> None:
        """Count the answer, write the request's log line, send the answer (in this order,
        so that a client holding its answer finds it in the health figures and the log)."""
        key_expr = self.keys.prefix + ("/gait" if kind == "gait" else "/step")
        body = render_plan(outcome.template, rid) if outcome.ok else b""
        with self._lock:
            if outcome.ok:
                self.served += 1
            else:
                self.errors += 1
        fields: dict[str, Any] = {"id": rid, "kind": kind, "status": "ok" if outcome.ok else outcome.code,
                                  "solve_s": None if outcome.solve_s is None or cached else round(outcome.solve_s, 4),
                                  "total_s": round(time.monotonic() - arrived, 4), "cached": cached}
        if queue_s is not None:
            fields["queue_s"] = round(queue_s, 4)
        if shared:
            fields["shared"] = True
        if outcome.worker is not None and not cached:
            fields["worker"] = outcome.worker  # (the pid of the worker that planned it)
        if not outcome.ok:
            fields["message"] = outcome.message
            if outcome.details.get("field"):
                fields["field"] = outcome.details["field"]
        self.log.event("request", **fields)
        if outcome.ok:
            self._reply(query, key_expr, body)
        else:
            self._reply_error(query, outcome.code, outcome.message, rid, outcome.details)

    def _reply(self, query: Any, key_expr: str, body: bytes) -> None:
        import zenoh

        try:
            query.reply(reply_key(query, key_expr), body, encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception as exc:  # the client went away
            self.log.event("reply_failed", error=f"{type(exc).__name__}: {exc}")
        finally:
            query.drop()

    def _reply_error(self, query: Any, code: str, message: str, rid: str | None,
                     details: dict[str, Any] | None = None) -> None:
        import zenoh

        try:
            query.reply_err(error_payload(code, message, rid, details), encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception as exc:
            self.log.event("reply_failed", error=f"{type(exc).__name__}: {exc}")
        finally:
            query.drop()

    # ------------------------------------------------------------------ health
    def health(self) -> dict[str, Any]:
        """This instance's health report (:func:`service.health.health_report`)."""
        return health_report(self)

    def stop_compile(self) -> None:
        """Stop the background build of the compiled functions, if one runs."""
        if self._compile is not None:
            self._compile.stop()

    @property
    def compile_status(self) -> str | None:
        """The background build of the compiled functions: running, finished, failed (None: none)."""
        rc = None if self._compile is None else self._compile.returncode
        return None if self._compile is None else "running" if rc is None else "finished" if rc == 0 else "failed"
