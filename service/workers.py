"""A pool of planner processes behind a bounded queue.

The solver holds the GIL for seconds, so each worker is a process (``spawn``: the service
process runs a zenoh runtime, which must not be forked) that builds its planner once at
start-up and then answers one request at a time over a pipe. In the service process, one
*runner* thread per worker takes jobs from the shared queue, sends them, and waits for the
answer at most ``time_limit_s``: past it the request is answered ``timeout`` and the worker
is killed and replaced; a worker that dies gets ``internal`` for its request and is replaced.

Admission is bounded: at most ``workers + queue_size`` jobs are admitted (running or
waiting); :meth:`WorkerPool.submit` refuses the rest at once and the caller answers ``busy``.

Memory is bounded by recycling: a worker whose resident memory has passed
``max_rss_mb``, or that has answered ``max_requests`` requests, is replaced between two
requests. Its successor is started at once while the old worker goes on answering; once the
successor is ready the old worker is asked to exit (it is idle then) and the successor takes
the next job. Jobs never leave the shared queue on a recycle, so none is lost, and the
slot never stands without a worker (docs/service.md, *Memory*).
"""

from __future__ import annotations

import multiprocessing as mp
import queue
import threading
import time
from typing import Any

from planner.errors import ErrorCode
from service.jobs import Job, Outcome
from service.logs import JsonLog
from service.worker_process import load_factory, retire, rss_mb, worker_main

__all__ = ["Job", "Outcome", "WorkerPool", "worker_main", "load_factory", "rss_mb"]


_STOP = object()

#: while its successor starts, a worker past its memory budget goes on answering as long as
#: its resident memory stays below this many times the budget; past it the slot waits for the
#: successor (seconds, tens of seconds on a loaded machine)
HARD_RSS_FACTOR = 1.25


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 1)


class _Slot:
    """One worker process and the runner thread that feeds it."""

    def __init__(self, pool: WorkerPool, index: int) -> None:
        self.pool = pool
        self.index = index
        self.proc: Any = None
        self.conn: Any = None
        self.ready = False
        self.failure = ""
        #: what the worker said about its planner when ready (``{"compiled": bool}``)
        self.info: dict[str, Any] = {}
        self.job: Job | None = None
        self.seq = 0
        #: requests the current worker process has answered (its request budget)
        self.answered = 0
        #: the worker was killed (time limit, crash): start another after the answer
        self.respawn_due = False
        #: a successor being started because this worker is past its budget:
        #: ``(process, pipe, reason, started)``; it takes over between two jobs once ready
        self.successor: tuple[Any, Any, str, float] | None = None
        self.thread = threading.Thread(target=self._run, name=f"planner-runner-{index}", daemon=True)

    # ---- process life
    def _start_process(self) -> tuple[Any, Any]:
        ctx = self.pool.ctx
        parent, child = ctx.Pipe(duplex=True)
        proc = ctx.Process(target=worker_main, args=(child, self.pool.model_path, self.pool.factory, self.index,
                                                     self.pool.max_rss_mb),
                           name=f"planner-worker-{self.index}", daemon=True)
        proc.start()
        child.close()
        return proc, parent

    def _spawn(self) -> None:
        self.proc, self.conn = self._start_process()
        self.ready = False
        self.answered = 0

    def _accept_ready(self, msg: tuple) -> None:
        """Take a worker's start-up message ``("ready", pid, setup_s, failure, info)``."""
        pid, setup_s, failure = msg[1:4]
        info = msg[4] if len(msg) > 4 else {}
        self.ready, self.failure, self.info = True, failure, dict(info)
        self.pool.log.event("worker", worker=self.index, pid=pid, state="ready",
                            setup_s=round(setup_s, 3), **info,
                            **({"failure": failure} if failure else {}))

    def _await_ready(self) -> bool:
        """Wait for the worker's start-up message; False if the pool is stopping."""
        while not self.pool.stopping:
            try:
                if self.conn.poll(0.2):
                    self._accept_ready(self.conn.recv())
                    return True
            except (EOFError, OSError):
                pass
            if not self.proc.is_alive() and not self.conn.poll(0):
                self.pool.log.event("worker", worker=self.index, state="died at start-up",
                                    exitcode=self.proc.exitcode)
                time.sleep(1.0)  # do not spin if it can never start
                self._spawn()
        return False

    def _kill(self) -> None:
        self.ready = False
        if self.proc is not None and self.proc.is_alive():
            self.proc.kill()
        if self.proc is not None:
            self.proc.join(5.0)
        if self.conn is not None:
            self.conn.close()

    def _replace(self, reason: str) -> None:
        """Kill the worker process; its successor is started once the job's answer is out
        (:meth:`_respawn`: a start-up takes seconds, the client should not wait for it)."""
        pid = self.proc.pid if self.proc is not None else None
        self._kill()
        self.pool.log.event("worker", worker=self.index, pid=pid, state="replaced", reason=reason)
        self.pool.replaced += 1
        self.respawn_due = True

    def _respawn(self) -> None:
        """Start the successor of a replaced worker (not while the pool stops); should the
        start fail (e.g. no file descriptors left), try again every second rather than leave
        the slot without a process. A successor already starting (a recycle) is taken."""
        while self.respawn_due and not self.pool.stopping:
            try:
                if self.successor is not None:
                    self.proc, self.conn = self.successor[:2]
                    self.successor = None
                    self.ready, self.answered = False, 0
                else:
                    self._spawn()
                self._await_ready()
                self.respawn_due = False
            except Exception as exc:
                self.pool.log.event("worker", worker=self.index, state="start failed",
                                    error=f"{type(exc).__name__}: {exc}")
                time.sleep(1.0)

    # ---- recycling (bounded memory)
    def over_budget(self) -> str | None:
        """Why the current worker should be recycled (its request or memory budget is
        spent), or None."""
        pool = self.pool
        if pool.max_requests and self.answered >= pool.max_requests:
            return f"{self.answered} requests answered (budget {pool.max_requests})"
        if pool.max_rss_mb:
            rss = rss_mb(self.proc.pid if self.proc is not None else None)
            if rss is not None and rss > pool.max_rss_mb:
                return f"resident memory {rss:.0f} MB (budget {pool.max_rss_mb:g} MB)"
        return None

    def _check_budget(self) -> None:
        """After an answer: start a successor if the worker is past its budget."""
        if self.successor is not None or not self.ready or self.respawn_due or self.pool.stopping:
            return
        reason = self.over_budget()
        if reason is None:
            return
        try:
            proc, conn = self._start_process()
        except Exception as exc:  # (no file descriptors, no memory): keep the old one, try later
            self.pool.log.event("worker", worker=self.index, state="start failed", error=f"{type(exc).__name__}: {exc}")
            return
        self.successor = (proc, conn, reason, time.monotonic())
        self.pool.log.event("worker", worker=self.index, pid=self.proc.pid, state="recycling", reason=reason,
                            successor=proc.pid, rss_mb=_round(rss_mb(self.proc.pid)))

    def _poll_successor(self) -> None:
        """Between two jobs: hand over to the successor once it is ready; the old worker is
        asked to exit (it is idle) and is killed should it not."""
        if self.successor is None:
            return
        proc, conn, reason, started = self.successor
        try:
            ready = conn.poll(0)
        except (EOFError, OSError):
            ready = False
        if not ready:
            if not proc.is_alive():
                self.pool.log.event("worker", worker=self.index, state="died at start-up", exitcode=proc.exitcode,
                                    pid=proc.pid)
                conn.close()
                self.successor = None  # (another is started after the next answer)
            return
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            self.successor = None
            return
        old_proc, old_conn, answered = self.proc, self.conn, self.answered
        old_rss = rss_mb(old_proc.pid)
        self.proc, self.conn, self.successor = proc, conn, None
        self.answered = 0
        self._accept_ready(msg)
        self.pool.recycled += 1
        self.pool.log.event("worker", worker=self.index, pid=old_proc.pid, state="recycled", reason=reason,
                            answered=answered, rss_mb=_round(old_rss), successor=proc.pid,
                            handover_s=round(time.monotonic() - started, 3))
        threading.Thread(target=retire, args=(old_proc, old_conn), name=f"retire-{old_proc.pid}", daemon=True).start()

    def _next_job(self) -> Any:
        """The next job of the shared queue (a successor that became ready meanwhile takes it).
        A worker past :data:`HARD_RSS_FACTOR` times its memory budget takes no more jobs: the
        slot waits for its successor (the other slots go on)."""
        while True:
            self._poll_successor()
            if self.successor is not None and self._past_hard_limit():
                time.sleep(0.1)
                continue
            try:
                return self.pool._queue.get(timeout=None if self.successor is None else 0.1)
            except queue.Empty:
                continue

    def _past_hard_limit(self) -> bool:
        if not self.pool.max_rss_mb:
            return False
        rss = rss_mb(self.proc.pid if self.proc is not None else None)
        return rss is not None and rss > HARD_RSS_FACTOR * self.pool.max_rss_mb

    def stop(self) -> None:
        """Ask the worker process to exit, kill it if it does not."""
        if self.proc is None:
            return
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.proc.join(2.0)
        self._kill()
        if self.successor is not None:
            proc, conn = self.successor[:2]
            self.successor = None
            retire(proc, conn)

    # ---- runner thread
    def _run(self) -> None:
        self._spawn()
        if not self._await_ready():
            return
        while True:
            job = self._next_job()
            if job is _STOP:
                return
            self.job = job
            try:
                outcome = self._execute(job)
            except Exception as exc:  # a bug here must not lose the request
                outcome = Outcome(False, code=ErrorCode.INTERNAL, message=f"service error: {type(exc).__name__}: {exc}")
            self.job = None
            self.answered += 1
            self.pool._finished(job, outcome)
            self._respawn()
            self._check_budget()
            if self.pool.stopping and not self.ready:
                return

    def _execute(self, job: Job) -> Outcome:
        job.started = time.monotonic()
        self.seq += 1
        pid = self.proc.pid
        try:
            self.conn.send((self.seq, job.op, job.request))
        except (OSError, ValueError):
            self._replace("pipe broken")
            return Outcome(False, code=ErrorCode.INTERNAL, message="the worker process was gone; try again", worker=pid)
        deadline = job.started + self.pool.time_limit_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self._replace("time limit")
                return Outcome(False, code=ErrorCode.TIMEOUT, worker=pid, solve_s=time.monotonic() - job.started,
                               message=f"no plan within the service's time limit of {self.pool.time_limit_s:g} s",
                               details={"time_limit_s": self.pool.time_limit_s})
            if self.pool.abandon.is_set():
                self._replace("shutdown")
                return Outcome(False, code=ErrorCode.BUSY, worker=pid,
                               message="the service is shutting down; the solve was abandoned",
                               details={"reason": "shutdown"})
            try:
                if self.conn.poll(min(remaining, 0.25)):
                    msg = self.conn.recv()
                    break
            except (EOFError, OSError):
                msg = None
                break
            if not self.proc.is_alive() and not self.conn.poll(0):
                msg = None
                break
        if msg is None or msg[0] != self.seq:
            self.proc.join(1.0)
            code = self.proc.exitcode
            self._replace(f"died (exit code {code})")
            return Outcome(False, code=ErrorCode.INTERNAL, worker=pid, solve_s=time.monotonic() - job.started,
                           message=f"the planner process died while planning (exit code {code}); it was replaced",
                           details={"exitcode": code})
        if msg[1] == "ok":
            return Outcome(True, template=msg[2], solve_s=msg[3], worker=pid)
        _, _, code, message, details, solve_s = msg
        return Outcome(False, code=code, message=message, details=details, solve_s=solve_s, worker=pid)


class WorkerPool:
    """N planner processes fed from one bounded queue.

    Parameters
    ----------
    size
        Number of worker processes.
    queue_size
        Jobs that may wait beyond those running.
    time_limit_s
        Longest time a worker may spend on one job [s].
    model_path
        Robot description each worker loads (None: the shipped model).
    factory
        ``module:callable`` building the planner from the model in each worker.
    log
        Where lifecycle events go.
    max_requests
        A worker that has answered this many requests is recycled (0: never).
    max_rss_mb
        A worker whose resident memory is above this after an answer is recycled [MB]
        (0: never).
    """

    def __init__(self, size: int, queue_size: int, time_limit_s: float, model_path: str | None,
                 factory: str, log: JsonLog, max_requests: int = 0, max_rss_mb: float = 0.0) -> None:
        self.size = size
        self.max_requests = int(max_requests)
        self.max_rss_mb = float(max_rss_mb)
        #: workers recycled past their budget (:attr:`replaced` counts those killed)
        self.recycled = 0
        self.queue_size = queue_size
        self.time_limit_s = time_limit_s
        self.model_path = model_path
        self.factory = factory
        self.log = log
        self.ctx = mp.get_context("spawn")
        self._queue: queue.Queue[Any] = queue.Queue()
        self._lock = threading.Lock()
        self._admitted = 0
        self.stopping = False
        self.abandon = threading.Event()
        self.replaced = 0
        self.slots = [_Slot(self, i) for i in range(size)]

    def start(self) -> None:
        """Start the worker processes (they build their planners in the background)."""
        for slot in self.slots:
            slot.thread.start()

    @property
    def ready(self) -> int:
        """Workers that have built their planner."""
        return sum(s.ready for s in self.slots)

    @property
    def on_vm(self) -> bool:
        """Whether a ready worker plans on CasADi's VM (its compiled functions missing)."""
        return any(s.ready and not s.info.get("compiled", False) for s in self.slots)

    @property
    def compiled(self) -> bool:
        """Whether every ready worker plans on compiled functions (False before any is ready)."""
        ready = [s for s in self.slots if s.ready]
        return bool(ready) and all(s.info.get("compiled", False) for s in ready)

    @property
    def failures(self) -> list[str]:
        """Why workers could not build their planner (empty when all could)."""
        return sorted({s.failure for s in self.slots if s.ready and s.failure})

    def worker_pids(self) -> list[int]:
        """Process ids of the current workers (successors being started not included)."""
        return [s.proc.pid for s in self.slots if s.proc is not None]

    def worker_rss_mb(self) -> list[float | None]:
        """Resident memory of each current worker [MB]."""
        return [_round(rss_mb(s.proc.pid if s.proc is not None else None)) for s in self.slots]

    @property
    def in_flight(self) -> int:
        return sum(s.job is not None for s in self.slots)

    @property
    def queued(self) -> int:
        return self._queue.qsize()

    @property
    def full(self) -> bool:
        return self._admitted >= self.size + self.queue_size

    def wait_ready(self, timeout: float) -> bool:
        """Wait until every worker is ready; False on timeout."""
        end = time.monotonic() + timeout
        while self.ready < self.size:
            if time.monotonic() > end or self.stopping:
                return False
            time.sleep(0.05)
        return True

    def submit(self, job: Job) -> bool:
        """Admit a job; False (not admitted) when full or stopping."""
        with self._lock:
            if self.stopping or self.full:
                return False
            self._admitted += 1
        self._queue.put(job)
        return True

    def reserve(self) -> bool:
        """Admit a piece of work that will run as internal jobs (a gait fanned out); False
        when full or stopping. :meth:`release` gives the admission back."""
        with self._lock:
            if self.stopping or self.full:
                return False
            self._admitted += 1
        return True

    def release(self) -> None:
        with self._lock:
            self._admitted -= 1

    def submit_internal(self, job: Job, front: bool = False) -> None:
        """Queue a job that an admitted piece of work needs (not counted again); at the front
        of the queue with ``front`` (a gait's join: its windows are done). While the pool
        stops, the job is answered ``busy`` at once."""
        job.counted = False
        with self._lock:
            stopping = self.stopping
        if stopping:
            self._finished(job, Outcome(False, code="busy", message="the service is shutting down",
                                        details={"reason": "shutdown"}))
            return
        if front:
            with self._queue.mutex:
                self._queue.queue.appendleft(job)
                self._queue.unfinished_tasks += 1
                self._queue.not_empty.notify()
        else:
            self._queue.put(job)

    def _finished(self, job: Job, outcome: Outcome) -> None:
        with self._lock:
            if job.counted:
                self._admitted -= 1
        try:
            job.on_done(job, outcome)
        except Exception as exc:  # the caller's bug must not stop the runner
            self.log.event("error", where="on_done", error=f"{type(exc).__name__}: {exc}")

    def stop(self, grace_s: float) -> None:
        """Refuse new jobs, answer the waiting ones ``busy``, let running ones finish for up to
        ``grace_s`` (then abandon them: ``busy``), and end the processes."""
        with self._lock:
            self.stopping = True
        while True:
            try:
                job = self._queue.get_nowait()
            except queue.Empty:
                break
            if job is not _STOP:
                self._finished(job, Outcome(False, code=ErrorCode.BUSY, message="the service is shutting down",
                                            details={"reason": "shutdown"}))
        for _ in self.slots:
            self._queue.put(_STOP)
        end = time.monotonic() + grace_s
        for slot in self.slots:
            slot.thread.join(max(0.0, end - time.monotonic()))
        self.abandon.set()
        for slot in self.slots:
            slot.thread.join(10.0)
        for slot in self.slots:
            slot.stop()
