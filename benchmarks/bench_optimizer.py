"""Benchmark: step OCP solve times (first version), cold and re-planned, in one run.

Run ``python benchmarks/bench_optimizer.py [--write docs/benchmarks.md]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dynamics import machine, write_section  # noqa: E402

from planner.model import load  # noqa: E402
from planner.optimization.planner import StepPlanner  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--write", type=Path, default=None)
    args = parser.parse_args()
    t0 = time.perf_counter()
    planner = StepPlanner(load())
    setup = time.perf_counter() - t0
    cases = [
        ("shift 0.1 m, 1.5 s", dict(kind="shift", target={"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))}, duration=1.5)),
        ("straight 0.3 m, 3.5 s", dict(kind="straight", length=0.3, duration=3.5)),
        ("straight 0.3 m, 3.5 s (unchanged re-plan, warm)", dict(kind="straight", length=0.3, duration=3.5)),
        ("straight 0.35 m, 3.5 s (changed length, warm)", dict(kind="straight", length=0.35, duration=3.5)),
    ]
    rows = []
    for label, kw in cases:
        kind = kw.pop("kind")
        t0 = time.perf_counter()
        try:
            res = planner.plan(kind, **kw)
        except Exception as exc:  # report, keep measuring the others
            rows.append(f"| {label} | - | - | - | - | {time.perf_counter() - t0:.1f} | failed: {exc} | - |")
            continue
        total = time.perf_counter() - t0
        s = res.solver
        rows.append(f"| {label} | {res.problem.n_knots} | {len(res.problem.lbx)} | {s.iterations} | "
                    f"{s.solve_time_s:.2f} | {total - s.solve_time_s:.1f} | {s.objective:.4f} | "
                    f"{'yes' if res.verification.ok else 'NO'} |")
    text = "\n".join([
        "## Optimizer",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/bench_optimizer.py --write docs/benchmarks.md`.",
        f"Ipopt, Gauss-Newton Hessian, full 27-body dynamics at every knot; planner set-up {setup:.1f} s.",
        "",
        "| problem | knots | variables | iterations | solve [s] | build + verify [s] | objective | dense check |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Targets (issue 4): <= 1 s cold, <= 0.5 s warm, <= 0.15 s unchanged re-plan for a full straight "
        "step: not met yet. Building the expanded NLP (SX, footholds folded in as constants) and its "
        "Gauss-Newton Hessian takes most of the time; the next step is stage functions parameterised "
        "by footholds, compiled once and cached, so that a request only solves.",
        "",
    ])
    print(text)
    if args.write:
        write_section(args.write, "## Optimizer", text)


if __name__ == "__main__":
    main()
