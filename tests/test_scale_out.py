"""Several planner instances on one prefix (issue 23), with real processes on loopback.

A ``centaurob router`` and three ``centaurob serve`` instances (the fake planner of
:mod:`service.testing`, one worker each) that listen nowhere: every instance and every client
is connected only to the router. The instances are named ``a1``, ``b2``, ``c3`` (``a1``, the
smallest, is the leader that serves the shared keys and forwards). A plan is counted from the
instances' logs: one ``request`` line with ``cached`` false per solve. The fake planner's
``side`` steps sleep their ``duration``, so that requests overlap and a kill lands mid-request.

The tests run in order on the same processes: plain load, a non-leader killed, a newcomer
joining, the leader killed, a newcomer that sorts first taking the shared keys over.
"""

from __future__ import annotations

import threading
import time
from datetime import datetime, timezone
from pathlib import Path

import pytest

from service.client import NoReply, PlannerClient, ServiceError
from service.testing import RouterProcess, ServiceProcess

FAKE = ("--planner", "service.testing:FakePlanner", "--workers", "1", "--queue", "32", "--grace", "2")
PREFIX = "scaletest/planner"


class Cluster:
    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.router = RouterProcess(log=tmp / "router.log")
        self.router.wait_ready()
        self.instances: dict[str, ServiceProcess] = {}

    def start(self, name: str) -> ServiceProcess:
        svc = ServiceProcess(*FAKE, "--instance", name, "--connect", self.router.endpoint, prefix=PREFIX,
                             log=self.tmp / f"{name}.log", listen=False)
        self.instances[name] = svc
        return svc

    def client(self) -> PlannerClient:
        return PlannerClient(connect=[self.router.endpoint], prefix=PREFIX)

    def log(self, name: str) -> list[dict]:
        return self.instances[name].log_lines()

    def plans(self) -> dict[str, list[str]]:
        """Request id -> the instances that planned it (solved, not from the cache)."""
        out: dict[str, list[str]] = {}
        for name in self.instances:
            for line in self.log(name):
                if line["event"] == "request" and not line["cached"] and not line.get("shared") and line["id"]:
                    out.setdefault(line["id"], []).append(name)
        return out

    def stop(self) -> None:
        for svc in self.instances.values():
            svc.stop(timeout=20)
        self.router.stop()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("scale"))
    try:
        for name in ("a1", "b2", "c3"):
            c.start(name)
        with c.client() as client:
            end = time.monotonic() + 60
            leaders: list[str] = []
            while time.monotonic() < end and leaders != ["a1"]:
                reports = client.instances()
                leaders = [name for name, r in sorted(reports.items()) if r["leader"]] if len(reports) == 3 else []
                time.sleep(0.1)
            assert leaders == ["a1"]
        yield c
    finally:
        c.stop()


def run_load(cluster: Cluster, requests: list[dict], clients: int = 4, timeout: float = 60) -> dict[str, list]:
    """Send ``requests`` from ``clients`` threads (each its own session, requests dealt
    round robin, one at a time per client); request id -> every answer the caller got."""
    answers: dict[str, list] = {r["id"]: [] for r in requests}
    lock = threading.Lock()

    def client_thread(k: int) -> None:
        with cluster.client() as c:
            for req in requests[k::clients]:
                try:
                    got = ("ok", c.step(req, timeout=timeout)["id"])
                except NoReply as exc:
                    got = ("no_reply", str(exc))
                except ServiceError as exc:
                    got = (exc.code, exc.id)
                with lock:
                    answers[req["id"]].append(got)

    threads = [threading.Thread(target=client_thread, args=(k,)) for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout + 30)
    return answers


_SERIES: list[str] = []


def slow(tag: str, n: int, duration: float) -> list[dict]:
    """``n`` requests, distinct from each other and from every other series (the fake planner
    sleeps ``duration`` on each)."""
    _SERIES.append(tag)
    base = 0.1 * len(_SERIES)
    return [{"kind": "side", "length": round(base + 0.001 * (i + 1), 3), "duration": duration, "id": f"{tag}{i}"}
            for i in range(n)]


def wait_leader(cluster: Cluster, expected: str, alive: list[str], timeout: float = 5.0) -> None:
    with cluster.client() as c:
        end, reports = time.monotonic() + timeout, {}
        while time.monotonic() < end:
            reports = c.instances()
            if sorted(reports) == alive and [n for n, r in reports.items() if r["leader"]] == [expected]:
                return
            time.sleep(0.05)
        raise AssertionError(f"leader not {expected} among {alive}: {reports}")


def ts(line: dict) -> float:
    return datetime.strptime(line["ts"], "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=timezone.utc).timestamp()


def test_each_instance_has_its_keys_token_and_load(cluster):
    with cluster.client() as c:
        reports = c.instances()
        assert sorted(c.alive()) == ["a1", "b2", "c3"]
        assert [name for name, r in sorted(reports.items()) if r["leader"]] == ["a1"]
        for name, report in reports.items():
            assert report["instance"] == name and report["status"] == "ok"
            assert report["load"] == {"queued": 0, "busy_workers": 0, "workers": 1, "compiled": False}
        assert c.health(instance="c3")["instance"] == "c3"
        # the instances' own keys are verbatim chunks: no wildcard reaches them
        assert [r for r in c.session.get(f"{PREFIX}/*/health", timeout=1.0)] == []
        assert c.health()["status"] == "ok"  # the shared health key


def test_distinct_requests_from_four_clients_are_planned_once(cluster):
    requests = slow("d", 60, 0.1)
    t0 = time.monotonic()
    answers = run_load(cluster, requests)
    wall = time.monotonic() - t0
    assert all(got == [("ok", rid)] for rid, got in answers.items()), answers
    plans = cluster.plans()
    assert all(plans.get(r["id"]) is not None and len(plans[r["id"]]) == 1 for r in requests), plans
    per_instance = {name: sum(1 for r in requests if plans[r["id"]] == [name]) for name in cluster.instances}
    assert all(n >= 8 for n in per_instance.values()), per_instance  # spread over all three
    # three workers in parallel: well under the sequential 6 s (2 s of sleeping each, 2.9-3.2 s
    # measured at load average 10 with the cores taken by other jobs: a bound of 3 s was flaky)
    assert wall < 60 * 0.1 * 0.6
    with cluster.client() as c:  # a gait goes the same way
        assert c.gait({"id": "g1", "steps": [{"kind": "stop"}, {"kind": "stop"}]}, timeout=10)["id"] == "g1"
    assert len(cluster.plans()["g1"]) == 1


def test_identical_requests_share_one_plan(cluster):
    """The leader sends a request identical to an earlier one (id aside) to the instance that
    planned it: its cache answers, no second instance plans it."""
    base = {"kind": "side", "length": 0.777, "duration": 0.3}
    answers = run_load(cluster, [{**base, "id": f"same{i}"} for i in range(8)], clients=4)
    assert all(got == [("ok", rid)] for rid, got in answers.items()), answers
    plans = cluster.plans()
    assert sum(len(plans.get(f"same{i}", [])) for i in range(8)) == 1, plans


def test_an_instance_killed_mid_request_loses_no_request(cluster):
    requests = slow("k", 24, 0.5)
    box: dict = {}
    load = threading.Thread(target=lambda: box.update(a=run_load(cluster, requests)))
    load.start()
    with cluster.client() as c:  # kill it while it plans one
        end = time.monotonic() + 10
        while c.health(instance="c3")["load"]["busy_workers"] == 0 and time.monotonic() < end:
            time.sleep(0.02)
    victim = cluster.instances["c3"]
    killed_at = time.time()
    victim.proc.kill()
    load.join(120)
    answers = box["a"]
    assert all(got == [("ok", rid)] for rid, got in answers.items()), answers
    plans = cluster.plans()
    assert all(len(plans[r["id"]]) == 1 for r in requests), plans
    leader = cluster.log("a1")
    left = [line for line in leader if line["event"] == "instance" and line["instance"] == "c3"
            and line["state"] == "left"]
    assert left and ts(left[0]) - killed_at < 1.0  # seen within a second
    assert any(line["event"] == "reroute" and line["lost"] == "c3" for line in leader)
    with cluster.client() as c:
        assert sorted(c.alive()) == ["a1", "b2"]


def test_an_instance_joining_under_load_gets_work_within_a_second(cluster):
    requests = slow("j", 30, 0.4)
    box: dict = {}
    load = threading.Thread(target=lambda: box.update(a=run_load(cluster, requests)))
    load.start()
    newcomer = cluster.start("d4")
    load.join(120)
    answers = box["a"]
    assert all(got == [("ok", rid)] for rid, got in answers.items()), answers
    ready = [line for line in cluster.log("d4") if line["event"] == "ready"]
    joined = [line for line in cluster.log("a1") if line["event"] == "instance" and line["instance"] == "d4"
              and line["state"] == "joined"]
    assert ready and joined and ts(joined[0]) - ts(ready[0]) < 1.0
    plans = cluster.plans()
    assert all(len(plans[r["id"]]) == 1 for r in requests), plans
    assert sum(plans[r["id"]] == ["d4"] for r in requests) >= 2  # it took some of the load
    assert newcomer.proc.poll() is None


def test_the_leader_killed_mid_request_loses_no_request(cluster):
    requests = slow("L", 16, 0.5)
    box: dict = {}
    load = threading.Thread(target=lambda: box.update(a=run_load(cluster, requests)))
    load.start()
    time.sleep(1.0)
    cluster.instances["a1"].proc.kill()
    load.join(120)
    answers = box["a"]
    assert all(got == [("ok", rid)] for rid, got in answers.items()), answers  # one answer each
    wait_leader(cluster, "b2", ["b2", "d4"])
    plans = cluster.plans()
    assert all(len(plans[r["id"]]) == 1 for r in requests), plans  # (the retries found their holder)


def test_a_newcomer_with_a_smaller_id_takes_over_without_a_gap_in_answers(cluster):
    """``a0`` sorts before the leader ``b2``: ``b2`` withdraws when it sees it, ``a0`` declares
    the shared keys 0.5 s later; a query in between finds no queryable, and the client asks
    again."""
    requests = slow("h", 24, 0.3)
    box: dict = {}
    load = threading.Thread(target=lambda: box.update(a=run_load(cluster, requests)))
    load.start()
    cluster.start("a0")
    load.join(120)
    answers = box["a"]
    assert all(got == [("ok", rid)] for rid, got in answers.items()), answers
    wait_leader(cluster, "a0", ["a0", "b2", "d4"])
    plans = cluster.plans()
    assert all(len(plans[r["id"]]) == 1 for r in requests), plans
    withdrawn = [line for line in cluster.log("b2") if line["event"] == "leader" and line["state"] == "withdrawn"]
    elected = [line for line in cluster.log("a0") if line["event"] == "leader" and line["state"] == "elected"]
    assert withdrawn and elected and ts(withdrawn[-1]) <= ts(elected[0])  # never both at once
