"""Calibration of a model's joint layout to published figures (``centaurob analyze calibrate``).

The source's drawings are missing; its text publishes figures (reaches, I_s ranges, condition
numbers, actuator rates). This package fits the free layout parameters of a model file to such
figures and reports how well each is met:

- :mod:`~planner.analysis.calibration.geometry`: the free parameters and how they lay out the
  joints (:class:`GeometryParameters`, :func:`apply`, :func:`extract`);
- :mod:`~planner.analysis.calibration.figures`: each figure computed by the project's own
  Ch. 4-5 studies (:class:`FigureEvaluator`);
- :mod:`~planner.analysis.calibration.targets`: the targets file and the log-ratio residuals;
- :mod:`~planner.analysis.calibration.fit`: differential evolution per long-axis direction,
  the distinct best layouts, a local least-squares polish;
- :mod:`~planner.analysis.calibration.run` and :mod:`~planner.analysis.calibration.report`:
  the whole run and its files.

A lab that measures its own robot writes its own targets file (the ``length`` and
``singularity_at`` figures take poses it can measure) and runs the same tool.
"""

from planner.analysis.calibration.figures import COARSE, FINE, FigureEvaluator, Resolution
from planner.analysis.calibration.fit import Candidate, FitResult, distinct_best, polish, search
from planner.analysis.calibration.geometry import GeometryParameters, apply, extract
from planner.analysis.calibration.run import TOLERANCE, Calibration, calibrate, write
from planner.analysis.calibration.targets import (Target, TargetError, load_targets,
                                                  loads_targets, measure)

__all__ = ["COARSE", "FINE", "FigureEvaluator", "Resolution", "Candidate", "FitResult",
           "distinct_best", "polish", "search", "GeometryParameters", "apply", "extract",
           "TOLERANCE", "Calibration", "calibrate", "write", "Target", "TargetError",
           "load_targets", "loads_targets", "measure"]
