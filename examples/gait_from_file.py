"""A problem file to a plan: read it, plan every step, write the plan and its replay.

    python examples/gait_from_file.py [PROBLEM] [--out DIR]

PROBLEM is a problem file (``problems/*.toml``: a model, a start, steps, options) or the name
of a shipped one (default ``straight_walk``). The steps are planned one after the other,
each from where the one before ended, into one plan; ``plan.json`` and ``plan.html`` are
written into ``--out``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from planner.api import Planner
from planner.model import load
from planner.profiles.outputs import write_visuals
from planner.profiles.problem import load_problem, resolve_problem
from planner.profiles.writers import summary, write_plan


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("problem", nargs="?", default="straight_walk", help="problem file or shipped name")
    parser.add_argument("--out", default=None, help="output folder (default out/examples/<problem>)")
    args = parser.parse_args(argv)

    path = resolve_problem(args.problem)
    model_path, gait = load_problem(path)  # the model file it names (None: the shipped one), the steps
    model = load(model_path)
    print(f"{path}: {len(gait['steps'])} steps ({', '.join(s['kind'] for s in gait['steps'])}) on model {model.name}")

    planner = Planner(model)
    plan = planner.plan_gait(gait, progress=lambda done, total, label: print(f"  step {done}/{total}: {label} planned"))

    s = summary(plan)
    print(f"plan: {s['duration_s']:.2f} s, {s['distance_m']:.3f} m at {s['speed_m_s']:.3f} m/s, "
          f"{len(plan['phases'])} phases; dense check {'passed' if plan['checks']['ok'] else 'FAILED'}; "
          f"solver {plan['solver']['status']} in {plan['solver']['solve_time_s']:.1f} s")
    out = Path(args.out or f"out/examples/{path.stem}")
    out.mkdir(parents=True, exist_ok=True)
    write_plan(plan, out / "plan.json")
    files = [out / "plan.json", *write_visuals(plan, model, out, kin=planner.kin, plots=False)]
    print(f"wrote {', '.join(str(f) for f in files)}")
    return 0 if plan["checks"]["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
