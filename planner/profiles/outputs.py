"""The optional output files of a plan: the PNG plots and ``plan.html``, the 3-D replay.

Both come from extras (``plots``: matplotlib, ``view``: meshcat's viewer bundle). Without
one, :func:`write_visuals` writes the other and reports what is missing and which extra to
install; the plan, CSV and report never depend on them.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

from planner.kinematics.robot import RobotKinematics
from planner.model import RobotModel
from planner.profiles.extras import MissingExtra

__all__ = ["write_visuals", "warn_stderr"]


def warn_stderr(message: str) -> None:
    """Print ``warning: message`` on stderr."""
    print(f"warning: {message}", file=sys.stderr)


def write_visuals(plan: dict, model: RobotModel, out: Path, *, kin: RobotKinematics | None = None,
                  plots: bool = True, view: bool = True, warn: Callable[[str], None] = warn_stderr) -> list[Path]:
    """Write the plots (:mod:`planner.profiles.plots`) and ``plan.html`` (:mod:`planner.viewer`)
    into ``out``.

    Parameters
    ----------
    plan, model
        The plan record and its robot.
    out
        The output folder (exists).
    kin
        The model's kinematics, if made already.
    plots, view
        Which of the two to write.
    warn
        Told, for each one that cannot be written, why (a missing extra, named).

    Returns
    -------
    list of Path
        The files written.
    """
    files: list[Path] = []
    if plots:
        try:
            from planner.profiles.plots import write_plots

            files += write_plots(plan, model, out)
        except MissingExtra as exc:
            warn(f"no plots: {exc}")
    if view:
        try:
            from planner.viewer import VIEW_FILE, write_view

            files.append(write_view(plan, model, out / VIEW_FILE, kin=kin))
        except MissingExtra as exc:
            warn(f"no {VIEW_FILE}: {exc}")
    return files
