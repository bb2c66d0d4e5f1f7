"""Benchmark: which kinematic rows the step OCP imposes at the interval midpoints.

Run ``python benchmarks/bench_midpoints.py [--write docs/benchmarks.md]``. One straight 0.3 m
step (3.5 s) is transcribed with each ``OcpOptions.midpoints`` choice and solved cold from the
same Ruckig guess, the variants interleaved four times in one process (these machines are
noisy: the best of four is reported, and the spread); the plan total of ``StepPlanner.plan``
for each (dense check, re-solves) follows.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dynamics import machine, write_section  # noqa: E402

from planner.model import load  # noqa: E402
from planner.optimization.phases import phases_for  # noqa: E402
from planner.checks import DenseChecker
from planner.optimization.planner import StepPlanner, nominal_stance  # noqa: E402
from planner.optimization.solve import solve  # noqa: E402
from planner.optimization.transcription import OcpOptions, build  # noqa: E402

VARIANTS = ("all", "motion", "rates", "velocity", "none")
REPEATS = 4


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--write", type=Path, default=None)
    args = parser.parse_args()
    model = load()
    planner = StepPlanner(model, compiled=True, checker=DenseChecker)
    plan = phases_for(model, "straight", nominal_stance(planner.kin), length=0.3, duration=3.5,
                      turn_segment_max=planner.turn_segment_max)
    problems = {}
    for v in VARIANTS:
        problem = build(model, planner.knots, plan, OcpOptions(midpoints=v), planner.structures)
        problem.x0 = planner._initial_guess(problem, problem.options)
        problems[v] = problem
        solve(problem)  # builds its solver
    runs: dict[str, list] = {v: [] for v in VARIANTS}
    for _ in range(REPEATS):
        for v in VARIANTS:
            runs[v].append(solve(problems[v]))
    rows = []
    for v in VARIANTS:
        times = sorted(r.solve_time_s for r in runs[v])
        best = min(runs[v], key=lambda r: r.solve_time_s)
        jac = best.stats.get("t_wall_nlp_jac_g", 0.0)
        t0 = time.perf_counter()
        result = StepPlanner(model, options=OcpOptions(midpoints=v), compiled=True, checker=DenseChecker).plan("straight", length=0.3,
                                                                                           duration=3.5)
        total = time.perf_counter() - t0
        rows.append(f"| {v} | {len(problems[v].lbg)} | {best.iterations} | {times[0]:.2f} ({times[-1]:.2f}) | "
                    f"{1e3 * times[0] / best.iterations:.0f} | {1e3 * jac / best.iterations:.0f} | {total:.2f} | "
                    f"{'yes' if result.verification.ok else 'NO'} |")
    load_avg = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    text = "\n".join([
        "## Midpoint rows",
        "",
        f"Machine: {machine()}; load average at the end {load_avg:.1f}.",
        "Command: `python benchmarks/bench_midpoints.py --write docs/benchmarks.md`. Straight 0.3 m in "
        "3.5 s, cold from the Ruckig guess, compiled functions; solve time best of "
        f"{REPEATS} interleaved runs (worst in brackets); \"plan total\" is a fresh planner's `plan` "
        "(includes the dense check and any re-solve the check asks for).",
        "",
        "| midpoints | rows | iterations | solve [s] | per iteration [ms] | of which Jacobian [ms] | plan total [s] | dense check |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ])
    print(text)
    if args.write:
        write_section(args.write, "## Midpoint rows", text)


if __name__ == "__main__":
    main()
