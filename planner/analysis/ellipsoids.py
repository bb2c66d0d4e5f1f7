"""Velocity ellipsoids of one leg over its workspace (5.3.1).

With the six joint rates bounded by ``|q_dot|^2 <= 6 q_dot_max^2`` (5.6), the foot velocities
relative to the hip fill the ellipsoid ``X_dot^T P X_dot <= 6 q_dot_max^2`` with ``P = J^T J``
(5.7), ``J`` the inverse Jacobian (5.5). Following 5.3.1 the 6-D ellipsoid is studied in two
3-D sections:

- *translational* ("swing"): ``omega = 0``, semi-axes ``sqrt(6) v_max / sqrt(lambda_k)`` of
  ``J_t^T J_t`` [m/s], over the agile workspace with the foot level;
- *rotational* ("landing"): ``v = 0``, semi-axes from ``J_r^T J_r`` [rad/s], on one ground
  plane (a height ``z`` of the agile workspace).

For each the axis lengths, their spread, the anisotropy ratios and the angle between the
characteristic axis and the foot displacement ``d_H-Fi`` are reported: the *minor* axis of
the translational ellipsoid (the direction the leg is slowest in) and the *major* axis of the
rotational one. The ellipsoids come from :func:`planner.kinematics.measures.velocity_ellipsoids`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner.analysis.sampling import LegSampler
from planner.analysis.workspace import IDENTITY
from planner.kinematics.measures import velocity_ellipsoids

__all__ = ["EllipsoidSurvey", "ellipsoid_survey", "axis_angle_to"]

Kind = Literal["translational", "rotational"]


def axis_angle_to(axis: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """Angle [rad] in ``[0, pi/2]`` between unsigned axes (N, 3) and vectors (N, 3)."""
    a = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    v = vector / np.linalg.norm(vector, axis=-1, keepdims=True)
    return np.arccos(np.clip(np.abs(np.sum(a * v, axis=-1)), 0.0, 1.0))


@dataclass(frozen=True)
class EllipsoidSurvey:
    """Velocity ellipsoids at a set of foot positions (level foot).

    Attributes
    ----------
    kind
        ``"translational"`` or ``"rotational"``.
    points
        (N, 3) foot displacements ``d_H-Fi`` [m] in {H}.
    axes
        (N, 3) semi-axis lengths, major first [m/s or rad/s] for the bound (5.6).
    directions
        (N, 3, 3) unit axis directions in {H}; column k belongs to ``axes[:, k]``.
    angle
        (N,) angle [rad] between the characteristic axis (translational: minor, rotational:
        major) and ``d_H-Fi``.
    rate_bound
        ``sqrt(6) * velocity_max`` [m/s], the joint-rate norm bound of (5.6) the axes are
        scaled to.
    """

    kind: str
    points: np.ndarray
    axes: np.ndarray
    directions: np.ndarray
    angle: np.ndarray
    rate_bound: float

    @property
    def unit_axes(self) -> np.ndarray:
        """(N, 3) semi-axes per unit joint-rate norm, ``1 / sqrt(lambda_k)`` of (5.7)."""
        return self.axes / self.rate_bound

    def statistics(self) -> dict[str, float]:
        """Summary figures (lengths in the unit of :attr:`axes`, angles in degrees).

        Returns
        -------
        dict
            For each axis (``major``, ``middle``, ``minor``): ``*_rms`` and the deviation of
            the smallest and largest sample from it, ``*_dev_min_pct``, ``*_dev_max_pct``;
            the anisotropy ratios ``major/minor``, ``middle/minor`` and ``major/middle`` as
            RMS values; the characteristic-axis angle ``angle_min_deg``, ``angle_max_deg``,
            ``angle_rms_deg``; and ``samples``.
        """
        out: dict[str, float] = {"samples": float(len(self.axes))}
        if len(self.axes) == 0:
            return out
        for k, name in enumerate(("major", "middle", "minor")):
            a = self.axes[:, k]
            rms = float(np.sqrt(np.mean(a**2)))
            out[f"{name}_rms"] = rms
            out[f"{name}_dev_min_pct"] = 100.0 * (float(a.min()) / rms - 1.0)
            out[f"{name}_dev_max_pct"] = 100.0 * (float(a.max()) / rms - 1.0)
        for (i, ni), (j, nj) in (((0, "major"), (2, "minor")), ((1, "middle"), (2, "minor")),
                                 ((0, "major"), (1, "middle"))):
            r = self.axes[:, i] / self.axes[:, j]
            out[f"{ni}/{nj}"] = float(np.sqrt(np.mean(r**2)))
        deg = np.degrees(self.angle)
        out["angle_min_deg"] = float(deg.min())
        out["angle_max_deg"] = float(deg.max())
        out["angle_rms_deg"] = float(np.sqrt(np.mean(deg**2)))
        return out


def ellipsoid_survey(sampler: LegSampler, points: np.ndarray, kind: Kind) -> EllipsoidSurvey:
    """Translational or rotational velocity ellipsoids (5.7) at foot positions, foot level.

    Parameters
    ----------
    sampler
        The leg.
    points
        (N, 3) foot displacements ``d_H-Fi`` [m].
    kind
        ``"translational"`` (swing, ``omega = 0``) or ``"rotational"`` (landing, ``v = 0``).

    Returns
    -------
    EllipsoidSurvey
    """
    if kind not in ("translational", "rotational"):
        raise ValueError(f"kind must be 'translational' or 'rotational', got {kind!r}")
    points = np.atleast_2d(np.asarray(points, float))
    bound = math.sqrt(6.0) * sampler.model.actuator.velocity_max
    if len(points) == 0:
        return EllipsoidSurvey(kind, points, np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros(0), bound)
    jac = sampler.leg_jacobian(points, IDENTITY)
    trans, rot = velocity_ellipsoids(jac)
    ell = trans if kind == "translational" else rot
    axes = ell.axes[:, ::-1] * bound  # major first
    directions = ell.directions[:, :, ::-1]
    char = directions[:, :, 2] if kind == "translational" else directions[:, :, 0]
    return EllipsoidSurvey(kind=kind, points=points, axes=axes, directions=directions,
                           angle=axis_angle_to(char, points), rate_bound=bound)
