"""The ``centaurob`` command line.

Subcommands:

- ``centaurob kinematics [--model F] [--hip X Y Z ROLL PITCH YAW] [--foot1 ...] [--foot2 ...]``:
  kinematics report of the nominal stance and, if a pose is given, of that state. Positions
  in m, angles in degrees (world frame; rotations applied as Rz(yaw) Ry(pitch) Rx(roll)).
- the others live next to what they drive and register themselves here through
  :data:`SUBCOMMANDS`: each module has ``add_parser(subparsers)``, which adds its parser and
  sets ``func`` (called with the parsed arguments, returns the exit code).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from planner.errors import PlannerError

__all__ = ["main", "SUBCOMMANDS"]

#: modules that add subcommands (``add_parser(subparsers)``); a missing module is skipped, so
#: the command line keeps working while a part of the product is being built
SUBCOMMANDS = (
    "planner.profiles.cli",   # gait, check
    "planner.viewer.cli",     # view
    "planner.analysis.cli",   # analyze
    "planner.optimization.compiled",  # compile
    "service.cli",            # serve, request
)


def _pose_arg(values: Sequence[float] | None, default_p: np.ndarray, default_q: np.ndarray):
    from planner.rotations import quat_from_rpy

    if values is None:
        return default_p, default_q
    x, y, z, roll, pitch, yaw = values
    return np.array([x, y, z]), quat_from_rpy(*np.radians([roll, pitch, yaw]))


def _cmd_kinematics(args: argparse.Namespace) -> int:
    from planner import model as model_mod
    from planner.kinematics.report import kinematics_report
    from planner.kinematics.robot import RobotKinematics

    model = model_mod.load(args.model)
    kin = RobotKinematics(model)
    nominal = kin.nominal
    print("== Nominal stance ==")
    print(kinematics_report(model, nominal, kin))
    if args.hip or args.foot1 or args.foot2:
        parts = []
        for b, given in enumerate((args.hip, args.foot1, args.foot2)):
            p, q = _pose_arg(given, nominal[7 * b : 7 * b + 3], nominal[7 * b + 3 : 7 * b + 7])
            parts += [p, q]
        pose = np.concatenate(parts)
        print()
        print("== Requested state ==")
        print(kinematics_report(model, pose, kin))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``centaurob``."""
    parser = argparse.ArgumentParser(prog="centaurob", description="CENTAUROB motion planner")
    sub = parser.add_subparsers(dest="command", required=True)
    kin = sub.add_parser("kinematics", help="kinematics report of the model at a state")
    kin.add_argument("--model", default=None, help="model file (default: models/centaurob.toml)")
    for name in ("hip", "foot1", "foot2"):
        kin.add_argument(
            f"--{name}", type=float, nargs=6, metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
            help=f"{name} pose in the world [m, deg] (default: nominal stance)",
        )
    kin.set_defaults(func=_cmd_kinematics)
    import importlib

    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name is not None and name.startswith(exc.name):
                continue  # that part of the product is not there yet
            raise
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``centaurob`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except PlannerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # e.g. an output file on a full disk (the earlier file stays)
        print(f"error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
