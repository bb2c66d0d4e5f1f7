"""Benchmark: random gaits within the request envelope, how many plan and pass (issue 19).

Run ``python benchmarks/bench_random_gaits.py [--n 300] [--seed 0] [--write docs/benchmarks.md]``.
Plans ``n`` gaits of :func:`planner.analysis.random_gaits.random_gait` (1-5 steps of straight,
side, turn, walk, swing, shift and stand, rates 50-1000 Hz) in one process on the default
model, and reports the share that plan and pass the dense check (target 98 %), the
distribution of the wall time per gait, and every gait that did not plan, with its answer. A
``defect`` (an internal error, or an infeasible answer that blames the dense check rather than
a limit of the request) is a bug.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dynamics import machine, write_section  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300, help="number of gaits")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write", type=Path, default=None, help="markdown file to update (section 'Random gaits')")
    args = ap.parse_args()
    from planner.analysis.random_gaits import plan_random_gaits
    from planner.api import Planner

    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    planner = Planner()
    setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    out = plan_random_gaits(planner, args.n, seed=args.seed)
    total = time.perf_counter() - t1
    verdicts = Counter(o.verdict for o in out)
    walls = np.array([o.wall_s for o in out])
    steps = Counter(s["kind"] for o in out for s in o.gait["steps"])
    ok = verdicts.get("ok", 0)
    lines = ["## Random gaits", "",
             f"Machine: {machine()}; load average at the start {load:.1f}. Command: `python "
             f"benchmarks/bench_random_gaits.py --n {args.n} --seed {args.seed} --write docs/benchmarks.md`. "
             f"Planner on {'compiled functions' if planner.compiled else 'CasADi VM'} (set-up {setup:.1f} s), "
             f"{args.n} gaits of 1-5 steps ({', '.join(f'{k} {v}' for k, v in sorted(steps.items()))}), "
             f"rates 50-1000 Hz, planned one after another in one process in {total:.0f} s.", "",
             "| gaits | plan and pass | infeasible (limit named) | invalid request | defects | "
             "wall per gait p50 / p95 / max [s] |", "|---:|---:|---:|---:|---:|---|",
             f"| {args.n} | {ok} ({100.0 * ok / max(1, args.n):.1f} %) | {verdicts.get('infeasible', 0)} | "
             f"{verdicts.get('invalid_request', 0)} | {verdicts.get('defect', 0)} | "
             f"{np.percentile(walls, 50):.1f} / {np.percentile(walls, 95):.1f} / {walls.max():.1f} |", ""]
    failures = [o for o in out if o.verdict != "ok"]
    lines.append(f"Target: at least 98 % plan and pass, and no defect: **{'met' if ok >= 0.98 * args.n and not verdicts.get('defect') else 'not met'}**.")
    if failures:
        lines += ["", "Gaits that did not plan:", ""]
        lines += [f"- {o.verdict} ({o.code}): {o.message[:200]}; gait `{json.dumps(o.gait)}`" for o in failures]
    text = "\n".join(lines)
    print(text)
    if args.write:
        write_section(args.write, "## Random gaits", text)


if __name__ == "__main__":
    main()
