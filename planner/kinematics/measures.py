"""Kinematic performance measures of a leg (Ch. 5.3, 5.4), from the one inverse Jacobian.

All measures use the per-leg inverse Jacobian ``J`` (5.5) of
:meth:`planner.kinematics.robot.RobotKinematics.leg_jacobian_in_hip`: rows the six limbs,
columns ``[v; omega]`` of the foot relative to the hip, in {H}.

- Condition number (5.8)-(5.9): ``kappa = sigma_max / sigma_min`` of ``[J_t, J_r / L]``,
  where the rotation columns are scaled by the inverse of a characteristic length ``L``.
  Following 5.3.2 we take ``L`` = the current leg length, the distance from the leg frame
  {Hi} origin (centroid of the six hip joints) to the foot frame {Fi} origin, so ``kappa`` is
  dimensionless, of the same kind as the source's figures (103-256, GCI 155; this
  reconstructed geometry gives 31-56, GCI 41, see docs/analysis.md).
- Velocity ellipsoids (5.7): with joint rates bounded by ``|q_dot| <= 1``, the reachable
  platform velocities of the translational ("swing", omega = 0) and rotational ("landing",
  v = 0) ellipsoids have semi-axes ``1 / sqrt(lambda_k)`` of ``J_t^T J_t`` and ``J_r^T J_r``
  (multiply by ``sqrt(6) * velocity_max`` for the source's bound (5.6)).
- GCI (5.10): the mean condition number over a set of poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Ellipsoid", "condition_numbers", "velocity_ellipsoids", "global_condition_index"]


def condition_numbers(leg_jacobian: np.ndarray, leg_length: np.ndarray) -> np.ndarray:
    """Scaled condition numbers of per-leg inverse Jacobians.

    Parameters
    ----------
    leg_jacobian
        (..., 6, 6) inverse Jacobians (rows limbs, columns [v; omega] in {H}).
    leg_length
        (...,) characteristic length [m] dividing the rotation columns.

    Returns
    -------
    numpy.ndarray
        (...,) condition numbers (inf where singular).
    """
    j = np.array(leg_jacobian, dtype=float, copy=True)
    j[..., 3:] /= np.asarray(leg_length, float)[..., None, None]
    s = np.linalg.svd(j, compute_uv=False)
    with np.errstate(divide="ignore"):
        return s[..., 0] / s[..., -1]


@dataclass(frozen=True)
class Ellipsoid:
    """Velocity ellipsoids of a batch of poses.

    Attributes
    ----------
    axes
        (..., 3) semi-axis lengths, ascending, per unit joint-rate norm [m/s or rad/s per m/s].
    directions
        (..., 3, 3) unit axis directions in {H} (column k belongs to ``axes[..., k]``).
    """

    axes: np.ndarray
    directions: np.ndarray

    @property
    def minor(self) -> np.ndarray:
        """(..., 3) direction of the shortest axis."""
        return self.directions[..., :, 0]

    @property
    def major(self) -> np.ndarray:
        """(..., 3) direction of the longest axis."""
        return self.directions[..., :, 2]


def velocity_ellipsoids(leg_jacobian: np.ndarray) -> tuple[Ellipsoid, Ellipsoid]:
    """Translational (swing) and rotational (landing) velocity ellipsoids (5.7).

    Parameters
    ----------
    leg_jacobian
        (..., 6, 6) per-leg inverse Jacobians.

    Returns
    -------
    (Ellipsoid, Ellipsoid)
        Translational ellipsoid (omega = 0) and rotational ellipsoid (v = 0).
    """
    out = []
    for cols in (slice(0, 3), slice(3, 6)):
        j = leg_jacobian[..., cols]
        p = np.swapaxes(j, -1, -2) @ j
        lam, vec = np.linalg.eigh(p)  # ascending eigenvalues -> descending axes
        axes = 1.0 / np.sqrt(lam[..., ::-1])
        out.append(Ellipsoid(axes=axes, directions=vec[..., ::-1]))
    return out[0], out[1]


def global_condition_index(kappa: np.ndarray) -> float:
    """GCI (5.10): mean of the finite condition numbers of a workspace sample."""
    k = np.asarray(kappa, float)
    return float(np.mean(k[np.isfinite(k)]))


def leg_geometry(positions: dict[str, np.ndarray], model) -> tuple[np.ndarray, np.ndarray]:
    """Foot origin relative to each leg frame {Hi}, in {H}, and its distance.

    Parameters
    ----------
    positions
        Output of :meth:`RobotKinematics.positions` (uses the body frames).
    model
        Robot description.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``d_H_Fi`` (N, 2, 3) [m] and its norm (N, 2) [m], the characteristic length of
        :func:`condition_numbers`.
    """
    origin = positions["body_origin"]
    rot_h = positions["body_rotation"][:, 0]
    d = np.empty((len(origin), 2, 3))
    for i, leg in enumerate(model.legs):
        rel = origin[:, 1 + i] - origin[:, 0]
        d[:, i] = np.einsum("nji,nj->ni", rot_h, rel) - leg.origin_in_hip
    return d, np.linalg.norm(d, axis=-1)
