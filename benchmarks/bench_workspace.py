"""Benchmark: full workspace of one leg at 10 mm / 2 deg (issue 7), against a per-point loop.

Run ``python benchmarks/bench_workspace.py [--write docs/benchmarks.md]``. Target: the full
search (constant-orientation, agile and standing sets of leg 1 over the Table 5.2 ranges,
extreme reaches refined) in <= 60 s on this machine. In the same run a per-point Python loop
(one position at a time, the same functions, stopping at the first failing tilt) classifies a
random subset of the grid; its time per point is compared with the batched search on the same
subset and extrapolated to the full grid.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from bench_dynamics import machine, write_section  # noqa: E402
from planner.analysis.sampling import LegSampler  # noqa: E402
from planner.analysis.workspace import IDENTITY, SearchRanges, search_workspace  # noqa: E402
from planner.model import load  # noqa: E402


def classify_batched(sampler: LegSampler, points: np.ndarray, tilts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constant-orientation and agile membership of ``points``, vectorised (the search's path)."""
    level = sampler.feasible(points, IDENTITY)
    agile = level.copy()
    agile[level] = sampler.feasible_for_all(points[level], tilts[:-1])
    return level, agile


def classify_loop(sampler: LegSampler, points: np.ndarray, tilts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The same, one position at a time (the reference for the speed-up)."""
    level = np.zeros(len(points), bool)
    agile = np.zeros(len(points), bool)
    for i, p in enumerate(points):
        if not sampler.feasible(p[None], IDENTITY)[0]:
            continue
        level[i] = True
        agile[i] = all(sampler.feasible(p[None], q)[0] for q in tilts[:-1])
    return level, agile


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", type=Path, default=None, help="markdown file to update")
    parser.add_argument("--subset", type=int, default=1500, help="grid points for the loop")
    parser.add_argument("--leg", type=int, default=1)
    args = parser.parse_args()
    model = load()
    t0 = time.perf_counter()
    sampler = LegSampler(model, args.leg)
    setup = time.perf_counter() - t0
    ranges = SearchRanges.table_5_2(model)  # 10 mm, 2 deg
    load_before = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    ws = search_workspace(model, ranges, args.leg, sampler=sampler)
    full, cpu = time.perf_counter() - t0, time.process_time() - c0
    unique, _ = ws.grid.unique_points()
    rng = np.random.default_rng(0)
    subset = unique[rng.choice(len(unique), min(args.subset, len(unique)), replace=False)]
    tilts = ws.tilts.quaternions
    t0 = time.perf_counter()
    batch = classify_batched(sampler, subset, tilts)
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    loop = classify_loop(sampler, subset, tilts)
    t_loop = time.perf_counter() - t0
    load_after = os.getloadavg()[0]
    same = all(np.array_equal(a, b) for a, b in zip(batch, loop))
    per_point_loop = t_loop / len(subset)
    extrapolated = per_point_loop * len(unique)
    nz, nr, nphi = ws.grid.shape
    ext = {w: ws.extremes(w) for w in ("agile", "constant")}

    def reach(w: str) -> str:
        e = ext[w]
        return ", ".join(f"{a} {1e3 * e[a][0]:+.0f} .. {1e3 * e[a][1]:+.0f}" for a in "xyz")

    status = "met" if full <= 60.0 else "not met"
    body = f"""## Workspace

Machine: {machine()}. Command: `python benchmarks/bench_workspace.py --write docs/benchmarks.md`
(one process, OMP threads 1; load average {load_before:.1f} before, {load_after:.1f} after: the machine is shared).

Full workspace of leg {args.leg} over the Table 5.2 ranges at {1e3 * ranges.step:.0f} mm / {math.degrees(ranges.phi_step):.0f} deg:
{nz} heights x {nr} radii x {nphi} angles ({len(unique):,} distinct positions); agile set with
{len(ws.tilts)} tilts up to {math.degrees(ranges.tilt_max):.0f} deg (outer ring every {math.degrees(ranges.rim_step):.0f} deg of arc,
inner rings every {math.degrees(ranges.tilt_step):.0f} deg), standing spin with {len(ws.yaws)} yaws, extreme reaches bisected to
{1e3 * ranges.refine_tol:.0f} mm. Set-up (sampler, compiled functions from the disk cache) {setup:.1f} s.

| run | positions | wall time [s] | per position [us] |
|---|---:|---:|---:|
| full search (batched) | {len(unique):,} | {full:.1f} (CPU {cpu:.1f}) | {1e6 * full / len(unique):.1f} |
| subset, batched | {len(subset):,} | {t_batch:.2f} | {1e6 * t_batch / len(subset):.1f} |
| subset, per-point Python loop | {len(subset):,} | {t_loop:.2f} | {1e6 * per_point_loop:.1f} |

- target <= 60 s for the full search: **{status}** ({full:.1f} s wall, {cpu:.1f} s of CPU time in this
  process, {ws.evaluations:,} leg evaluations; on a shared machine the wall time exceeds the CPU time)
- batched vs loop on the same random subset: **{t_loop / t_batch:.0f}x**; the loop extrapolated to the
  full grid would take {extrapolated:.0f} s, **{extrapolated / full:.0f}x** the batched search
- loop and batched classification of the subset agree: {"yes" if same else "NO"}
- agile: {len(ws.points("agile")):,} positions, {ws.volume("agile"):.4f} m^3, reach [mm] {reach("agile")}
- constant orientation: {len(ws.points("constant")):,} positions, {ws.volume("constant"):.4f} m^3, reach [mm] {reach("constant")}
"""
    print(body)
    if args.write:
        write_section(args.write, "## Workspace", body)


if __name__ == "__main__":
    main()
