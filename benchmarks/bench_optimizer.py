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

from planner._data import data_dir  # noqa: E402
from planner.casadi_tools import COMPILE_RECORDS  # noqa: E402
from planner.model import load  # noqa: E402
from planner.optimization.baselines import (HipShiftSetup, fold_line_search, plan_fri_range, plan_stance_fri_metric)
from planner.optimization.baselines_swing import SwingSetup, hip_compensation_search
from planner.optimization.phases import Stance, phases_for  # noqa: E402
from planner.checks import DenseChecker
from planner.optimization.planner import StepPlanner, nominal_stance  # noqa: E402
from planner.optimization.search_scan import (  # noqa: E402
    SearchScan,
    fold_line_grids,
    scan_settings,
    swing_search_settings,
)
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
    ("straight 0.3 m, 4.0 s", "straight", dict(length=0.3, duration=4.0), "cold"),
    ("straight 0.3 m, 4.5 s (after 4.0 s)", "straight", dict(length=0.3, duration=4.5), "retimed"),
    ("straight 0.35 m, 4.0 s", "straight", dict(length=0.35, duration=4.0), "changed"),
    ("straight 0.35 m, 4.0 s", "straight", dict(length=0.35, duration=4.0), "unchanged"),
    ("straight 0.35 m, 4.0 s, from where the last ended", "straight", dict(length=0.35, duration=4.0), "next"),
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
#: the same OCPs weighted for the compared metric (the stance FRI's distance from its target;
#: the FRI range): the optimizer's counterpart of tuning a search's settings
SWING_FRI_OPTIONS = OcpOptions(knots_per_second=6.0, w_fri=100.0)
SHIFT_RANGE_OPTIONS = OcpOptions(objective="fri_range", w_range=1000.0)
#: the searches are tuned on a budget of this many optimizer plans
BUDGET_FACTOR = 10.0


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
            planner = StepPlanner(model, options=OcpOptions(initial_guess=guess), compiled=compiled, checker=DenseChecker)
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


def _swing_scene(kin) -> tuple[Stance, dict, SwingSetup]:
    """7.3.2: foot 1 swings 0.5 m along x; the optimizer's request and the search's scene (the
    forward half of Table 6.7 case 3 in the optimizer's single-support time)."""
    start = nominal_stance(kin)
    target = {"foot": 1, "pose": (start.foot1[0] + [SWING_LENGTH, 0.0, 0.0], np.zeros(3))}
    plan = phases_for(kin.model, "swing", start, target=target, duration=SWING_DURATION)
    single = sum(p.duration for p in plan.phases if p.support != "both")
    return start, target, SwingSetup(amp=SWING_LENGTH, period=single, out_and_back=False)


def _shift_scene(kin) -> tuple[Stance, tuple[np.ndarray, np.ndarray]]:
    """7.4.5: the double-support hip shift (start stance, goal hip pose)."""
    base = SHIFT.base_pose(kin)
    zero = np.zeros(3)
    start = Stance((base[0:3].copy(), zero), (base[7:10].copy(), zero), (base[14:17].copy(), zero))
    return start, (base[0:3] + [SHIFT.amp, 0.0, 0.0], zero)


def _ocp(model, compiled: bool, kind: str, options: OcpOptions, **request) -> tuple[float, float, object]:
    """One cold plan (a planner without previous solutions; the NLP of the grid may be built
    already): (plan total [s], metric [m], result)."""
    planner = StepPlanner(model, compiled=compiled, checker=DenseChecker)
    t0 = time.perf_counter()
    res = planner.plan(kind, options=options, **request)
    total = time.perf_counter() - t0
    metric = (plan_stance_fri_metric if kind == "swing" else plan_fri_range)(
        planner.kin, res.verification, res.trajectory.support)
    return total, metric, res


def _ocp_cell(total: float, metric: float, res) -> str:
    """Table cell of one optimizer plan: metric [mm], plan time, iterations, solve time."""
    return (f"{1e3 * metric:.1f} mm, {total:.2f} s ({res.solver.iterations} it., solve "
            f"{res.solver.solve_time_s:.2f} s{'' if res.verification.ok else ', dense check FAILED'})")


def baseline_rows(model, compiled: bool) -> tuple[list[str], list[str], list[str]]:
    """The source's searches and the OCP on the same problems, and the searches tuned on a
    budget of ten optimizer plans (:func:`scan_settings`): the two tables' rows and the
    verdicts."""
    shared = StepPlanner(model, compiled=compiled, checker=DenseChecker)
    kin, idm = shared.kin, shared.idm
    rows, scans, verdicts = [], [], []
    # 7.3.2 swing
    start, target, setup = _swing_scene(kin)
    request = dict(start=start, target=target, duration=SWING_DURATION)
    build_t0 = time.perf_counter()
    _ocp(model, compiled, "swing", SWING_OPTIONS, **request)  # builds the grid's NLP
    build_s = time.perf_counter() - build_t0
    plain = _ocp(model, compiled, "swing", SWING_OPTIONS, **request)
    weighted = _ocp(model, compiled, "swing", SWING_FRI_OPTIONS, **request)
    search = hip_compensation_search(kin, idm, setup)
    rows.append(f"| 7.3.2 swing of foot 1 by 0.5 m, max stance-FRI distance from its target | "
                f"{1e3 * search.fri_metric_uncompensated:.1f} mm (hip still) | {1e3 * search.fri_metric:.1f} mm, "
                f"{search.wall_time_s:.2f} s ({search.evaluated} candidates) | {_ocp_cell(*plain)} | "
                f"{_ocp_cell(*weighted)} | 98 -> 36 mm |")

    searched = []  # every search result, in the scan's order

    def swing_run(kw):
        searched.append(hip_compensation_search(kin, idm, setup, **kw))
        return searched[-1].fri_metric, searched[-1].wall_time_s
    scan = scan_settings(swing_run, swing_search_settings(setup.period), BUDGET_FACTOR * weighted[0], weighted[1])
    best = searched[scan.best]
    kw = scan.best_setting
    scans.append(_scan_row("7.3.2 swing", scan, weighted,
                           f"dt {kw['dt']:.2f} s, radius {1e3 * kw['rho_max']:.1f} mm, {kw['n_rho']} x {kw['n_phi']} grid"
                           + ("" if best.limits_kept else f"; breaks a leg limit at t = {best.first_limit_break_s:.2f} s")))
    verdicts.append(_verdict("7.3.2 swing", scan, weighted))
    # 7.4.5 shift
    start, hip = _shift_scene(kin)
    request = dict(start=start, target={"hip": hip}, duration=SHIFT_PERIOD)
    _ocp(model, compiled, "shift", SHIFT_OPTIONS, **request)  # builds the grid's NLP
    plain = _ocp(model, compiled, "shift", SHIFT_OPTIONS, **request)
    weighted = _ocp(model, compiled, "shift", SHIFT_RANGE_OPTIONS, **request)
    fold = fold_line_search(kin, idm, SHIFT_PERIOD, SHIFT)
    rows.append(f"| 7.4.5 hip shift 0.4 m at 1 m in 1.5 s, FRI range | - | {1e3 * fold.fri_range:.1f} mm, "
                f"{fold.wall_time_s:.2f} s ({fold.evaluated} profiles) | {_ocp_cell(*plain)} | "
                f"{_ocp_cell(*weighted)} | 318 mm at 1.5 s |")

    def fold_run(kw):
        r = fold_line_search(kin, idm, SHIFT_PERIOD, SHIFT, **kw)
        return r.fri_range, r.wall_time_s
    scan = scan_settings(fold_run, fold_line_grids(), BUDGET_FACTOR * weighted[0], weighted[1])
    scans.append(_scan_row("7.4.5 hip shift", scan, weighted, f"{scan.best_setting['grid']} points per parameter"))
    verdicts.append(_verdict("7.4.5 hip shift", scan, weighted))
    return rows, scans, verdicts + [f"(the swing's NLP of {SWING_OPTIONS.knots_per_second:g} knots/s built in {build_s:.1f} s before the timed plans)"]


def _scan_row(label: str, scan: SearchScan, ocp: tuple[float, float, object], best: str) -> str:
    """Table row of a budgeted search scan against the optimizer's ``(plan time, metric, result)``."""
    reached = "not reached" if scan.reached_s is None else f"{scan.reached_s:.2f} s"
    return (f"| {label} | {scan.budget_s:.1f} s | {len(scan.settings)} settings, {scan.elapsed_s:.1f} s | "
            f"{1e3 * scan.best_metric:.1f} mm after {scan.best_found_s:.2f} s ({best}) | {reached} | "
            f"{1e3 * ocp[1]:.1f} mm in {ocp[0]:.2f} s |")


def _verdict(label: str, scan: SearchScan, ocp: tuple[float, float, object]) -> str:
    """Whether the optimizer is 10x faster than the tuned search at an equal or better metric."""
    if scan.reached_s is None:
        return (f"- {label}: the search tuned for {scan.elapsed_s:.1f} s ({scan.elapsed_s / ocp[0]:.0f}x the optimizer's "
                f"{ocp[0]:.2f} s) does not reach the optimizer's {1e3 * ocp[1]:.1f} mm (best {1e3 * scan.best_metric:.1f} mm): "
                f"at an equal or better metric the optimizer is more than {scan.elapsed_s / ocp[0]:.0f}x faster, "
                f"target 10x **{'met' if scan.elapsed_s >= 10 * ocp[0] else 'not shown'}**")
    ratio = scan.reached_s / ocp[0]
    return (f"- {label}: the search reaches the optimizer's {1e3 * ocp[1]:.1f} mm after {scan.reached_s:.2f} s of tuning, "
            f"{ratio:.1f}x the optimizer's {ocp[0]:.2f} s: target 10x **{'met' if ratio >= 10 else 'not met'}**")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--write", type=Path, default=None)
    parser.add_argument("--vm", action="store_true", help="also CasADi's VM functions (slower)")
    parser.add_argument("--baselines", action="store_true", help="only the comparison with the searches (printed)")
    args = parser.parse_args()
    model = load()
    t0 = time.perf_counter()
    StepPlanner(model, compiled=True, checker=DenseChecker).knots.point_functions(False)
    setup_c = time.perf_counter() - t0
    if args.baselines:
        print("\n".join(line for part in baseline_rows(model, True) for line in part))
        return
    rows = step_rows(model, True)
    cold = [c for c in CASES if c[3] == "cold" and c[1] != "turn"]
    rows += step_rows(model, True, guess="default", cases=cold)
    rows += step_rows(model, True, cases=CASES[:6], solver="fatrop")
    if args.vm:
        rows += step_rows(model, False, cases=CASES[:5])
    # the source's searches bound no jerk: compared on the model they were tuned on
    base, scans, verdicts = baseline_rows(load(data_dir("models") / "centaurob_reconstruction_2026.toml"), True)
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
        "unchanged. Baselines on the same problems (compiled functions), on the frozen first reconstruction "
        "`models/centaurob_reconstruction_2026.toml` (first envelope, no jerk bounds: the source's searches bound "
        "no jerk, so the optimizer is compared under the same limits):",
        "",
        "| problem | no compensation | source's search | optimizer, default weights | optimizer, weighted for the metric | source |",
        "|---|---|---|---|---|---|",
        *base,
        "",
        "Optimizer times are plan totals from a planner without previous solutions (guess, solve, dense check at "
        f"200 Hz) once the grid's NLP is built; weighted for the metric: `w_fri = {SWING_FRI_OPTIONS.w_fri:g}` for the swing "
        f"(default {SWING_OPTIONS.w_fri:g}), `w_range = {SHIFT_RANGE_OPTIONS.w_range:g}` for the shift (default "
        f"{SHIFT_OPTIONS.w_range:g}).",
        "",
        f"The searches tuned on a budget of {BUDGET_FACTOR:g} weighted optimizer plans "
        "(`planner.optimization.search_scan`: settings tried cheapest first until the budget is spent or one "
        "reaches the optimizer's metric; the swing search over time steps of 2-30 intervals, 14 radii from 0.5 to "
        "200 mm and two polar grids, the fold-line grid from 9 to 41 points per parameter):",
        "",
        "| problem | budget | tried | best metric, when found (setting) | time to the optimizer's metric | optimizer |",
        "|---|---|---|---|---|---|",
        *scans,
        "",
        *verdicts,
        "",
    ])
    print(text)
    if args.write:
        write_section(args.write, "## Optimizer", text)


if __name__ == "__main__":
    main()
