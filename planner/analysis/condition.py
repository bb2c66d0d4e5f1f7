"""Scaled condition number of one leg over its agile workspace, its trend and the GCI (5.3.2).

``kappa = sigma_max / sigma_min`` of the inverse Jacobian ``[J_t, J_r / L]`` (5.8)-(5.9) with
the rotation columns divided by the current leg length ``L = |d_H-Fi|`` (the distance from the
leg frame {Hi} to the foot frame {Fi}), :func:`planner.kinematics.measures.condition_numbers`.
Over the agile workspace (foot level) this gives the distribution of fig. 5.24, the least-
squares line ``kappa = kappa_0 + slope * |d_H-Fi|`` fitted through it (fig. 5.24(b), the
source's 0.2176 per mm) and the global condition index, the mean of (5.10).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.analysis.sampling import LegSampler
from planner.analysis.workspace import IDENTITY
from planner.kinematics.measures import condition_numbers, global_condition_index

__all__ = ["ConditionSurvey", "condition_survey", "fit_line"]


def fit_line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares line ``y = intercept + slope * x``; returns ``(slope, intercept)``."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if len(x) < 2 or np.ptp(x) == 0.0:
        return float("nan"), float(np.mean(y)) if len(y) else float("nan")
    slope, intercept = np.polyfit(x, y, 1)
    return float(slope), float(intercept)


@dataclass(frozen=True)
class ConditionSurvey:
    """Condition numbers at a set of foot positions (level foot).

    Attributes
    ----------
    points
        (N, 3) foot displacements ``d_H-Fi`` [m] in {H}.
    displacement
        (N,) ``|d_H-Fi|`` [m], also the scaling length ``L``.
    kappa
        (N,) scaled condition numbers [-].
    gci
        Global condition index (5.10) [-].
    slope, intercept
        The fitted line ``kappa = intercept + slope * |d|`` [1/m, -].
    """

    points: np.ndarray
    displacement: np.ndarray
    kappa: np.ndarray
    gci: float
    slope: float
    intercept: float

    def binned(self, width: float = 0.02) -> dict[str, np.ndarray]:
        """Distribution over the displacement in bins of ``width`` [m]: ``center`` [m],
        ``count``, ``mean``, ``min``, ``max`` of kappa."""
        if len(self.kappa) == 0:
            return {k: np.zeros(0) for k in ("center", "count", "mean", "min", "max")}
        lo = np.floor(self.displacement.min() / width) * width
        idx = np.floor((self.displacement - lo) / width).astype(int)
        n = idx.max() + 1
        count = np.bincount(idx, minlength=n)
        total = np.bincount(idx, weights=self.kappa, minlength=n)
        kmin = np.full(n, np.inf)
        kmax = np.full(n, -np.inf)
        np.minimum.at(kmin, idx, self.kappa)
        np.maximum.at(kmax, idx, self.kappa)
        keep = count > 0
        return {"center": (lo + (np.arange(n) + 0.5) * width)[keep], "count": count[keep],
                "mean": (total / np.maximum(count, 1))[keep], "min": kmin[keep], "max": kmax[keep]}


def condition_survey(sampler: LegSampler, points: np.ndarray) -> ConditionSurvey:
    """Scaled condition numbers, fitted slope and GCI over foot positions (5.3.2).

    Parameters
    ----------
    sampler
        The leg.
    points
        (N, 3) foot displacements ``d_H-Fi`` [m], usually the agile workspace.

    Returns
    -------
    ConditionSurvey
    """
    points = np.atleast_2d(np.asarray(points, float))
    if len(points) == 0:
        e = np.zeros(0)
        return ConditionSurvey(points, e, e, float("nan"), float("nan"), float("nan"))
    length = np.linalg.norm(points, axis=1)
    kappa = condition_numbers(sampler.leg_jacobian(points, IDENTITY), length)
    finite = np.isfinite(kappa)
    slope, intercept = fit_line(length[finite], kappa[finite])
    return ConditionSurvey(points=points, displacement=length, kappa=kappa,
                           gci=global_condition_index(kappa), slope=slope, intercept=intercept)
