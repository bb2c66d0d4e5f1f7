"""``centaurob gait PROBLEM.toml --out DIR`` and ``centaurob check PLAN.json``.

``gait`` plans a problem file offline (:func:`planner.profiles.problem.load_problem`, then
:meth:`planner.api.Planner.plan_gait`, with a progress bar over the steps on stderr) and
writes ``DIR/plan.json``, ``DIR/actuators.csv``, ``DIR/report.md``, the plots ``DIR/*.png``
and the 3-D replay ``DIR/plan.html`` (:mod:`planner.profiles.writers`,
:mod:`planner.profiles.plots`, :mod:`planner.viewer`; the last two only with their extras).
A shipped problem can be named alone: ``centaurob gait straight_walk``.

``check`` re-verifies a plan file on every sample (:func:`planner.profiles.check.check_plan`)
and exits 0 if every limit holds, 1 listing each violation otherwise (2: the file cannot be
read or checked). With ``--pinocchio`` the forces and the FRI are also recomputed by the
independent Pinocchio model (:mod:`planner.profiles.pinocchio_check`), and a disagreement fails
the check too.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

__all__ = ["add_parser", "run_gait", "run_check", "run_pinocchio_check", "read_plan", "ProgressBar"]


class ProgressBar:
    """A text progress bar over the steps of a gait, on a stream (stderr by default)."""

    def __init__(self, total: int, stream=None, width: int = 30) -> None:
        self.total = total
        self.stream = stream or sys.stderr
        self.width = width
        self.t0 = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.update(0, "planning")

    def update(self, done: int, label: str = "") -> None:
        filled = int(round(self.width * done / max(1, self.total)))
        bar = "#" * filled + "." * (self.width - filled)
        text = f"[{bar}] {done}/{self.total} steps  {time.perf_counter() - self.t0:6.1f} s  {label}"
        if self.tty:
            self.stream.write("\r" + text.ljust(self.width + 40))
            if done == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def __call__(self, done: int, total: int, label: str) -> None:
        self.update(done, f"step {done}: {label} done")


def run_gait(problem: str | Path, out: str | Path, *, plots: bool = True, view: bool = True,
             quiet: bool = False) -> dict:
    """Plan a problem (a file, or the name of a shipped one) and write the output files;
    returns the plan and wall times. Plots and ``plan.html`` are skipped, with a warning, when
    their extra is not installed.

    Returns
    -------
    dict
        ``{"plan": plan, "timings": {label: seconds}, "files": [paths]}``.
    """
    from planner import model as model_mod
    from planner.api import shared_planner
    from planner.compile_mode import compiler_path
    from planner.profiles.outputs import write_visuals
    from planner.profiles.problem import load_problem
    from planner.profiles.writers import output_folder, write_actuators_csv, write_plan, write_report

    t0 = time.perf_counter()
    model_path, gait = load_problem(problem)
    created = not Path(out).exists()
    out = output_folder(out)  # (checked before the planning, which may take minutes)
    try:
        model = model_mod.load(model_path)
        planner = shared_planner(model)
        t1 = time.perf_counter()
        if not quiet and not planner.compiled and planner.compile_mode == "cached" and compiler_path() is not None:
            print("planning on CasADi's virtual machine: `centaurob compile` (once, minutes) makes it 3-5x faster",
                  file=sys.stderr)
        bar = None if quiet else ProgressBar(len(gait["steps"]))
        plan = planner.plan_gait(gait, progress=bar)
    except BaseException:
        if created and not any(out.iterdir()):  # (a folder made for nothing)
            out.rmdir()
        raise
    t2 = time.perf_counter()
    files = [out / "plan.json", out / "actuators.csv", out / "report.md"]
    write_plan(plan, files[0])
    write_actuators_csv(plan, files[1])
    t3 = time.perf_counter()
    timings = {"set-up (model, planner)": t1 - t0, "planning (all steps, profiles, dense check)": t2 - t1}
    files += write_visuals(plan, model, out, kin=planner.kin, plots=plots, view=view)
    t4 = time.perf_counter()
    timings["files"] = t3 - t2
    if plots or view:
        timings["plots and plan.html" if plots and view else "plots" if plots else "plan.html"] = t4 - t3
    write_report(plan, model, files[2], title=f"Gait: {Path(problem).name}", timings=timings, kin=planner.kin)
    return {"plan": plan, "timings": timings, "files": files}


def _cmd_gait(args: argparse.Namespace) -> int:
    from planner.profiles.writers import summary
    from planner.requests import InvalidRequest

    try:
        res = run_gait(args.problem, args.out, plots=not args.no_plots, view=not args.no_view)
    except InvalidRequest as exc:  # (a step of the file: name the file too)
        print(f"error: {args.problem}: {exc}", file=sys.stderr)
        return 2
    s = summary(res["plan"])
    print(f"wrote {', '.join(str(f) for f in res['files'])}")
    print(f"duration {s['duration_s']:.2f} s, distance {s['distance_m']:.3f} m, mean speed {s['speed_m_s']:.3f} m/s, "
          f"dense check {'passed' if res['plan']['checks']['ok'] else 'FAILED'}")
    return 0


def run_check(plan_path: str | Path, model_path: str | Path | None = None, coarse: bool = False):
    """Load and check a plan file; returns a :class:`planner.profiles.check.CheckResult`
    (``coarse``: a plan sampled below 100 Hz is checked on its samples alone, not failed)."""
    from planner import model as model_mod
    from planner.profiles.check import check_plan

    return check_plan(read_plan(plan_path), model_mod.load(model_path), coarse=coarse)


def read_plan(plan_path: str | Path) -> dict:
    """A plan file's JSON record.

    Raises
    ------
    planner.profiles.readback.PlanFormatError
        Not UTF-8, not JSON, or not accepted as JSON.
    """
    from planner.profiles.readback import PlanFormatError

    with open(plan_path, "rb") as fh:
        raw = fh.read()
    try:
        plan = json.loads(raw.decode("utf-8"), parse_int=float)  # (a 400-digit integer: inf, refused below)
    except UnicodeDecodeError as exc:
        raise PlanFormatError("file", f"not UTF-8 ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise PlanFormatError("file", f"not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from None
    except RecursionError:
        raise PlanFormatError("file", "nested too deeply") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise PlanFormatError("file", f"not accepted as JSON: {str(exc).split(':')[0]}") from None
    return plan


def run_pinocchio_check(plan_path: str | Path, model_path: str | Path | None = None):
    """The plan file's forces and FRI recomputed by the independent Pinocchio model
    (:func:`planner.profiles.pinocchio_check.pinocchio_check`)."""
    from planner import model as model_mod
    from planner.profiles.pinocchio_check import pinocchio_check

    return pinocchio_check(read_plan(plan_path), model_mod.load(model_path))


def _cmd_check(args: argparse.Namespace) -> int:
    try:
        res = run_check(args.plan, args.model, coarse=args.coarse)
    except (OSError, ValueError) as exc:  # (PlanFormatError is a ValueError)
        print(f"error: {args.plan}: {exc}", file=sys.stderr)
        return 2
    for w in res.warnings:
        print(f"warning: {w}", file=sys.stderr)
    ok = res.ok
    if res.ok:
        print(f"{args.plan}: every limit holds on all {res.samples} samples")
    else:
        print(f"{args.plan}: {len(res.violations)} violation(s) on {res.samples} samples:")
        for line in res.violations:
            print(f"  {line}")
    if args.pinocchio:
        try:
            pin = run_pinocchio_check(args.plan, args.model)
        except (OSError, ValueError) as exc:
            print(f"error: {args.plan}: {exc}", file=sys.stderr)
            return 2
        print(f"{args.plan}: Pinocchio on {pin.samples} samples: forces within {pin.force:.1e} (relative), "
              f"FRI within {pin.fri:.1e} m, accelerations within {pin.acceleration:.1e}, "
              f"double-support residual {pin.residual:.1e}" + ("" if pin.ok else ":"))
        for line in pin.violations:
            print(f"  {line}")
        ok = ok and pin.ok
    return 0 if ok else 1


def _shipped() -> list[str]:
    from planner.profiles.problem import shipped_problems

    return shipped_problems()


def add_parser(subparsers) -> None:
    """Register ``gait`` and ``check`` with the ``centaurob`` command line."""
    g = subparsers.add_parser("gait", help="plan a problem file offline and write plan, CSV, report, plots and "
                                           "plan.html")
    g.add_argument("problem", help="problem file (a path, or the name of a shipped one: "
                                   f"{', '.join(_shipped()) or 'none found'})")
    g.add_argument("--out", required=True, help="output directory")
    g.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    g.add_argument("--no-view", action="store_true", help="skip plan.html (the 3-D replay)")
    g.set_defaults(func=_cmd_gait)
    c = subparsers.add_parser("check", help="re-verify a plan file against the model's limits on every sample")
    c.add_argument("plan", help="plan file (plan.json)")
    c.add_argument("--model", default=None, help="model file (default: models/centaurob.toml)")
    c.add_argument("--coarse", action="store_true",
                   help="check a plan sampled below 100 Hz on its samples alone (without it such a plan fails: "
                        "its samples do not show the motion between them)")
    c.add_argument("--pinocchio", action="store_true",
                   help="also recompute the forces and the FRI with the independent Pinocchio model "
                        "(closed loops; shares no code with the planner's dynamics)")
    c.set_defaults(func=_cmd_check)
