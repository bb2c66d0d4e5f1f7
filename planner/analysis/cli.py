"""``centaurob analyze workspace|ellipsoids|condition|singularity|design|calibrate``.

Each subcommand studies one leg of a model file (default: the shipped model, leg 1), writes
CSV files and PNG figures into ``--out DIR`` and prints a summary. Resolution options are in
the units people use (mm, degrees); everything inside is SI.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from planner import model as model_mod
from planner.analysis import plots, report
from planner.analysis.condition import condition_survey
from planner.analysis.design import sweep_hip_ellipse
from planner.analysis.ellipsoids import ellipsoid_survey
from planner.analysis.sampling import LegSampler
from planner.analysis.singularity import singularity_map, singularity_scenarios
from planner.analysis.workspace import SearchRanges, Workspace, search_workspace

__all__ = ["add_parser"]

_HELP = {
    "workspace": "agile, constant-orientation and standing workspaces of one leg (5.2.4, Table 5.2)",
    "ellipsoids": "translational and rotational velocity ellipsoids (5.3.1)",
    "condition": "scaled condition number over the agile workspace, fitted slope, GCI (5.3.2)",
    "singularity": "screw singularity indicator over the scenarios of 5.4.2",
    "design": "GCI and slope over the hip-joint ellipse, a/b ratio and scale (5.3.2)",
    "calibrate": "fit the model's joint layout to published figures (targets file)",
}


def _ranges(args: argparse.Namespace, model) -> SearchRanges:
    ang = math.radians(args.angle_step_deg)
    return SearchRanges.table_5_2(model, step=args.step_mm / 1e3, phi_step=ang, rim_step=ang,
                                  yaw_step=ang, tilt_step=math.radians(args.tilt_step_deg))


def _setup(args: argparse.Namespace) -> tuple:
    model = model_mod.load(args.model)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = None if args.progress is None else args.progress
    return model, out, progress


def _workspace(model, args, sampler: LegSampler, progress) -> Workspace:
    return search_workspace(model, _ranges(args, model), args.leg, sampler=sampler, progress=progress)


def _finish(out: Path, files: list[Path], figures: list[Path], text: str, start: float) -> int:
    print(text)
    names = ", ".join(p.name for p in files + figures)
    print(f"wrote {len(files) + len(figures)} files to {out}: {names} ({time.perf_counter() - start:.1f} s)")
    return 0


def _plots_on(args: argparse.Namespace) -> bool:
    if args.no_plots:
        return False
    if not plots.available():
        print("note: matplotlib is not installed (extra 'plots'); CSV files only", file=sys.stderr)
        return False
    return True


def _cmd_workspace(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    model, out, progress = _setup(args)
    sampler = LegSampler(model, args.leg)
    ws = _workspace(model, args, sampler, progress)
    files = report.write_workspace(ws, out)
    figs = []
    if _plots_on(args):
        figs = [plots.workspace_slices(ws, out / "workspace_slices.png"),
                plots.workspace_projections(ws, out / "workspace_projections.png")]
    return _finish(out, files, figs, report.workspace_text(ws), start)


def _cmd_ellipsoids(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    model, out, progress = _setup(args)
    sampler = LegSampler(model, args.leg)
    ws = _workspace(model, args, sampler, progress)
    agile = ws.points("agile")
    ground = args.ground_z
    if ground is None:
        ground = -(model.nominal_hip_height - sampler.leg.sole_offset)
    level = ws.grid.z[int(abs(ws.grid.z - ground).argmin())]
    trans = ellipsoid_survey(sampler, agile, "translational")
    rot = ellipsoid_survey(sampler, agile[abs(agile[:, 2] - level) < 1e-9], "rotational")
    files = report.write_ellipsoids(trans, rot, out)
    figs = [plots.ellipsoid_figure(trans, rot, out / "ellipsoids.png")] if _plots_on(args) else []
    return _finish(out, files, figs, report.ellipsoid_text(trans, rot, level), start)


def _cmd_condition(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    model, out, progress = _setup(args)
    sampler = LegSampler(model, args.leg)
    ws = _workspace(model, args, sampler, progress)
    cond = condition_survey(sampler, ws.points("agile"))
    files = report.write_condition(cond, out)
    figs = [plots.condition_figure(cond, out / "condition.png")] if _plots_on(args) else []
    return _finish(out, files, figs, report.condition_text(cond), start)


def _cmd_singularity(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    model, out, progress = _setup(args)
    sampler = LegSampler(model, args.leg)
    ws = _workspace(model, args, sampler, progress)
    scenarios = singularity_scenarios(sampler, ws, z0=args.z0,
                                      angle_step=math.radians(args.angle_step_deg),
                                      length_step=args.step_mm / 1e3)
    maps = [singularity_map(sampler, sc) for sc in scenarios]
    files = report.write_singularity(maps, out)
    figs = []
    if _plots_on(args):
        figs = [plots.singularity_figure(mp, out / f"singularity_{mp.scenario.name}.png") for mp in maps]
    return _finish(out, files, figs, report.singularity_text(maps), start)


def _cmd_design(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    model, out, progress = _setup(args)
    sweep = sweep_hip_ellipse(model, args.ratios, args.scales, ranges=_ranges(args, model),
                              leg_id=args.leg, progress=progress)
    files = report.write_design(sweep, out)
    figs = [plots.design_figure(sweep, out / "design.png")] if _plots_on(args) else []
    return _finish(out, files, figs, report.design_text(sweep), start)


_COMMANDS = {
    "workspace": _cmd_workspace,
    "ellipsoids": _cmd_ellipsoids,
    "condition": _cmd_condition,
    "singularity": _cmd_singularity,
    "design": _cmd_design,
}


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from planner.analysis.calibration import FINE, Resolution, calibrate, load_targets, write

    start = time.perf_counter()
    model = model_mod.load(args.model)
    targets = load_targets(args.targets)
    if not args.budget_s > 0:
        print("error: --budget-s must be > 0", file=sys.stderr)
        return 2
    coarse = Resolution(step=args.step_mm / 1e3, angle_step=math.radians(args.angle_step_deg))
    verify = None if args.no_verify else FINE
    cal = calibrate(model, targets, budget_s=args.budget_s, long_axes=args.long_axes,
                    count=args.best, seed=args.seed, resolution=coarse, verify=verify,
                    progress=args.progress is not False, workers=args.workers)
    files = write(cal, Path(args.out), plots=_plots_on(args))
    chosen = cal.best[cal.chosen]
    final = cal.fine[cal.chosen] or chosen.measurement
    text = [f"calibrated {model.source or 'model'} against {len(targets)} targets: cost "
            f"{(cal.before_fine or cal.before).cost:.3f} -> {final.cost:.3f} (fit {cal.chosen + 1})"]
    unmet = cal.unmet()
    text.append("every target within 15 %" if not unmet else
                f"{len(unmet)} figures outside 15 %: " + "; ".join(unmet))
    return _finish(Path(args.out), files, [], "\n".join(text), start)


def _add_calibrate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help=_HELP["calibrate"], description=(
        "Fit the free joint layout of a model file (hip-joint angles on the ellipse, foot-joint "
        "radius and angle, Cardan base yaws, nominal foot depth, the ellipse's long axis) to the "
        "figures of a targets file; writes model.toml, report.md, figures.csv, candidates.csv "
        "and layout.png into --out."))
    p.add_argument("--targets", required=True, metavar="FILE",
                   help="targets file (TOML; the source's figures: models/source_targets.toml)")
    p.add_argument("--model", default=None, help="model file (default: models/centaurob.toml)")
    p.add_argument("--out", default="calibration", metavar="DIR", help="output folder")
    p.add_argument("--budget-s", type=float, default=900.0,
                   help="wall time of the search [s] (default %(default)s; per direction with "
                        "--workers 2; the verification comes on top)")
    p.add_argument("--long-axes", nargs="+", choices=("y", "x"), default=["y", "x"],
                   help="directions of the hip ellipse's long axis to try (default: both)")
    p.add_argument("--workers", type=int, default=1,
                   help="processes: 2 searches the two long-axis directions in parallel")
    p.add_argument("--best", type=int, default=3, help="distinct best layouts to verify and report")
    p.add_argument("--seed", type=int, default=0, help="random seed of the search")
    p.add_argument("--step-mm", type=float, default=40.0, help="grid step of the fit [mm]")
    p.add_argument("--angle-step-deg", type=float, default=8.0, help="angle step of the fit [deg]")
    p.add_argument("--no-verify", action="store_true",
                   help="skip the verification of the best layouts on the 10 mm / 2 deg grid")
    p.add_argument("--no-plots", action="store_true", help="no layout figure")
    bar = p.add_mutually_exclusive_group()
    bar.add_argument("--progress", dest="progress", action="store_true", default=None,
                     help="print the search's progress (default)")
    bar.add_argument("--no-progress", dest="progress", action="store_false")
    p.set_defaults(func=_cmd_calibrate)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Add ``analyze`` and its subcommands to the ``centaurob`` command line."""
    parser = subparsers.add_parser("analyze", help="kinematic analysis of one leg (Ch. 5)",
                                   description="Kinematic analysis of one leg (Ch. 5 of the source): "
                                   "workspace, velocity ellipsoids, condition number, singularity, "
                                   "hip-layout design sweep.")
    sub = parser.add_subparsers(dest="analysis", required=True, metavar="ANALYSIS")
    _add_calibrate(sub)
    for name, func in _COMMANDS.items():
        coarse = name == "design"  # one workspace per design: a coarser default grid
        p = sub.add_parser(name, help=_HELP[name], description=_HELP[name])
        p.add_argument("--model", default=None, help="model file (default: models/centaurob.toml)")
        p.add_argument("--leg", type=int, choices=(1, 2), default=1, help="leg to study (default 1)")
        p.add_argument("--out", default="analysis-results", metavar="DIR",
                       help="folder for the CSV files and figures (default: analysis-results)")
        p.add_argument("--step-mm", type=float, default=30.0 if coarse else 10.0,
                       help="grid step of z and rho [mm] (default %(default)s)")
        p.add_argument("--angle-step-deg", type=float, default=6.0 if coarse else 2.0,
                       help="step of phi, of the outer tilt ring and of the yaw [deg] (default %(default)s)")
        p.add_argument("--tilt-step-deg", type=float, default=10.0,
                       help="spacing of the inner tilt rings [deg] (default %(default)s)")
        p.add_argument("--no-plots", action="store_true", help="CSV files only")
        bar = p.add_mutually_exclusive_group()
        bar.add_argument("--progress", dest="progress", action="store_true", default=None,
                         help="always draw the progress bar (default: when stderr is a terminal)")
        bar.add_argument("--no-progress", dest="progress", action="store_false")
        if name == "ellipsoids":
            p.add_argument("--ground-z", type=float, default=None, metavar="M",
                           help="height z of d_H-Fi of the ground plane of the rotational "
                                "ellipsoids [m] (default: the nominal foot depth)")
        if name == "singularity":
            p.add_argument("--z0", type=float, default=None, metavar="M",
                           help="foot height z of d_H-Fi for spinning and terrain adaption [m] "
                                "(default: the nominal foot depth)")
        if name == "design":
            p.add_argument("--ratios", type=float, nargs="+",
                           default=[1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6], help="values of a/b")
            p.add_argument("--scales", type=float, nargs="+", default=[0.8, 0.9, 1.0, 1.1, 1.2],
                           help="factors on both semi-axes")
        p.set_defaults(func=func)
