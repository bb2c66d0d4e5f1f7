"""A client we did not write: ``zenoh-cli`` (PyPI, the ``zenoh`` command) against the service.

The command lines are those of docs/service.md, *Other clients*: client mode, one loopback
endpoint, multicast scouting off, zenoh's query timeout raised from 10 s (a plan on CasADi's
virtual machine can take longer), the payload sent and the reply printed as text. The
service runs the real planner in one worker on a free loopback port.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from service.testing import ServiceProcess

ZENOH = Path(sys.executable).parent / "zenoh"


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    if not ZENOH.exists():
        pytest.fail(f"{ZENOH}: zenoh-cli is missing (it is in the dev extra: pip install -e '.[dev]')")
    svc = ServiceProcess("--workers", "1", "--no-compile", log=tmp_path_factory.mktemp("zenoh-cli") / "service.log")
    svc.wait_until("ok", timeout=180)
    yield svc
    svc.stop()


def zenoh_get(service: ServiceProcess, key: str, value: dict | None = None) -> subprocess.CompletedProcess:
    """``zenoh ... get -s KEY [-v JSON]``, as docs/service.md writes it."""
    cmd = [str(ZENOH), "--mode", "client", "--connect", service.endpoint,
           "--cfg", "scouting/multicast/enabled:false", "--cfg", "queries_default_timeout:300000",
           "get", "-s", f"{service.prefix}/{key}", "--decoder", "text"]
    if value is not None:
        cmd += ["-v", json.dumps(value), "--encoder", "text"]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=330)


def error_reply(stderr: str) -> dict:
    """The error reply zenoh-cli logs: ``Received error (b'...') on get(KEY)``."""
    match = re.search(r"Received error \((b'.*'|b\".*\")\) on get\(", stderr)
    assert match, stderr
    return json.loads(ast.literal_eval(match[1]))


def test_health(service):
    run = zenoh_get(service, "health")
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert report["status"] == "ok" and report["model"]["name"] == "centaurob"


def test_step(service):
    run = zenoh_get(service, "step", {"id": "cli-step", "kind": "straight", "length": 0.25, "duration": 4.0})
    assert run.returncode == 0, run.stderr
    plan = json.loads(run.stdout)
    assert plan["schema"] == "centaurob.plan/1" and plan["id"] == "cli-step" and plan["checks"]["ok"]
    assert plan["t"][-1] == pytest.approx(4.0) and len(plan["actuators"]["length"][0]) == 12


def test_error_reply(service):
    run = zenoh_get(service, "step", {"id": "cli-bad", "kind": "straight", "length": 0.25, "lenght": 0.3})
    assert run.stdout.strip() == ""  # no plan
    error = error_reply(run.stderr)
    assert error["schema"] == "centaurob.error/1" and error["id"] == "cli-bad"
    assert error["code"] == "invalid_request" and error["details"]["field"] == "lenght"
    run = zenoh_get(service, "step", {"id": "cli-far", "kind": "straight", "length": 9.0})
    assert error_reply(run.stderr)["code"] == "invalid_request"  # |length| > 5 m
