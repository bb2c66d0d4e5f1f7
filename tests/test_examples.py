"""Every example in ``examples/`` runs, as a user runs it, and does what its README line says.

Each runs as a script in a subprocess from a temporary folder (the planner on CasADi's
virtual machine, as everywhere in the suite). ``zenoh_client.py`` talks to a real planner
service on a free loopback port; ``export_trajectory.py`` exports the plan ``plan_step.py``
wrote; ``gait_from_file.py`` plans the one-step shipped problem ``seed_hip_shift``.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def _run(name: str, *args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    run = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, capture_output=True, text=True,
                         timeout=timeout)
    assert run.returncode == 0, f"{name}: exit {run.returncode}\n{run.stdout}\n{run.stderr[-3000:]}"
    return run


def test_every_example_is_listed_and_tested():
    readme = (EXAMPLES / "README.md").read_text()
    this = Path(__file__).read_text()
    for script in sorted(EXAMPLES.glob("*.py")):
        row = [line for line in readme.splitlines() if line.startswith(f"| [`{script.name}`]")]
        assert row, f"{script.name}: no line in examples/README.md"
        assert re.search(r"\d+ (s|min)|a second", row[0]), f"{script.name}: its README line says not how long it takes"
        assert f'"{script.name}"' in this, f"{script.name}: not run by this file"


@pytest.fixture(scope="module")
def step(tmp_path_factory) -> dict:
    cwd = tmp_path_factory.mktemp("plan_step")
    run = _run("plan_step.py", "--length", "0.25", "--duration", "4.0", "--out", "step", cwd=cwd)
    return {"out": cwd / "step", "stdout": run.stdout}


def test_plan_step(step):
    out = step["out"]
    for name in ("plan.json", "actuators.csv", "report.md", "plan.html", "lengths.png"):
        assert (out / name).stat().st_size > 1000, name
    plan = json.loads((out / "plan.json").read_text())
    assert plan["checks"]["ok"] and plan["request"]["length"] == 0.25 and plan["t"][-1] == pytest.approx(4.0)
    lines = step["stdout"].splitlines()
    assert lines[0].startswith("plan example-step: 0.250 m in 4.00 s")
    margins = [line for line in lines if line.startswith("  ")]
    assert len(margins) >= 10 and any(line.split()[0] == "velocity" for line in margins)


def test_export_trajectory(step, tmp_path):
    from mcap.reader import make_reader

    _run("export_trajectory.py", str(step["out"] / "plan.json"), "--out", "export", cwd=tmp_path)
    plan = json.loads((step["out"] / "plan.json").read_text())
    traj = json.loads((tmp_path / "export" / "joint_trajectory.json").read_text())
    assert traj["joint_names"] == plan["actuators"]["names"] and len(traj["joint_names"]) == 12
    points = traj["points"]
    assert len(points) == len(plan["t"])
    assert set(points[0]) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
    positions = np.array([p["positions"] for p in points])
    assert np.allclose(positions, plan["actuators"]["length_cmd"])
    assert np.allclose(np.array([p["effort"] for p in points]), plan["actuators"]["force_friction"])
    stamps = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points])
    assert np.allclose(stamps, plan["t"], atol=1e-9) and all(0 <= p["time_from_start"]["nanosec"] < 1e9 for p in points)
    # the rates of the commanded length: within a millimetre per second of the geometric length's
    velocities = np.array([p["velocities"] for p in points])
    assert np.abs(velocities - np.array(plan["actuators"]["velocity"])).max() < 1e-3
    with open(tmp_path / "export" / "trajectory.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {"/centaurob/joint_trajectory", "/centaurob/joint_states", "/tf"}
        for channel in topics.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            assert json.loads(schema.data)["type"] == "object"
        counts = summary.statistics.channel_message_counts
        assert counts[topics["/centaurob/joint_states"].id] == len(points) == counts[topics["/tf"].id]
        assert counts[topics["/centaurob/joint_trajectory"].id] == 1
        states = [(m.log_time, json.loads(m.data)) for _, c, m in reader.iter_messages(topics=["/centaurob/joint_states"])]
    assert np.allclose([t * 1e-9 for t, _ in states], plan["t"], atol=1e-9)
    assert np.allclose([s["position"] for _, s in states], positions)


def test_gait_from_file(tmp_path):
    run = _run("gait_from_file.py", "seed_hip_shift", "--out", "gait", cwd=tmp_path)
    assert "1 steps (shift)" in run.stdout and "dense check passed" in run.stdout
    plan = json.loads((tmp_path / "gait" / "plan.json").read_text())
    assert plan["id"] == "seed-hip-shift" and plan["checks"]["ok"]
    assert (tmp_path / "gait" / "plan.html").stat().st_size > 500_000


def test_analysis(tmp_path):
    run = _run("analysis.py", "--step-mm", "40", "--out", "analysis", cwd=tmp_path)
    assert "constant" in run.stdout and "agile" in run.stdout
    rows = (tmp_path / "analysis" / "workspace_slice.csv").read_text().splitlines()
    assert rows[0] == "x_m,y_m,z_m,agile" and len(rows) > 100
    values = np.array([[float(v) for v in row.split(",")] for row in rows[1:]])
    assert np.allclose(values[:, 2], values[0, 2])  # one slice
    assert 0 < values[:, 3].sum() < len(values)  # the agile set is a part of the level-foot set
    assert (tmp_path / "analysis" / "workspace_slice.png").stat().st_size > 1000


def test_zenoh_client(tmp_path):
    from service.testing import ServiceProcess

    service = ServiceProcess("--workers", "1", "--no-compile", log=tmp_path / "service.log")
    try:
        service.wait_until("ok", timeout=180)
        run = _run("zenoh_client.py", "--connect", service.endpoint, "--prefix", service.prefix, "--timeout", "240",
                   cwd=tmp_path)
    finally:
        service.stop()
    lines = run.stdout.splitlines()
    assert lines[0].startswith("health: ok")
    assert lines[1].startswith("plan zenoh-step: 4.00 s") and "dense check ok" in lines[1]
    assert lines[2].startswith("plan zenoh-gait: 8.00 s")
    assert "invalid_request on field 'lenght'" in lines[3]
    # the service saw exactly these requests (the client reached the real one)
    seen = [(e.get("id"), e.get("status")) for e in service.log_lines() if e.get("event") == "request"]
    assert seen == [("zenoh-step", "ok"), ("zenoh-gait", "ok"), ("zenoh-bad", "invalid_request")]
