"""A motion sampled on a time grid: the record the dense check and the plan files share.

:class:`DenseTrajectory` holds, per sample, the optimizer coordinates and the platforms'
poses, twists and accelerations in the layout of :mod:`planner.kinematics.robot`;
:func:`to_dense` makes one from coordinates with the one platform map
(:func:`planner.trajectory.coordinates.platform_map`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.trajectory.coordinates import batch_platform_map

__all__ = ["DenseTrajectory", "to_dense"]


@dataclass
class DenseTrajectory:
    """Platform trajectories sampled on a uniform grid.

    Attributes
    ----------
    t
        (M,) times [s].
    coords
        (M, 54) optimizer coordinates (``[p, rpy]`` per platform and derivatives).
    pose, twist, accel
        (M, 21), (M, 18), (M, 18) in the layout of :mod:`planner.kinematics.robot`.
    support
        (M,) ``both``, ``foot1`` or ``foot2``.
    phase
        (M,) phase index.
    """

    t: np.ndarray
    coords: np.ndarray
    pose: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    support: np.ndarray
    phase: np.ndarray


def to_dense(t: np.ndarray, coords: np.ndarray, support: np.ndarray, phase: np.ndarray) -> DenseTrajectory:
    """A :class:`DenseTrajectory` of coordinates (M, 54) with the model's platform map."""
    out = batch_platform_map()(coords[:, :18], coords[:, 18:36], coords[:, 36:54])
    return DenseTrajectory(t=np.asarray(t, float), coords=coords, pose=out["pose"], twist=out["twist"],
                           accel=out["accel"], support=np.asarray(support), phase=np.asarray(phase))
