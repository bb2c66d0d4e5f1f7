"""Benchmark: the terrain envelope of the shipped model (issue 21), found by bisection, and the
planning time on terrain against the same motion on flat ground.

Run ``python benchmarks/bench_terrain.py [--write docs/benchmarks.md] [--iterations 4]``
(writes or replaces the ``## Terrain`` section). Compiled functions when they are in the cache.

Each envelope figure is the largest value for which one step request plans (its dense check
passes), bisected between a value that plans and one that does not; the limit named is the one
the first failing value was refused on (the optimizer's binding row or the dense check's first
violation), with the planning time of the largest value that planned:

- curb up / down: a straight 0.5 m step onto a curb whose edge is 0.22 m ahead of the feet /
  off a curb whose edge is 0.28 m ahead of them (both feet end on the other level);
- slope up / down: a straight 0.5 m step from level ground onto a plane rising / falling along
  x from 0.2 m ahead;
- stair: a straight 0.35 m step onto a stair of 0.35 m run whose riser is 0.18 m ahead;
- foot tilt: a 0.3 m side step onto a patch tilted about x from 0.32 m to the side (foot 2's
  sole flat on it, its roll the tilt).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench_dynamics import machine, write_section  # noqa: E402

from planner.api import Planner  # noqa: E402
from planner.errors import PlannerError  # noqa: E402
from planner.model import load  # noqa: E402


def _box(x0: float, x1: float, y0: float = -1.5, y1: float = 1.5) -> list[list[float]]:
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


def _tilt_about_y(angle: float) -> list[float]:
    """Normal of a plane rising along +x by ``angle`` [rad] (falling for a negative angle)."""
    return [-math.sin(angle), 0.0, math.cos(angle)]


def _tilt_about_x(angle: float) -> list[float]:
    """Normal of a plane rising along +y by ``angle`` [rad]."""
    return [0.0, -math.sin(angle), math.cos(angle)]


def _start_on(model, height: float) -> dict:
    """The nominal stance raised by ``height`` [m] (feet on a level patch at that height)."""
    q = [0.0, 0.0, 0.0, 1.0]
    hip = model.nominal_hip_height + height
    return {"hip": {"p": [0.0, 0.0, hip], "q": q},
            "foot1": {"p": [0.0, -0.211, 0.07 + height], "q": q},
            "foot2": {"p": [0.0, 0.211, 0.07 + height], "q": q}}


def requests(model) -> dict[str, tuple[str, callable, float, float]]:
    """name -> (unit, request of a value, a value that plans, a value to start above)."""
    return {
        "curb up": ("m", lambda h: {"kind": "straight", "length": 0.5, "terrain": {
            "patches": [{"polygon": _box(0.22, 2.0), "z": h}]}}, 0.05, 0.30),
        "curb down": ("m", lambda h: {"kind": "straight", "length": 0.5, "start": _start_on(model, h), "terrain": {
            "patches": [{"polygon": _box(-1.5, 0.28), "z": h}]}}, 0.05, 0.30),
        "slope up": ("deg", lambda a: {"kind": "straight", "length": 0.5, "terrain": {
            "patches": [{"polygon": _box(0.2, 2.5), "z": 0.0, "normal": _tilt_about_y(math.radians(a))}]}}, 2.0, 25.0),
        "slope down": ("deg", lambda a: {"kind": "straight", "length": 0.5, "terrain": {
            "patches": [{"polygon": _box(0.2, 2.5), "z": 0.0, "normal": _tilt_about_y(-math.radians(a))}],
            "default": 0.0}}, 2.0, 25.0),
        "stair rise (run 0.35 m)": ("m", lambda h: {"kind": "straight", "length": 0.35, "terrain": {
            "patches": [{"polygon": _box(0.18, 0.53), "z": h}, {"polygon": _box(0.53, 2.0), "z": 2 * h}]}},
            0.05, 0.30),
        "foot tilt (side step)": ("deg", lambda a: {"kind": "side", "length": 0.3, "terrain": {
            "patches": [{"polygon": _box(-1.0, 1.0, 0.32, 1.5), "z": 0.0,
                         "normal": _tilt_about_x(math.radians(a))}]}}, 2.0, 25.0),
    }


def _attempt(planner: Planner, request: dict) -> tuple[bool, str, float]:
    """(planned, the limit that refused it or '', planning wall time [s])."""
    t = time.perf_counter()
    try:
        planner.plan_step(request)
        return True, "", time.perf_counter() - t
    except PlannerError as exc:
        limit = exc.details.get("limit") or exc.details.get("field") or exc.code
        where = exc.details.get("where") or exc.details.get("limb") or exc.details.get("platform") or ""
        return False, f"{limit} ({where})" if where else str(limit), time.perf_counter() - t


def envelope(planner: Planner, make, lo: float, hi: float, iterations: int) -> dict:
    """Bisection between ``lo`` (must plan) and ``hi``."""
    ok, why, secs = _attempt(planner, make(lo))
    if not ok:
        return {"value": None, "limit": why, "seconds": secs, "tried": 1}
    best, best_s, limit, tried = lo, secs, "none up to the search's top", 1
    ok, why, secs = _attempt(planner, make(hi))
    tried += 1
    if ok:
        return {"value": hi, "limit": "none up to the search's top", "seconds": secs, "tried": tried}
    limit = why
    for _ in range(iterations):
        mid = 0.5 * (best + hi)
        ok, why, secs = _attempt(planner, make(mid))
        tried += 1
        if ok:
            best, best_s = mid, secs
        else:
            hi, limit = mid, why
    return {"value": best, "first_failing": hi, "limit": limit, "seconds": best_s, "tried": tried}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", type=Path, help="docs/benchmarks.md to update")
    ap.add_argument("--iterations", type=int, default=4, help="bisection steps per figure")
    ap.add_argument("--only", nargs="*", help="figures to measure (names as in the table)")
    args = ap.parse_args(argv)
    model = load()
    planner = Planner(model)
    rows = []
    for name, (unit, make, lo, hi) in requests(model).items():
        if args.only and name not in args.only:
            continue
        r = envelope(planner, make, lo, hi, args.iterations)
        rows.append((name, unit, r))
        print(name, r, flush=True)
    # planning time on terrain against the same motion on flat ground
    flat_s = _attempt(Planner(model), {"kind": "straight", "length": 0.5})[2]
    curb = requests(model)["curb up"][1](0.10)
    curb_s = _attempt(Planner(model), curb)[2]
    lines = [f"Machine: {machine()}. Compiled: {planner.compiled}. Bisection of {args.iterations} steps per figure "
             "(`python benchmarks/bench_terrain.py --write docs/benchmarks.md`; the requests are in the script's "
             "docstring). Each figure is the largest value that planned; the limit is the one the first failing "
             "value was refused on.", "",
             "| figure | largest that plans | first that fails | refused on | planning time | source |",
             "|---|---|---|---|---|---|"]
    source = {"curb up": "walking on uneven terrain (abstract); no figure given",
              "slope up": "slope-climbing in the workspace demands (5.3); no angle given",
              "foot tilt (side step)": "terrain adaption of the foot platform (5.4 case 4, 5.5)"}
    for name, unit, r in rows:
        fmt = (lambda v: "-" if v is None else (f"{v:.3f} m" if unit == "m" else f"{v:.1f} deg"))
        lines.append(f"| {name} | {fmt(r['value'])} | {fmt(r.get('first_failing'))} | {r['limit']} | "
                     f"{r['seconds']:.1f} s | {source.get(name, '')} |")
    lines += ["", f"Planning time, straight 0.5 m step (fresh planner each): flat ground {flat_s:.1f} s, "
                  f"onto a 0.10 m curb {curb_s:.1f} s (the terrain's grid is finer: 14 knots per second, midpoint rows)."]
    text = "\n".join(lines)
    print(text)
    if args.write:
        write_section(args.write, "## Terrain", "## Terrain\n\n" + text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
