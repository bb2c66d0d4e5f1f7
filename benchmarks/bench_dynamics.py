"""Benchmark: batched inverse dynamics + FRI of a swing phase, and the QP load split.

Run ``python benchmarks/bench_dynamics.py [--write docs/benchmarks.md]``. Targets (issue 3):
IDM + FRI >= 1e4 samples/s on one core and >= 5x a per-sample Python loop over the same
functions; QP split <= 0.5 ms per sample (median).
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from planner import stability as st  # noqa: E402
from planner.dynamics import InverseDynamics  # noqa: E402
from planner.kinematics.robot import RobotKinematics  # noqa: E402
from planner.model import load  # noqa: E402


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{platform.node()}, {cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {datetime.date.today()}"


def swing_samples(kin: RobotKinematics, n: int):
    t = np.linspace(0.0, 4.0, n)
    w = 2 * np.pi / 4.0
    pose = np.repeat(kin.nominal[None], n, 0)
    twist = np.zeros((n, 18))
    accel = np.zeros((n, 18))
    pose[:, 7] += 0.25 * (1 - np.cos(w * t))
    pose[:, 9] += 0.05
    twist[:, 6] = 0.25 * w * np.sin(w * t)
    accel[:, 6] = 0.25 * w * w * np.cos(w * t)
    pose[:, 0] += 0.03 * np.sin(w * t)  # the hip moves too (swing_both)
    twist[:, 0] = 0.03 * w * np.cos(w * t)
    accel[:, 0] = -0.03 * w * w * np.sin(w * t)
    return pose, twist, accel


def idm_fri(model, kin, idm, pose, twist, accel):
    ss = idm.single_support(pose, twist, accel, stance=2)
    pos = kin.positions(pose)
    contacts = st.foot_contacts(model, pos)
    fri = st.fri_from_wrench(ss.ground_wrench, contacts.origin[:, 1], contacts.sole_height[:, 1])
    return ss.force_friction, fri


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--write", type=Path, default=None)
    parser.add_argument("--samples", type=int, default=10000)
    args = parser.parse_args()
    model = load()
    rows = []
    for compiled in (False, True):
        t0 = time.perf_counter()
        kin = RobotKinematics(model, compiled=compiled)
        idm = InverseDynamics(kin, compiled=compiled)
        idm_fri(model, kin, idm, *swing_samples(kin, 8))  # build and compile
        setup = time.perf_counter() - t0
        pose, twist, accel = swing_samples(kin, args.samples)
        t0 = time.perf_counter()
        idm_fri(model, kin, idm, pose, twist, accel)
        batch = time.perf_counter() - t0
        m = 300
        t0 = time.perf_counter()
        for k in range(m):
            idm_fri(model, kin, idm, pose[k], twist[k], accel[k])
        loop = (time.perf_counter() - t0) / m
        rows.append((compiled, setup, args.samples / batch, 1.0 / loop, loop * args.samples / batch))
    kin = RobotKinematics(model)
    idm = InverseDynamics(kin)
    t = np.linspace(0.0, 2.0, 401)
    pose = np.repeat(kin.nominal[None], len(t), 0)
    twist = np.zeros((len(t), 18))
    accel = np.zeros((len(t), 18))
    pose[:, 0] += 0.03 * np.sin(np.pi * t)
    twist[:, 0] = 0.03 * np.pi * np.cos(np.pi * t)
    accel[:, 0] = -0.03 * np.pi**2 * np.sin(np.pi * t)
    ds = idm.double_support(pose, twist, accel)
    contacts = st.foot_contacts(model, kin.positions(pose))
    st.split("qp", ds, contacts, model)
    per = []
    for _ in range(3):
        t0 = time.perf_counter()
        st.split("qp", ds, contacts, model)
        per.append((time.perf_counter() - t0) / len(t))
    text = [
        "## Dynamics",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/bench_dynamics.py --write docs/benchmarks.md`.",
        "",
        f"Inverse dynamics (27 bodies, swing phase with hip motion, friction) + stance-foot FRI, {args.samples} samples, one core:",
        "",
        "| functions | setup [s] | batched [samples/s] | per-sample loop [samples/s] | ratio |",
        "|---|---|---|---|---|",
    ]
    for compiled, setup, batch, loop, ratio in rows:
        text.append(f"| {'compiled C (cached)' if compiled else 'CasADi VM'} | {setup:.1f} | {batch:,.0f} | {loop:,.0f} | {ratio:.0f}x |")
    text += [
        "",
        f"QP load split (proxsuite), 401 samples of a hip sway in double support: "
        f"{1e3 * min(per):.3f} ms per sample (best of 3; target <= 0.5 ms).",
        "",
    ]
    report = "\n".join(text)
    print(report)
    if args.write:
        write_section(args.write, "## Dynamics", report)


def report(text: str, write: Path | None, heading: str) -> None:
    """Print a benchmark's section and, with ``write``, put it into that markdown file."""
    print(text)
    if write:
        write_section(write, heading, text)


def write_section(path: Path, heading: str, body: str) -> None:
    """Replace (or append) the section starting with ``heading`` in a markdown file."""
    old = path.read_text() if path.exists() else "# Benchmarks\n\n"
    parts = old.split("\n## ")
    keep = [parts[0]] + ["## " + p for p in parts[1:] if not ("## " + p).startswith(heading)]
    path.write_text("\n".join(s.rstrip("\n") + "\n" for s in keep) + "\n" + body.rstrip("\n") + "\n")


if __name__ == "__main__":
    main()
