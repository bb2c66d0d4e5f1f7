"""Benchmark: step OCP solve times, cold, changed and unchanged re-plans, in one run.

Run ``python benchmarks/bench_optimizer.py [--compiled] [--write docs/benchmarks.md]``.
``--compiled`` measures the C-compiled per-point functions as well (same run, same problems);
their first compilation takes minutes (the dynamics Jacobian) and is cached on disk.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dynamics import machine, write_section  # noqa: E402

from planner.model import load  # noqa: E402
from planner.optimization.planner import StepPlanner  # noqa: E402

CASES = [
    ("shift 0.1 m, 1.5 s", dict(kind="shift", target={"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))}, duration=1.5)),
    ("straight 0.3 m, 3.5 s (first of its size)", dict(kind="straight", length=0.3, duration=3.5)),
    ("straight 0.35 m, 3.5 s (changed step, same size)", dict(kind="straight", length=0.35, duration=3.5)),
    ("straight 0.35 m, 3.5 s (unchanged re-plan)", dict(kind="straight", length=0.35, duration=3.5)),
    ("side 0.3 m (default timing)", dict(kind="side", length=0.3)),
]


def run(compiled: bool) -> tuple[float, list[str]]:
    t0 = time.perf_counter()
    planner = StepPlanner(load(), compiled=compiled)
    planner.knots.point_functions(False)
    setup = time.perf_counter() - t0
    rows = []
    for label, kw in CASES:
        kw = dict(kw)
        kind = kw.pop("kind")
        t0 = time.perf_counter()
        try:
            res = planner.plan(kind, **kw)
        except Exception as exc:  # report, keep measuring the others
            rows.append(f"| {'C' if compiled else 'VM'} | {label} | - | - | - | - | - | {time.perf_counter() - t0:.1f} | failed: {exc} |")
            continue
        total = time.perf_counter() - t0
        s = res.solver
        jac = s.stats.get("t_wall_nlp_jac_g", 0.0)
        rows.append(f"| {'C' if compiled else 'VM'} | {label} | {res.problem.n_knots} | {len(res.problem.lbx)} / "
                    f"{len(res.problem.lbg)} | {s.iterations} | {s.solve_time_s:.2f} | {jac:.2f} | {total:.1f} | "
                    f"{'yes' if res.verification.ok else 'NO'} |")
    return setup, rows


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--write", type=Path, default=None)
    parser.add_argument("--compiled", action="store_true", help="also the compiled per-point functions")
    args = parser.parse_args()
    setup_vm, rows = run(False)
    notes = [f"set-up (model functions, per-point Jacobians): VM {setup_vm:.1f} s"]
    if args.compiled:
        setup_c, rows_c = run(True)
        rows += rows_c
        notes.append(f"compiled {setup_c:.1f} s (loading the cached libraries)")
    load_avg = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    text = "\n".join([
        "## Optimizer",
        "",
        f"Machine: {machine()}; load average at the end {load_avg:.1f} (other jobs share the 2 cores).",
        "Command: `python benchmarks/bench_optimizer.py [--compiled] --write docs/benchmarks.md`.",
        "Ipopt (MUMPS), Gauss-Newton Hessian, full 27-body dynamics at every knot, one NLP per grid "
        "size with footholds, supports and targets as bounds and parameters; " + "; ".join(notes) + ".",
        "",
        "| functions | problem | knots | variables / rows | iterations | solve [s] | of which Jacobian [s] | plan total [s] | dense check |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "\"plan total\" includes building the NLP structure the first time a grid size is seen, the "
        "dense check at 200 Hz and any re-solve with tightened margins. Targets (issue 4): <= 1 s "
        "cold, <= 0.5 s warm, <= 0.15 s unchanged re-plan for a full straight step: the unchanged "
        "re-plan is met (the solution is reused); cold and changed solves are not. About half of "
        "each iteration is the constraint Jacobian (VM), the rest ipopt's own linear algebra on "
        "about 15k rows; compiling the per-point functions does not remove the second half.",
        "",
    ])
    print(text)
    if args.write:
        write_section(args.write, "## Optimizer", text)


if __name__ == "__main__":
    main()
