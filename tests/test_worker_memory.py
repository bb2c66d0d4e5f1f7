"""Bounded memory (issue 19 part 6): a worker past its request or memory budget is recycled
between two requests, and no request is lost or answered twice (the queued ones go to the
successor). The fake planner (no physics) keeps it cheap."""

from __future__ import annotations

import json
import time

import pytest

from service.config import ServiceConfig
from service.testing import ServiceProcess, send_all

FAKE = ("--planner", "service.testing:FakePlanner")


def _zenoh_session(endpoint: str):
    import zenoh

    from service.config import client_session_config

    return zenoh.open(client_session_config([endpoint]))


def test_budgets_are_validated():
    with pytest.raises(ValueError, match="worker_max_rss_mb"):
        ServiceConfig(worker_max_rss_mb=-1).validate()
    with pytest.raises(ValueError, match="worker_max_requests"):
        ServiceConfig(worker_max_requests=-2).validate()
    ServiceConfig(worker_max_rss_mb=0, worker_max_requests=0).validate()


@pytest.mark.parametrize("budget, n", [(("--worker-max-requests", "2"), 6), (("--worker-max-rss", "1"), 4)],
                         ids=["requests", "rss"])
def test_a_recycled_worker_loses_no_request(tmp_path, budget, n):
    """One worker, a budget of 2 requests, 6 distinct requests sent at once (or 1 MB, spent by
    every answer and past the hard limit at once, so that each request waits for a successor:
    4 requests): each is answered once, with its own id; the worker is recycled on the way and
    its successors plan the requests still queued."""
    log = tmp_path / "svc.log"
    svc = ServiceProcess(*FAKE, "--workers", "1", "--queue", "8", *budget, log=log)
    try:
        health = svc.wait_until("ok", timeout=60)
        assert health["memory"]["recycled"] == 0
        session = _zenoh_session(svc.endpoint)
        try:
            # 'side' makes the fake planner sleep 'duration' s: the queue holds the rest meanwhile
            payloads = [json.dumps({"kind": "side", "length": 0.1 + 0.01 * i, "duration": 0.4, "id": f"r{i}"}).encode()
                        for i in range(n)]
            results = send_all(session, f"{svc.prefix}/step", payloads, timeout=60)
        finally:
            session.close()
        assert [r[0] for r in results] == ["ok"] * n, results
        assert [r[1]["id"] for r in results] == [f"r{i}" for i in range(n)]
        # (on a loaded machine a successor may take longer to start than the 6 requests take)
        deadline = time.monotonic() + 30
        with svc.client() as client:
            while client.health(timeout=5)["memory"]["recycled"] == 0 and time.monotonic() < deadline:
                time.sleep(0.2)
            client.step({"kind": "side", "length": 0.3, "duration": 0.1, "id": "after"}, timeout=30)
            health = client.health(timeout=5)
        time.sleep(0.2)
        lines = svc.log_lines()
        requests = [ln for ln in lines if ln.get("event") == "request"]
        assert sorted(ln["id"] for ln in requests) == sorted([f"r{i}" for i in range(n)] + ["after"])  # once each
        assert all(ln["status"] == "ok" for ln in requests)
        recycled = [ln for ln in lines if ln.get("event") == "worker" and ln.get("state") == "recycled"]
        # (the health was read before these lines: a recycle may have been logged since)
        assert len(recycled) >= 1 and 1 <= health["memory"]["recycled"] <= len(recycled)
        assert len({ln["worker"] for ln in requests}) >= 2  # planned by the worker and a successor
        assert not [ln for ln in lines if ln.get("event") == "worker" and ln.get("state") == "replaced"]
        assert health["workers"]["ready"] == 1 and len(health["memory"]["worker_pids"]) == 1
        # the retired workers exited (no zombies left behind)
        retired = {ln["pid"] for ln in recycled}
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_is_worker(p) for p in retired):
            time.sleep(0.2)
        assert not any(_is_worker(p) for p in retired)
    finally:
        svc.stop()


def _is_worker(pid: int) -> bool:
    """Whether ``pid`` is a planner worker (a multiprocessing spawn child, not its resource
    tracker) still alive."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read().replace(b"\0", b" ")
        with open(f"/proc/{pid}/stat", "rb") as f:
            state = f.read().rsplit(b")", 1)[1].split()[0]
    except OSError:
        return False
    return b"spawn_main" in cmd and state != b"Z"


def test_a_worker_over_its_shed_level_drops_its_planners_oldest_sizes():
    """:func:`service.worker_process.release`: under the level nothing is dropped; over it
    the heap is trimmed and the planner shrinks step by step (3, 2, 1, none kept) until the
    process is under, here never (a level of 1 MB)."""
    from service.worker_process import release, rss_mb

    class Planner:
        def __init__(self) -> None:
            self.kept: list[int] = []

        def shrink(self, keep: int) -> None:
            self.kept.append(keep)

    trims: list[int] = []
    planner = Planner()
    now = rss_mb(__import__("os").getpid())
    assert now is not None and now > 1.0
    assert release(planner, trims.append, 10.0 * now) == pytest.approx(now, rel=0.5) and planner.kept == [] and not trims
    after = release(planner, trims.append, 1.0)
    assert planner.kept == [3, 2, 1, 0] and len(trims) == 5 and after is not None and after > 1.0
    release(object(), trims.append, 1.0)  # a planner that cannot shrink: the heap trimmed only
    assert len(trims) == 6
