"""The service with the real planner, over real zenoh sessions on loopback.

One service (2 workers) serves the whole module. Real solves take seconds to tens of seconds,
so they are kept to one batch, sent at once at the start: a round trip of every step kind and
one infeasible step. Everything after it (malformed requests, 8 concurrent clients, the
500-request soak) is answered by validation, the health queryable or the plan cache, which is
a product feature: an identical request (ids aside) is answered from the cache with its own id.
"""

from __future__ import annotations

import json
import random
import subprocess
import sys
import threading
import time

import pytest

from planner.requests import normalize_step
from service.client import ServiceError
from service.testing import ServiceProcess, send_all

REST = {"p": [0.0, 0.0, 1.07], "q": [0.0, 0.0, 0.0, 1.0]}


def _moving_start(model, hip_v):
    start = normalize_step({"kind": "stop"}, model)["start"]
    start["hip_v"] = hip_v
    return start


def kinds(model) -> dict[str, dict]:
    """One inexpensive request of every kind (where the optimizer's own tests have one, the same
    step: those are the ones kept working)."""
    return {
        "straight": {"kind": "straight", "length": 0.3, "duration": 4.0},
        "side": {"kind": "side", "length": 0.2},
        "turn": {"kind": "turn", "angle": 0.4363},  # 25 deg, one segment
        "swing": {"kind": "swing", "target": {"foot": 2, "pose": {"p": [0.05, 0.211, 0.07], "q": [0, 0, 0, 1]}}},
        "shift": {"kind": "shift", "target": {"hip": {"p": [0.1, 0.0, 1.05], "q": [0, 0, 0, 1]}}, "duration": 1.5},
        "stand": {"kind": "stand", "target": {"hip": {"p": [0.0, 0.0, 1.05], "q": [0, 0, 0, 1]}}},
        "stop": {"kind": "stop", "start": _moving_start(model, [0.05, 0.0, 0.0, 0.0, 0.0, 0.0])},
        "custom": {"kind": "custom", "target": {"phases": [
            {"name": "sway", "support": "both", "duration": 1.0,
             "hip_pose": {"p": [0.03, 0.0, 1.07], "q": [0, 0, 0, 1]}}]}},
    }


def infeasible_request(model) -> dict:
    """A robot moving at 1 m/s: stopping it exceeds the actuators' rate limit at once."""
    return {"kind": "stop", "start": _moving_start(model, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0])}


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    svc = ServiceProcess("--workers", "2", "--queue", "16", "--time-limit", "400",
                         log=tmp_path_factory.mktemp("real") / "service.log")
    try:
        svc.wait_until("ok", timeout=300)
        yield svc
    finally:
        svc.stop()


@pytest.fixture(scope="module")
def client(real):
    with real.client() as c:
        yield c


@pytest.fixture(scope="module")
def first_batch(real, client, model):
    """Every kind and the infeasible step, sent at once; ``{name: (ok|err, body, seconds)}``."""
    requests = {name: {**req, "id": f"rt-{name}"} for name, req in kinds(model).items()}
    requests["infeasible"] = {**infeasible_request(model), "id": "rt-infeasible"}
    payloads = [json.dumps(r).encode() for r in requests.values()]
    results = send_all(client.session, client.keys.step, payloads, timeout=600)
    return requests, dict(zip(requests, results))


@pytest.fixture(scope="module")
def checker(model):
    """``centaurob check`` as a function (the CLI's own code), or None before it exists."""
    try:
        from planner.kinematics.robot import RobotKinematics
        from planner.profiles.check import check_plan
    except ImportError:
        return None
    kin = RobotKinematics(model)
    return lambda plan: check_plan(plan, model, kin=kin)


@pytest.mark.parametrize("kind", ["straight", "side", "turn", "swing", "shift", "stand", "stop", "custom"])
def test_round_trip_of_every_kind(first_batch, checker, kind, model):
    requests, results = first_batch
    status, plan, _ = results[kind]
    assert status == "ok", plan
    assert plan["schema"] == "centaurob.plan/1" and plan["status"] == "ok" and plan["id"] == f"rt-{kind}"
    assert plan["model"]["sha256"] == model.sha256
    assert plan["request"] == normalize_step(requests[kind], model)  # the normalised request, echoed
    assert plan["checks"]["ok"] is True
    n = len(plan["t"])
    assert n >= 2 and plan["t"][0] == 0.0 and len(plan["actuators"]["length"]) == n
    if checker is not None:
        res = checker(plan)
        assert res.ok, res.violations[:5]


def test_a_reply_passes_the_check_command(first_batch, tmp_path):
    _, results = first_batch
    _, plan, _ = results["shift"]
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    out = subprocess.run([sys.executable, "-m", "planner.cli", "check", str(path)], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_client_writes_the_offline_files(first_batch, real, tmp_path):
    _, results = first_batch
    assert results["straight"][0] == "ok"
    out = subprocess.run([sys.executable, "-m", "service", "request", "step", "--kind", "straight", "--length", "0.3",
                          "--duration", "4.0", "--id", "files", "--connect", real.endpoint, "--prefix", real.prefix,
                          "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "plan files: straight" in out.stdout
    names = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"plan.json", "actuators.csv", "report.md"} <= names
    assert any(n.endswith(".png") for n in names) or "matplotlib" in out.stderr
    assert "plan.html" in names or "centaurob-planner[view]" in out.stderr  # the 3-D replay, or why not
    assert json.loads((tmp_path / "out" / "plan.json").read_text())["id"] == "files"


def test_infeasible_step_names_the_limit(first_batch):
    _, results = first_batch
    status, err, _ = results["infeasible"]
    assert status == "err" and err["schema"] == "centaurob.error/1"
    assert err["code"] == "infeasible" and err["id"] == "rt-infeasible"
    assert err["details"]["limit"] and ("time" in err["details"] or "where" in err["details"])


def test_a_step_cut_off_by_its_own_time_limit_is_a_timeout_and_planned_again(first_batch, real, client):
    """The real planner through a worker: a feasible step given 50 ms has no plan yet, which is
    ``timeout`` naming the limit, not ``infeasible``; the same request again is planned again
    (``timeout`` is not cached)."""
    request = {"kind": "straight", "length": 0.31, "duration": 4.0, "options": {"time_limit_s": 0.05}}
    for rid in ("tl-1", "tl-2"):
        with pytest.raises(ServiceError) as err:
            client.step({**request, "id": rid}, timeout=120)
        assert err.value.code == "timeout" and err.value.id == rid
        assert err.value.details["time_limit_s"] == 0.05 and err.value.details["limit"]
    answers = [line for line in real.log_lines() if line["event"] == "request" and line["id"] in ("tl-1", "tl-2")]
    assert [(a["status"], a["cached"]) for a in answers] == [("timeout", False), ("timeout", False)]


MALFORMED = [
    (b'{"kind": "straight", "length": 0.3', "payload"),
    (b"\x80\x81", "payload"),
    (b'["kind", "straight"]', "payload"),
    (b'{"kind": "straight", "length": 0.3, "legnth": 1}', "legnth"),
    (b'{"kind": "straight", "length": "far"}', "length"),
    (b'{"kind": "hop"}', "kind"),
    (b'{"kind": "turn"}', "angle"),
    (b'{"kind": "swing", "target": {"foot": 1}}', "target.pose"),
    (b'{"kind": "straight", "length": NaN}', "length"),
    (b'{"kind": "straight", "length": Infinity}', "length"),
    (b'{"kind": "straight", "length": 0.3, "duration": -1}', "duration"),
    (b'{"kind": "straight", "length": 0.3, "rate_hz": 5000}', "rate_hz"),
    (b'{"kind": "straight", "length": 7.5}', "length"),
    (b'{"kind": "stop", "start": {"hip": {"p": [0, 0, 1.07], "q": [0, 0, 0, 0]}, "foot1": '
     + json.dumps(REST).encode() + b', "foot2": ' + json.dumps(REST).encode() + b"}}", "start.hip.q"),
    (b'{"kind": "stop", "id": "' + b"x" * (1 << 20) + b'"}', "payload"),
    (b"", "payload"),
]


@pytest.mark.parametrize("payload, field", MALFORMED, ids=[f for _, f in MALFORMED])
def test_malformed_requests_are_refused_and_the_service_goes_on(first_batch, client, payload, field):
    requests, _ = first_batch
    with pytest.raises(ServiceError) as err:
        client.call(client.keys.step, payload, timeout=10)
    assert err.value.code == "invalid_request" and err.value.details["field"] == field
    plan = client.step({**requests["shift"], "id": "next"}, timeout=10)  # answered from the cache
    assert plan["id"] == "next" and plan["status"] == "ok"


def test_malformed_gait_names_the_step(first_batch, client):
    with pytest.raises(ServiceError) as err:
        client.gait({"steps": [{"kind": "stop"}, {"kind": "straight", "length": 9}]}, timeout=10)
    assert err.value.code == "invalid_request" and err.value.details["field"] == "steps[1].length"


def _mixed_requests(first_batch, prefix: str, n: int, seed: int, smallest: int | None = None):
    """``n`` requests mixing cached plans (of the ``smallest`` plans only, if given), invalid
    requests and health queries."""
    requests, results = first_batch
    cached = sorted((name for name, r in results.items() if r[0] == "ok"), key=lambda k: len(results[k][1]["t"]))
    cached = cached[:smallest] if smallest else cached
    rng = random.Random(seed)
    out = []
    for i in range(n):
        rid = f"{prefix}-{i}"
        roll = rng.random()
        if roll < 0.6:
            out.append(("step", {**requests[rng.choice(cached)], "id": rid}))
        elif roll < 0.8:
            out.append(("step", {"kind": "straight", "length": 99, "id": rid}))
        else:
            out.append(("health", rid))
    return out


def _ask(c, what, body):
    if what == "health":
        return "health", c.health(timeout=10)
    try:
        return "ok", c.step(body, timeout=20)
    except ServiceError as exc:
        return exc.code, {"id": exc.id, "field": exc.details.get("field")}


def test_eight_concurrent_clients(first_batch, real):
    answers: dict[int, list] = {}
    errors: list = []

    def run(k: int) -> None:
        try:
            with real.client() as c:
                answers[k] = [(what, body, _ask(c, what, body)) for what, body in
                              _mixed_requests(first_batch, f"c{k}", 10, seed=k)]
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors and len(answers) == 8
    ids = []
    for k, items in answers.items():
        assert len(items) == 10
        for what, body, (status, reply) in items:
            if what == "health":
                assert status == "health" and reply["status"] in ("ok", "busy")
                continue
            assert reply["id"] == body["id"]  # each reply is the answer to its own request
            assert status == ("invalid_request" if body.get("length") == 99 else "ok")
            ids.append(body["id"])
    assert len(ids) == len(set(ids))
    logged = [line["id"] for line in real.log_lines() if line["event"] == "request" and str(line["id"]).startswith("c")]
    assert sorted(logged) == sorted(ids)  # none lost, none answered twice


def test_soak_500_sequential_requests(first_batch, real, client):
    for what, body in _mixed_requests(first_batch, "warm", 20, seed=99):
        _ask(client, what, body)
    rss0 = real.rss_mb()
    t0 = time.monotonic()
    failures = []
    for what, body in _mixed_requests(first_batch, "soak", 500, seed=1, smallest=4):
        status, reply = _ask(client, what, body)
        expected = "health" if what == "health" else ("invalid_request" if body.get("length") == 99 else "ok")
        if status != expected or (what != "health" and reply["id"] != body["id"]):
            failures.append((body, status))
    growth = real.rss_mb() - rss0
    assert not failures, failures[:3]
    assert growth < 50.0, f"RSS grew by {growth:.1f} MB over 500 requests"
    assert time.monotonic() - t0 < 120


def test_health_counts_the_work(first_batch, client):
    health = client.health()
    assert health["status"] == "ok" and health["in_flight"] == 0 and health["queued"] == 0
    assert health["served"] >= 8 and health["errors"] >= 1 and health["cache"]["hits"] > 0
    assert health["workers"] == {"total": 2, "ready": 2, "replaced": 0}
