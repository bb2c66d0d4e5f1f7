"""Tuning the source's searches within a wall-time budget: the fair side of "time to an
equal FRI metric" in the optimizer-against-baselines comparison (issue 4).

The searches of :mod:`planner.optimization.baselines` have free settings the source does not
give (the 7.3.2 search's time step, radius and polar grid; the 7.4.5 grid's resolution), and
their result depends strongly on them: on the 7.3.2 swing the source-like setting
(dt 0.2 s, radius 0.5 mm) ends at 64 mm, three 1 s steps of radius 50 mm at 6.4 mm. A lab
tuning such a search tries settings until one is good enough. :func:`scan_settings` does
that on a budget: it runs a search on a list of settings, cheapest first, until the
budget is spent or a setting reaches a target metric (the optimizer's), and keeps the time
at which the target was reached. "The optimizer is at least 10x faster at an equal or better
metric" then reads: with a budget of 10 optimizer plans the scan does not reach the
optimizer's metric.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["SearchScan", "scan_settings", "swing_search_settings", "fold_line_grids"]

#: one run of a search at a setting: its metric [m] (smaller is better) and wall time [s]
SearchRun = Callable[[Mapping[str, Any]], tuple[float, float]]


@dataclass
class SearchScan:
    """Settings tried by :func:`scan_settings`, in the order tried.

    Attributes
    ----------
    settings, metrics, wall_times_s
        Each setting (keyword arguments of the search), its metric [m] and its wall time [s].
    budget_s
        Wall-time budget of the scan [s].
    target
        Metric the scan stopped at when reached [m] (None: none).
    reached_s
        Total search time until a setting first reached ``target`` [s], None if none did.
    """

    budget_s: float
    target: float | None = None
    settings: list[dict[str, Any]] = field(default_factory=list)
    metrics: list[float] = field(default_factory=list)
    wall_times_s: list[float] = field(default_factory=list)
    reached_s: float | None = None

    @property
    def elapsed_s(self) -> float:
        """Total search time of the settings tried [s]."""
        return float(sum(self.wall_times_s))

    @property
    def best(self) -> int:
        """Index of the setting with the smallest metric (NaN metrics never win)."""
        m = np.asarray(self.metrics, float)
        if m.size == 0 or np.isnan(m).all():
            raise ValueError("the scan has no setting with a metric")
        return int(np.nanargmin(m))

    @property
    def best_metric(self) -> float:
        """The smallest metric of the settings tried [m]."""
        return float(self.metrics[self.best])

    @property
    def best_setting(self) -> dict[str, Any]:
        """The setting (keyword arguments) with the smallest metric."""
        return self.settings[self.best]

    @property
    def best_found_s(self) -> float:
        """Total search time until the best setting had run [s]."""
        return float(sum(self.wall_times_s[: self.best + 1]))


def scan_settings(run: SearchRun, settings: Iterable[Mapping[str, Any]], budget_s: float,
                  target: float | None = None) -> SearchScan:
    """Run a search on ``settings`` in order until their wall times add up to ``budget_s``,
    a setting's metric is ``<= target``, or the settings run out.

    Parameters
    ----------
    run
        One search at one setting: ``(metric [m], wall time [s])``. Only the search's own
        wall time counts (not the evaluation of the reported metric).
    settings
        Keyword-argument mappings, the cheapest first.
    budget_s
        Wall-time budget [s], > 0. The setting that crosses it still counts (it ran).
    target
        Stop when a metric is at most this [m].

    Returns
    -------
    SearchScan
    """
    if not budget_s > 0.0:
        raise ValueError(f"budget_s must be > 0, got {budget_s}")
    scan = SearchScan(budget_s=float(budget_s), target=target)
    for setting in settings:
        metric, wall = run(setting)
        scan.settings.append(dict(setting))
        scan.metrics.append(float(metric))
        scan.wall_times_s.append(float(wall))
        if target is not None and metric <= target:
            scan.reached_s = scan.elapsed_s
            break
        if scan.elapsed_s >= budget_s:
            break
    return scan


def swing_search_settings(period_s: float, intervals: Iterable[int] = (2, 3, 4, 5, 6, 8, 10, 15, 20, 30),
                          radii_m: Iterable[float] = tuple(np.geomspace(5e-4, 0.2, 14)),
                          grids: Iterable[tuple[int, int]] = ((3, 8), (6, 16))) -> list[dict[str, Any]]:
    """Settings of :func:`planner.optimization.baselines_swing.hip_compensation_search` for a swing.

    Parameters
    ----------
    period_s
        Duration of the swing [s].
    intervals
        Numbers ``n`` of time steps: ``dt = period_s / n`` [s].
    radii_m
        Search radii ``rho_max`` [m].
    grids
        Polar grids ``(n_rho, n_phi)``.

    Returns
    -------
    list of dict
        Every combination, fewer time steps (cheaper) first.
    """
    return [dict(dt=period_s / n, rho_max=float(rho), n_rho=nr, n_phi=nphi)
            for n in intervals for nr, nphi in grids for rho in radii_m]


def fold_line_grids(points: Iterable[int] = (9, 13, 17, 21, 25, 29, 33, 41)) -> list[dict[str, Any]]:
    """Settings of :func:`planner.optimization.baselines.fold_line_search`.

    Parameters
    ----------
    points
        Grid points per parameter (the search's cost grows with their cube).

    Returns
    -------
    list of dict
        ``{"grid": points}``, in the given order (coarsest first by default).
    """
    return [dict(grid=int(g)) for g in points]
