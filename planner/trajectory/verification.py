"""The records of a dense check, and what a stage that checks a motion is handed.

The dense check itself (:mod:`planner.checks`) sits above the optimizer and the time laws:
they never import it. A stage that judges its own attempts (the step planner's re-solves, a
retiming's search) is handed a :class:`DenseCheck`, a callable the layer above builds
(:class:`planner.checks.DenseChecker`), and reads its answer through the types of this module:
:class:`CheckViolation` (one limit at one sample, typed; no string is parsed back) and
:class:`Verification` (the whole record).

The grid rule lives here too: :func:`check_rate`, the internal rate of a check for delivery
(at least :data:`MIN_CHECK_HZ`, a multiple of the output rate).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from planner.trajectory.platforms import PLATFORMS

if TYPE_CHECKING:
    from planner.terrain import Terrain
    from planner.trajectory.dense import DenseTrajectory

__all__ = ["CheckViolation", "Verification", "DenseCheck", "check_rate", "merge_checks", "with_fri_margin",
           "fri_margin_short", "MIN_CHECK_HZ",
           "JERK_CHECKS", "WHERE_PLATFORMS"]

#: least rate of a dense check for delivery [Hz]: its jerk is that of the motion, not an
#: average over a coarse output interval (issue 18: a plan's safety must not depend on its
#: output rate)
MIN_CHECK_HZ = 1000.0

#: the ``checks`` keys that only a fine grid measures (a difference of accelerations over a
#: coarse interval is their average)
JERK_CHECKS = ("max_abs_jerk", "max_hip_jerk")

#: names that are platforms in :attr:`CheckViolation.where` (the others name a limb, a DCJ, a
#: leg or a pair of limbs): the three platforms and ``feet``, both standing feet together
WHERE_PLATFORMS: tuple[str, ...] = (*PLATFORMS, "feet")


def check_rate(rate_hz: float, least_hz: float = MIN_CHECK_HZ) -> float:
    """The rate of the internal check grid for output rate ``rate_hz`` [Hz]: the smallest
    integer multiple of ``rate_hz`` that is at least ``least_hz``, so that every output
    sample ``k / rate_hz`` is also a check sample.

    >>> check_rate(200.0), check_rate(300.0), check_rate(1500.0)
    (1000.0, 1200.0, 1500.0)
    """
    if rate_hz <= 0.0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
    return float(rate_hz) * max(1, int(np.ceil(least_hz / float(rate_hz) - 1e-9)))


def merge_checks(a: dict, b: dict, ok: bool = True) -> dict:
    """The ``checks`` record of two checks of one motion (e.g. the output samples and some
    keys of the internal grid): the smaller ``min_*`` and the larger ``max_*`` of each key
    either has, ``ok`` and ``joint_ranges_ok`` of both, and ``ok`` false unless ``ok``."""
    out = dict(a)
    out["ok"] = bool(out.get("ok", True) and ok)
    for key, value in b.items():
        if key not in out:
            out[key] = value
        elif key.startswith("min_"):
            out[key] = min(out[key], value)
        elif key.startswith("max_"):
            out[key] = max(out[key], value)
        else:
            out[key] = bool(out[key] and value)
    return out


class CheckViolation(NamedTuple):
    """One limit broken at one sample.

    Attributes
    ----------
    limit
        The limit's name (the list is in :mod:`planner.checks`).
    where
        The limb (``1A``), DCJ (``1BC``), leg (``leg1``), pair of limbs (``1A-2C``) or the
        platform (``hip``, ``foot1``, ``foot2``, ``feet`` for both standing feet).
    time
        Time of the sample [s].
    value, bound
        The measured value and the bound it breaks (SI units of the limit).

    >>> v = CheckViolation("force", "2C", 3.17, -1500.64, 1500.0)
    >>> v.limb, v.platform, v.details()["limb"]
    ('2C', None, '2C')
    >>> str(CheckViolation("fri_margin", "foot1", 1.0, -0.002, 0.0))
    'fri_margin (foot1) at t = 1.000 s: -0.002 vs bound 0'
    """

    limit: str
    where: str
    time: float
    value: float
    bound: float

    @property
    def platform(self) -> str | None:
        """The platform concerned, or None when a limb is."""
        return self.where if self.where in WHERE_PLATFORMS else None

    @property
    def limb(self) -> str | None:
        """The limb, DCJ, leg or pair of limbs concerned, or None when a platform is."""
        return None if self.where in WHERE_PLATFORMS else self.where

    def details(self) -> dict:
        """The ``details`` of an ``infeasible`` error (``centaurob.error/1``): ``limit``,
        ``limb`` or ``platform``, ``time``, ``value``, ``bound``."""
        key = "platform" if self.platform is not None else "limb"
        return {"limit": self.limit, key: self.where, "time": self.time, "value": self.value, "bound": self.bound}

    def __str__(self) -> str:
        return f"{self.limit} ({self.where}) at t = {self.time:.3f} s: {self.value:.6g} vs bound {self.bound:.6g}"


@dataclass
class Verification:
    """Dense check of a trajectory.

    Attributes
    ----------
    ok
        Every limit holds at every sample.
    violations
        Human-readable list (limit, limb or platform, time, value, bound), in time order;
        for messages only: :attr:`records` are the same, typed.
    first
        The first violation (:class:`CheckViolation`), or None.
    checks
        The plan schema's ``checks`` record.
    force, force_friction
        (M, 12) [N].
    fri, fri_local, gcom, margin, polygons
        Stability record per sample.
    positions
        Kinematic outputs per sample.
    length_rate, length_accel
        (M, 12).
    length_jerk
        (M, 12) actuator jerk [m/s^3] (:func:`planner.checks.sample_jerk`).
    hip_jerk
        (M,) norm of the hip's linear jerk [m/s^3].
    records
        Every violation as a :class:`CheckViolation`, in time order.
    screened
        The answer of a screening check (``screen=k``): only every k-th sample was
        checked, and one of them failed.
    cop_margin, friction_margin, yaw_margin
        (M, 2) per foot, where it stands: its CoP's distance inside its sole [m] (in its sole
        plane), ``mu - |f_t| / f_n`` of its ground force in its contact frame, and its yaw
        moment's distance inside the bounds of its sole's contact-wrench cone [N m]; NaN where
        the foot does not stand.
    """

    ok: bool
    violations: list[str]
    first: CheckViolation | None
    checks: dict
    force: np.ndarray
    force_friction: np.ndarray
    fri: np.ndarray
    fri_local: list
    gcom: np.ndarray
    margin: np.ndarray
    polygons: list
    positions: dict = field(repr=False, default_factory=dict)
    length_rate: np.ndarray | None = None
    length_accel: np.ndarray | None = None
    length_jerk: np.ndarray | None = None
    hip_jerk: np.ndarray | None = None
    records: list[CheckViolation] = field(default_factory=list)
    screened: bool = False
    cop_margin: np.ndarray | None = None
    friction_margin: np.ndarray | None = None
    yaw_margin: np.ndarray | None = None

    @property
    def limits(self) -> set[str]:
        """The names of the limits broken (empty when ``ok``)."""
        return {r.limit for r in self.records}


def fri_margin_short(margin: np.ndarray, support: np.ndarray, bound: float) -> list[tuple[int, str]]:
    """``(sample, where)`` of the first 50 samples whose FRI margin (:attr:`Verification.margin`
    [m]) is short of ``bound`` [m], NaN included; ``where`` is ``feet`` in double support, else
    the standing foot. The rule of the check's ``fri_margin`` records."""
    return [(int(s), "feet" if support[s] == "both" else str(support[s]))
            for s in np.flatnonzero(~(margin >= bound - 1e-9))[:50]]


def with_fri_margin(ver: Verification, traj: DenseTrajectory, bound: float) -> Verification:
    """``ver`` (a check at the physical limits) that also demands an FRI margin of ``bound``
    [m]: a ``fri_margin`` record at every sample :func:`fri_margin_short` names, in time order
    with the others. On coplanar level support the margin is the global FRI's, which no load
    split changes (the ground wrench is the motion's), and in single support the stance sole's
    CoP: this is then the check at that margin but for the split's own margin inside each sole
    in double support. ``ver`` itself is not changed."""
    short = fri_margin_short(ver.margin, traj.support, bound)
    if not short:
        return ver
    extra = [CheckViolation("fri_margin", where, float(traj.t[s]), float(ver.margin[s]), float(bound))
             for s, where in short]
    records = sorted(ver.records + extra, key=lambda r: r.time)
    return replace(ver, ok=False, records=records, first=records[0], violations=[str(r) for r in records],
                   checks={**ver.checks, "ok": False})


class DenseCheck(Protocol):
    """What checks a sampled motion: every limit on every sample (:class:`planner.checks.DenseChecker`)."""

    def __call__(self, traj: DenseTrajectory, *, length_margin: float = 0.0, fri_margin: float = 0.0,
                 load_split: str = "qp", singularity_min: float | None = None, screen: int = 1,
                 terrain: Terrain | None = None) -> Verification:
        """Check ``traj`` (:func:`planner.checks.verify` gives the parameters' meaning)."""
        ...
