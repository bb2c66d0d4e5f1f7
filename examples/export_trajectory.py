"""The 12 actuator profiles of a plan as a ROS-style JointTrajectory (JSON) and an MCAP file.

    python examples/export_trajectory.py [PLAN.json] [--out DIR]

Writes into ``--out`` (default: beside the plan):

- ``joint_trajectory.json``: a ``trajectory_msgs/msg/JointTrajectory`` in the JSON shape of
  ROS 2's message (``header``, ``joint_names``, ``points[]`` with ``positions`` [m],
  ``velocities`` [m/s], ``accelerations`` [m/s^2], ``effort`` [N], ``time_from_start``
  ``{sec, nanosec}``), one point per sample, one prismatic joint per actuator (1A..2F);
- ``trajectory.mcap``: channels with JSON-schema encoding, which Foxglove opens:
  ``/centaurob/joint_trajectory`` (the message above), ``/centaurob/joint_states``
  (``sensor_msgs/msg/JointState``, one message per sample, logged at its time) and ``/tf``
  (``foxglove.FrameTransforms``: the hip and feet in the world frame, for the 3-D panel).

Positions are the commanded lengths (``length_cmd``: corrected for the passive rotation of
the ball screw, what an actuator's position controller tracks); velocities and accelerations
are their rates (central differences of the samples; the plan records those of the geometric
length, which differ by the passive rotation's rate times lead / 2 pi); efforts are the forces
with friction. Without PLAN, a 0.3 m straight step is planned first. The MCAP file needs the
``mcap`` package (``pip install 'centaurob-planner[examples]'``; without it, the JSON alone).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

DURATION = {"type": "object", "properties": {"sec": {"type": "integer"}, "nanosec": {"type": "integer"}}}
TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
HEADER = {"type": "object", "properties": {"stamp": DURATION, "frame_id": {"type": "string"}}}
FLOATS = {"type": "array", "items": {"type": "number"}}
VECTOR3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
QUATERNION = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
SCHEMAS: dict[str, dict[str, Any]] = {
    "trajectory_msgs/msg/JointTrajectory": {
        "type": "object", "properties": {
            "header": HEADER, "joint_names": {"type": "array", "items": {"type": "string"}},
            "points": {"type": "array", "items": {"type": "object", "properties": {
                "positions": FLOATS, "velocities": FLOATS, "accelerations": FLOATS, "effort": FLOATS,
                "time_from_start": DURATION}}}}},
    "sensor_msgs/msg/JointState": {
        "type": "object", "properties": {"header": HEADER, "name": {"type": "array", "items": {"type": "string"}},
                                         "position": FLOATS, "velocity": FLOATS, "effort": FLOATS}},
    "foxglove.FrameTransforms": {
        "type": "object", "properties": {"transforms": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
            "translation": VECTOR3, "rotation": QUATERNION}}}}},
}


def duration(seconds: float) -> dict[str, int]:
    """``builtin_interfaces/msg/Duration`` of a time [s]."""
    ns = int(round(seconds * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def joint_trajectory(plan: dict) -> dict[str, Any]:
    """The plan's actuator profiles as a ``trajectory_msgs/msg/JointTrajectory`` (module docstring)."""
    t = np.asarray(plan["t"], float)
    position = np.asarray(plan["actuators"]["length_cmd"], float)
    velocity = np.gradient(position, t, axis=0)
    acceleration = np.gradient(velocity, t, axis=0)
    effort = np.asarray(plan["actuators"]["force_friction"], float)
    points = [{"positions": position[i].tolist(), "velocities": velocity[i].tolist(),
               "accelerations": acceleration[i].tolist(), "effort": effort[i].tolist(),
               "time_from_start": duration(t[i])} for i in range(len(t))]
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
            "joint_names": list(plan["actuators"]["names"]), "points": points}


def write_mcap(plan: dict, trajectory: dict[str, Any], path: Path) -> None:
    """``trajectory.mcap`` (module docstring); log times are the plan's times from 0."""
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="", library="centaurob examples/export_trajectory.py")
        channels = {}
        for topic, schema in (("/centaurob/joint_trajectory", "trajectory_msgs/msg/JointTrajectory"),
                              ("/centaurob/joint_states", "sensor_msgs/msg/JointState"),
                              ("/tf", "foxglove.FrameTransforms")):
            schema_id = writer.register_schema(name=schema, encoding="jsonschema",
                                               data=json.dumps(SCHEMAS[schema]).encode())
            channels[topic] = writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)

        def add(topic: str, seconds: float, message: dict) -> None:
            ns = int(round(seconds * 1e9))
            writer.add_message(channels[topic], log_time=ns, publish_time=ns, data=json.dumps(message).encode())

        add("/centaurob/joint_trajectory", 0.0, trajectory)
        platforms = plan["platforms"]
        for i, point in enumerate(trajectory["points"]):
            t = float(plan["t"][i])
            stamp = duration(t)
            add("/centaurob/joint_states", t, {"header": {"stamp": stamp, "frame_id": ""},
                                               "name": trajectory["joint_names"], "position": point["positions"],
                                               "velocity": point["velocities"], "effort": point["effort"]})
            add("/tf", t, {"transforms": [
                {"timestamp": {"sec": stamp["sec"], "nsec": stamp["nanosec"]}, "parent_frame_id": "world",
                 "child_frame_id": name,
                 "translation": dict(zip("xyz", platforms[name]["p"][i])),
                 "rotation": dict(zip("xyzw", platforms[name]["q"][i]))} for name in ("hip", "foot1", "foot2")]})
        writer.finish()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plan", nargs="?", help="plan file (default: plan a 0.3 m straight step)")
    parser.add_argument("--out", default=None, help="output folder (default: beside the plan)")
    args = parser.parse_args(argv)
    if args.plan:
        plan = json.loads(Path(args.plan).read_text(encoding="utf-8"))
        out = Path(args.out) if args.out else Path(args.plan).parent
    else:
        from planner.api import Planner
        from planner.model import load

        plan = Planner(load()).plan_step({"id": "export", "kind": "straight", "length": 0.3, "duration": 4.0})
        out = Path(args.out or "out/examples/export")
    out.mkdir(parents=True, exist_ok=True)
    trajectory = joint_trajectory(plan)
    (out / "joint_trajectory.json").write_text(json.dumps(trajectory), encoding="utf-8")
    files = [out / "joint_trajectory.json"]
    try:
        write_mcap(plan, trajectory, out / "trajectory.mcap")
        files.append(out / "trajectory.mcap")
    except ImportError:
        print("no trajectory.mcap: the mcap package is not installed (pip install 'centaurob-planner[examples]')")
    t = trajectory["points"][-1]["time_from_start"]
    print(f"{len(trajectory['points'])} points of {len(trajectory['joint_names'])} joints over "
          f"{t['sec'] + 1e-9 * t['nanosec']:.2f} s: wrote {', '.join(str(f) for f in files)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
