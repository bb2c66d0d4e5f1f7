"""One planner process of the pool: built once, then one request at a time over a pipe.

:func:`worker_main` is the process's entry (``spawn``): it builds the planner with the
configured factory (:func:`load_factory`), says it is ready, and answers each job sent to it;
the pool side (:mod:`service.workers`) runs the queue, the time limit and the recycling.
"""

from __future__ import annotations

import gc
import importlib
import os
import signal
import time
import traceback
from collections.abc import Callable
from typing import Any

from planner.errors import ErrorCode

__all__ = ["worker_main", "load_factory", "rss_mb", "retire", "release", "SHED_FRACTION"]


def rss_mb(pid: int | None) -> float | None:
    """Resident memory of process ``pid`` [MB] (``VmRSS`` of ``/proc/<pid>/status``), or None
    when it cannot be read (no such process, not Linux)."""
    if pid is None:
        return None
    try:
        with open(f"/proc/{pid}/status", "rb") as f:
            for line in f:
                if line.startswith(b"VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        return None
    return None


def load_factory(spec: str) -> Callable[[Any], Any]:
    """The callable named by ``module:attribute``."""
    module, _, attr = spec.partition(":")
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def _die_with_parent() -> None:
    """Linux: ask the kernel to kill this process when its parent dies."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class _Answered(Exception):
    """Carries a worker's reply out of its planning block (a window's segments)."""

    def __init__(self, reply: tuple) -> None:
        super().__init__()
        self.reply = reply


def _malloc_trim() -> Callable[[int], Any] | None:
    """glibc's ``malloc_trim`` (None elsewhere)."""
    try:
        import ctypes

        fn = ctypes.CDLL("libc.so.6").malloc_trim
        fn.argtypes, fn.restype = [ctypes.c_size_t], ctypes.c_int
        return fn
    except (OSError, AttributeError):
        return None


#: a worker with a memory budget keeps itself under this fraction of it between requests
#: (:func:`release`), so that a request's own working memory (a new grid size's NLP
#: structure, the solver's factorisations, the dense check at 1 kHz) fits above it under the
#: budget (docs/service.md, *Memory*)
SHED_FRACTION = 0.7


def release(planner: Any, trim: Callable[[int], Any], level_mb: float) -> float | None:
    """Bring the worker's resident memory under ``level_mb`` [MB] between two requests: hand
    the freed heap back to the kernel (glibc's ``malloc_trim``), then, while still above,
    have the planner drop what it keeps for its least recently used grid sizes
    (:meth:`planner.api.Planner.shrink`: 3, 2, 1, then none kept). Returns the resident
    memory after [MB]."""
    pid = os.getpid()
    rss = rss_mb(pid)
    if rss is None or rss <= level_mb:
        return rss
    trim(0)
    shrink = getattr(planner, "shrink", None)
    for keep in (3, 2, 1, 0):
        rss = rss_mb(pid)
        if shrink is None or rss is None or rss <= level_mb:
            break
        shrink(keep)
        gc.collect()  # (the structures' CasADi objects may sit in reference cycles)
        trim(0)
    return rss_mb(pid)


def worker_main(conn: Any, model_path: str | None, factory_spec: str, index: int = 0,
                trim_above_mb: float = 0.0) -> None:
    """Body of a worker process: build the planner, then answer ``(seq, op, request)``
    messages with ``(seq, "ok", template, solve_s)`` or ``(seq, "error", code, message,
    details, solve_s)`` until it receives None or the pipe closes. Worker ``index`` switches
    to newly compiled functions ``10 * index`` s after they are built (one at a time).

    A worker with a memory budget (``trim_above_mb``; 0: none) brings itself under
    :data:`SHED_FRACTION` of it after each request, before it answers (:func:`release`): it
    hands the heap memory the request freed back to the kernel (glibc's ``malloc_trim``,
    milliseconds to tens of them; the planner's process settings,
    :mod:`planner.optimization.runtime`, keep up to 1 GB of freed memory in the heap for the
    solver's iterations), then drops its planner's least recently used grid sizes until it is
    under. The service recycles a worker that stays above the budget itself (a leak).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the service process decides when to stop
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from planner.errors import PlannerError
    from planner.model import load
    from service.protocol import ERROR_CODES, jsonable, make_template

    t0 = time.perf_counter()
    planner: Any = None
    failure = ""
    try:
        model = load(model_path)
        planner = load_factory(factory_spec)(model)
    except Exception as exc:  # the worker stays up and answers 'internal' with the reason
        failure = f"the planner could not be built ({factory_spec}): {type(exc).__name__}: {exc}"
    conn.send(("ready", os.getpid(), time.perf_counter() - t0, failure,
               {"compiled": bool(getattr(planner, "compiled", False))}))
    # while idle, a planner on CasADi's VM looks (one stat a second) whether the compiled
    # functions have been built meanwhile, and switches to them (seconds of loading: the
    # workers one after the other)
    refresh = getattr(planner, "refresh_compiled", None)
    trim = _malloc_trim() if trim_above_mb > 0 else None
    while True:
        try:
            if refresh is not None and not conn.poll(1.0):
                try:
                    refresh(settle_s=10.0 * index)
                except Exception:  # e.g. a library that does not load: stay on the VM
                    refresh = None
                continue
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        seq, op, request = msg
        t = time.perf_counter()
        try:
            if planner is None:
                raise RuntimeError(failure)
            if op == "window":  # a part of a gait fanned out (service.fanout): its segments
                from service.fanout import FANOUT_UNSUPPORTED, plan_window

                from service.wire import UnsupportedSegment, encode_windows

                segments = plan_window(planner, request)
                try:  # (the wire format, not a pickle: windows also go to other hosts)
                    blob = encode_windows(segments)
                except UnsupportedSegment as exc:  # (a segment of a kind that cannot be sent)
                    reply = (seq, "error", FANOUT_UNSUPPORTED, f"the segments cannot be sent back: {exc}", {},
                             time.perf_counter() - t)
                else:
                    reply = (seq, "ok", blob, time.perf_counter() - t)
                del segments
                raise _Answered(reply)
            if op == "join":
                from service.fanout import join_windows

                plan = join_windows(planner, request)
            else:
                plan = planner.plan_step(request) if op == "step" else planner.plan_gait(request)
            checks = plan.get("checks") if isinstance(plan, dict) else None
            if not isinstance(plan, dict) or plan.get("status", "ok") != "ok":
                raise RuntimeError(f"the planner returned no plan with status 'ok' ({type(plan).__name__})")
            if isinstance(checks, dict) and checks.get("ok") is False:
                reply: tuple = (seq, "error", ErrorCode.INFEASIBLE, "the plan fails its own checks",
                                {"limit": "checks", "checks": jsonable(checks)}, time.perf_counter() - t)
            else:
                reply = (seq, "ok", make_template(plan), time.perf_counter() - t)
        except _Answered as answered:
            reply = answered.reply
        except PlannerError as exc:
            code = exc.code if exc.code in ERROR_CODES else ErrorCode.INTERNAL
            reply = (seq, "error", code, exc.message, jsonable(exc.details), time.perf_counter() - t)
        except Exception as exc:
            tb = traceback.extract_tb(exc.__traceback__)
            where = f"{tb[-1].filename}:{tb[-1].lineno}" if tb else ""
            notes = [str(n) for n in getattr(exc, "__notes__", [])]  # e.g. the gait's step
            details = {"exception": type(exc).__name__, "where": where, **({"notes": notes} if notes else {})}
            reply = (seq, "error", ErrorCode.INTERNAL, "; ".join([f"{type(exc).__name__}: {exc}", *notes]),
                     details, time.perf_counter() - t)
        if trim is not None:
            release(planner, trim, SHED_FRACTION * trim_above_mb)
        try:
            conn.send(reply)
        except (BrokenPipeError, OSError):
            return


def retire(proc: Any, conn: Any) -> None:
    """Ask an idle worker process to exit; kill it if it has not within 5 s."""
    try:
        conn.send(None)
    except (OSError, ValueError):
        pass
    proc.join(5.0)
    if proc.is_alive():
        proc.kill()
        proc.join(5.0)
    try:
        conn.close()
    except OSError:
        pass
