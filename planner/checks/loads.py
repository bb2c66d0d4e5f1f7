"""The actuator forces and ground wrenches of a sampled motion, from its generalized forces.

The check solves them itself from :meth:`planner.dynamics.InverseDynamics.generalized` (one
batched evaluation for every sample): in single support the 12 forces that drive the hip and
the swinging foot (6.46), in double support the affine system (6.53)-(6.54) a load split
completes (:mod:`planner.stability.load_split`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from planner.dynamics.inverse import DoubleSupportSystem, platform_columns, solve_batched

__all__ = ["SingleSupportLoads", "single_support", "double_support"]


class SingleSupportLoads(NamedTuple):
    """Single-support forces (N, 12) [N] and the stance foot's ground wrench (N, 6) [N, N m]
    about its origin."""

    force: np.ndarray
    ground_wrench: np.ndarray


def single_support(gen: dict[str, np.ndarray], rows: np.ndarray, stance: int) -> SingleSupportLoads:
    """(6.46) in single support from the generalized forces ``Q`` and the inverse Jacobian
    ``J`` of the samples ``rows``: the 12 forces that drive the hip and the swinging foot,
    ``J_free^T tau = Q_free``, and the ground wrench ``Q_st - J_st^T tau`` on the stance foot
    (as :meth:`planner.dynamics.InverseDynamics.single_support`, phase ``swing_both``).

    Raises
    ------
    SingularConfigurationError
        The 12 x 12 system is singular at a sample (its reciprocal condition below
        :data:`planner.dynamics.inverse.RCOND_MIN`).
    """
    q, jac = gen["Q"][rows], gen["J"][rows]
    hip, swing, st_cols = platform_columns(0), platform_columns(3 - stance), platform_columns(stance)
    cols = np.r_[np.arange(18)[hip], np.arange(18)[swing]]
    mat = np.swapaxes(jac[:, :, cols], 1, 2)
    tau = solve_batched(mat, q[:, cols], "the 12 x 12 inverse Jacobian of hip and swing foot", samples=rows)
    wrench = q[:, st_cols] - np.einsum("nji,nj->ni", jac[:, :, st_cols], tau)
    return SingleSupportLoads(force=tau, ground_wrench=wrench)


def double_support(gen: dict[str, np.ndarray], rows: np.ndarray) -> DoubleSupportSystem:
    """The affine system of double support (6.53)-(6.54) of the samples ``rows`` (as
    :meth:`planner.dynamics.InverseDynamics.double_support`)."""
    q, jac = gen["Q"][rows], gen["J"][rows]
    a = np.swapaxes(jac[:, :, platform_columns(0)], 1, 2)
    b_mats = np.stack([np.swapaxes(jac[:, :, platform_columns(p)], 1, 2) for p in (1, 2)], 1)
    c = np.stack([q[:, platform_columns(p)] for p in (1, 2)], 1)
    return DoubleSupportSystem(A=a, b=q[:, platform_columns(0)], B=b_mats, c=c, length_rate=gen["length_rate"][rows])
