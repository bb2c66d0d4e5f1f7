"""Access control for several instances behind one router: the shipped
``service/zenoh-cluster.json5`` (the router's, on a test port and prefix) and
``service/zenoh-instance.json5`` (each instance's, user ``planner``).

A router with the policy, the listed instances ``planner-1`` (the leader) and ``planner-2``,
and ``planner-9``, with the instances' credentials but a name the policy does not list; each
in its own process, the fake planner, connected only through the router. The router enforces
the policy on every session connected to it: the operator is served on the shared keys (and
the leader's forwards to ``planner-2``'s own keys pass), but reaches no instance's own
``step``, ``gait``, ``window`` or ``has``; the monitor reads health only; ``planner-9`` is seen
by nobody and given nothing; a session without credentials cannot connect.
"""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from service.acl import DEFAULT_INSTANCES, cluster_policy, render_cluster_config
from service.client import NoReply, PlannerClient
from service.testing import ServiceProcess, _stop, free_port, send_all

ROOT = Path(__file__).resolve().parents[1]
USERS = dict(line.split(":", 1) for line in (ROOT / "service" / "zenoh-users.txt").read_text().split())
PREFIX = "authcluster/planner"
LISTED, UNLISTED = ("planner-1", "planner-2"), "planner-9"
FAKE = ("--planner", "service.testing:FakePlanner", "--workers", "1", "--grace", "2")


class Secured:
    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        for name, out in (("zenoh-cluster.json5", "router.json5"), ("zenoh-instance.json5", "instance.json5")):
            text = (ROOT / "service" / name).read_text()
            assert "tcp/127.0.0.1:7447" in text
            (tmp / out).write_text(text.replace("tcp/127.0.0.1:7447", self.endpoint)
                                   .replace("centaurob/planner", PREFIX))
        shutil.copy(ROOT / "service" / "zenoh-users.txt", tmp / "zenoh-users.txt")  # relative to the config
        # (the router's stderr: zenoh logs "Unknown id" when a session undeclares what it was denied)
        self.router = subprocess.Popen([sys.executable, "-m", "service", "router",
                                        "--config", str(tmp / "router.json5"), "--log", str(tmp / "router.log")],
                                       stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.instances: dict[str, ServiceProcess] = {}

    def wait_router(self, timeout: float = 30.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            assert self.router.poll() is None, "the router exited"
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5):
                    return
            except OSError:
                time.sleep(0.05)
        raise TimeoutError("router not listening")

    def start(self, name: str) -> None:
        self.instances[name] = ServiceProcess("--config", str(self.tmp / "instance.json5"), "--instance", name, *FAKE,
                                              port=self.port, prefix=PREFIX, log=self.tmp / f"{name}.log",
                                              listen=False)

    def client(self, user: str | None = None) -> PlannerClient:
        return PlannerClient(connect=[self.endpoint], prefix=PREFIX, user=user,
                             password=USERS[user] if user else None)

    def planned(self) -> dict[str, list[str]]:
        """Instance -> the request ids it planned (solved, not from its cache)."""
        return {name: [line["id"] for line in svc.log_lines()
                       if line["event"] == "request" and not line["cached"] and not line.get("shared")]
                for name, svc in self.instances.items()}

    def seen_by(self, name: str) -> set[str]:
        """The other instances that ``name`` logged as joined."""
        return {line["instance"] for line in self.instances[name].log_lines()
                if line["event"] == "instance" and line["state"] == "joined"}

    def stop(self) -> None:
        for svc in self.instances.values():
            svc.stop(timeout=20)
        _stop(self.router, 15, 20)


@pytest.fixture(scope="module")
def secured(tmp_path_factory):
    s = Secured(tmp_path_factory.mktemp("authcluster"))
    try:
        s.wait_router()
        for name in (*LISTED, UNLISTED):
            s.start(name)
        with s.client("operator") as op:
            end, reports = time.monotonic() + 60, {}
            while time.monotonic() < end:
                reports = op.instances()
                ready = any(line["event"] == "ready" for line in s.instances[UNLISTED].log_lines())
                if sorted(reports) == list(LISTED) and reports["planner-1"]["leader"] and ready:
                    break
                time.sleep(0.1)
            else:
                raise AssertionError(f"instances not ready: {reports}")
        yield s
    finally:
        s.stop()


def test_the_shipped_router_configuration_is_the_generators_output():
    assert (ROOT / "service" / "zenoh-cluster.json5").read_text() == render_cluster_config(DEFAULT_INSTANCES)
    keys = [k for r in cluster_policy(["a", "b"], "p")["rules"] for k in r["key_exprs"]]
    assert "p/@a/**" in keys and "p/@b/**" in keys and "p/@a/health" in keys and "p/alive/b" in keys
    for bad in ([], ["a", "a"], ["a/b"], ["*"]):
        with pytest.raises(ValueError):
            cluster_policy(bad)


def test_the_command_line_writes_it_for_any_names(tmp_path):
    out = subprocess.run([sys.executable, "-m", "service", "cluster-config", "--instance", "left",
                          "--instance", "right", "--prefix", "lab/planner", "--out", str(tmp_path / "router.json5")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "router.json5").read_text() == render_cluster_config(["left", "right"], "lab/planner")
    out = subprocess.run([sys.executable, "-m", "service", "cluster-config", "--instance", "a/b"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "instance 'a/b'" in out.stderr


def test_without_valid_credentials_nothing_connects(secured):
    with pytest.raises(NoReply, match="cannot connect"):
        secured.client()
    with pytest.raises(NoReply, match="cannot connect"):
        PlannerClient(connect=[secured.endpoint], prefix=PREFIX, user="operator", password="wrong")


def test_the_operator_is_served_and_the_leader_forwards_under_the_acl(secured):
    with secured.client("operator") as op:
        assert op.health()["status"] == "ok"
        assert op.health(instance="planner-2")["instance"] == "planner-2"
        assert sorted(op.alive()) == list(LISTED)
        # distinct requests at once (the fake planner sleeps 0.3 s on each): the leader keeps
        # some and forwards others to planner-2's own key
        reqs = [{"kind": "side", "length": round(0.1 + 0.01 * i, 3), "duration": 0.3, "id": f"fw{i}"}
                for i in range(8)]
        results = send_all(op.session, f"{PREFIX}/step", [json.dumps(r).encode() for r in reqs], timeout=20)
    assert [(kind, body.get("id")) for kind, body, _ in results] == [("ok", r["id"]) for r in reqs]
    time.sleep(0.3)  # (the log lines of the last answers)
    planned = {name: sorted(i for i in ids if i.startswith("fw")) for name, ids in secured.planned().items()}
    assert planned["planner-1"] and planned["planner-2"], planned
    assert sorted(planned["planner-1"] + planned["planner-2"]) == sorted(r["id"] for r in reqs), planned
    assert planned[UNLISTED] == []


def test_the_operator_reaches_no_instances_own_keys(secured):
    body = json.dumps({"kind": "stop", "id": "own"})
    with secured.client("operator") as op, secured.client("operator") as other:
        for key in ("@planner-1/step", "@planner-2/step", "@planner-2/gait", "@planner-1/window",
                    "@planner-2/has/step"):
            assert list(op.session.get(f"{PREFIX}/{key}", payload=body, timeout=2.0)) == [], key
        # nor may it serve the shared keys or pose as an instance
        got: list[str] = []
        queryable = op.session.declare_queryable(f"{PREFIX}/step", lambda q: got.append(str(q.key_expr)))
        token = op.session.liveliness().declare_token(f"{PREFIX}/alive/planner-3")
        time.sleep(0.5)
        assert other.step({"kind": "stop", "id": "shared"}, timeout=10)["id"] == "shared"
        assert got == []
        assert sorted(other.alive()) == list(LISTED)
        queryable.undeclare()
        token.undeclare()
    assert not any("own" in ids for ids in secured.planned().values())
    assert "planner-3" not in secured.seen_by("planner-1") | secured.seen_by("planner-2")


def test_the_monitor_reads_health_and_plans_nothing(secured):
    with secured.client("monitor") as mon:
        assert mon.health()["status"] == "ok"
        assert sorted(mon.alive()) == list(LISTED)
        assert sorted(mon.instances()) == list(LISTED)  # each instance's @NAME/health
        with pytest.raises(NoReply):
            mon.step({"kind": "stop", "id": "mon"}, timeout=2)
        assert list(mon.session.get(f"{PREFIX}/@planner-1/step", payload=json.dumps({"kind": "stop"}),
                                    timeout=1.0)) == []
    assert not any("mon" in ids for ids in secured.planned().values())


def test_an_instance_the_policy_does_not_list_is_seen_by_nobody_and_given_nothing(secured):
    # it runs, and sees the listed instances (their tokens reach every instance) ...
    assert any(line["event"] == "ready" for line in secured.instances[UNLISTED].log_lines())
    assert secured.seen_by(UNLISTED) == set(LISTED)
    # ... but its token and its own keys do not pass the router
    assert secured.seen_by("planner-1") == {"planner-2"} and secured.seen_by("planner-2") == {"planner-1"}
    with secured.client("operator") as op:
        assert UNLISTED not in op.alive()
        with pytest.raises(NoReply):
            op.health(instance=UNLISTED, timeout=1.0)
    assert secured.planned()[UNLISTED] == []
