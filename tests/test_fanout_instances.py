"""A gait's windows fanned out across instances (issue 23): the assignment by load, the
validation of a window another instance sends, and a router with two single-worker instances
(the fake planner, each in its own process, connected only through the router) that share a
gait's windows, lose one of them mid-gait, and still answer the gait once."""

from __future__ import annotations

import json
import random
import signal
import threading
import time

import pytest

from planner.model import load
from planner.requests import InvalidRequest, normalize_gait
from service.fanout import windows
from service.fanout_instances import Capacity, assign, read_window_request, window_request
from service.testing import RouterProcess, ServiceProcess

FAKE = ("--planner", "service.testing:FakePlanner", "--workers", "1", "--queue", "16", "--grace", "2")
PREFIX = "fanouttest/planner"


@pytest.fixture(scope="module")
def model():
    return load()


def test_windows_go_where_the_workers_are_free():
    idle = {"b": Capacity(0, 1), "c": Capacity(0, 1)}
    assert assign(4, Capacity(0, 1), idle) == [None, "b", "c", None]  # this instance first on a tie
    assert assign(3, Capacity(0, 1), {"b": Capacity(3, 1)}) == [None, None, None]  # b's queue is long
    assert assign(3, Capacity(0, 1), {"b": Capacity(0, 4)}).count("b") == 2
    assert assign(2, Capacity(1, 1), {"b": Capacity(0, 2)}) == ["b", "b"]
    rng = random.Random(5)
    for _ in range(300):  # windows of equal cost: the last one ends as soon as it can
        caps = {f"i{k}": Capacity(rng.randint(0, 4), rng.randint(1, 3)) for k in range(rng.randint(0, 3))}
        local, n = Capacity(rng.randint(0, 4), rng.randint(1, 3)), rng.randint(1, 9)
        out = assign(n, local, caps)
        every = {None: local, **caps}
        assert len(out) == n and set(out) <= set(every)
        # the rounds of work until the last window ends, against the fewest that take n windows
        last = max(-((every[i].busy + out.count(i)) // -every[i].workers) for i in set(out))
        best = next(r for r in range(1, 20) if sum(max(0, r * c.workers - c.busy) for c in every.values()) >= n)
        assert last == best, (local, caps, n, out)


def test_a_window_from_another_instance_is_validated(model):
    gait = normalize_gait({"steps": [{"kind": "straight", "length": 0.2}, {"kind": "side", "length": 0.1}]}, model)
    parts = windows(gait, model)
    payload = parts[1].payload(gait)
    got = read_window_request(window_request(payload, model.sha256, "a1"), model)
    assert got["first"] == 1 and len(got["start"]) == 18 and got["steps"][0]["kind"] == "side"
    assert "start" not in got["steps"][0]  # (only the gait's first step gives one)

    def refused(field, raw):
        with pytest.raises(InvalidRequest) as err:
            read_window_request(raw, model)
        assert err.value.details["field"] == field, err.value.message

    refused("model_sha256", window_request(payload, "0" * 64, "a1"))
    refused("window.start", window_request({**payload, "start": [0.0] * 17}, model.sha256, "a1"))
    refused("window.start", window_request({**payload, "start": [float("nan")] * 18}, model.sha256, "a1")
            .replace(b"NaN", b"1e999"))
    refused("window.first", window_request({**payload, "first": -1}, model.sha256, "a1"))
    refused("length", window_request({**payload, "steps": [{**payload["steps"][0], "kind": "straight",
                                                            "length": "far"}]}, model.sha256, "a1"))
    refused("window", window_request({**payload, "extra": 1}, model.sha256, "a1"))
    refused("payload", json.dumps({"window": payload}).encode())


def _events(svc, event):
    return [ln for ln in svc.log_lines() if ln.get("event") == event]


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fanout")
    router = RouterProcess(log=tmp / "router.log")
    router.wait_ready()
    svcs = {name: ServiceProcess(*FAKE, "--instance", name, "--connect", router.endpoint, prefix=PREFIX,
                                 log=tmp / f"{name}.log", listen=False) for name in ("a1", "b2")}
    try:
        with svcs["a1"].client(connect=[router.endpoint]) as client:
            end = time.monotonic() + 60
            reports: dict = {}
            while time.monotonic() < end and not (len(reports) == 2 and all(
                    r["status"] == "ok" for r in reports.values())):
                reports = client.instances()
                time.sleep(0.1)
            assert sorted(reports) == ["a1", "b2"], reports
        yield router, svcs
    finally:
        for svc in svcs.values():
            svc.stop(timeout=20)
        router.stop()


def _gait_on(router, svc, name, steps, gid, timeout=30.0):
    """The gait sent to instance ``name``'s own key (so that it is the one that fans out)."""
    with svc.client(connect=[router.endpoint]) as client:
        raw = client.call(client.keys.instance(name).gait, json.dumps({"steps": steps, "id": gid}), timeout)
    return json.loads(raw)


def test_a_gait_is_shared_by_two_single_worker_instances(pair):
    router, svcs = pair
    steps = [{"kind": "side", "length": 0.1 + 0.01 * i, "duration": 0.6} for i in range(4)]
    t = time.monotonic()
    plan = _gait_on(router, svcs["a1"], "a1", steps, "g1")
    wall = time.monotonic() - t
    assert plan["id"] == "g1" and plan["status"] == "ok"
    sent = plan["solver"]["windows"]
    assert [[seg["step"] for seg in w] for w in sent] == [[0], [1], [2], [3]]
    assert len({seg["pid"] for w in sent for seg in w}) == 2  # a1's worker and b2's
    # (one worker alone: 2.4 s; 1.96 s was measured with three other processes on the two
    # cores, so the bound leaves room for a loaded machine)
    assert wall < 0.9 * 4 * 0.6, wall
    fan = [ln for ln in _events(svcs["a1"], "fanout") if ln["state"] == "joined"]
    assert fan[-1]["window_instances"] == ["a1", "b2", "a1", "b2"]
    remote = [ln for ln in _events(svcs["b2"], "window")]  # each of b2's windows planned once, there
    assert sorted(ln["steps"][0] for ln in remote) == [1, 3] and {ln["state"] for ln in remote} == {"planned"}
    assert not [ln for ln in _events(svcs["a1"], "window")]  # a1 planned its own as internal jobs
    # an infeasible step planned on the other instance answers the gait with its index
    from service.client import ServiceError

    bad = [*steps[:3], {"kind": "straight", "length": 3.0}]
    with pytest.raises(ServiceError) as err:
        _gait_on(router, svcs["a1"], "a1", bad, "g2")
    assert err.value.code == "infeasible" and err.value.details["step"] == 3


def test_an_instance_killed_mid_gait_loses_no_window(pair):
    """b2 dies (SIGKILL) while it plans its windows: a1 sees its token vanish, plans them itself,
    and answers the gait once; b2's windows are the only work done twice."""
    router, svcs = pair
    steps = [{"kind": "side", "length": 0.2 + 0.01 * i, "duration": 1.0} for i in range(4)]
    box: dict = {}

    def ask():
        try:
            box["plan"] = _gait_on(router, svcs["a1"], "a1", steps, "g3", timeout=40)
        except Exception as exc:  # (reported below)
            box["error"] = exc

    asker = threading.Thread(target=ask)
    asker.start()
    end = time.monotonic() + 10  # until b2 has taken its windows, then a moment into the first
    while time.monotonic() < end and not _b2_busy(router, svcs):
        time.sleep(0.05)
    time.sleep(0.3)
    svcs["b2"].proc.send_signal(signal.SIGKILL)
    asker.join(45)
    assert "error" not in box, box.get("error")
    plan = box["plan"]
    assert plan["id"] == "g3" and plan["status"] == "ok"
    assert [[seg["step"] for seg in w] for w in plan["solver"]["windows"]] == [[0], [1], [2], [3]]
    rerouted = [ln for ln in _events(svcs["a1"], "fanout") if ln["state"] == "window rerouted"]
    assert sorted(ln["window"][0] for ln in rerouted) == [1, 3] and {ln["instance"] for ln in rerouted} == {"b2"}
    joined = [ln for ln in _events(svcs["a1"], "fanout") if ln["state"] == "joined"][-1]
    assert joined["window_instances"] == ["a1"] * 4
    answers = [ln for ln in _events(svcs["a1"], "request") if ln["id"] == "g3"]
    assert len(answers) == 1 and answers[0]["status"] == "ok"


def _b2_busy(router, svcs) -> bool:
    with svcs["a1"].client(connect=[router.endpoint]) as client:
        report = client.health(instance="b2", timeout=2.0)
    return report["load"]["busy_workers"] > 0
