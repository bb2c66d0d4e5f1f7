"""Benchmark: what the dense check costs, per second of motion at 1 kHz and inside a plan (issue 19).

Run ``python benchmarks/bench_verify.py [--write docs/benchmarks.md]``.

For a few plans (a straight, a side and a turn step, and a three-step gait), on one planner:

- the check of the plan's motion sampled at 1 kHz (best of 3), per second of motion, and how
  it divides among its families (:mod:`planner.checks`): the batched kinematics and
  generalized forces, the leg workspace, the motion's own limits, the standing feet, the
  collisions, the forces and contacts;
- the families issue 19 added to the check that existed before it (the standing feet, the
  collisions other than limb against limb of the two legs, and each standing foot's contact
  conditions), timed inside a real plan (``Planner.plan_gait``, every dense check it runs:
  the step planner's own and the final one on the 1 kHz grid). Target: they make a plan at
  most 20 % slower than the plan without them.

Each plan is planned once to build its NLP and warm the planner, then again a centimetre or a
degree longer (a new problem, from the first solution), which is the one timed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dynamics import machine, report  # noqa: E402

#: (label, the gait, the same gait a little longer)
PLANS = (
    ("straight 0.30 m", [{"kind": "straight", "length": 0.30}], [{"kind": "straight", "length": 0.31}]),
    ("side 0.20 m", [{"kind": "side", "length": 0.20}], [{"kind": "side", "length": 0.21}]),
    ("turn 0.30 rad", [{"kind": "turn", "angle": 0.30}], [{"kind": "turn", "angle": 0.3175}]),
    ("gait: straight 0.3 m, side 0.2 m, turn 0.3 rad",
     [{"kind": "straight", "length": 0.30}, {"kind": "side", "length": 0.20}, {"kind": "turn", "angle": 0.30}],
     [{"kind": "straight", "length": 0.31}, {"kind": "side", "length": 0.21}, {"kind": "turn", "angle": 0.3175}]),
)

#: the families of the check (what each wrapper times), in the order of the table
FAMILIES = ("kinematics", "generalized forces", "leg workspace", "motion limits", "standing feet", "collisions",
            "of which limbs of the two legs", "forces and contacts", "of which contact conditions")


class Clock:
    """Wall time spent in wrapped functions, by family, inside the check only (the planner's
    other calls of the same functions are not its cost); a family's inner calls count once."""

    def __init__(self) -> None:
        self.spent: dict[str, float] = defaultdict(float)
        self.depth: dict[str, int] = defaultdict(int)

    def wrap(self, family: str, fn):
        def timed(*args, **kwargs):
            if family != "check" and not self.depth["check"]:
                return fn(*args, **kwargs)
            self.depth[family] += 1
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.depth[family] -= 1
                if self.depth[family] == 0:
                    self.spent[family] += time.perf_counter() - t0
        return timed


@contextmanager
def timing(clock: Clock, planner):
    """Every family of the check timed by ``clock`` while the block runs."""
    from planner.checks import contacts, dense
    from planner.kinematics import clearance, limits

    patches = [
        (dense, "verify", "check"),
        (dense, "motion_violations", "motion limits"),
        (dense, "standing_violations", "standing feet"),
        (dense, "collision_violations", "collisions"),
        (clearance, "leg_pair_distance", "of which limbs of the two legs"),
        (dense, "support_record", "forces and contacts"),
        (contacts, "contact_violations", "of which contact conditions"),
        (limits, "check", "leg workspace"),
        (limits, "margins", "leg workspace"),
        (limits, "singularity_distance", "leg workspace"),
    ]
    saved = []
    for owner, name, family in patches:
        saved.append((owner, name, getattr(owner, name)))
        setattr(owner, name, clock.wrap(family, getattr(owner, name)))
    kin, idm = planner.kin, planner.idm
    real_positions, real_generalized = kin.positions, idm.generalized
    kin.positions = clock.wrap("kinematics", real_positions)
    idm.generalized = clock.wrap("generalized forces", real_generalized)
    try:
        yield
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)
        kin.positions, idm.generalized = real_positions, real_generalized


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", type=Path, default=None, help="markdown file to update (section 'Dense check')")
    args = ap.parse_args()
    from planner.api import Planner
    from planner.checks import dense

    load = os.getloadavg()[0]
    planner = Planner()
    rows_cost, rows_plan = [], []
    for label, warm, timed in PLANS:
        planner.plan_gait({"steps": warm})  # (builds the NLPs of these sizes, warms the planner)
        clock = Clock()
        with timing(clock, planner):
            t0 = time.perf_counter()
            planner.plan_gait({"steps": timed})
            wall = time.perf_counter() - t0
        added = (clock.spent["standing feet"] + clock.spent["collisions"] - clock.spent["of which limbs of the two legs"]
                 + clock.spent["of which contact conditions"])
        rows_plan.append((label, wall, clock.spent["check"], added, added / max(wall - added, 1e-9)))
        # the check alone on the motion at 1 kHz
        timeline, _ = planner.gait_timeline({"steps": timed})
        traj = timeline.sample(1000.0)
        seconds = float(traj.t[-1] - traj.t[0])
        best: tuple[float, Clock] | None = None
        for _ in range(3):
            c = Clock()
            with timing(c, planner):
                t0 = time.perf_counter()
                ver = dense.verify(planner.kin, planner.idm, traj)
                spent = time.perf_counter() - t0
            assert ver.ok, ver.violations[:3]
            if best is None or spent < best[0]:
                best = (spent, c)
        spent, c = best
        rows_cost.append((label, seconds, len(traj.t), spent, {f: c.spent[f] for f in FAMILIES}))
        print(label, f"{wall:.2f} s plan, check {1e3 * spent:.0f} ms", flush=True)

    lines = ["## Dense check", "",
             f"Machine: {machine()}; load average at the start {load:.1f}. Command: `python benchmarks/bench_verify.py "
             f"--write docs/benchmarks.md`. Planner on {'compiled functions' if planner.compiled else 'CasADi VM'}; "
             "the check is `planner.checks.verify` (every limit it names on every sample).", "",
             "The check of each plan's motion at 1 kHz (best of 3), per second of motion, and by family [ms]:", "",
             "| plan | motion [s] | samples | check [ms] | per second of motion [ms] | "
             + " | ".join(FAMILIES) + " |",
             "|---|---:|---:|---:|---:|" + "---:|" * len(FAMILIES)]
    for label, seconds, n, spent, fam in rows_cost:
        lines.append(f"| {label} | {seconds:.2f} | {n} | {1e3 * spent:.0f} | {1e3 * spent / seconds:.1f} | "
                     + " | ".join(f"{1e3 * fam[f]:.0f}" for f in FAMILIES) + " |")
    lines += ["", "Inside a plan (`Planner.plan_gait` from a warm planner, every dense check it runs): the families "
              "issue 19 added (standing feet, collisions other than limb against limb of the two legs, contact "
              "conditions) against the plan without them:", "",
              "| plan | plan [s] | all its dense checks [s] | the added families [s] | plan slower by |",
              "|---|---:|---:|---:|---:|"]
    worst = 0.0
    for label, wall, check, added, ratio in rows_plan:
        worst = max(worst, ratio)
        lines.append(f"| {label} | {wall:.2f} | {check:.2f} | {added:.3f} | {100 * ratio:.1f} % |")
    lines += ["", f"Target: the added families make a plan at most 20 % slower: **{'met' if worst <= 0.2 else 'not met'}** "
              f"(worst {100 * worst:.1f} %)."]
    report("\n".join(lines), args.write, "## Dense check")


if __name__ == "__main__":
    main()
