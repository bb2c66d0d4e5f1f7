"""Hip-joint layout study (5.3.2, figs. 5.26-5.28): GCI and slope over the hip ellipse.

The twelve hip Cardan centres lie on one ellipse in the {H} plane, ``(b cos t, a sin t)``: ``b``
the semi-axis along x and ``a`` along y (the source's design: a = 405.16 mm, b = 315.2 mm).
:func:`hip_ellipse` fits ``a``, ``b`` and each joint's ellipse angle ``t`` to a model;
:func:`with_hip_ellipse` moves the joints to the same angles on another ellipse; and
:func:`sweep_hip_ellipse` evaluates, for each ``(a/b, scale)``, the agile workspace of the
design, the condition numbers over it, the GCI (5.10) and the slope of the fitted line, with
the model's own ellipse as the reference point (ratio ``a0/b0``, scale 1). ``scale``
multiplies both semi-axes; the ratio is varied at fixed ``b = scale * b0``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.analysis.condition import condition_survey
from planner.analysis.progress import Progress
from planner.analysis.sampling import LegSampler
from planner.analysis.workspace import SearchRanges, search_workspace
from planner.model import RobotModel

__all__ = ["HipEllipse", "hip_ellipse", "with_hip_ellipse", "DesignPoint", "DesignSweep",
           "sweep_hip_ellipse"]


@dataclass(frozen=True)
class HipEllipse:
    """The ellipse through the hip joints.

    Attributes
    ----------
    a
        Semi-axis along the hip y axis [m].
    b
        Semi-axis along the hip x axis [m].
    angles
        (2, 6) ellipse angle ``t`` of each joint, legs 1 and 2, limbs A..F [rad]:
        the joint is at ``(b cos t, a sin t, 0)``.
    residual
        Largest distance of a joint from the fitted ellipse, measured as
        ``|(x/b)^2 + (y/a)^2 - 1|`` [-].
    """

    a: float
    b: float
    angles: np.ndarray
    residual: float

    @property
    def ratio(self) -> float:
        """``a / b`` [-]."""
        return self.a / self.b


def hip_ellipse(model: RobotModel) -> HipEllipse:
    """Fit the centred, axis-aligned ellipse through the model's twelve hip joints.

    Solves ``u x^2 + v y^2 = 1`` for ``u = 1/b^2`` and ``v = 1/a^2`` by least squares.

    Raises
    ------
    ValueError
        When the joints do not lie on such an ellipse within 1e-3.
    """
    pts = np.concatenate([leg.hip_joints_in_hip[:, :2] for leg in model.legs])
    coef, *_ = np.linalg.lstsq(pts**2, np.ones(len(pts)), rcond=None)
    if np.any(coef <= 0):
        raise ValueError("the hip joints do not lie on a centred ellipse")
    b, a = 1.0 / math.sqrt(coef[0]), 1.0 / math.sqrt(coef[1])
    resid = float(np.max(np.abs((pts[:, 0] / b) ** 2 + (pts[:, 1] / a) ** 2 - 1.0)))
    if resid > 1e-3:
        raise ValueError(f"the hip joints are off a centred ellipse by {resid:.2e} (not an ellipse layout)")
    angles = np.arctan2(pts[:, 1] / a, pts[:, 0] / b).reshape(2, 6)
    return HipEllipse(a=a, b=b, angles=angles, residual=resid)


def with_hip_ellipse(model: RobotModel, a: float, b: float) -> RobotModel:
    """A copy of ``model`` with its hip joints at the same ellipse angles on semi-axes
    ``a`` (y) and ``b`` (x) [m]; nothing else changes (``raw`` and ``sha256`` still describe
    the original file)."""
    if a <= 0 or b <= 0:
        raise ValueError(f"semi-axes must be positive, got a={a}, b={b}")
    ell = hip_ellipse(model)
    legs = []
    for leg, t in zip(model.legs, ell.angles):
        joints = np.column_stack([b * np.cos(t), a * np.sin(t), np.zeros(6)])
        legs.append(dataclasses.replace(leg, hip_joints_in_hip=joints))
    return dataclasses.replace(model, legs=tuple(legs))


@dataclass(frozen=True)
class DesignPoint:
    """One hip layout.

    Attributes
    ----------
    ratio, scale
        ``a / b`` and the scale of both semi-axes relative to the model [-].
    a, b
        Semi-axes [m].
    gci
        Global condition index over the design's agile workspace [-] (5.10).
    slope
        Slope of the fitted kappa-over-displacement line [1/m].
    kappa_min, kappa_max
        Range of the condition number [-].
    agile_volume
        Volume of the agile workspace [m^3] (the workspace side of the compromise).
    samples
        Agile grid points the figures are taken over.
    reference
        True for the model's own ellipse.
    """

    ratio: float
    scale: float
    a: float
    b: float
    gci: float
    slope: float
    kappa_min: float
    kappa_max: float
    agile_volume: float
    samples: int
    reference: bool


@dataclass(frozen=True)
class DesignSweep:
    """Result of :func:`sweep_hip_ellipse`.

    Attributes
    ----------
    ellipse
        The model's fitted ellipse.
    points
        One :class:`DesignPoint` per (ratio, scale), ratio varying fastest.
    ranges
        Workspace resolution used for every design.
    seconds
        Wall time [s].
    """

    ellipse: HipEllipse
    points: tuple[DesignPoint, ...]
    ranges: SearchRanges
    seconds: float

    def at_scale(self, scale: float) -> list[DesignPoint]:
        """Designs of one scale, by increasing ratio."""
        return sorted((p for p in self.points if math.isclose(p.scale, scale)), key=lambda p: p.ratio)

    def ratio_trend(self, scale: float = 1.0) -> tuple[bool, tuple[DesignPoint, DesignPoint] | None]:
        """Whether the GCI falls strictly as ``a/b`` grows at this scale (fixed ``b``), and
        the first pair of neighbouring designs where it does not."""
        pts = [p for p in self.at_scale(scale) if math.isfinite(p.gci)]
        for lo, hi in zip(pts, pts[1:]):
            if not hi.gci < lo.gci:
                return False, (lo, hi)
        return True, None


def sweep_hip_ellipse(
    model: RobotModel,
    ratios: Sequence[float],
    scales: Sequence[float] = (1.0,),
    ranges: SearchRanges | None = None,
    leg_id: int = 1,
    compiled: bool = False,
    progress: bool | None = None,
) -> DesignSweep:
    """GCI and slope over hip ellipses (5.3.2, fig. 5.28).

    Parameters
    ----------
    model
        Robot description; its ellipse is the reference and is always included.
    ratios
        Values of ``a / b`` [-].
    scales
        Factors on both semi-axes [-].
    ranges
        Workspace search (default: Table 5.2 at 30 mm, 6 deg).
    leg_id
        Leg to study.
    compiled
        Compile each design's functions to C (each design is new code; the CasADi virtual
        machine is as fast here because the limit checks dominate).
    progress
        Progress bar on stderr (default: when stderr is a terminal).

    Returns
    -------
    DesignSweep
    """
    start = time.perf_counter()
    ell = hip_ellipse(model)
    ranges = ranges or SearchRanges.table_5_2(
        model, step=0.03, phi_step=math.radians(6.0), rim_step=math.radians(6.0))
    ratio_list = sorted(set(float(r) for r in ratios) | {ell.ratio})
    scale_list = sorted(set(float(s) for s in scales) | {1.0})
    designs = [(r, s) for s in scale_list for r in ratio_list]
    out = []
    with Progress("design", len(designs), progress) as bar:
        for r, s in designs:
            b = s * ell.b
            a = r * b
            reference = math.isclose(r, ell.ratio) and math.isclose(s, 1.0)
            variant = model if reference else with_hip_ellipse(model, a, b)  # the file's joints as they are
            sampler = LegSampler(variant, leg_id, compiled=compiled)
            ws = search_workspace(variant, ranges, leg_id, sampler=sampler, refine=False,
                                  progress=False)
            cond = condition_survey(sampler, ws.points("agile"))
            finite = cond.kappa[np.isfinite(cond.kappa)]
            out.append(DesignPoint(
                ratio=r, scale=s, a=a, b=b, gci=cond.gci, slope=cond.slope,
                kappa_min=float(finite.min()) if len(finite) else math.nan,
                kappa_max=float(finite.max()) if len(finite) else math.nan,
                agile_volume=ws.volume("agile"), samples=len(cond.kappa),
                reference=reference))
            bar.advance()
    return DesignSweep(ellipse=ell, points=tuple(out), ranges=ranges,
                       seconds=time.perf_counter() - start)
