"""The planner's compiled functions: build them once (``centaurob compile``), find them later.

The optimizer's per-point functions and their Jacobians, the knot functions, the kinematics
and the generalized forces of one model are generated as C and compiled into the disk cache
(:func:`planner.casadi_tools.compile_function`). The first build takes minutes (the
dynamics Jacobian is 14 MB of C); a planner answering requests must never wait for it, so:

- :func:`build` compiles what is missing (the ``centaurob compile`` command, or a background
  process started by the service) and then touches :func:`stamp_path`;
- :func:`cached_step_planner` builds a compiled :class:`StepPlanner` from the cache only, or
  returns None naming nothing compiled (the caller plans on CasADi's virtual machine, which
  gives the same results, some 3-5x slower); the stamp's time tells a running planner that a
  build has finished since it last looked.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

from planner.casadi_tools import NotCompiled, cache_dir, cached_only
from planner.compile_mode import compiler_path
from planner.model import RobotModel, load
from planner.optimization.planner import StepPlanner

__all__ = ["build", "built_step_planner", "cached_step_planner", "stamp_path", "stamp_time", "add_parser"]


def stamp_path() -> Path:
    """File touched after each finished :func:`build` (its time is all that matters)."""
    return cache_dir() / "compiled.stamp"


def stamp_time() -> float:
    """Modification time of :func:`stamp_path` [s since the epoch]; 0 when there is none."""
    try:
        return stamp_path().stat().st_mtime
    except OSError:
        return 0.0


def _all_functions(model: RobotModel) -> StepPlanner:
    """A compiled StepPlanner with every per-point function set built (plain and turning)."""
    steps = StepPlanner(model, compiled=True)
    steps.kin.prepare()
    for turn in (False, True):
        steps.knots.point_functions(turn)
    return steps


def cached_step_planner(model: RobotModel) -> StepPlanner | None:
    """A :class:`StepPlanner` on compiled functions, if every one of them is in the cache.

    Returns
    -------
    StepPlanner or None
        None when a library is missing or there is no C compiler (nothing is compiled here).
    """
    if compiler_path() is None:
        return None
    try:
        with cached_only():
            return _all_functions(model)
    except NotCompiled:
        return None


def build(model: RobotModel, log: Callable[[str], None] = print) -> float:
    """Compile every function the planner uses that is not in the cache yet.

    Returns
    -------
    float
        Wall time [s] (seconds when everything was cached, minutes the first time).
    """
    t0 = time.perf_counter()
    built_step_planner(model, log)
    return time.perf_counter() - t0


def built_step_planner(model: RobotModel, log: Callable[[str], None] = print) -> StepPlanner:
    """:func:`build`, and the compiled :class:`StepPlanner` it built (so that a caller who
    wants one does not load every function a second time)."""
    if compiler_path() is None:
        raise RuntimeError("no C compiler found ($CC, gcc or cc): the planner runs on CasADi's virtual machine")
    t0 = time.perf_counter()
    steps = _all_functions(model)
    stamp_path().touch()
    log(f"compiled functions ready in {cache_dir()} ({time.perf_counter() - t0:.1f} s)")
    return steps


def _watch_parent() -> None:
    """Stop this process group (this process and its compiler) once the parent has gone."""
    import os
    import signal
    import threading

    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os.killpg(os.getpgrp(), signal.SIGTERM)

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()


def _cmd_compile(args: argparse.Namespace) -> int:
    import os
    import signal
    import sys

    # stopped (the service stops its background build with SIGTERM): unwind, so that the
    # half-built library's temporary folder is removed (exit code 143)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    if args.background:
        os.nice(10)
        _watch_parent()
    if compiler_path() is None:
        print("error: no C compiler found ($CC, gcc or cc); the planner runs on CasADi's virtual machine",
              file=sys.stderr)
        return 2
    model = load(args.model)
    print(f"compiling the planner's functions for model {model.name!r} into {cache_dir()} "
          "(minutes the first time, seconds when cached)", flush=True)
    build(model)
    return 0


def add_parser(subparsers) -> None:
    """``centaurob compile [--model F] [--background]``."""
    p = subparsers.add_parser("compile", help="compile the planner's functions into the disk cache (once)")
    p.add_argument("--model", default=None, help="robot model file (default: models/centaurob.toml)")
    p.add_argument("--background", action="store_true",
                   help="low priority, and exit when the parent process does (the service's background build)")
    p.set_defaults(func=_cmd_compile)
