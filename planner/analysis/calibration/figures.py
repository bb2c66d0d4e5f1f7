"""The published figures a calibration fits, computed for any model by the Ch. 5 studies.

Each figure is named by a *kind* and a few fields (the target file's ``figure`` and its keys);
:class:`FigureEvaluator` computes it with the project's own analyses, so a calibrated figure is
exactly what ``centaurob analyze`` reports for the calibrated model:

- ``reach``: extreme foot position of the constant-orientation or agile workspace (5.2.4,
  :func:`planner.analysis.search_workspace`), along ``x`` or ``y``, measured in the hip frame
  {H} (``frame = "hip"``, Table 5.2's ``d_H-Fi``) or from the leg frame {Hi} (``"leg"``) [m];
- ``singularity``: the range of ``I_s`` over a scenario of 5.4.2 (``spinning``, ``rising``,
  ``swinging``, ``terrain_x``, ``terrain_y``, ``tilt_map``), over its poses inside the joint
  limits (:func:`planner.analysis.singularity.singularity_map`) [m];
- ``condition``: ``kappa_min``, ``kappa_max``, ``gci`` or ``slope`` [1/m] of the scaled
  condition number over the agile workspace, foot level (5.3.2,
  :func:`planner.analysis.condition_survey`);
- ``length_rate`` and ``passive_shift``: the largest ``|length rate|`` [m/s] and ``|passive
  shift|`` [m] of leg 1's actuators under a hip motion of 4.6.1 (``motion = "yaw"``:
  ``amplitude sin(2 pi t / period)`` about z; ``"x"``: the same along x), both feet standing
  at the nominal stance;
- ``length``, ``joint_angle`` and ``singularity_at``: an actuator length [m], a Cardan angle
  (``angle = "cardan_alpha"`` or ``"cardan_beta"``, (4.35)) [rad] or ``I_s`` [m] of a leg at
  one foot pose ``d`` (from the leg frame {Hi}, in {H}) and rotation vector ``r``: smooth
  figures that a lab measures on its own robot (encoders, a tracker), and what the
  calibration's recovery test fits.

The grid figures are taken at a :class:`Resolution`; the fit uses a coarse one and checks its
best candidates on a fine one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.analysis.condition import condition_survey
from planner.analysis.orientations import rotvec_quaternions
from planner.analysis.sampling import LegSampler
from planner.analysis.singularity import singularity_map, singularity_scenarios
from planner.analysis.workspace import SearchRanges, Workspace, search_workspace
from planner.model import LIMB_NAMES, RobotModel

__all__ = ["Resolution", "COARSE", "FINE", "FIGURE_KINDS", "FigureEvaluator", "figure_fields"]


@dataclass(frozen=True)
class Resolution:
    """Grid resolution of the workspace and singularity studies.

    Attributes
    ----------
    step
        Spacing of heights, radii and line positions [m].
    angle_step
        Spacing of ``phi``, the outer tilt ring and the singularity grids' angles [rad].
    refine
        Bisect the workspace's extreme reaches to 1 mm.
    """

    step: float
    angle_step: float
    refine: bool = True

    def ranges(self, model: RobotModel) -> SearchRanges:
        """Table 5.2 at this resolution."""
        return SearchRanges.table_5_2(model, step=self.step, phi_step=self.angle_step,
                                      rim_step=self.angle_step,
                                      tilt_step=max(math.radians(10.0), self.angle_step),
                                      yaw_step=max(math.radians(2.0), self.angle_step))


#: The fit's grid: 40 mm, 8 deg.
COARSE = Resolution(step=0.04, angle_step=math.radians(8.0))
#: The verification grid of docs/analysis.md: 10 mm, 2 deg.
FINE = Resolution(step=0.01, angle_step=math.radians(2.0))

#: Figure kinds and the fields each needs (besides ``value``, ``weight``, ...).
FIGURE_KINDS: dict[str, tuple[str, ...]] = {
    "reach": ("set", "axis", "frame"),
    "singularity": ("scenario",),
    "condition": ("stat",),
    "length_rate": ("motion", "amplitude", "period"),
    "passive_shift": ("motion", "amplitude", "period"),
    "length": ("leg", "limb", "d", "r"),
    "joint_angle": ("leg", "limb", "angle", "d", "r"),
    "singularity_at": ("leg", "d", "r"),
}

_CHOICES: dict[str, tuple[Any, ...]] = {
    "set": ("constant", "agile"), "axis": ("x", "y"), "frame": ("hip", "leg"),
    "scenario": ("spinning", "rising", "swinging", "terrain_x", "terrain_y", "tilt_map"),
    "stat": ("kappa_min", "kappa_max", "gci", "slope"), "motion": ("yaw", "x"),
    "leg": (1, 2), "limb": LIMB_NAMES, "angle": ("cardan_alpha", "cardan_beta"),
}


def figure_fields(kind: str) -> tuple[str, ...]:
    """Fields of a figure kind; raises ValueError for an unknown kind."""
    if kind not in FIGURE_KINDS:
        raise ValueError(f"unknown figure {kind!r} (one of {', '.join(FIGURE_KINDS)})")
    return FIGURE_KINDS[kind]


def check_field(kind: str, name: str, value: Any) -> Any:
    """Validate one field of a figure; returns the value in its internal form."""
    if name in _CHOICES:
        if value not in _CHOICES[name]:
            raise ValueError(f"{name} must be one of {list(_CHOICES[name])}, got {value!r}")
        return value
    if name in ("amplitude", "period"):
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
            raise ValueError(f"{name} must be a positive number, got {value!r}")
        return float(value)
    if name in ("d", "r"):
        arr = np.asarray(value, dtype=float) if isinstance(value, list) else None
        if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be 3 finite numbers [m or rad], got {value!r}")
        return tuple(float(x) for x in arr)
    raise ValueError(f"unknown field {name!r} of figure {kind!r}")


class FigureEvaluator:
    """Figures of one model, each study run once and shared by the figures that need it.

    Parameters
    ----------
    model
        The robot description.
    resolution
        Grid resolution of the workspace and singularity figures.
    leg_id
        The leg the workspace, condition and singularity figures study (the source's leg 1).
    """

    def __init__(self, model: RobotModel, resolution: Resolution = COARSE, leg_id: int = 1) -> None:
        self.model = model
        self.resolution = resolution
        self.leg_id = leg_id
        self._samplers: dict[int, LegSampler] = {}
        self._workspace: Workspace | None = None
        self._condition = None
        self._singularity: dict[str, dict[str, float]] | None = None
        self._motions: dict[tuple, dict[str, float]] = {}

    def sampler(self, leg_id: int | None = None) -> LegSampler:
        """The leg's sampler on CasADi's virtual machine (each candidate is new code)."""
        leg_id = leg_id or self.leg_id
        if leg_id not in self._samplers:
            self._samplers[leg_id] = LegSampler(self.model, leg_id, compiled=False)
        return self._samplers[leg_id]

    def workspace(self) -> Workspace:
        """Constant-orientation and agile workspaces of the studied leg (5.2.4)."""
        if self._workspace is None:
            self._workspace = search_workspace(
                self.model, self.resolution.ranges(self.model), self.leg_id,
                sampler=self.sampler(), refine=self.resolution.refine, progress=False)
        return self._workspace

    def value(self, kind: str, fields: dict[str, Any]) -> tuple[float, float] | float:
        """One figure: a ``(min, max)`` pair for ``reach`` and ``singularity``, a number
        otherwise (SI units, see the module docstring). NaN when the figure does not exist
        for this model (e.g. an empty workspace)."""
        if kind == "reach":
            ext = self.workspace().extremes(fields["set"])
            k = "xyz".index(fields["axis"])
            lo, hi = ext[fields["axis"]]
            if fields["frame"] == "hip":
                off = float(self.model.legs[self.leg_id - 1].origin_in_hip[k])
                lo, hi = lo + off, hi + off
            return lo, hi
        if kind == "singularity":
            s = self._singularity_summary().get(fields["scenario"])
            if s is None:
                return math.nan, math.nan
            return s["limits_is_min"], s["limits_is_max"]
        if kind == "condition":
            return self._condition_stats()[fields["stat"]]
        if kind in ("length_rate", "passive_shift"):
            key = (fields["motion"], fields["amplitude"], fields["period"])
            if key not in self._motions:
                self._motions[key] = self._hip_motion(*key)
            return self._motions[key][kind]
        if kind in ("length", "joint_angle", "singularity_at"):
            sampler = self.sampler(fields["leg"])
            d = np.array([fields["d"]])
            q = rotvec_quaternions(np.array([fields["r"]]))
            if kind == "singularity_at":
                return float(sampler.singularity_indicator(d, q)[0])
            pos = sampler.positions(d, q)
            key = "length" if kind == "length" else fields["angle"]
            return float(pos[key][0, LIMB_NAMES.index(fields["limb"])])
        raise ValueError(f"unknown figure {kind!r}")

    def _condition_stats(self) -> dict[str, float]:
        if self._condition is None:
            cond = condition_survey(self.sampler(), self.workspace().points("agile"))
            k = cond.kappa[np.isfinite(cond.kappa)]
            self._condition = {
                "kappa_min": float(k.min()) if len(k) else math.nan,
                "kappa_max": float(k.max()) if len(k) else math.nan,
                "gci": float(cond.gci), "slope": float(cond.slope)}
        return self._condition

    def _singularity_summary(self) -> dict[str, dict[str, float]]:
        if self._singularity is None:
            res = self.resolution
            scenarios = singularity_scenarios(self.sampler(), self.workspace(),
                                              angle_step=res.angle_step, length_step=res.step)
            self._singularity = {sc.name: singularity_map(self.sampler(), sc).summary()
                                 for sc in scenarios}
        return self._singularity

    def _hip_motion(self, motion: str, amplitude: float, period: float) -> dict[str, float]:
        """4.6.1: hip ``amplitude sin(2 pi t / period)`` (yaw [rad] or x [m]) over one period,
        feet at the nominal stance; leg 1's largest |length rate| and |passive shift|."""
        kin = self.sampler().kin
        t = np.linspace(0.0, period, 201)
        w = 2.0 * math.pi / period
        pose = np.repeat(kin.nominal[None], len(t), axis=0)
        twist = np.zeros((len(t), 18))
        if motion == "yaw":
            angle = amplitude * np.sin(w * t)
            pose[:, 3:7] = np.column_stack([np.zeros((len(t), 2)), np.sin(angle / 2), np.cos(angle / 2)])
            twist[:, 5] = amplitude * w * np.cos(w * t)
        else:
            pose[:, 0] += amplitude * np.sin(w * t)
            twist[:, 0] = amplitude * w * np.cos(w * t)
        rates = np.einsum("nij,nj->ni", kin.jacobian(pose), twist)
        shift = kin.positions(pose)["passive_shift"]
        return {"length_rate": float(np.max(np.abs(rates[:, :6]))),
                "passive_shift": float(np.max(np.abs(shift[:, :6])))}
