"""A whole calibration: search, pick the distinct best layouts, verify them, write the files.

:func:`calibrate` is what ``centaurob analyze calibrate`` runs; :func:`write` puts its results
into a folder:

- ``model.toml``: the input model file with the best verified layout;
- ``report.md``: the layouts side by side and every target before and after;
- ``figures.csv``: the same table for the best layout;
- ``candidates.csv``: every layout the search evaluated, with its cost;
- ``layout.png``: the hip and foot joints, before and after (with matplotlib).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.analysis.calibration.figures import COARSE, FINE, FigureEvaluator, Resolution
from planner.analysis.calibration.fit import Candidate, FitResult, distinct_best, search
from planner.analysis.calibration.geometry import PARAMETER_NAMES, GeometryParameters, apply, extract
from planner.analysis.calibration.report import measurement_rows, model_toml, report_text
from planner.analysis.calibration.targets import Measurement, Target, measure
from planner.analysis.tables import write_csv
from planner.model import RobotModel

__all__ = ["Calibration", "calibrate", "write", "TOLERANCE"]

#: Relative error under which a target counts as met.
TOLERANCE = 0.15


@dataclass
class Calibration:
    """Result of :func:`calibrate`.

    Attributes
    ----------
    model
        The input model.
    targets
        The fitted targets.
    start
        The input model's own layout.
    before
        The input model's figures on the fit grid.
    before_fine
        The same on the verification grid (None when not verified).
    result
        Every layout the search evaluated.
    best
        The distinct best layouts, by cost on the fit grid.
    fine
        Their figures on the verification grid (None entries when not verified).
    chosen
        Index into ``best`` of the layout written out: the lowest cost on the verification
        grid.
    """

    model: RobotModel
    targets: list[Target]
    start: GeometryParameters
    before: Measurement
    before_fine: Measurement | None
    result: FitResult
    best: list[Candidate]
    fine: list[Measurement | None]
    chosen: int

    @property
    def calibrated(self) -> RobotModel:
        """The input model with the chosen layout."""
        return apply(self.model, self.best[self.chosen].params)

    def unmet(self) -> list[str]:
        """Targets of the chosen layout outside :data:`TOLERANCE`, with their errors."""
        m = self.fine[self.chosen] or self.best[self.chosen].measurement
        assert m is not None
        err = m.relative_error()
        return [f"{lab}: {100 * e:.0f} % off" if np.isfinite(e) else f"{lab}: missing"
                for lab, e in zip(m.labels, err) if not e <= TOLERANCE]


def calibrate(model: RobotModel, targets: Sequence[Target], budget_s: float = 900.0,
              long_axes: Sequence[str] = ("y", "x"), count: int = 3, seed: int = 0,
              resolution: Resolution = COARSE, verify: Resolution | None = FINE,
              progress: bool = False, workers: int = 1) -> Calibration:
    """Fit the model's free layout to the targets (see :mod:`planner.analysis.calibration`).

    Parameters
    ----------
    model
        The model to calibrate; its own layout starts the search of its long-axis direction.
    targets
        The figures.
    budget_s
        Wall time of the search [s] (the verification comes on top): of each direction's
        search when they run in parallel (``workers > 1``).
    long_axes
        Directions of the hip ellipse's long axis to try.
    count
        Number of distinct best layouts to verify and report.
    seed
        Random seed of the search.
    resolution, verify
        The fit grid and the verification grid (None: no verification).
    progress
        Print the search's progress.
    workers
        Processes for the search (one per long-axis direction at most).
    """
    start = extract(model)
    targets = list(targets)
    before = measure(FigureEvaluator(model, resolution), targets)
    before_fine = measure(FigureEvaluator(model, verify), targets) if verify else None
    result = search(model, targets, long_axes=long_axes, budget_s=budget_s, resolution=resolution,
                    seed=seed, start=start, progress=progress, workers=workers)
    best = distinct_best(result.candidates, count)
    if not best:
        raise RuntimeError("no valid layout was found within the budget")
    fine: list[Measurement | None] = []
    for c in best:
        t0 = time.perf_counter()
        fine.append(measure(FigureEvaluator(apply(model, c.params), verify), targets) if verify else None)
        if progress and verify:
            print(f"  verified fit {len(fine)} on the fine grid in {time.perf_counter() - t0:.0f} s",
                  flush=True)
    costs = [f.cost if f is not None else c.cost for c, f in zip(best, fine)]
    return Calibration(model, targets, start, before, before_fine, result, best, fine,
                       int(np.argmin(costs)))


def write(cal: Calibration, out: Path, plots: bool = True) -> list[Path]:
    """Write the calibration's files into ``out`` (see the module docstring)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    chosen = cal.best[cal.chosen]
    header = ("Calibrated by `centaurob analyze calibrate` (fit "
              f"{cal.chosen + 1} of {len(cal.best)}): the layout keys were fitted, everything "
              "else is the input file's.")
    files = [out / "model.toml"]
    files[0].write_text(model_toml(cal.model, chosen.params, header), encoding="utf-8")
    files.append(out / "report.md")
    files[1].write_text(report_text(cal.targets, cal.start, cal.before_fine or cal.before, cal.best,
                                    cal.fine, cal.result, cal.unmet()), encoding="utf-8")
    assert chosen.measurement is not None
    rows = measurement_rows(cal.targets, cal.before_fine or cal.before, chosen.measurement,
                            cal.fine[cal.chosen])
    files.append(write_csv(out / "figures.csv", {k: [r[k] for r in rows] for k in rows[0]}))
    cands = cal.result.candidates
    cols: dict[str, list] = {"long_axis": [c.params.long_axis for c in cands]}
    for name in PARAMETER_NAMES:
        cols[name] = [getattr(c.params, name) for c in cands]
    cols["cost"] = [c.cost for c in cands]
    files.append(write_csv(out / "candidates.csv", cols))
    if plots:
        from planner.analysis import plots as figures

        if figures.available():
            files.append(figures.layout_figure(
                [("before", cal.model), ("after", cal.calibrated)], out / "layout.png"))
    return files
