"""Foot orientations relative to the hip used by the Ch. 5 studies, as quaternions.

All rotations are of the foot frame {Fi} relative to the hip frame {H}, written as the rotation
vector ``r_H-Fi`` (4.7): a rotation by ``|r|`` [rad] about ``r / |r|``. Quaternions are
``[qx, qy, qz, qw]`` (scalar last), the layout of :mod:`planner.kinematics.robot`.

- *Tilt* (agile workspace, 5.2.4, Table 5.2): ``r = gamma [cos a, sin a, 0]``, an axis in the
  x-y plane at angle ``a`` and a tilt ``gamma <= 30 deg``.
- *Spin* (standing mode, case 1 of 5.4.2): the tilt ``r(1)`` first, then a yaw ``r(2) = [0, 0,
  psi]``: ``R = exp(r(2)) exp(r(1))``, not ``exp(r(1) + r(2))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["rotvec_quaternions", "quat_product", "yaw_quaternions", "TiltSet", "tilt_set",
           "tilt_grid"]


def rotvec_quaternions(rotvec: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4) of rotation vectors (N, 3) [rad] (4.7)."""
    r = np.atleast_2d(np.asarray(rotvec, float))
    angle = np.linalg.norm(r, axis=1)
    # sin(angle/2)/angle, with its limit 1/2 at zero
    scale = np.where(angle > 1e-12, np.sin(0.5 * angle) / np.where(angle > 1e-12, angle, 1.0), 0.5)
    return np.column_stack([r * scale[:, None], np.cos(0.5 * angle)])


def quat_product(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton products ``q1 * q2`` (rotation ``q2`` first, then ``q1``), broadcast over rows."""
    q1 = np.asarray(q1, float)
    q2 = np.asarray(q2, float)
    x1, y1, z1, w1 = np.moveaxis(q1, -1, 0)
    x2, y2, z2, w2 = np.moveaxis(q2, -1, 0)
    return np.stack([
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    ], axis=-1)


def yaw_quaternions(yaw: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4) of rotations by ``yaw`` [rad] about the hip z axis."""
    yaw = np.atleast_1d(np.asarray(yaw, float))
    zeros = np.zeros_like(yaw)
    return np.column_stack([zeros, zeros, np.sin(0.5 * yaw), np.cos(0.5 * yaw)])


@dataclass(frozen=True)
class TiltSet:
    """Samples of the tilt disc ``{gamma [cos a, sin a, 0] : gamma <= tilt_max}``.

    Attributes
    ----------
    tilt
        (K,) tilt angles ``gamma`` [rad], the outer ring first, the zero tilt last.
    axis_angle
        (K,) direction ``a`` of the rotation axis in the hip x-y plane [rad].
    quaternions
        (K, 4) the rotations.
    """

    tilt: np.ndarray
    axis_angle: np.ndarray
    quaternions: np.ndarray

    @property
    def rotvec(self) -> np.ndarray:
        """(K, 3) rotation vectors [rad]."""
        return np.column_stack([self.tilt * np.cos(self.axis_angle),
                                self.tilt * np.sin(self.axis_angle), np.zeros_like(self.tilt)])

    def __len__(self) -> int:
        return len(self.tilt)


def _spread_order(n: int) -> np.ndarray:
    """The indices 0..n-1 of n equally spaced directions, each next one as far as possible
    from those already taken (0, n/2, n/4, 3n/4, ...): a search that stops at the first
    failing direction finds a failing arc after a few of them."""
    order = [0]
    dist = np.minimum(np.arange(n), n - np.arange(n)).astype(float)
    for _ in range(n - 1):
        k = int(np.argmax(dist))
        order.append(k)
        step = np.abs(np.arange(n) - k)
        dist = np.minimum(dist, np.minimum(step, n - step))
    return np.array(order, dtype=float)


def tilt_set(tilt_max: float, step: float, rim_step: float | None = None) -> TiltSet:
    """Polar samples of the tilt disc.

    Rings at ``tilt_max * k / n`` (``n = ceil(tilt_max / step)``). On a ring of tilt ``g`` the
    axis directions are ``4 * ceil(2 pi g / (4 s))`` equally spaced angles from 0, where the
    arc spacing ``s`` is ``rim_step`` on the outer ring and ``step`` inside: the arc between
    neighbours is at most ``s``, and pure roll and pitch (``a`` = 0, 90, 180, 270 deg) are
    always included. The outer ring, where nearly every failing pose fails first, comes first
    so that a search can drop a position early; it is also the ring worth sampling finely.
    Within a ring the directions are ordered so that each is far from the previous ones.

    Parameters
    ----------
    tilt_max
        Largest tilt [rad] (Table 5.2: 30 deg).
    step
        Spacing of the inner rings and of the directions on them [rad].
    rim_step
        Arc spacing of the directions on the outer ring [rad] (default ``step``).

    Returns
    -------
    TiltSet
        Includes the zero tilt (last).
    """
    if tilt_max <= 0.0:
        return TiltSet(np.zeros(1), np.zeros(1), np.array([[0.0, 0.0, 0.0, 1.0]]))
    rim_step = step if rim_step is None else rim_step
    if step <= 0.0 or rim_step <= 0.0:
        raise ValueError(f"orientation steps must be positive, got {step}, {rim_step}")
    rings = math.ceil(tilt_max / step - 1e-9)
    tilt, axis = [], []
    for k in range(rings, 0, -1):
        g = tilt_max * k / rings
        s = rim_step if k == rings else step
        n = 4 * math.ceil(2.0 * math.pi * g / (4.0 * s) - 1e-9)
        tilt.append(np.full(n, g))
        axis.append(2.0 * math.pi * _spread_order(n) / n)
    tilt.append(np.zeros(1))
    axis.append(np.zeros(1))
    t, a = np.concatenate(tilt), np.concatenate(axis)
    rv = np.column_stack([t * np.cos(a), t * np.sin(a), np.zeros_like(t)])
    return TiltSet(tilt=t, axis_angle=a, quaternions=rotvec_quaternions(rv))


def tilt_grid(tilt_max: float, step: float) -> tuple[np.ndarray, np.ndarray]:
    """A square grid of tilt rotation vectors ``[rx, ry, 0]`` with ``|r| <= tilt_max``.

    Used by the singularity scenarios (5.4.2), whose maps are drawn over ``rx`` and ``ry``.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The axis values ``-tilt_max .. tilt_max`` (n,) [rad] and a (n, n) mask of the grid
        nodes inside the disc.
    """
    n = 2 * math.ceil(tilt_max / step - 1e-9) + 1
    axis = np.linspace(-tilt_max, tilt_max, n)
    rx, ry = np.meshgrid(axis, axis, indexing="ij")
    return axis, np.hypot(rx, ry) <= tilt_max * (1.0 + 1e-9)
