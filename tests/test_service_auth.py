"""Access control: the shipped ``service/zenoh-auth.json5`` (on a test port and prefix) lets
only authenticated users in, and its policy lets the operator plan and the monitor only read
health. The service runs with the fake planner: this is about who gets answered."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from service.client import NoReply, PlannerClient
from service.testing import ServiceProcess, free_port

ROOT = Path(__file__).resolve().parents[1]
USERS = dict(line.split(":", 1) for line in (ROOT / "service" / "zenoh-users.txt").read_text().split())


@pytest.fixture(scope="module")
def secured(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("auth")
    port, prefix = free_port(), "authtest/planner"
    text = (ROOT / "service" / "zenoh-auth.json5").read_text()
    assert "tcp/127.0.0.1:7447" in text and "centaurob/planner" in text
    (tmp / "server.json5").write_text(text.replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{port}")
                                      .replace("centaurob/planner", prefix))
    shutil.copy(ROOT / "service" / "zenoh-users.txt", tmp / "zenoh-users.txt")  # relative to the config
    client_text = (ROOT / "service" / "zenoh-operator.json5").read_text()
    (tmp / "operator.json5").write_text(client_text.replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{port}"))
    svc = ServiceProcess("--config", str(tmp / "server.json5"), "--planner", "service.testing:EchoPlanner",
                         port=port, prefix=prefix, listen=False)
    try:
        svc.wait_until("ok", timeout=60, user="operator", password=USERS["operator"])
        yield svc, tmp
    finally:
        svc.stop()


def test_unauthenticated_clients_get_nothing(secured):
    svc, _ = secured
    with pytest.raises(NoReply, match="cannot connect"):
        PlannerClient(connect=[svc.endpoint], prefix=svc.prefix)
    with pytest.raises(NoReply, match="cannot connect"):
        PlannerClient(connect=[svc.endpoint], prefix=svc.prefix, user="operator", password="wrong")
    # a peer without credentials opens a session but the service never talks to it
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([svc.endpoint]))
    session = zenoh.open(conf)
    try:
        time.sleep(0.5)
        assert list(session.get(f"{svc.prefix}/health", timeout=1.0)) == []
        step = json.dumps({"kind": "stop"})
        assert list(session.get(f"{svc.prefix}/step", payload=step, timeout=1.0)) == []
    finally:
        session.close()


def test_the_operator_is_served_and_the_monitor_only_reads_health(secured):
    svc, tmp = secured
    with svc.client(user="operator", password=USERS["operator"]) as op:
        assert op.step({"kind": "stop", "id": "auth1"}, timeout=10)["id"] == "auth1"
        assert op.health()["status"] == "ok"
    with svc.client(user="monitor", password=USERS["monitor"]) as mon:
        assert mon.health()["status"] == "ok"
        assert len(mon.alive()) == 1
        with pytest.raises(NoReply):
            mon.step({"kind": "stop"}, timeout=2)
    # the command line with the operator's client configuration
    out = subprocess.run([sys.executable, "-m", "service", "request", "health", "--zenoh-config",
                          str(tmp / "operator.json5"), "--prefix", svc.prefix],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["status"] == "ok"
    out = subprocess.run([sys.executable, "-m", "service", "request", "health", "--connect", svc.endpoint,
                          "--prefix", svc.prefix], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "cannot connect" in out.stderr


def test_an_operator_can_neither_serve_nor_pose_as_the_service(secured):
    """An operator's own queryable on the shared step key and a token posing as an instance
    are refused by the service: another operator's request is planned by the service alone,
    and only the service's token is seen."""
    svc, _ = secured
    with svc.client(user="operator", password=USERS["operator"]) as op, \
            svc.client(user="operator", password=USERS["operator"]) as other:
        got: list[str] = []
        queryable = op.session.declare_queryable(f"{svc.prefix}/step", lambda q: got.append(str(q.key_expr)))
        token = op.session.liveliness().declare_token(f"{svc.prefix}/alive/impostor")
        try:
            time.sleep(0.5)
            assert other.step({"kind": "stop", "id": "auth2"}, timeout=10)["id"] == "auth2"
            assert got == []
            assert len(other.alive()) == 1 and "impostor" not in other.alive()
        finally:
            token.undeclare()
            queryable.undeclare()
