"""The service's mechanics over real zenoh sessions on loopback, with a fake planner
(:mod:`service.testing`) standing in for the optimizer: queue and ``busy``, time limit,
crashes, health and liveliness over start, load and shutdown, and a fuzz of the input.

Each service runs in a subprocess on its own free port and key prefix."""

from __future__ import annotations

import json
import signal
import threading
import time

import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.requests import STEP_KINDS
from service.client import NoReply, ServiceError
from service.testing import ServiceProcess, send_all

FAKE = ("--planner", "service.testing:FakePlanner")
TIME_LIMIT = 2.0


@pytest.fixture(scope="module")
def fake(tmp_path_factory):
    svc = ServiceProcess(*FAKE, "--workers", "2", "--queue", "2", "--time-limit", str(TIME_LIMIT), "--grace", "5",
                         log=tmp_path_factory.mktemp("fake") / "service.log")
    try:
        svc.wait_until("ok", timeout=60)
        yield svc
    finally:
        svc.stop()


@pytest.fixture(scope="module")
def client(fake):
    with fake.client() as c:
        yield c


def expect_error(fn, code: str) -> ServiceError:
    with pytest.raises(ServiceError) as err:
        fn()
    assert err.value.code == code, err.value
    return err.value


def test_round_trip_echoes_ids_and_caches(fake, client):
    plan = client.step({"kind": "straight", "length": 0.5, "id": "m1"}, timeout=10)
    assert plan["id"] == "m1" and plan["status"] == "ok" and plan["schema"] == "centaurob.plan/1"
    assert plan["request"]["id"] == "m1" and plan["request"]["lead_foot"] == 1 and plan["request"]["rate_hz"] == 200
    again = client.step({"kind": "straight", "length": 0.5, "id": "m2"}, timeout=10)
    assert again["id"] == "m2" and again["request"]["id"] == "m2"
    assert again["solver"]["calls"] == plan["solver"]["calls"]  # the cache answered, no second plan
    anonymous = client.step({"length": 0.5, "kind": "straight"}, timeout=10)
    assert anonymous["id"] is None and "id" not in anonymous["request"]
    gait = client.gait({"id": "g1", "steps": [{"kind": "straight", "length": 0.5}, {"kind": "stop"}]}, timeout=10)
    assert gait["id"] == "g1" and len(gait["request"]["steps"]) == 2
    lines = [line for line in fake.log_lines() if line["event"] == "request" and line["id"] in ("m1", "m2", "g1")]
    assert [(line["id"], line["kind"], line["status"], line["cached"]) for line in lines] == [
        ("m1", "straight", "ok", False), ("m2", "straight", "ok", True), ("g1", "gait", "ok", False)]
    assert all("solve_s" in line and "total_s" in line for line in lines)


def test_errors_are_answered_and_the_service_keeps_serving(fake, client):
    err = expect_error(lambda: client.step({"kind": "straight", "length": 3.5, "id": "inf"}, timeout=10), "infeasible")
    assert err.details["limit"] == "length" and err.id == "inf"
    err = expect_error(lambda: client.step({"kind": "turn", "angle": 0.2, "id": "bug"}, timeout=10), "internal")
    assert "ZeroDivisionError" in err.message and err.id == "bug"
    replaced = client.health()["workers"]["replaced"]
    target = {"foot": 1, "pose": {"p": [0.1, -0.21, 0.07], "q": [0, 0, 0, 1]}}
    err = expect_error(lambda: client.step({"kind": "swing", "target": target, "id": "crash"}, timeout=10), "internal")
    assert "died" in err.message
    t0 = time.monotonic()
    err = expect_error(lambda: client.step({"kind": "side", "length": 0.1, "duration": 30, "id": "slow"}, timeout=20),
                       "timeout")
    assert TIME_LIMIT <= time.monotonic() - t0 < TIME_LIMIT + 1.5  # (the successor starts after the answer)
    assert err.details["time_limit_s"] == TIME_LIMIT
    assert client.step({"kind": "straight", "length": 0.25, "id": "after"}, timeout=10)["id"] == "after"
    health = client.health()
    assert health["workers"]["replaced"] >= replaced + 2 and health["status"] == "ok"
    assert health["errors"] >= 4


def test_a_request_that_ran_out_of_its_own_time_limit_is_not_cached(fake, client):
    """``timeout`` depends on the machine, not only on the request: asked again, the same
    request is planned again (the worker answers, not the cache)."""
    hip = {"p": [0.0, 0.0, 1.05], "q": [0, 0, 0, 1]}
    request = {"kind": "stand", "target": {"hip": hip}, "options": {"time_limit_s": 0.5}}
    for rid in ("tl1", "tl2"):
        err = expect_error(lambda: client.step({**request, "id": rid}, timeout=10), "timeout")
        assert err.id == rid and err.details["time_limit_s"] == 0.5
    answers = [line for line in fake.log_lines() if line["event"] == "request" and line.get("id") in ("tl1", "tl2")]
    assert [(a["status"], a["cached"]) for a in answers] == [("timeout", False), ("timeout", False)]


def test_overload_gets_busy_at_once_and_memory_stays_bounded(fake, client):
    client.health()
    rss0 = fake.rss_mb(children=False)
    n = 240
    # distinct slow requests (no two share a solve): 2 run, 2 wait, the rest are busy
    payloads = [json.dumps({"kind": "side", "length": 0.001 * (i + 1), "duration": 1.2, "id": f"o{i}"}).encode()
                for i in range(n)]
    # and oversize payloads among them
    payloads += [b'{"kind": "stop", "id": "' + b"x" * (1 << 20) + b'"}'] * 8
    results = send_all(client.session, client.keys.step, payloads, timeout=15)
    busy = [r for r in results[:n] if r[0] == "err" and r[1]["code"] == "busy"]
    served = [r for r in results[:n] if r[0] == "ok"]
    assert len(busy) + len(served) == n
    assert 4 <= len(served) <= 12 and len(busy) >= n - 12
    assert max(r[2] for r in busy) < 5.0  # refused at once, not after a wait
    for kind, body, _ in results[:n]:
        assert body["id"].startswith("o")
    assert all(r[0] == "err" and r[1]["code"] == "invalid_request" and r[1]["details"]["field"] == "payload"
               for r in results[n:])
    assert fake.rss_mb(children=False) - rss0 < 40.0
    assert client.step({"kind": "straight", "length": 0.5}, timeout=10)["status"] == "ok"


def test_health_reflects_load(fake, client):
    payloads = [json.dumps({"kind": "side", "length": 0.2 + 0.01 * i, "duration": 1.5}).encode() for i in range(4)]
    box: dict = {}
    sender = threading.Thread(target=lambda: box.update(r=send_all(client.session, client.keys.step, payloads, 20)))
    sender.start()
    time.sleep(0.5)
    health = client.health()
    sender.join()
    assert health["in_flight"] == 2 and health["queued"] == 2 and health["status"] == "busy"
    assert [r[0] for r in box["r"]] == ["ok"] * 4
    assert client.health()["in_flight"] == 0


def test_start_load_and_shutdown(tmp_path):
    svc = ServiceProcess(*FAKE, "--workers", "1", "--queue", "1", "--grace", "1.5",
                         log=tmp_path / "life.log", env={"CENTAUROB_FAKE_SETUP_S": "3"})
    try:
        first = svc.wait_until("starting", timeout=30)
        assert first["workers"]["ready"] == 0
        with svc.client() as c:
            assert c.alive() == []  # no token before the planner is built
            watch = c.session.liveliness().declare_subscriber(f"{svc.prefix}/alive/**", zenoh.handlers.FifoChannel(8))
            svc.wait_until("ok", timeout=30)
            token = watch.recv()
            assert token.kind == zenoh.SampleKind.PUT
            alive, end = [], time.monotonic() + 5
            while not alive and time.monotonic() < end:  # a liveliness query may trail the token a little
                alive = c.alive()
            (instance,) = alive
            assert str(token.key_expr).endswith(instance) and c.health()["instance"] == instance
            # one solve that finishes within the grace, one that does not, one waiting
            payloads = [json.dumps({"kind": "side", "length": 0.1, "duration": 1.0, "id": "finishes"}).encode(),
                        json.dumps({"kind": "side", "length": 0.2, "duration": 1.0, "id": "waits"}).encode()]
            box: dict = {}
            sender = threading.Thread(target=lambda: box.update(r=send_all(c.session, c.keys.step, payloads, 20)))
            sender.start()
            time.sleep(0.4)
            assert c.health()["in_flight"] == 1 and c.health()["queued"] == 1
            svc.proc.send_signal(signal.SIGTERM)
            gone = watch.recv()
            assert gone.kind == zenoh.SampleKind.DELETE  # the token is withdrawn first
            sender.join()
            (a, b) = box["r"]
            assert a[0] == "ok" and a[1]["id"] == "finishes"  # in flight: answered
            assert b[0] == "err" and b[1]["code"] == "busy" and b[1]["details"]["reason"] == "shutdown"  # told
            assert svc.proc.wait(20) == 0
            with pytest.raises(NoReply):
                c.health(timeout=1.0)
            assert c.alive() == []
        events = [line["event"] for line in svc.log_lines()]
        assert events[0] == "start" and events[-1] == "stopped"
        assert events.index("ready") < events.index("stop")
    finally:
        svc.stop()


def test_abandoned_solves_are_told(tmp_path):
    svc = ServiceProcess(*FAKE, "--workers", "1", "--grace", "0.5", log=tmp_path / "abandon.log")
    try:
        svc.wait_until("ok", timeout=30)
        with svc.client() as c:
            box: dict = {}
            payload = [json.dumps({"kind": "side", "length": 0.3, "duration": 20, "id": "long"}).encode()]
            sender = threading.Thread(target=lambda: box.update(r=send_all(c.session, c.keys.step, payload, 30)))
            sender.start()
            time.sleep(0.5)
            t0 = time.monotonic()
            svc.proc.send_signal(signal.SIGINT)
            sender.join()
            assert box["r"][0][0] == "err" and box["r"][0][1]["code"] == "busy" and box["r"][0][1]["id"] == "long"
            assert svc.proc.wait(20) == 0 and time.monotonic() - t0 < 10
    finally:
        svc.stop()


# ------------------------------------------------------------------------------- fuzz

@pytest.fixture(scope="module")
def echo():
    svc = ServiceProcess("--planner", "service.testing:EchoPlanner", "--workers", "1", "--queue", "4")
    try:
        svc.wait_until("ok", timeout=60)
        with svc.client() as c:
            yield svc, c
    finally:
        svc.stop()


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats() | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=10), inner, max_size=5),
    max_leaves=20,
)
fields = st.sampled_from(["kind", "length", "angle", "target", "duration", "hip_height", "lead_foot", "start",
                          "rate_hz", "options", "id", "steps", "lenght", ""])
near_valid = st.fixed_dictionaries(
    {"kind": st.sampled_from(STEP_KINDS) | st.text(max_size=8)},
    optional={"length": st.floats(-6, 6) | json_values, "angle": st.floats(-14, 14), "duration": st.floats(-1, 200),
              "rate_hz": st.floats(0, 3000), "lead_foot": st.integers(0, 3), "hip_height": st.floats(0.5, 1.5),
              "id": st.text(max_size=30), "options": st.dictionaries(st.sampled_from(["solver", "retime", "x"]), json_values),
              "target": json_values},
)
payloads = st.one_of(
    near_valid.map(lambda d: json.dumps(d).encode()),
    st.dictionaries(fields, json_values, max_size=6).map(lambda d: json.dumps(d).encode()),
    json_values.map(lambda v: json.dumps(v).encode()),
    st.binary(max_size=64),
    st.text(max_size=64).map(str.encode),
)


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(payload=payloads, gait=st.booleans())
def test_fuzz_every_payload_is_answered(echo, payload, gait):
    svc, c = echo
    key = c.keys.gait if gait else c.keys.step
    t0 = time.monotonic()
    try:
        reply = json.loads(c.call(key, payload, timeout=5.0))
        assert reply["status"] == "ok"
    except NoReply:
        pytest.fail(f"no reply within 5 s to {payload[:200]!r}")
    except ServiceError as err:
        assert err.code == "invalid_request", err
        assert isinstance(err.details.get("field"), str) and err.details["field"]
    assert time.monotonic() - t0 < 5.0


def test_after_the_fuzz_the_service_is_healthy(echo):
    svc, c = echo
    health = c.health()
    assert health["status"] == "ok" and health["served"] + health["errors"] >= 1000
    assert svc.proc.poll() is None


# ------------------------------------------------------------------------ command line

def cli(*args: str, timeout: float = 120):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "service", *args], capture_output=True, text=True, timeout=timeout)


def test_request_commands_print_and_exit_with_the_outcome(fake, tmp_path):
    where = ("--connect", fake.endpoint, "--prefix", fake.prefix)
    out = cli("request", "step", "--kind", "straight", "--length", "0.4", "--id", "cli1", *where)
    assert out.returncode == 0, out.stderr
    assert "plan cli1: straight" in out.stdout
    out = cli("request", "step", "--kind", "straight", "--length", "0.4", "--lead-foot", "2", "--json", *where)
    assert out.returncode == 0 and json.loads(out.stdout)["request"]["lead_foot"] == 2
    out = cli("request", "step", "--kind", "turn", "--length", "0.4", *where)
    assert out.returncode == 1 and "invalid_request" in out.stderr and '"field": "length"' in out.stderr
    problem = tmp_path / "walk.toml"
    problem.write_text('rate_hz = 100\n[[steps]]\nkind = "straight"\nlength = 0.2\n[[steps]]\nkind = "stop"\n')
    out = cli("request", "gait", str(problem), "--id", "g-cli", "--json", *where)
    assert out.returncode == 0, out.stderr
    plan = json.loads(out.stdout)
    assert plan["id"] == "g-cli" and plan["rate_hz"] == 100 and len(plan["request"]["steps"]) == 2
    out = cli("request", "step", "--kind", "stop", "--connect", fake.endpoint, "--prefix", "nobody/here", "--timeout", "2")
    assert out.returncode == 2 and "no reply" in out.stderr


def test_a_planner_that_cannot_be_built_degrades_the_service(tmp_path):
    svc = ServiceProcess("--planner", "service.no_such_module:Planner", log=tmp_path / "degraded.log")
    try:
        health = svc.wait_until("degraded", timeout=60)
        assert "no_such_module" in health["failures"][0]
        with svc.client() as c:
            err = expect_error(lambda: c.step({"kind": "stop", "id": "d1"}, timeout=10), "internal")
            assert "could not be built" in err.message and err.id == "d1"
    finally:
        assert svc.stop() == 0


def test_an_idle_worker_switches_to_the_compiled_functions_once_they_exist(tmp_path):
    """The workers of a service start on CasADi's VM when the compiled functions are missing;
    once a build has finished (here: a stand-in planner watching a file), an idle worker
    switches and the next plans come from the compiled functions."""
    stamp = tmp_path / "built"
    svc = ServiceProcess("--planner", "service.testing:CompilingPlanner", log=tmp_path / "service.log",
                         env={"CENTAUROB_FAKE_STAMP": str(stamp)})
    try:
        svc.wait_until("ok", timeout=60)
        with svc.client() as c:
            assert c.step({"kind": "straight", "length": 0.4}, timeout=10)["solver"]["compiled"] is False
            stamp.touch()
            deadline, length, compiled = time.monotonic() + 20.0, 0.41, False
            while not compiled and time.monotonic() < deadline:
                time.sleep(1.5)  # the worker looks once a second while idle
                compiled = c.step({"kind": "straight", "length": length}, timeout=10)["solver"]["compiled"]
                length += 0.01  # (a new request each time: the cache must not answer)
            assert compiled
        ready = [json.loads(line) for line in (tmp_path / "service.log").read_text().splitlines()
                 if '"state": "ready"' in line]
        assert ready and ready[0]["compiled"] is False
        # a fake planner: no background build was started
        assert '"compile"' not in (tmp_path / "service.log").read_text()
    finally:
        assert svc.stop() == 0
