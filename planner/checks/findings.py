"""How the checks hand on what they find: one typed record per limit broken at one sample."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner.trajectory.verification import CheckViolation

__all__ = ["Report", "Findings"]

#: ``report(limit, where, sample, value, bound)``: a check's callback for one violation at the
#: sample index ``sample``
Report = Callable[[str, str, int, float, float], None]


class Findings:
    """The violations a check reports, as :class:`CheckViolation` records at the samples' times.

    >>> found = Findings(np.array([0.0, 0.001]))
    >>> found("velocity", "1A", 1, 0.61, 0.6)
    >>> found.records
    [CheckViolation(limit='velocity', where='1A', time=0.001, value=0.61, bound=0.6)]
    """

    def __init__(self, t: np.ndarray) -> None:
        self.t = t
        self.records: list[CheckViolation] = []

    def __call__(self, limit: str, where: str, sample: int, value: float, bound: float) -> None:
        self.records.append(CheckViolation(limit, where, float(self.t[sample]), float(value), float(bound)))

    def in_time_order(self) -> list[CheckViolation]:
        """The records sorted by time (stable: at one time, in the order found)."""
        return sorted(self.records, key=lambda f: f.time)
