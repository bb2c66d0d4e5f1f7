"""A fake planner for tests of the service's mechanics (queue, time limit, crashes, shutdown).

Start a service with ``--planner service.testing:FakePlanner`` (the ``planner_factory``
hook). It answers at once with a small plan shaped like ``centaurob.plan/1`` (no physics),
except:

- ``side``: sleeps ``duration`` seconds first (provokes ``busy`` and ``timeout``);
- ``straight`` with ``|length| >= 3``: raises an infeasible :class:`planner.errors.PlannerError`
  naming the limit ``length``;
- ``stand`` with ``options.time_limit_s``: raises a ``timeout`` PlannerError (the request's own
  time limit ran out; such an answer must not be cached);
- ``turn``: raises ``ZeroDivisionError`` (not a PlannerError: the reply is ``internal``);
- ``swing``: the process exits at once (a crashed worker: ``internal``, then replaced);
- ``stop`` with ``duration``: returns a plan of ``duration`` seconds at ``rate_hz`` (a big
  reply, for memory tests).

``CENTAUROB_FAKE_SETUP_S`` delays the start-up (to observe the ``starting`` state).
:class:`EchoPlanner` answers every request with a fake plan at once (for fuzzing the
service's input handling). :class:`ServiceProcess` runs ``centaurob serve`` in a subprocess on
a free loopback port, :class:`RouterProcess` ``centaurob router``, for tests and benchmarks.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from typing import Any

from planner.errors import ErrorCode, PlannerError
from planner.model import RobotModel

__all__ = ["FakePlanner", "FakeInfeasible", "FakeTimeLimit", "EchoPlanner", "CompilingPlanner", "ServiceProcess", "RouterProcess", "free_port", "send_all"]


class FakeInfeasible(PlannerError):
    code = ErrorCode.INFEASIBLE


class FakeTimeLimit(PlannerError):
    code = ErrorCode.TIMEOUT


class FakePlanner:
    """Stands in for :class:`planner.api.Planner` (same two methods)."""

    def __init__(self, model: RobotModel) -> None:
        time.sleep(float(os.environ.get("CENTAUROB_FAKE_SETUP_S", "0")))
        self.model = model
        self.calls = 0

    def _plan(self, request: dict[str, Any], duration: float) -> dict[str, Any]:
        rate = float(request.get("rate_hz", 200.0))
        n = max(2, int(round(duration * rate)) + 1)
        return {
            "schema": "centaurob.plan/1",
            "id": request.get("id"),
            "status": "ok",
            "model": {"name": self.model.name, "sha256": self.model.sha256},
            "request": request,
            "rate_hz": rate,
            "t": [i / rate for i in range(n)],
            "phases": [{"name": "fake", "support": ["foot1", "foot2"], "moving": [], "t0": 0.0, "t1": (n - 1) / rate}],
            "checks": {"ok": True},
            "solver": {"name": "fake", "status": "ok", "iterations": 0, "solve_time_s": 0.0, "objective": 0.0,
                       "calls": self.calls},
        }

    def plan_step(self, request: dict[str, Any]) -> dict[str, Any]:
        """A fake plan, or the misbehaviour the request's kind asks for (module docstring)."""
        self.calls += 1
        kind = request["kind"]
        if kind == "side":
            time.sleep(float(request.get("duration") or 0.0))
        elif kind == "straight" and abs(request["length"]) >= 3.0:
            raise FakeInfeasible("step out of reach: actuator length limit", limit="length", limb="1A", time=1.0)
        elif kind == "stand" and (request.get("options") or {}).get("time_limit_s") is not None:
            limit = request["options"]["time_limit_s"]
            raise FakeTimeLimit(f"no plan within the time limit of {limit:g} s", time_limit_s=limit, limit="length")
        elif kind == "turn":
            return {"bad": 1 / 0}
        elif kind == "swing":
            os._exit(7)
        elif kind == "stop" and request.get("duration"):
            return self._plan(request, float(request["duration"]))
        return self._plan(request, 1.0)

    def plan_gait(self, gait: dict[str, Any]) -> dict[str, Any]:
        """A fake plan covering every step (one second each)."""
        self.calls += 1
        return self._plan({**gait}, float(len(gait["steps"])))


    def plan_window(self, request: dict[str, Any]) -> list[tuple[int, list[Any]]]:
        """A window of a gait fanned out (:mod:`service.fanout`): per step a stand-in segment
        naming the step and this process; a ``side`` step sleeps ``duration`` s first, a
        ``straight`` one with ``|length| >= 3`` raises infeasible naming its step."""
        self.calls += 1
        out = []
        for j, step in enumerate(request["steps"]):
            i = int(request["first"]) + j
            if step["kind"] == "side":
                time.sleep(float(step.get("duration") or 0.0))
            elif step["kind"] == "straight" and abs(step["length"]) >= 3.0:
                raise FakeInfeasible("step out of reach: actuator length limit", limit="length", limb="1A", step=i)
            out.append((i, [{"step": i, "kind": step["kind"], "pid": os.getpid(), "start": request.get("start")}]))
        return out

    def join_windows(self, gait: dict[str, Any], windows: list[list[tuple[int, list[Any]]]]) -> dict[str, Any]:
        """The fake plan of a joined gait: one second a step; ``solver.windows`` lists what each
        window's worker sent (step, kind, pid)."""
        self.calls += 1
        plan = self._plan({**gait}, float(len(gait["steps"])))
        plan["solver"]["windows"] = [[seg for _, segs in w for seg in segs] for w in windows]
        plan["solver"]["join_pid"] = os.getpid()
        return plan


class EchoPlanner(FakePlanner):
    """Answers every request with a fake plan at once."""

    def plan_step(self, request: dict[str, Any]) -> dict[str, Any]:
        self.calls += 1
        return self._plan(request, 0.1)


class CompilingPlanner(FakePlanner):
    """A fake planner on "the virtual machine" until the file ``$CENTAUROB_FAKE_STAMP`` exists:
    then :meth:`refresh_compiled` (called by an idle worker) switches it; its plans say which
    (``solver.compiled``)."""

    def __init__(self, model: RobotModel) -> None:
        super().__init__(model)
        self.compiled = False

    def refresh_compiled(self, settle_s: float = 0.0) -> bool:
        stamp = Path(os.environ.get("CENTAUROB_FAKE_STAMP", "/nonexistent"))
        if not self.compiled and stamp.exists() and time.time() >= stamp.stat().st_mtime + settle_s:
            self.compiled = True
            return True
        return False

    def plan_step(self, request: dict[str, Any]) -> dict[str, Any]:
        plan = super().plan_step(request)
        plan["solver"]["compiled"] = self.compiled
        return plan


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rss_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


def child_pids(pid: int) -> list[int]:
    """The pids of a process's children (from /proc; empty when it has none or is gone)."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


class ServiceProcess:
    """``centaurob serve`` in a subprocess, listening on a free loopback port.

    Parameters
    ----------
    args
        Further ``serve`` arguments (``--workers``, ``--planner``, ``--config`` ...).
    port
        Port to listen on (a free one when None); not used when ``listen=False`` (the
        arguments, e.g. a ``--config`` file, then say where to listen).
    prefix
        Key prefix (a unique one when None, so services never answer each other's tests).
    log
        File for the service's JSON log lines.
    env
        Extra environment variables.
    """

    def __init__(self, *args: str, port: int | None = None, prefix: str | None = None,
                 log: str | Path | None = None, env: dict[str, str] | None = None, listen: bool = True) -> None:
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.prefix = prefix or f"test/{uuid.uuid4().hex[:8]}/planner"
        self.log = Path(log) if log is not None else None
        cmd = [sys.executable, "-m", "service", "serve", "--prefix", self.prefix, *args]
        if listen:
            cmd += ["--listen", self.endpoint]
        if self.log is not None:
            cmd += ["--log", str(self.log)]
        full_env = {**os.environ, "OMP_NUM_THREADS": "1", **(env or {})}
        self.proc = subprocess.Popen(cmd, env=full_env, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=None if self.log is None else subprocess.DEVNULL)

    def client(self, **kwargs: Any) -> Any:
        """A :class:`service.client.PlannerClient` connected to this service."""
        from service.client import PlannerClient

        kwargs.setdefault("connect", [self.endpoint])
        return PlannerClient(prefix=self.prefix, **kwargs)

    def wait_until(self, status: str = "ok", timeout: float = 120.0, **client_kwargs: Any) -> dict[str, Any]:
        """Poll the health report until its status is ``status``; the report."""
        from service.client import ServiceError

        end = time.monotonic() + timeout
        last: Any = None
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the service exited with {self.proc.returncode}")
            try:
                with self.client(**client_kwargs) as c:
                    last = c.health(timeout=2.0)
                    if last["status"] == status:
                        return last
            except ServiceError as exc:
                last = exc
            time.sleep(0.1)
        raise TimeoutError(f"service not '{status}' within {timeout} s (last: {last})")

    def rss_mb(self, children: bool = True) -> float:
        """Resident memory of the service process (and its workers) [MB]."""
        pids = [self.proc.pid] + (child_pids(self.proc.pid) if children else [])
        return sum(_rss_kb(p) for p in pids) / 1024.0

    def worker_pids(self) -> list[int]:
        return child_pids(self.proc.pid)

    def log_lines(self) -> list[dict[str, Any]]:
        """The JSON log lines written so far."""
        if self.log is None or not self.log.exists():
            return []
        return [json.loads(line) for line in self.log.read_text().splitlines() if line.strip()]

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 60.0) -> int:
        """Send ``sig`` and wait for the exit; the return code (killed after ``timeout``)."""
        return _stop(self.proc, sig, timeout)


class RouterProcess:
    """``centaurob router`` in a subprocess, listening on a free loopback port.

    Parameters
    ----------
    port
        Port to listen on (a free one when None).
    log
        File for the router's JSON log lines.
    """

    def __init__(self, port: int | None = None, log: str | Path | None = None) -> None:
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        cmd = [sys.executable, "-m", "service", "router", "--listen", self.endpoint]
        if log is not None:
            cmd += ["--log", str(log)]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=None if log is None else subprocess.DEVNULL)

    def wait_ready(self, timeout: float = 30.0) -> None:
        """Wait until the router accepts TCP connections."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                raise RuntimeError(f"the router exited with {self.proc.returncode}")
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5):
                    return
            except OSError:
                time.sleep(0.05)
        raise TimeoutError(f"router not listening on {self.endpoint} within {timeout} s")

    def stop(self, timeout: float = 20.0) -> int:
        """Stop the router; its return code (killed after ``timeout``)."""
        return _stop(self.proc, signal.SIGTERM, timeout)


def _stop(proc: subprocess.Popen, sig: int, timeout: float) -> int:
    """Send ``sig`` to a running ``proc`` and wait for its exit; its return code (killed after
    ``timeout`` seconds)."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
    return int(proc.returncode)


def send_all(session: Any, key: str, payloads: list[bytes], timeout: float) -> list[tuple[str, dict[str, Any], float]]:
    """Send every payload at once on ``key``; per payload, in order, ``("ok"|"err", reply
    body, seconds after the first was sent)``. Raises ``AssertionError`` if a query gets no
    reply at all (zenoh's own timeout reply counts as one: ``{"code": "Timeout"}``)."""
    results: list[Any] = [None] * len(payloads)
    done = threading.Semaphore(0)
    t0 = time.monotonic()

    def handler(i: int) -> Any:
        def on_reply(reply: Any) -> None:
            if results[i] is not None:
                return
            if reply.ok is not None:
                results[i] = ("ok", json.loads(reply.ok.payload.to_bytes()), time.monotonic() - t0)
            else:
                raw = reply.err.payload.to_bytes()
                try:
                    body = json.loads(raw)
                except ValueError:
                    body = {"code": raw.decode("utf-8", "replace")}
                results[i] = ("err", body, time.monotonic() - t0)
            done.release()
        return on_reply

    for i, p in enumerate(payloads):
        session.get(key, handler(i), payload=p, timeout=timeout)
    for _ in payloads:
        if not done.acquire(timeout=timeout + 5):
            raise AssertionError("a query got no reply at all")
    return results
