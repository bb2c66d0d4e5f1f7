"""Plan one step from Python, print the smallest margin to every limit, write the files.

    python examples/plan_step.py [--length M] [--duration S] [--out DIR]

Plans a straight step with :class:`planner.api.Planner` (what the service runs), prints the
summary and the margin table of ``report.md``, and writes ``plan.json``, ``actuators.csv``,
``report.md``, the plots and ``plan.html`` (the 3-D replay) into ``--out``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from planner.api import Planner
from planner.model import load
from planner.profiles.outputs import write_visuals
from planner.profiles.writers import limit_margins, summary, write_actuators_csv, write_plan, write_report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--length", type=float, default=0.3, help="step length [m] (default 0.3)")
    parser.add_argument("--duration", type=float, default=4.0,
                        help="duration [s] (default 4.0; 0: the shortest that meets every limit, slower to plan)")
    parser.add_argument("--out", default="out/examples/plan_step", help="output folder")
    args = parser.parse_args(argv)

    model = load()  # the shipped model (models/centaurob.toml)
    planner = Planner(model)
    request = {"id": "example-step", "kind": "straight", "length": args.length}
    if args.duration > 0:
        request["duration"] = args.duration
    plan = planner.plan_step(request)  # a centaurob.plan/1 record, as the service answers it

    s = summary(plan)
    print(f"plan {plan['id']}: {s['distance_m']:.3f} m in {s['duration_s']:.2f} s, {len(plan['t'])} samples, "
          f"phases {', '.join(p['name'] for p in plan['phases'])}; dense check "
          f"{'passed' if plan['checks']['ok'] else 'FAILED'}")
    print("smallest margin to each limit (bound - value, positive: within the limit):")
    for m in limit_margins(model, plan, planner.kin):
        print(f"  {m.limit:40s} {m.margin:10.4g} {m.unit:6s} {m.where:6s} t = {m.time:.2f} s")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "plan.json", out / "actuators.csv", out / "report.md"]
    write_plan(plan, files[0])
    write_actuators_csv(plan, files[1])
    files += write_visuals(plan, model, out, kin=planner.kin)  # plots and plan.html (with their extras)
    write_report(plan, model, files[2], title="Example: one straight step", kin=planner.kin)
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0 if plan["checks"]["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
