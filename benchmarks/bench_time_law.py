"""Benchmark: TOPP-RA's own time law vs the smoothed law, the smoothed law slowed uniformly to
the jerk bounds, and the jerk-limited law (:mod:`planner.timing.jerk_law`), on a few steps.

Run ``python benchmarks/bench_time_law.py [--write docs/benchmarks.md]``. Every law is
checked on a 1 kHz grid with the revised envelope of the model specification (section 3:
actuator |v| <= 0.60 m/s, |a| <= 4.0 m/s^2, jerk 40 m/s^3, hip jerk 15 m/s^3; a side step with
hip jerk 25 m/s^3 too). Columns: duration [s], largest actuator |jerk| and hip jerk norm
[m/s^3] (differences of the 1 kHz samples), largest actuator |acceleration| [m/s^2], wall time
of the retiming [s], and whether the dense check passes.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench_dynamics import machine, write_section  # noqa: E402

from planner.checks import DenseChecker, verify  # noqa: E402
from planner.dynamics import InverseDynamics  # noqa: E402
from planner.kinematics.robot import RobotKinematics  # noqa: E402
from planner.model import load  # noqa: E402
from planner.optimization.planner import StepPlanner  # noqa: E402
from planner.optimization.segment import OptimizedSegment  # noqa: E402
from planner.timing.toppra import RetimeFailed, retime  # noqa: E402
from planner.trajectory.segments import RetimedSegment, Timeline  # noqa: E402

STEPS = (("straight", 0.3, 15.0), ("straight", 0.2, 15.0), ("side", 0.10, 15.0), ("side", 0.10, 25.0))


class _Slowed:
    """A law ``k`` times slower: ``s(t / k)`` (jerk divided by ``k^3`` exactly)."""

    def __init__(self, law, k: float) -> None:
        self.law, self.k = law, float(k)
        self.duration = law.duration * self.k

    def __call__(self, t):
        s, sd, sdd = self.law(np.asarray(t, float) / self.k)
        return s, sd / self.k, sdd / self.k**2

    def time_of(self, s):
        return self.law.time_of(s) * self.k


def revised(model, hip_jerk_max: float):
    act = dataclasses.replace(model.actuator, velocity_max=0.60, acceleration_max=4.0, jerk_max=40.0)
    return dataclasses.replace(model, actuator=act, limits=dataclasses.replace(model.limits, hip_jerk_max=hip_jerk_max))


def row(name: str, kin, idm, seg, wall: float | None) -> str:
    ver = verify(kin, idm, Timeline([seg], [""]).sample(1000.0))
    c = ver.checks
    ok = "yes" if ver.ok else f"no ({ver.first[0]})"
    wall_s = "" if wall is None else f"{wall:.2f}"
    return (f"| {name} | {seg.duration:.3f} | {c['max_abs_jerk']:.0f} | {c['max_hip_jerk']:.0f} | "
            f"{c['max_abs_acceleration']:.2f} | {wall_s} | {ok} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--write", type=Path, help="replace the '## Time law' section of this markdown file")
    args = ap.parse_args()
    base = load()
    lines = ["| step, law | duration [s] | max actuator jerk | max hip jerk | max actuator acc. | wall [s] | check |",
             "|---|---|---|---|---|---|---|"]
    for kind, length, hip_jerk in STEPS:
        model = revised(base, hip_jerk)
        unbounded = dataclasses.replace(model, actuator=dataclasses.replace(model.actuator, jerk_max=None),
                                        limits=dataclasses.replace(model.limits, hip_jerk_max=None))
        kin, kin0 = RobotKinematics(model), RobotKinematics(unbounded)
        idm, idm0 = InverseDynamics(kin), InverseDynamics(kin0)
        path = OptimizedSegment.from_result(StepPlanner(model, checker=DenseChecker).plan(kind, length=length, check=False))
        tag = f"{kind} {length:.2f} m, hip jerk {hip_jerk:.0f}"
        t0 = time.perf_counter()
        smooth = retime(kin0, idm0, path, check=DenseChecker(kin0, idm0), rate_hz=200.0)  # today's retiming (no jerk bounds)
        wall = time.perf_counter() - t0
        lines.append(row(f"{tag}: TOPP-RA's own law", kin, idm, smooth.raw, None))
        name = "smoothed law" if smooth.smoothed else "retime's law (TOPP-RA's own: no smoothed law passed)"
        lines.append(row(f"{tag}: {name}", kin, idm, smooth.segment, wall))
        ver = verify(kin, idm, Timeline([smooth.segment], [""]).sample(1000.0)).checks
        k = max(1.0, (ver["max_abs_jerk"] / model.actuator.jerk_max) ** (1 / 3),
                (ver["max_hip_jerk"] / model.limits.hip_jerk_max) ** (1 / 3))
        lines.append(row(f"{tag}: smoothed law slowed {k:.2f}x", kin, idm, RetimedSegment(path, _Slowed(smooth.segment.law, k)), None))
        t0 = time.perf_counter()
        try:
            jl = retime(kin, idm, path, check=DenseChecker(kin, idm), rate_hz=200.0, time_law="jerk_limited")
            lines.append(row(f"{tag}: jerk-limited law ({jl.attempts} attempts)", kin, idm, jl.segment,
                             time.perf_counter() - t0))
        except RetimeFailed as exc:
            lines.append(f"| {tag}: jerk-limited law | none | | | | {time.perf_counter() - t0:.2f} | {exc.message[:90]} |")
        print(*lines[-4:], sep="\n", flush=True)
    body = "\n".join(["## Time law", "",
                      f"`benchmarks/bench_time_law.py` on {machine()}, CasADi's VM. Each step's path is the "
                      "optimizer's (no jerk bounds in the OCP); every law checked on a 1 kHz grid with the revised "
                      "envelope (actuator 0.60 m/s, 4.0 m/s^2, 40 m/s^3; hip g/2 and the hip jerk shown). "
                      "Jerk [m/s^3] and acceleration [m/s^2] from the 1 kHz samples; wall time of the retiming "
                      "(the smoothed law's with TOPP-RA's included).", ""] + lines)
    print(body)
    if args.write:
        write_section(args.write, "## Time law", body)


if __name__ == "__main__":
    main()
