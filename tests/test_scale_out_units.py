"""Pieces of the scale-out (issue 23) without processes: instance ids and keys, the session
configurations of an instance behind a router and of the router, and the leader's choice of
instance (:class:`service.forwarder.Forwarder.pick`) on a stand-in directory."""

from __future__ import annotations

import json

import pytest

from service.config import ServiceConfig, router_session_config, server_session_config
from service.forwarder import Forwarder, affinity_key
from service.logs import JsonLog
from service.protocol import Keys, validate_instance_id


def test_instance_ids_and_keys():
    assert validate_instance_id("host-a.1_x") == "host-a.1_x"
    for bad in ("", "a/b", "a*", "@a", "a b", "x" * 65):
        with pytest.raises(ValueError, match="instance"):
            validate_instance_id(bad)
    with pytest.raises(ValueError, match="instance"):
        ServiceConfig(instance="a/b").validate()
    keys = Keys("centaurob/planner").instance("a1")
    assert (keys.step, keys.gait, keys.health, keys.has("step")) == (
        "centaurob/planner/@a1/step", "centaurob/planner/@a1/gait", "centaurob/planner/@a1/health",
        "centaurob/planner/@a1/has/step")
    assert Keys("centaurob/planner").instance_of("centaurob/planner/alive/a1") == "a1"


def test_affinity_ignores_the_id_and_key_order():
    a = affinity_key("step", b'{"id": "x", "kind": "straight", "length": 0.3}')
    assert a == affinity_key("step", b'{"length": 0.3, "kind": "straight", "id": "y"}')
    assert a != affinity_key("gait", b'{"length": 0.3, "kind": "straight"}')
    assert affinity_key("step", b"[1, 2]") is None and affinity_key("step", b"{") is None


def get(conf, key: str):
    return json.loads(conf.get_json(key))


def test_an_instance_given_a_router_is_its_client():
    conf = server_session_config(connect=["tcp/10.0.0.1:7447"])
    assert get(conf, "mode") == "client" and get(conf, "connect/endpoints") == ["tcp/10.0.0.1:7447"]
    assert get(conf, "scouting/multicast/enabled") is False
    conf = server_session_config(listen=["tcp/0.0.0.0:7448"], connect=["tcp/10.0.0.1:7447"])
    assert get(conf, "mode") == "peer" and get(conf, "listen/endpoints") == ["tcp/0.0.0.0:7448"]
    conf = server_session_config()  # the contract's default session, unchanged
    assert get(conf, "mode") == "peer" and get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7447"]


def test_router_session():
    conf = router_session_config()
    assert get(conf, "mode") == "router" and get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7447"]
    assert get(conf, "scouting/multicast/enabled") is False
    conf = router_session_config(listen=["tcp/0.0.0.0:7447"], connect=["tcp/10.0.0.2:7447"])
    assert get(conf, "connect/endpoints") == ["tcp/10.0.0.2:7447"]


class Directory:
    def __init__(self, alive: list[str]) -> None:
        self._alive = alive

    def alive(self) -> list[str]:
        return sorted(self._alive)


def forwarder(alive: list[str], local_load: float = 0.0) -> Forwarder:
    return Forwarder(None, Keys("p"), Directory(alive), "a", lambda op, q: None, lambda: local_load,
                     lambda op, raw: None, JsonLog(None), timeout_s=10.0)


def test_the_least_loaded_instance_is_chosen_and_identical_requests_stick():
    f = forwarder(["a", "b", "c"], local_load=2.0)
    f._reports = {"b": {"status": "ok", "load": {"busy_workers": 1, "queued": 1, "workers": 2}},
                  "c": {"status": "ok", "load": {"busy_workers": 1, "queued": 2, "workers": 1}}}
    assert f.pick("k1") == "b"  # 2 / 2 workers against a's 2.0 and c's 3.0
    assert f._outstanding["b"] == 1
    assert f.pick("k1") == "b"  # in flight there: joined, whatever the load
    f._reports["b"]["load"]["queued"] = 9
    f._in_flight.clear()
    assert f.pick("k1") == "a"  # no longer in flight and much busier: the least loaded
    assert f.pick("k2", exclude={"a"}) == "c"  # b: 10 / 2 workers, c: 3 / 1
    assert f.pick("k3", prefer="c") == "c"  # a retry goes to the instance that holds it
    f._reports["c"]["status"] = "degraded"
    assert f.pick("k4", exclude={"a", "b"}) == "c"  # (nothing better left)
    assert forwarder([]).pick("k5") == "a"  # its own token may trail: itself


def test_a_router_whose_endpoint_is_taken_exits_2(capsys):
    import socket
    import threading

    from service.router import run_router

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert run_router(listen=[f"tcp/127.0.0.1:{port}"], log=JsonLog(None)) == 2
    assert "could not start" in capsys.readouterr().err
    ready, stop = threading.Event(), threading.Event()
    box: dict = {}
    thread = threading.Thread(target=lambda: box.update(rc=run_router(listen=[f"tcp/127.0.0.1:{port}"],
                                                                      log=JsonLog(None), ready=ready, stop=stop)))
    thread.start()
    assert ready.wait(10)
    stop.set()
    thread.join(10)
    assert box["rc"] == 0
