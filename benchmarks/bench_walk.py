"""Benchmark: the ``walk`` kind (straight 3 m, side 1.5 m, turn 90 deg) against the source's
walks (7.5.1-7.5.3), the planning time per metre of straight walks of growing length, and the
old stop-and-go ``problems/straight_walk.toml`` and ``problems/turn_90.toml``.

Run ``python benchmarks/bench_walk.py [--write docs/benchmarks.md]`` (writes or replaces the
``## Walk`` section). Compiled functions when they are in the cache. Every walk is planned by a
planner of its own (no warm start from an earlier walk) sharing the process's built functions
and optimizer structures (the first walk of a window size builds its structure once).

Per walk: the plan's duration and mean speed (rest to rest), the steady speed (hip advance
between the lift-offs of the second swing and of the last one of the same foot before the
final swing, over the time between them),
the longest foot displacement of a swing, the mean swing and hip-shift durations, the smallest
FRI margin, the largest actuator rate and acceleration (the plan's dense check) and jerk
(differences of the delivered accelerations), and the planning wall time.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench_dynamics import machine, write_section  # noqa: E402
from bench_time_law import revised  # noqa: E402

from planner.api import Planner  # noqa: E402
from planner.profiles.problem import load_problem  # noqa: E402

WALKS = (("straight 3 m", {"kind": "walk", "distance": 3.0}, "0.28 m/s steady (7.5.1)"),
         ("side 1.5 m", {"kind": "walk", "lateral": 1.5}, "0.12 m/s (0.5 m in 4.2 s, 7.5.2)"),
         ("turn 90 deg", {"kind": "walk", "angle": math.pi / 2}, "3 x 30 deg segments, 4.2 s (7.5.3, Fig. 7.29)"))
#: straight walks for the planning time per metre
LENGTHS = (1.5, 3.0, 6.0)


def _planned(model, request: dict, time_law: str = "smoothed") -> tuple[dict, float]:
    """A plan of ``request`` by a planner of its own, and the planning wall time [s]."""
    planner = Planner(model, time_law=time_law)
    t = time.perf_counter()
    plan = planner.plan_step(request)
    return plan, time.perf_counter() - t


def _swings(plan: dict) -> list[dict]:
    return [p for p in plan["phases"] if len(p["support"]) == 1]


def _actuator_jerk(plan: dict) -> float:
    acc = np.asarray(plan["actuators"]["acceleration"])
    return float(np.abs(np.diff(acc, axis=0)).max() * plan["rate_hz"])


def _foot_step(plan: dict) -> float:
    """Longest foot displacement of one swing [m] (horizontal, lift-off to touch-down)."""
    t = np.asarray(plan["t"])
    best = 0.0
    for ph in _swings(plan):
        foot = ({"foot1", "foot2"} - set(ph["support"])).pop()
        p = np.asarray(plan["platforms"][foot]["p"])[:, :2]
        k0, k1 = int(np.argmin(np.abs(t - ph["t0"]))), int(np.argmin(np.abs(t - ph["t1"])))
        best = max(best, float(np.linalg.norm(p[k1] - p[k0])))
    return best


def _steady_speed(plan: dict) -> float | None:
    """Hip speed between the lift-offs of the second swing and the last swing of the same foot
    before the final one (whole strides, so that the hip stands over the same foot) [m/s]."""
    swings = _swings(plan)
    last = len(swings) - 2 if (len(swings) - 3) % 2 == 0 else len(swings) - 3
    if last <= 1:
        return None
    t = np.asarray(plan["t"])
    hip = np.asarray(plan["platforms"]["hip"]["p"])[:, :2]
    ta, tb = swings[1]["t0"], swings[last]["t0"]
    ka, kb = int(np.argmin(np.abs(t - ta))), int(np.argmin(np.abs(t - tb)))
    return float(np.linalg.norm(hip[kb] - hip[ka]) / (t[kb] - t[ka]))


def _mean(names: list[float]) -> str:
    return f"{np.mean(names):.2f}" if names else "-"


def row(label: str, plan: dict, wall: float, distance: float | None, source: str) -> str:
    c = plan["checks"]
    dur = float(plan["t"][-1])
    swings = [p["t1"] - p["t0"] for p in _swings(plan)]
    shifts = [p["t1"] - p["t0"] for p in plan["phases"] if "hip_shift" in p["name"] or p["name"].startswith("shift")]
    steady = _steady_speed(plan) if distance else None  # (a turn's hip does not travel)
    speed = f"{distance / dur:.3f}" if distance else f"{90.0 / dur:.1f} deg/s"
    return (f"| {label} | {source} | {dur:.2f} | {speed} | {'-' if steady is None else f'{steady:.3f}'} | "
            f"{_foot_step(plan):.3f} | {len(swings)} | {_mean(swings)} | {_mean(shifts)} | "
            f"{1000 * c['min_fri_margin']:.1f} | {c['max_abs_velocity']:.3f} | "
            f"{np.abs(np.asarray(plan['actuators']['acceleration'])).max():.2f} | {c.get('max_abs_jerk', _actuator_jerk(plan)):.1f} | "
            f"{'yes' if c['ok'] else 'no'} | {wall:.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--write", type=Path, help="replace the '## Walk' section of this markdown file")
    ap.add_argument("--no-revised", action="store_true",
                    help="skip the walks under the revised envelope of MODEL.md section 3")
    ap.add_argument("--revised-law", default="smoothed", choices=("smoothed", "jerk_limited"),
                    help="time law of the planner for the revised envelope (smoothed: with jerk bounds in the model "
                         "the optimizer's own jerk-bounded motion, not retimed)")
    ap.add_argument("--revised-only", action="store_true", help="plan only the walks under the revised envelope")
    args = ap.parse_args()
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    planner = Planner()
    setup = time.perf_counter() - t0
    head = ["| walk | source | duration [s] | mean speed [m/s] | steady speed [m/s] | longest swing [m] | swings | "
            "swing [s] | hip shift [s] | min FRI margin [mm] | max actuator rate [m/s] | max actuator acc. [m/s^2] | "
            "max actuator jerk [m/s^3] | check | planning wall [s] |",
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|"]
    lines = list(head)
    for label, req, source in ([] if args.revised_only else WALKS):
        plan, wall = _planned(planner.model, req)
        lines.append(row(label, plan, wall, req.get("distance") or req.get("lateral"), source))
        print(lines[-1], flush=True)
    if not args.no_revised:
        model = revised(planner.model, 15.0)
        for label, req, source in WALKS:
            try:
                plan, wall = _planned(model, req, time_law=args.revised_law)
            except Exception as exc:  # (reported: it does not plan)
                lines.append(f"| {label}, revised envelope | {source} | {type(exc).__name__}: {str(exc)[:100]} |")
                continue
            lines.append(row(f"{label}, revised envelope, {args.revised_law} law", plan, wall,
                             req.get("distance") or req.get("lateral"), source))
            print(lines[-1], flush=True)
    per_metre = ["| straight walk [m] | walk duration [s] | planning wall [s] | planning per metre [s/m] | "
                 "walk time / planning time |", "|---:|---:|---:|---:|---:|"]
    for length in ([] if args.revised_only else LENGTHS):
        plan, wall = _planned(planner.model, {"kind": "walk", "distance": length})
        dur = float(plan["t"][-1])
        per_metre.append(f"| {length:.1f} | {dur:.2f} | {wall:.1f} | {wall / length:.2f} | {dur / wall:.2f} |")
        print(per_metre[-1], flush=True)
    for name, source in ([] if args.revised_only else (("straight_walk", "0.28 m/s"), ("turn_90", "4.2 s"))):
        _, gait = load_problem(name)
        t = time.perf_counter()
        try:
            old = Planner(planner.model).plan_gait(gait)
        except Exception as exc:  # (reported: the old problem does not plan)
            lines.append(f"| old {name}.toml | {source} | {type(exc).__name__}: {str(exc)[:100]} |")
            continue
        wall = time.perf_counter() - t
        hip = np.asarray(old["platforms"]["hip"]["p"])
        dist = float(np.linalg.norm(hip[-1, :2] - hip[0, :2])) if name == "straight_walk" else None
        lines.append(row(f"old {name}.toml ({len(gait['steps'])} stop-and-go steps)", old, wall, dist, source))
        print(lines[-1], flush=True)
    body = "\n".join(["## Walk", "",
                      f"`benchmarks/bench_walk.py` on {machine()}; load average at the start {load:.1f} (a shared VM: "
                      f"wall times vary with the other jobs). Planner on {'compiled functions' if planner.compiled else 'CasADi VM'}"
                      f", set-up {setup:.1f} s; the walks in this order in one process; default step length, timing "
                      f"left to the planner ({'the optimizer' + chr(39) + 's own jerk-bounded motion: the model bounds jerk' if planner.model.actuator.jerk_max is not None else 'TOPP-RA retiming of each part' + chr(39) + 's stitched path'}). Speeds are of the hip, "
                      "rest to rest (mean) and over whole strides between the lift-offs of the second swing and "
                      "the last one of the same foot before the final swing (steady); swing and hip-shift durations are means; actuator jerk: the plan's `checks.max_abs_jerk` "
                      "where it reports one (its 1 kHz check grid), else differences of the delivered accelerations "
                      "at the plan's rate (200 Hz)." + ("" if args.no_revised else " Rows marked *revised envelope*: the "
                      "model with MODEL.md section 3's envelope (actuator 0.60 m/s, 4.0 m/s^2, 40 m/s^3, hip jerk "
                      f"15 m/s^3) and the planner's {args.revised_law} time law."), ""] + lines
                     + ["", "Planning time of straight walks by length (each by a planner of its own):", ""]
                     + per_metre)
    print(body)
    if args.write:
        write_section(args.write, "## Walk", body)


if __name__ == "__main__":
    main()
