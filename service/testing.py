"""A fake planner for tests of the service's mechanics (queue, time limit, crashes, shutdown).

Start a service with ``--planner service.testing:FakePlanner`` (the ``planner_factory``
hook). It answers at once with a small plan shaped like ``centaurob.plan/1`` (no physics),
except:

- ``side``: sleeps ``duration`` seconds first (provokes ``busy`` and ``timeout``);
- ``straight`` with ``|length| >= 3``: raises an infeasible :class:`planner.errors.PlannerError`
  naming the limit ``length``;
- ``turn``: raises ``ZeroDivisionError`` (not a PlannerError: the reply is ``internal``);
- ``swing``: the process exits at once (a crashed worker: ``internal``, then replaced);
- ``stop`` with ``duration``: returns a plan of ``duration`` seconds at ``rate_hz`` (a big
  reply, for memory tests).

``CENTAUROB_FAKE_SETUP_S`` delays the start-up (to observe the ``starting`` state).
"""

from __future__ import annotations

import os
import time
from typing import Any

from planner.errors import PlannerError
from planner.model import RobotModel

__all__ = ["FakePlanner", "FakeInfeasible"]


class FakeInfeasible(PlannerError):
    code = "infeasible"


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
