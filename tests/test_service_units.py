"""Service pieces without a network: plan templates, the cache, settings, error parsing."""

from __future__ import annotations

import json

import pytest

from service.cache import CachedAnswer, PlanCache, cache_key
from service.client import NoReply, ServiceError
from service.config import ServiceConfig, client_session_config, server_session_config
from service.protocol import error_payload, make_template, render_plan


def test_plan_template_takes_each_request_id():
    plan = {"schema": "centaurob.plan/1", "id": "first", "status": "ok",
            "request": {"kind": "stop", "id": "first", "rate_hz": 200.0}, "t": [0.0, 0.005]}
    template = make_template(plan)
    a = json.loads(render_plan(template, "second"))
    assert a["id"] == "second" and a["request"]["id"] == "second"
    assert {k: v for k, v in a.items() if k != "id"} == {**{k: v for k, v in plan.items() if k != "id"},
                                                         "request": {**plan["request"], "id": "second"}}
    b = json.loads(render_plan(template, None))
    assert b["id"] is None and "id" not in b["request"] and b["request"]["kind"] == "stop"
    tricky = 'a"b\\c{"id":'
    assert json.loads(render_plan(template, tricky))["request"]["id"] == tricky


def test_error_payload_follows_the_schema():
    err = json.loads(error_payload("busy", "full", "r1", {"queue_size": 2}))
    assert err == {"schema": "centaurob.error/1", "id": "r1", "code": "busy", "message": "full",
                   "details": {"queue_size": 2}}
    assert json.loads(error_payload("weird", "x"))["code"] == "internal"
    parsed = ServiceError.from_payload(error_payload("infeasible", "too far", None, {"limit": "length"}))
    assert parsed.code == "infeasible" and parsed.details["limit"] == "length"
    assert isinstance(ServiceError.from_payload(b"Timeout"), NoReply)


def test_cache_is_bounded_and_ignores_ids():
    cache = PlanCache(max_entries=3, max_bytes=100_000)
    assert cache_key("step", {"id": "a", "kind": "stop"}) == cache_key("step", {"kind": "stop", "id": "b"})
    assert cache_key("step", {"kind": "stop"}) != cache_key("gait", {"kind": "stop"})
    for i in range(5):
        cache.put(f"k{i}", CachedAnswer(True, b"x" * 1000))
    assert len(cache) == 3 and cache.get("k0") is None and cache.get("k4") is not None
    cache.put("big", CachedAnswer(True, b"x" * 60_000))  # more than a quarter of the budget
    assert cache.get("big") is None
    for i in range(40):
        cache.put(f"m{i}", CachedAnswer(True, b"x" * 20_000))
    assert cache.nbytes <= 100_000


def test_config_checks_and_sessions():
    ServiceConfig().validate()
    for bad in (ServiceConfig(workers=0), ServiceConfig(prefix="a/*"), ServiceConfig(time_limit_s=0),
                ServiceConfig(planner_factory="nocolon")):
        with pytest.raises(ValueError):
            bad.validate()
    conf = server_session_config()
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    client = client_session_config(["tcp/127.0.0.1:1234"], user="u", password="p")
    assert json.loads(client.get_json("transport/auth/usrpwd/user")) == "u"


def test_a_worker_that_fails_to_start_again_is_retried_and_no_job_is_lost(tmp_path, monkeypatch):
    """A worker killed by the time limit is started again after its answer; if that start
    fails (e.g. no file descriptors left) the runner tries again instead of dying with its
    queue unanswered. (Processes faked: only the runner's bookkeeping runs.)"""
    import threading
    import time

    from service import workers
    from service.logs import JsonLog

    spawns: list[float] = []

    def spawn(self):
        spawns.append(time.monotonic())
        if len(spawns) == 2:
            raise OSError("[Errno 24] Too many open files")
        self.proc = type("Proc", (), {"pid": len(spawns), "join": lambda proc, timeout=None: None})()
        self.conn = type("Conn", (), {"send": lambda conn, message: None})()
        self.ready = False

    def await_ready(self):
        self.ready = True
        return True

    def execute(self, job):
        self._replace("time limit")
        return workers.Outcome(False, code="timeout", message="no plan within the time limit")

    monkeypatch.setattr(workers._Slot, "_spawn", spawn)
    monkeypatch.setattr(workers._Slot, "_await_ready", await_ready)
    monkeypatch.setattr(workers._Slot, "_execute", execute)
    monkeypatch.setattr(workers._Slot, "_kill", lambda self: setattr(self, "ready", False))
    monkeypatch.setattr(workers.time, "sleep", lambda s: None)
    pool = workers.WorkerPool(1, 2, 1.0, None, "x:y", JsonLog(str(tmp_path / "log.jsonl")))
    pool.start()
    done = threading.Event()
    answered: list[tuple[int, str]] = []

    def on_done(i):
        def record(job, outcome):
            answered.append((i, outcome.code))
            if len(answered) == 3:
                done.set()
        return record

    for i in range(3):
        assert pool.submit(workers.Job("step", {}, on_done(i)))
    assert done.wait(10.0), answered
    assert answered == [(0, "timeout"), (1, "timeout"), (2, "timeout")]
    assert pool.slots[0].thread.is_alive() and pool.ready == 1
    events = [json.loads(line) for line in (tmp_path / "log.jsonl").read_text().splitlines()]
    assert any(e.get("state") == "start failed" for e in events)
    pool.stop(0.1)
