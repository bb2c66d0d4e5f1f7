"""Continuous-time pieces of a plan and their chaining into one timeline.

A plan is a sequence of :class:`Segment` objects, each a continuous trajectory of the 54
optimizer coordinates ``[c, cd, cdd]`` (:mod:`planner.trajectory.poses`) over its own time
``[0, duration]`` with a list of phases. :class:`Timeline` puts them end to end (each starts
where the previous ends, in pose, rate and acceleration) and samples the whole on a uniform
grid ``t_k = k / rate_hz`` into a :class:`planner.trajectory.dense.DenseTrajectory`.

Segments:

- :class:`planner.optimization.segment.OptimizedSegment`: the optimizer's piecewise-cubic
  solution (constant jerk per interval, exact); it lives with the optimizer, whose
  constant-jerk cubic it evaluates.
- :class:`RetimedSegment`: the same geometric path under a new time law ``s(t)``
  (:mod:`planner.timing.timelaw`), with the chain rule ``cd = c' s'``,
  ``cdd = c' s'' + c'' s'^2``.
- :class:`SampledSegment`: any trajectory given as a function of time (Ruckig transitions).

The grid's last sample is the first grid time at or after the end; the robot holds the final
state (every plan ends at rest) over that last fraction of a sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from planner.trajectory.dense import DenseTrajectory, to_dense

__all__ = ["PhaseSpan", "Segment", "RetimedSegment", "SampledSegment", "Timeline", "support_list", "moving_list"]


def support_list(support: str) -> list[str]:
    """The schema's ``support`` list of a support label ``both``/``foot1``/``foot2``."""
    return ["foot1", "foot2"] if support == "both" else [support]


def moving_list(support: str) -> list[str]:
    """Platforms that move in a phase of a step with that support (hip and swing foot)."""
    return {"both": ["hip"], "foot1": ["hip", "foot2"], "foot2": ["hip", "foot1"]}[support]


@dataclass
class PhaseSpan:
    """A phase on a segment's (or the timeline's) clock.

    Attributes
    ----------
    name
        Label.
    support
        ``both``, ``foot1`` or ``foot2``.
    moving
        Platforms that move in it.
    t0, t1
        Start and end [s].
    """

    name: str
    support: str
    moving: list[str]
    t0: float
    t1: float


class Segment:
    """A continuous trajectory on ``[0, duration]`` (base class).

    Attributes
    ----------
    duration
        [s].
    phases
        :class:`PhaseSpan` list covering ``[0, duration]``.
    solver
        The schema's ``solver`` record of what produced it.
    checked
        ``(samples, verification)`` of a dense check of this segment alone, from time 0,
        against the physical limits with the ``qp`` load split, when its maker ran one (the
        retiming does); a plan record of exactly those samples reuses it.
    """

    duration: float
    phases: list[PhaseSpan]
    solver: dict
    checked: tuple | None = None

    def coords(self, t: np.ndarray) -> np.ndarray:
        """``[c, cd, cdd]`` (M, 54) at local times ``t`` (M,), clamped to ``[0, duration]``."""
        raise NotImplementedError

    def phase_index(self, t: np.ndarray) -> np.ndarray:
        """Index into :attr:`phases` of each local time (a boundary instant belongs to the
        phase that starts there)."""
        ends = np.array([p.t1 for p in self.phases[:-1]])
        return np.searchsorted(ends, np.asarray(t, float), side="right")

    def end_row(self) -> np.ndarray:
        """The final ``[c, cd, cdd]`` (54,)."""
        return self.coords(np.array([self.duration]))[0]

    def start_row(self) -> np.ndarray:
        """The initial ``[c, cd, cdd]`` (54,)."""
        return self.coords(np.array([0.0]))[0]


class RetimedSegment(Segment):
    """A segment's geometric path under a new time law.

    Parameters
    ----------
    path
        The original segment; its own time is the path parameter ``s`` [s].
    law
        A time law (:class:`planner.timing.timelaw.TimeLaw`): ``law(t) -> (s, s', s'')``,
        ``law.duration``, ``law.time_of(s)``.
    solver
        The ``solver`` record (the path's, by default).
    """

    def __init__(self, path: Segment, law, solver: dict | None = None) -> None:
        self.path = path
        self.law = law
        self.duration = float(law.duration)
        # (the law's inverse is a bisection: one call for every phase boundary)
        bounds = law.time_of(np.array([t for p in path.phases for t in (p.t0, p.t1)]))
        self.phases = [PhaseSpan(p.name, p.support, list(p.moving), float(bounds[2 * i]), float(bounds[2 * i + 1]))
                       for i, p in enumerate(path.phases)]
        self.phases[0].t0 = 0.0
        self.phases[-1].t1 = self.duration
        self.solver = dict(solver or path.solver)

    def coords(self, t: np.ndarray) -> np.ndarray:
        s, sd, sdd = self.law(np.clip(np.asarray(t, float), 0.0, self.duration))
        row = self.path.coords(s)
        c, c1, c2 = row[:, :18], row[:, 18:36], row[:, 36:54]
        return np.concatenate([c, c1 * sd[:, None], c1 * sdd[:, None] + c2 * (sd * sd)[:, None]], axis=1)


class SampledSegment(Segment):
    """A segment given by a function of time (e.g. a Ruckig trajectory).

    Parameters
    ----------
    fn
        ``fn(t (M,)) -> (M, 54)`` for ``t`` in ``[0, duration]``.
    duration
        [s].
    phases
        Its phases.
    solver
        The ``solver`` record.
    """

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], duration: float,
                 phases: list[PhaseSpan], solver: dict) -> None:
        self._fn = fn
        self.duration = float(duration)
        self.phases = phases
        self.solver = solver

    def coords(self, t: np.ndarray) -> np.ndarray:
        return self._fn(np.clip(np.asarray(t, float), 0.0, self.duration))


@dataclass
class Timeline:
    """Segments end to end on one clock.

    Attributes
    ----------
    segments
        In order; each starts at the end state of the previous one.
    names
        Optional prefix per segment for phase names (e.g. ``step2.``).
    """

    segments: list[Segment] = field(default_factory=list)
    names: list[str] = field(default_factory=list)

    def append(self, segment: Segment, prefix: str = "") -> None:
        self.segments.append(segment)
        self.names.append(prefix)

    @property
    def offsets(self) -> np.ndarray:
        """Start time of each segment [s]."""
        return np.concatenate([[0.0], np.cumsum([s.duration for s in self.segments])])[:-1]

    @property
    def duration(self) -> float:
        return float(sum(s.duration for s in self.segments))

    def grid(self, rate_hz: float) -> np.ndarray:
        """Uniform sample times ``k / rate_hz`` up to the first one at or after the end."""
        n = int(np.ceil(self.duration * rate_hz - 1e-6)) + 1
        return np.arange(n) / float(rate_hz)

    def phases(self, rate_hz: float | None = None) -> list[PhaseSpan]:
        """All phases on the timeline's clock (the last one ends at the last sample when
        ``rate_hz`` is given)."""
        out = []
        for off, seg, pre in zip(self.offsets, self.segments, self.names):
            for p in seg.phases:
                out.append(PhaseSpan(pre + p.name, p.support, list(p.moving), off + p.t0, off + p.t1))
        if out and rate_hz is not None:
            out[-1].t1 = float(self.grid(rate_hz)[-1])
        return out

    def sample(self, rate_hz: float) -> DenseTrajectory:
        """The whole timeline on the uniform grid (phase indices into :meth:`phases`)."""
        t = self.grid(rate_hz)
        coords = np.empty((len(t), 54))
        support = np.empty(len(t), dtype=object)
        phase = np.empty(len(t), dtype=int)
        offsets = self.offsets
        which = np.clip(np.searchsorted(offsets, t, side="right") - 1, 0, len(self.segments) - 1)
        first = 0
        for i, seg in enumerate(self.segments):
            rows = np.flatnonzero(which == i)
            if rows.size:
                local = t[rows] - offsets[i]
                coords[rows] = seg.coords(local)
                idx = np.minimum(seg.phase_index(local), len(seg.phases) - 1)
                phase[rows] = first + idx
                support[rows] = np.array([seg.phases[k].support for k in idx], dtype=object)
            first += len(seg.phases)
        return to_dense(t, coords, support.astype(str), phase)
