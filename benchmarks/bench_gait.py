"""Benchmark: producing a gait problem offline (``centaurob gait``), step by step.

Run ``python benchmarks/bench_gait.py [--problem problems/straight_walk.toml] [--write
docs/benchmarks.md]``. Measures, in one fresh process: the set-up (model, planner), every
step (optimizer, TOPP-RA retiming and its dense check), sampling the whole walk at the
problem's rate with the final dense check and the plan record, writing plan.json and
actuators.csv, and the plots; reports the walk's figures (duration, distance, speed) and the
optimizer's versus TOPP-RA's duration of each step. Totals with plots excluded and included.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dynamics import machine, write_section  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default=str(ROOT / "problems" / "straight_walk.toml"))
    ap.add_argument("--write", type=Path, default=None, help="markdown file to update (section 'Gait')")
    args = ap.parse_args()

    t0 = time.perf_counter()
    from planner import model as model_mod
    from planner.api import Planner
    from planner.profiles.plots import write_plots
    from planner.profiles.problem import load_problem
    from planner.timing.timelaw import EndRampedLaw
    from planner.trajectory.segments import RetimedSegment
    from planner.profiles.writers import summary, write_actuators_csv, write_plan

    model_path, gait = load_problem(args.problem)
    model = model_mod.load(model_path)
    planner = Planner(model)
    setup = time.perf_counter() - t0
    marks = [time.perf_counter()]
    timeline, g = planner.gait_timeline(gait, progress=lambda done, total, label: marks.append(time.perf_counter()))
    steps_wall = [b - a for a, b in zip(marks, marks[1:])]
    t1 = time.perf_counter()
    plan = planner.record(timeline, g)
    record = time.perf_counter() - t1
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        t2 = time.perf_counter()
        write_plan(plan, out / "plan.json")
        write_actuators_csv(plan, out / "actuators.csv")
        files = time.perf_counter() - t2
        size = (out / "plan.json").stat().st_size
        t3 = time.perf_counter()
        write_plots(plan, model, out)
        plots = time.perf_counter() - t3
    s = summary(plan)
    planning = sum(steps_wall)
    no_plots = setup + planning + record + files
    rows = []
    for i, seg in enumerate(timeline.segments):
        original = seg.path.duration if isinstance(seg, RetimedSegment) else seg.duration
        law = ("smoothed" if isinstance(getattr(seg, "law", None), EndRampedLaw) else "TOPP-RA's own"
               if isinstance(seg, RetimedSegment) else "not retimed")
        rows.append((i + 1, steps_wall[i] if i < len(steps_wall) else float("nan"), original, seg.duration, law))
    name = Path(args.problem).name
    text = [
        "## Gait",
        "",
        f"Machine: {machine()}; load average at the start {os.getloadavg()[0]:.1f} (a shared VM: wall times vary "
        f"with the other jobs). Command: `python benchmarks/bench_gait.py --write docs/benchmarks.md`.",
        "",
        f"`{name}` offline in one fresh process ({len(g['steps'])} steps, profiles at {g['rate_hz']:g} Hz, "
        f"{len(plan['t'])} samples): {s['distance_m']:.2f} m in {s['duration_s']:.2f} s, mean speed "
        f"**{s['speed_m_s']:.3f} m/s** (source 7.5: 0.28 m/s with 0.7 m steps).",
        "",
        "| part | wall time [s] |",
        "|---|---:|",
        f"| set-up (model, planner) | {setup:.1f} |",
    ]
    for i, wall, _, _, _ in rows:
        text.append(f"| step {i}: optimizer, retiming (without jerk bounds in the model) and dense check | {wall:.1f} |")
    text += [
        f"| whole walk sampled, dense check, plan record | {record:.1f} |",
        f"| plan.json ({size / 1e6:.1f} MB) and actuators.csv | {files:.1f} |",
        f"| **total, plots excluded** | **{no_plots:.1f}** |",
        f"| plots (5 PNGs) | {plots:.1f} |",
        f"| **total, plots included** | **{no_plots + plots:.1f}** |",
        "",
        f"Planner on {'compiled functions' if planner.compiled else 'CasADi' + chr(39) + 's VM'}. "
        f"Optimizer: {plan['solver']['iterations']} iterations, {plan['solver']['solve_time_s']:.1f} s in the solver "
        "over all steps. The first step carries the optimizer's one-time build for its grid size.",
        "",
        "| step | optimizer's duration [s] | delivered [s] | time law |",
        "|---|---:|---:|---|",
    ]
    for i, _, original, retimed, law in rows:
        text.append(f"| {i} | {original:.3f} | {retimed:.3f} | {law} |")
    report = "\n".join(text) + "\n"
    print(report)
    if args.write:
        write_section(args.write, "## Gait", report)


if __name__ == "__main__":
    main()
