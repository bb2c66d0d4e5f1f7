"""Benchmark: the step OCP, cold and warm, both initial guesses, and the source's searches on
the same problems, in one run.

Run ``python benchmarks/bench_optimizer.py [--compiled] [--vm] [--write docs/benchmarks.md]``.
``--compiled`` (default) uses the C-compiled per-point functions (cached on disk; their first
compilation takes minutes, most of it the dynamics Jacobian: about 3 min on the machine of
2026-12-17), ``--vm`` CasADi's virtual machine as well (what the tests use).

- step kinds: solves from the nominal stance with default parameters, "cold" (no previous
  solution: the initial guess), "changed" (the previous solution of a 5 cm shorter step of the
  same grid as the start), "unchanged" (the same request again);
- initial guesses: the same cold solves from the quintic smoothstep guess and from the Ruckig
  guess;
- baselines: the 7.3.2 hip-compensation search and the 7.4.5 fold-line grid search against
  the OCP on the same problems, wall time and FRI metric;
- fatrop on the first cases (the same NLP in its stage-wise form);
- one-time compile times of the per-point libraries, from the records the disk cache keeps.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_dynamics import machine, write_section  # noqa: E402

from planner.casadi_tools import COMPILE_RECORDS  # noqa: E402
from planner.model import load  # noqa: E402
from planner.optimization.baselines import (  # noqa: E402
    HipShiftSetup,
    SwingSetup,
    fold_line_search,
    hip_compensation_search,
    plan_fri_range,
    plan_stance_fri_metric,
)
from planner.optimization.phases import Stance, phases_for  # noqa: E402
from planner.optimization.planner import StepPlanner, nominal_stance  # noqa: E402
from planner.optimization.transcription import OcpOptions  # noqa: E402

SHIFT_TARGET = {"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))}
#: (as tests/test_service_planner.py) foot 2 from its stance 5 cm forward and 7 cm up
SWING_TARGET = {"foot": 2, "pose": (np.array([0.05, 0.211, 0.07]), np.zeros(3))}
SWING_TARGET_2 = {"foot": 2, "pose": (np.array([0.06, 0.211, 0.07]), np.zeros(3))}
CUSTOM_TARGET = {"phases": [{"name": "sway", "support": "both", "duration": 1.0,
                             "hip_pose": (np.array([0.03, 0.0, 1.07]), np.zeros(3))}]}

#: (label, kind, request, role): role "cold" on a fresh planner, "changed"/"unchanged"/
#: "retimed" after the rows before it
CASES = [
    ("shift 0.1 m, 1.5 s", "shift", dict(target=SHIFT_TARGET, duration=1.5), "cold"),
    ("straight 0.3 m, 3.5 s", "straight", dict(length=0.3, duration=3.5), "cold"),
    ("straight 0.3 m, 3.0 s (after 3.5 s)", "straight", dict(length=0.3, duration=3.0), "retimed"),
    ("straight 0.35 m, 3.5 s", "straight", dict(length=0.35, duration=3.5), "changed"),
    ("straight 0.35 m, 3.5 s", "straight", dict(length=0.35, duration=3.5), "unchanged"),
    ("straight 0.35 m, 3.5 s, from where the last ended", "straight", dict(length=0.35, duration=3.5), "next"),
    ("straight 0.7 m (default timing, 7.5.1)", "straight", dict(length=0.7), "cold"),
    ("side 0.3 m (default timing)", "side", dict(length=0.3), "cold"),
    ("side 0.35 m (default timing)", "side", dict(length=0.35), "changed"),
    ("side 0.5 m (default timing, 7.5.2)", "side", dict(length=0.5), "cold"),
    ("turn 90 deg (default timing, 7.5.3)", "turn", dict(angle=np.radians(90.0)), "cold"),
    # the other kinds, and warm starts of other kinds
    ("turn 25 deg (default timing)", "turn", dict(angle=np.radians(25.0)), "cold"),
    ("turn 30 deg (default timing)", "turn", dict(angle=np.radians(30.0)), "changed"),
    ("swing foot 2 by 5 cm, 7 cm up", "swing", dict(target=SWING_TARGET), "cold"),
    ("swing foot 2 by 6 cm, 7 cm up", "swing", dict(target=SWING_TARGET_2), "changed"),
    ("stand: hip up 5 cm", "stand", dict(target={"hip": (np.array([0.0, 0.0, 1.05]), np.zeros(3))}), "cold"),
    ("custom: one 1 s hip sway", "custom", dict(target=CUSTOM_TARGET), "cold"),
]

#: 7.3.2 and 7.4.5 problems (as tests/test_ocp_vs_baselines.py)
SWING_LENGTH, SWING_DURATION = 0.5, 6.0
SWING_OPTIONS = OcpOptions(knots_per_second=6.0)
SHIFT = HipShiftSetup(amp=0.4, hip_height=1.0)
SHIFT_PERIOD = 1.5
SHIFT_OPTIONS = OcpOptions(objective="fri_range")


def _row(tag: str, label: str, role: str, res, total: float, reused: bool = False) -> str:
    s = res.solver
    solve = ("0 (solution reused) | - | -" if reused else
             f"{s.iterations} | {s.solve_time_s:.2f} | {s.stats.get('t_wall_nlp_jac_g', 0.0):.2f}")
    seen = s.stats.get("n_rows")
    if role != "cold" and not reused and s.stats.get("start") == "guess":
        role = f"{role}: another grid, so from the guess"
    return (f"| {tag} | {label} | {role} | {res.problem.n_knots} | {len(res.problem.lbx)} / {len(res.problem.lbg)}"
            f"{'' if reused or seen is None else f' ({seen})'} | "
            f"{solve} | {total:.2f} | {s.objective:.4g} | {'yes' if res.verification.ok else 'NO'} |")


def step_rows(model, compiled: bool, guess: str = "ruckig", cases=CASES, solver: str = "ipopt") -> list[str]:
    """One table row per case; a fresh planner (no previous solutions) for every cold case."""
    tag = (("C" if compiled else "VM") + ("" if guess == "ruckig" else f", {guess} guess")
           + ("" if solver == "ipopt" else f", {solver}"))
    rows = []
    planner = None
    last = last_result = None
    for label, kind, kw, role in cases:
        if role == "cold" or planner is None:
            planner = StepPlanner(model, options=OcpOptions(initial_guess=guess), compiled=compiled)
        if role == "next" and last_result is not None:  # the next step of a walk
            goal = last_result.plan.goal
            kw = dict(kw, start=Stance(goal.hip, goal.foot1, goal.foot2))
        t0 = time.perf_counter()
        try:
            res = planner.plan(kind, solver=solver, **kw)
        except Exception as exc:  # report, keep measuring the others
            rows.append(f"| {tag} | {label} | {role} | - | - | - | - | - | {time.perf_counter() - t0:.1f} | - | failed: {exc} |")
            continue
        rows.append(_row(tag, label, role, res, time.perf_counter() - t0, reused=last is not None and res.solver is last))
        last, last_result = res.solver, res
    return rows


def baseline_rows(model, compiled: bool) -> tuple[list[str], tuple[float, float]]:
    """The source's searches and the OCP on the same problems: table rows, and the OCP's
    metrics (max stance-FRI distance of the swing, FRI range of the shift) [m]."""
    planner = StepPlanner(model, compiled=compiled)
    kin, idm = planner.kin, planner.idm
    rows = []
    # 7.3.2: foot 1 swings 0.5 m along x
    start = nominal_stance(kin)
    target = {"foot": 1, "pose": (start.foot1[0] + [SWING_LENGTH, 0.0, 0.0], np.zeros(3))}
    t0 = time.perf_counter()
    ocp = planner.plan("swing", start=start, target=target, duration=SWING_DURATION, options=SWING_OPTIONS)
    t_ocp = time.perf_counter() - t0
    plan = phases_for(model, "swing", start, target=target, duration=SWING_DURATION)
    single = sum(p.duration for p in plan.phases if p.support != "both")
    search = hip_compensation_search(kin, idm, SwingSetup(amp=SWING_LENGTH, period=single, out_and_back=False))
    m_ocp = plan_stance_fri_metric(kin, ocp.verification, ocp.trajectory.support)
    rows.append(f"| 7.3.2 swing of foot 1 by 0.5 m, max stance-FRI distance from its target | "
                f"{1e3 * search.fri_metric_uncompensated:.1f} mm (hip still) | {1e3 * search.fri_metric:.1f} mm, "
                f"{search.wall_time_s:.2f} s ({search.evaluated} candidates) | {1e3 * m_ocp:.1f} mm, "
                f"{t_ocp:.2f} s ({ocp.solver.iterations} it.) | 98 -> 36 mm |")
    # 7.4.5: the double-support hip shift, FRI range
    base = SHIFT.base_pose(kin)
    zero = np.zeros(3)
    start = Stance((base[0:3].copy(), zero), (base[7:10].copy(), zero), (base[14:17].copy(), zero))
    hip = (base[0:3] + [SHIFT.amp, 0.0, 0.0], zero)
    t0 = time.perf_counter()
    ocp = planner.plan("shift", start=start, target={"hip": hip}, duration=SHIFT_PERIOD, options=SHIFT_OPTIONS)
    t_ocp = time.perf_counter() - t0
    fold = fold_line_search(kin, idm, SHIFT_PERIOD, SHIFT)
    r_ocp = plan_fri_range(kin, ocp.verification, ocp.trajectory.support)
    rows.append(f"| 7.4.5 hip shift 0.4 m at 1 m in 1.5 s, FRI range | - | {1e3 * fold.fri_range:.1f} mm, "
                f"{fold.wall_time_s:.2f} s ({fold.evaluated} profiles) | {1e3 * r_ocp:.1f} mm, {t_ocp:.2f} s "
                f"({ocp.solver.iterations} it.) | 318 mm at 1.5 s |")
    return rows, (m_ocp, r_ocp)


#: finer settings of the searches: (label, keyword arguments)
SWING_SEARCHES = [("default: dt 0.2 s, radius 0.5 mm, 3 x 8 grid", {}),
                  ("6 x 16 grid", dict(n_rho=6, n_phi=16)),
                  ("dt 0.1 s, radius 0.2 mm, 6 x 16 grid", dict(dt=0.1, rho_max=2e-4, n_rho=6, n_phi=16)),
                  ("dt 0.4 s, radius 0.2 mm", dict(dt=0.4, rho_max=2e-4))]
FOLD_GRIDS = (9, 13, 17, 25)


def finer_search_rows(model, compiled: bool, ocp_metrics: tuple[float, float]) -> list[str]:
    """The searches at finer settings than the source's: whether any reaches the optimizer's
    metric, and at what cost."""
    planner = StepPlanner(model, compiled=compiled)
    kin, idm = planner.kin, planner.idm
    start = nominal_stance(kin)
    target = {"foot": 1, "pose": (start.foot1[0] + [SWING_LENGTH, 0.0, 0.0], np.zeros(3))}
    plan = phases_for(model, "swing", start, target=target, duration=SWING_DURATION)
    single = sum(p.duration for p in plan.phases if p.support != "both")
    setup = SwingSetup(amp=SWING_LENGTH, period=single, out_and_back=False)
    rows = []
    for label, kw in SWING_SEARCHES:
        r = hip_compensation_search(kin, idm, setup, **kw)
        rows.append(f"| 7.3.2 swing | {label} | {1e3 * r.fri_metric:.1f} mm | {r.wall_time_s:.2f} s "
                    f"({r.evaluated} candidates) | {1e3 * ocp_metrics[0]:.1f} mm |")
    for grid in FOLD_GRIDS:
        r = fold_line_search(kin, idm, SHIFT_PERIOD, SHIFT, grid=grid)
        rows.append(f"| 7.4.5 hip shift | {grid} points per parameter | {1e3 * r.fri_range:.1f} mm | "
                    f"{r.wall_time_s:.2f} s ({r.evaluated} profiles) | {1e3 * ocp_metrics[1]:.1f} mm |")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--write", type=Path, default=None)
    parser.add_argument("--vm", action="store_true", help="also CasADi's VM functions (slower)")
    args = parser.parse_args()
    model = load()
    t0 = time.perf_counter()
    StepPlanner(model, compiled=True).knots.point_functions(False)
    setup_c = time.perf_counter() - t0
    rows = step_rows(model, True)
    cold = [c for c in CASES if c[3] == "cold" and c[1] != "turn"]
    rows += step_rows(model, True, guess="default", cases=cold)
    rows += step_rows(model, True, cases=CASES[:6], solver="fatrop")
    if args.vm:
        rows += step_rows(model, False, cases=CASES[:5])
    base, ocp_metrics = baseline_rows(model, True)
    finer = finer_search_rows(model, True, ocp_metrics)
    compile_notes = ", ".join(f"{name} {rec['compile_s']:.0f} s ({rec['c_bytes'] / 1e6:.1f} MB of C)"
                              for name, rec in sorted(COMPILE_RECORDS.items()) if "compile_s" in rec
                              and name.startswith("centaurob_point"))
    load_avg = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    text = "\n".join([
        "## Optimizer",
        "",
        f"Machine: {machine()}; load average at the end {load_avg:.1f}.",
        "Command: `python benchmarks/bench_optimizer.py [--vm] --write docs/benchmarks.md`.",
        "Ipopt (MUMPS) unless marked fatrop, Gauss-Newton Hessian, full 27-body dynamics at every knot, one NLP per grid "
        f"size; compiled per-point functions loaded from the disk cache in {setup_c:.1f} s"
        + (f"; their one-time compilation: {compile_notes}" if compile_notes else
           " (compiled before the cache kept compile times)")
        + ". fatrop rows: the same NLP in fatrop's stage-wise form (docs/optimization.md).",
        "",
        "A cold solve starts from the initial guess (Ruckig unless marked), on a planner without "
        "previous solutions; the first rows of a grid size include building its NLP in \"plan total\" "
        "(a running service has built it), the solve time does not; "
        "\"changed\" starts from the previous solution of a slightly shorter step (5 cm, 5 deg, 1 cm) when "
        "it has the same grid (at the default timing a side or turn step of another size usually has not: it "
        "starts from the guess, as the column says); \"unchanged\" "
        "reuses it; \"retimed\" is the cold step asked with another duration (another grid: it starts from that solution mapped onto its grid, as any step whose poses differ by 5 cm or less); \"next\" is the same step from where the last one ended (the last solution moved along, with its multipliers). \"plan total\" adds the guess, the dense check at 200 Hz and any re-solve with "
        "tightened margins.",
        "",
        "| functions | problem | start | knots | variables / rows (given to the solver) | iterations | solve [s] | of which Jacobian [s] | plan total [s] | objective | dense check |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Targets (issue 4) for a full straight step: <= 1 s cold, <= 0.5 s changed, <= 0.15 s "
        "unchanged. Baselines on the same problems (compiled functions):",
        "",
        "| problem | no compensation | source's search | optimizer | source |",
        "|---|---|---|---|---|",
        *base,
        "",
        "The searches at finer settings than the source's (does any reach the optimizer's metric, "
        "and at what cost?):",
        "",
        "| problem | search setting | its metric | its wall time | optimizer's metric |",
        "|---|---|---|---|---|",
        *finer,
        "",
    ])
    print(text)
    if args.write:
        write_section(args.write, "## Optimizer", text)


if __name__ == "__main__":
    main()
