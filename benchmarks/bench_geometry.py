"""Benchmark: what the geometry changes, two model files side by side.

Run ``python benchmarks/bench_geometry.py [--models OLD NEW] [--compiled] [--write
docs/benchmarks.md]`` (default: the shipped model, the 2026 reconstruction, against the calibrated one).
For each model, in one process:

- the source's published figures (``models/source_targets.toml``) on the 10 mm / 2 deg grid of
  docs/analysis.md: reaches, I_s ranges, condition numbers, the 4.6.1 rates and shifts;
- the longest straight and side steps that plan (``StepPlanner.plan`` at the default timing,
  densely checked), found by bisection to 10 cm between a length that plans and one that does
  not, with the limit that stops the longer one.

Writes the section "Geometry" of the markdown file.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_dynamics import machine, write_section  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def longest_step(planner, kind: str, lo: float, hi: float, tol: float = 0.1) -> tuple[float, str, float]:
    """Bisect the longest ``kind`` step that plans: (length [m], why the next fails, seconds)."""
    from planner.errors import PlannerError

    t0 = time.perf_counter()
    why = "not reached"

    def plans(length: float) -> bool:
        nonlocal why
        try:
            res = planner.plan(kind, length=length)
        except PlannerError as exc:
            why = f"{length:.2f} m: {str(exc).split(': ', 1)[-1][:110]}"
            return False
        ok = bool(res.verification.ok)
        if not ok:
            why = f"{length:.2f} m: {res.verification.violations[0]}"[:120]
        return ok

    if not plans(lo):
        return float("nan"), why, time.perf_counter() - t0
    while hi - lo > tol:
        mid = round(0.5 * (lo + hi), 3)
        if plans(mid):
            lo = mid
        else:
            hi = mid
    return lo, why, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs=2, type=Path,
                    default=[ROOT / "models" / "centaurob.toml",
                             ROOT / "models" / "centaurob_calibrated.toml"])
    ap.add_argument("--targets", type=Path, default=ROOT / "models" / "source_targets.toml")
    ap.add_argument("--compiled", action="store_true", help="plan on the compiled functions")
    ap.add_argument("--no-steps", action="store_true", help="figures only")
    ap.add_argument("--write", type=Path, default=None)
    args = ap.parse_args()

    from planner.analysis.calibration import FINE, FigureEvaluator, load_targets, measure
    from planner.model import load
    from planner.checks import DenseChecker
    from planner.optimization.planner import StepPlanner

    targets = load_targets(args.targets)
    rows, steps, seconds = [], [], []
    for path in args.models:
        model = load(path)
        t0 = time.perf_counter()
        rows.append(measure(FigureEvaluator(model, FINE), targets))
        seconds.append(time.perf_counter() - t0)
        if not args.no_steps:
            planner = StepPlanner(model, compiled=args.compiled, checker=DenseChecker)
            steps.append({kind: longest_step(planner, kind, 0.3, hi)
                          for kind, hi in (("straight", 1.2), ("side", 0.9))})
        print(f"{path.name}: figures in {seconds[-1]:.0f} s, cost {rows[-1].cost:.3f}", flush=True)

    names = [p.name for p in args.models]
    lines = ["## Geometry", "",
             f"Machine: {machine()}. Command: `python benchmarks/bench_geometry.py"
             f"{' --compiled' if args.compiled else ''} --write docs/benchmarks.md`.", "",
             "The source's published figures (models/source_targets.toml) computed on the "
             "10 mm / 2 deg grid of docs/analysis.md, leg 1 (lengths and I_s in mm, rates in "
             "mm/s; error = |figure - source| / |source|):", "",
             "| figure | source | " + " | ".join(f"{n} | error" for n in names) + " |",
             "|---|---:|" + "---:|---:|" * len(names)]
    scale = {"reach": 1e3, "is_": 1e3, "rate": 1e3, "shift": 1e3}
    m0 = rows[0]
    for i, lab in enumerate(m0.labels):
        k = next((v for key, v in scale.items() if lab.startswith(key)), 1.0)
        cells = [f"{m0.wanted[i] * k:.4g}"]
        for m in rows:
            err = m.relative_error()[i]
            cells += [f"{m.computed[i] * k:.4g}", f"{100 * err:.0f} %" if err < 1e6 else "missing"]
        lines.append(f"| {lab} | " + " | ".join(cells) + " |")
    within = [int((m.relative_error() <= 0.15).sum()) for m in rows]
    lines += ["", "- figures within 15 % of the source: " + ", ".join(
        f"{n} {w} of {len(m0.labels)} (cost {m.cost:.2f})" for n, w, m in zip(names, within, rows)),
        "- figures computed in " + ", ".join(f"{s:.0f} s" for s in seconds), ""]
    if steps:
        lines += ["Longest steps that plan from the nominal stance at the default timing, densely "
                  "checked (bisection to 10 cm; the limit that stops the next length):", "",
                  "| model | straight [m] | stopped by | side [m] | stopped by | seconds |",
                  "|---|---:|---|---:|---|---:|"]
        for n, s in zip(names, steps):
            st, sd = s["straight"], s["side"]
            lines.append(f"| {n} | {st[0]:.2f} | {st[1]} | {sd[0]:.2f} | {sd[1]} | "
                         f"{st[2] + sd[2]:.0f} |")
    body = "\n".join(lines) + "\n"
    print(body)
    if args.write:
        write_section(args.write, "## Geometry", body)


if __name__ == "__main__":
    main()
