"""Fitting a model's free geometry to target figures: a global search, then a local polish.

The cost of a layout is the weighted sum of squared residuals of
:func:`planner.analysis.calibration.targets.measure` (log-ratios), each figure computed by the
project's own studies on the candidate model. The grid figures (reaches, workspace statistics)
are piecewise constant in the parameters, which rules out gradients on the coarse grid, so
the global stage is SciPy's differential evolution, once per direction of the hip ellipse's
long axis, under a wall-time budget; every candidate it evaluates is recorded, and
:func:`distinct_best` picks the best layouts that differ from each other. Smooth targets
(lengths at poses, I_s at poses, the 4.6.1 rates) can be polished locally with
:func:`polish`, SciPy's trust-region least squares on the residual vector.

SciPy is imported here only: it comes with TOPP-RA, which the planner depends on.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from planner.analysis.calibration.figures import COARSE, FigureEvaluator, Resolution
from planner.analysis.calibration.geometry import (PARAMETER_BOUNDS, PARAMETER_NAMES,
                                                   GeometryParameters, apply)
from planner.analysis.calibration.targets import MISSING_RESIDUAL, Measurement, Target, measure
from planner.model import RobotModel

__all__ = ["Candidate", "FitResult", "evaluate", "search", "distinct_best", "polish",
           "parameter_distance", "INVALID_COST"]

#: Cost of a layout that breaks a structural rule or cannot be evaluated.
INVALID_COST = 1e4

#: Which parameters are lengths [m] (the others are angles [deg]).
_LENGTHS = np.array([n in ("foot_radius", "foot_depth") for n in PARAMETER_NAMES])


@dataclass(frozen=True)
class Candidate:
    """One evaluated layout.

    Attributes
    ----------
    params
        The layout.
    cost
        Weighted sum of squared residuals (:data:`INVALID_COST` when invalid).
    measurement
        Its figures, None when invalid.
    """

    params: GeometryParameters
    cost: float
    measurement: Measurement | None = None


@dataclass
class FitResult:
    """Everything a search evaluated.

    Attributes
    ----------
    candidates
        Every evaluated layout, in evaluation order.
    seconds
        Wall time [s].
    evaluations
        Per long-axis direction, the number of layouts evaluated.
    """

    candidates: list[Candidate] = field(default_factory=list)
    seconds: float = 0.0
    evaluations: dict[str, int] = field(default_factory=dict)

    def best(self) -> Candidate:
        """The lowest-cost candidate."""
        return min(self.candidates, key=lambda c: c.cost)


def evaluate(model: RobotModel, params: GeometryParameters, targets: Sequence[Target],
             resolution: Resolution = COARSE) -> Candidate:
    """Cost and figures of one layout (:data:`INVALID_COST` when it breaks a rule of
    :meth:`GeometryParameters.violations` or its model cannot be evaluated)."""
    if params.violations():
        return Candidate(params, INVALID_COST)
    try:
        m = measure(FigureEvaluator(apply(model, params), resolution), list(targets))
    except (ValueError, RuntimeError, np.linalg.LinAlgError):
        return Candidate(params, INVALID_COST)
    return Candidate(params, m.cost, m)


def _bounds() -> list[tuple[float, float]]:
    return [PARAMETER_BOUNDS[n] for n in PARAMETER_NAMES]


def search(
    model: RobotModel,
    targets: Sequence[Target],
    long_axes: Sequence[str] = ("y", "x"),
    budget_s: float = 600.0,
    resolution: Resolution = COARSE,
    popsize: int = 4,
    seed: int = 0,
    start: GeometryParameters | None = None,
    progress: bool = False,
    workers: int = 1,
) -> FitResult:
    """Differential evolution over the layout, once per long-axis direction.

    Parameters
    ----------
    model
        The model whose free geometry is fitted (everything else is kept).
    targets
        The figures to fit.
    long_axes
        Directions of the hip ellipse's long axis to try.
    budget_s
        Wall time of each direction's search [s] when the directions run in parallel,
        of all of them together when they run one after another; a direction stops after the
        generation that uses up its share.
    resolution
        Grid of the figures.
    popsize
        Population size per parameter (SciPy's ``popsize``).
    seed
        Random seed (the search is reproducible for a given seed and number of generations).
    start
        A layout put into the first population (e.g. the model's own), for its direction.
    progress
        Print one line per generation.
    workers
        Processes: with more than one, the directions are searched in parallel.

    Returns
    -------
    FitResult
    """
    t0 = time.perf_counter()
    result = FitResult()
    jobs = [(model, list(targets), axis, budget_s if workers > 1 else budget_s / len(long_axes),
             resolution, popsize, seed + k, start if start is not None and start.long_axis == axis
             else None, progress) for k, axis in enumerate(long_axes)]
    if workers > 1 and len(jobs) > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        ctx = multiprocessing.get_context("spawn")  # no CasADi state shared with the parent
        with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx) as pool:
            parts = list(pool.map(_search_axis, *zip(*jobs)))
    else:
        parts = [_search_axis(*job) for job in jobs]
    for axis, cands in zip(long_axes, parts):
        result.candidates.extend(cands)
        result.evaluations[axis] = len(cands)
    result.seconds = time.perf_counter() - t0
    return result


def _search_axis(model: RobotModel, targets: list[Target], axis: str, budget_s: float,
                 resolution: Resolution, popsize: int, seed: int,
                 start: GeometryParameters | None, progress: bool) -> list[Candidate]:
    """Differential evolution of one long-axis direction; every evaluated candidate."""
    from scipy.optimize import differential_evolution

    found: list[Candidate] = []
    t0 = time.perf_counter()

    def cost(v: np.ndarray) -> float:
        cand = evaluate(model, GeometryParameters.from_vector(v, axis), targets, resolution)
        found.append(cand)
        return cand.cost

    rng = np.random.default_rng(seed)
    lo, hi = np.array(_bounds()).T
    n = len(PARAMETER_NAMES)
    init = lo + (hi - lo) * _latin_hypercube(rng, popsize * n, n)
    init = np.array([_ordered(x) for x in init])
    if start is not None:
        init[0] = np.clip(start.vector(), lo, hi)

    def stop(*_args, **_kw) -> bool:
        if progress:
            print(f"  calibrate axis {axis}: {len(found)} layouts, best cost "
                  f"{min(c.cost for c in found):.3f}, {time.perf_counter() - t0:.0f} s", flush=True)
        return time.perf_counter() - t0 > budget_s

    differential_evolution(cost, _bounds(), init=init, maxiter=100_000, tol=1e-10,
                           seed=int(rng.integers(2**31)), polish=False, callback=stop,
                           updating="deferred", mutation=(0.5, 1.0), recombination=0.7)
    return found


def _latin_hypercube(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """``n`` stratified samples of the unit cube ``[0, 1]^d``."""
    u = (rng.permuted(np.tile(np.arange(n), (d, 1)), axis=1).T + rng.random((n, d))) / n
    return u


def _ordered(v: np.ndarray) -> np.ndarray:
    """Sort the three hip-joint angles so that a random start respects A < B < C."""
    v = v.copy()
    v[:3] = np.sort(v[:3])
    return v


def distinct_best(candidates: Sequence[Candidate], count: int = 3, min_angle_deg: float = 8.0,
                  min_length: float = 0.03) -> list[Candidate]:
    """The best candidates that differ pairwise by at least ``min_angle_deg`` in some angle
    parameter or ``min_length`` [m] in the radius or depth, or in the long axis."""
    chosen: list[Candidate] = []
    for c in sorted(candidates, key=lambda c: c.cost):
        if c.cost >= INVALID_COST:
            break
        if all(_differs(c.params, o.params, min_angle_deg, min_length) for o in chosen):
            chosen.append(c)
            if len(chosen) == count:
                break
    return chosen


def _differs(a: GeometryParameters, b: GeometryParameters, angle: float, length: float) -> bool:
    if a.long_axis != b.long_axis:
        return True
    d_length, d_angle = parameter_distance(a, b)
    return d_length >= length or d_angle >= angle


def polish(model: RobotModel, targets: Sequence[Target], start: GeometryParameters,
           resolution: Resolution = COARSE, max_evaluations: int = 400) -> Candidate:
    """Local least squares from ``start`` (trust-region reflective, bounded, finite-difference
    Jacobian), for targets that are smooth in the layout.

    Returns
    -------
    Candidate
        The polished layout.
    """
    from scipy.optimize import least_squares

    axis = start.long_axis
    lo, hi = np.array(_bounds()).T
    scale = np.where(_LENGTHS, 0.01, 1.0)

    def residuals(v: np.ndarray) -> np.ndarray:
        cand = evaluate(model, GeometryParameters.from_vector(v, axis), targets, resolution)
        if cand.measurement is None:
            return np.full(sum(len(t.value) for t in targets), MISSING_RESIDUAL)
        m = cand.measurement
        return np.sqrt(m.weights) * m.residuals

    fit = least_squares(residuals, np.clip(start.vector(), lo, hi), bounds=(lo, hi),
                        x_scale=scale, diff_step=1e-7, xtol=1e-12, ftol=1e-14, gtol=1e-14,
                        max_nfev=max_evaluations)
    return evaluate(model, GeometryParameters.from_vector(fit.x, axis), targets, resolution)


def parameter_distance(a: GeometryParameters, b: GeometryParameters) -> tuple[float, float]:
    """Largest difference of two layouts: ``(length [m], angle [deg])``."""
    d = np.abs(a.vector() - b.vector())
    return float(d[_LENGTHS].max()), float(d[~_LENGTHS].max())

