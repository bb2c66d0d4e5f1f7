"""Inverse dynamics of CENTAUROB for the three motion phases of 6.3.5, with friction (6.55).

Forces are actuator forces along the limbs [N], positive when the actuator pushes its two
ends apart, ordered 1A..1F, 2A..2F.

Phases
------
``swing_both`` (6.50)-(6.52)
    One foot stands (fixed to the ground), the hip and the other foot move: the 12 columns
    of the hip and the swing foot give 12 equations for the 12 forces, unique when the
    12 x 12 Jacobian is regular.
``swing_one`` (6.47)-(6.49)
    The stance leg is locked by its brakes, so the hip is at rest and forms one rigid body
    with the stance leg; the six swing-leg forces follow from the swing foot's six columns.
    The locked stance leg's forces are what it takes to hold the hip (the hip columns),
    reported too, since the stance foot's load needs them.
``double_support`` (6.53)-(6.54)
    Both feet stand, the hip moves: 6 equations for 12 forces; a load split
    (:mod:`planner.stability.load_split`) chooses them.

The ground wrench on a standing foot follows from the same equations (see
:mod:`planner.dynamics.generalized`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from planner.dynamics.friction import friction_force
from planner.dynamics.generalized import GeneralizedForces
from planner.errors import SingularConfigurationError
from planner.kinematics.robot import RobotKinematics

__all__ = ["InverseDynamics", "SingleSupport", "DoubleSupportSystem", "platform_columns"]

Phase = Literal["swing_both", "swing_one"]

#: Reciprocal condition number below which a Jacobian is called singular.
RCOND_MIN = 1e-9


def platform_columns(platform: int) -> slice:
    """Twist columns of platform 0 (hip), 1 (foot 1) or 2 (foot 2)."""
    return slice(6 * platform, 6 * platform + 6)


def solve_batched(mat: np.ndarray, rhs: np.ndarray, what: str, samples: np.ndarray | None = None) -> np.ndarray:
    """Batched solve ``mat[n] x[n] = rhs[n]`` with a clear error on (near-)singular matrices
    (reciprocal condition at most :data:`RCOND_MIN`), naming ``what`` and the sample: its index
    in the batch, or ``samples[index]`` when given."""
    s = np.linalg.svd(mat, compute_uv=False)
    rcond = s[:, -1] / s[:, 0]
    bad = np.flatnonzero(~(rcond > RCOND_MIN))
    if bad.size:
        at = int(bad[0] if samples is None else samples[bad[0]])
        raise SingularConfigurationError(
            f"{what} is singular at sample {at} (reciprocal condition "
            f"{rcond[bad[0]]:.2e}); the platforms' motion does not determine the forces",
            sample=at, quantity="jacobian", rcond=float(rcond[bad[0]]),
        )
    return np.linalg.solve(mat, rhs[..., None])[..., 0]


@dataclass(frozen=True)
class SingleSupport:
    """Result of a single-support inverse dynamics.

    Attributes
    ----------
    force
        (N, 12) rigid-body actuator forces [N].
    force_friction
        (N, 12) forces including friction (what the actuators must deliver) [N].
    ground_wrench
        (N, 6) wrench of the ground on the stance foot [N, N m]: force and moment about the
        stance foot's frame origin, world frame.
    length_rate
        (N, 12) [m/s].
    stance
        1 or 2.
    """

    force: np.ndarray
    force_friction: np.ndarray
    ground_wrench: np.ndarray
    length_rate: np.ndarray
    stance: int


@dataclass(frozen=True)
class DoubleSupportSystem:
    """The hip's dynamics in double support, affine in the 12 forces.

    ``A @ tau = b`` (6 equations, the hip columns of (6.53)) must hold; the ground wrench on
    foot i is then ``W_i = c_i - B_i @ tau`` (force, moment about foot i's origin, world).

    Attributes
    ----------
    A
        (N, 6, 12).
    b
        (N, 6).
    B
        (N, 2, 6, 12).
    c
        (N, 2, 6).
    length_rate
        (N, 12) [m/s].
    """

    A: np.ndarray
    b: np.ndarray
    B: np.ndarray
    c: np.ndarray
    length_rate: np.ndarray

    def ground_wrenches(self, force: np.ndarray) -> np.ndarray:
        """(N, 2, 6) ground wrenches on both feet for forces (N, 12)."""
        return self.c - np.einsum("nikj,nj->nik", self.B, force)

    def residual(self, force: np.ndarray) -> np.ndarray:
        """(N, 6) residual of the hip's dynamics, zero for consistent forces."""
        return np.einsum("nkj,nj->nk", self.A, force) - self.b


class InverseDynamics:
    """Inverse dynamics by virtual work over all 27 bodies (6.44)-(6.55).

    Parameters
    ----------
    kin
        Robot kinematics.
    compiled
        Use compiled CasADi functions.
    """

    def __init__(self, kin: RobotKinematics, compiled: bool = False) -> None:
        self.kin = kin
        self.model = kin.model
        self.generalized = GeneralizedForces(kin, compiled=compiled)

    def friction(self, length_rate: np.ndarray) -> np.ndarray:
        """Friction force (N, 12) [N] to add to the rigid-body force (6.55)."""
        return friction_force(self.model.actuator.friction, length_rate)

    def single_support(
        self,
        pose: np.ndarray,
        twist: np.ndarray,
        accel: np.ndarray,
        stance: int,
        phase: Phase = "swing_both",
    ) -> SingleSupport:
        """Actuator forces with one foot on the ground.

        Parameters
        ----------
        pose, twist, accel
            States (N, 21), (N, 18), (N, 18); the stance foot's twist and acceleration must be
            zero, and the hip's too for ``swing_one``.
        stance
            Standing foot, 1 or 2.
        phase
            ``swing_both`` (hip and swing foot move) or ``swing_one`` (stance leg locked).

        Returns
        -------
        SingleSupport

        Raises
        ------
        ValueError
            Stance foot (or locked hip) moving.
        planner.errors.SingularConfigurationError
            The relevant Jacobian is singular at some sample.
        """
        if stance not in (1, 2):
            raise ValueError(f"stance must be 1 or 2, got {stance}")
        pose, twist, accel = (np.atleast_2d(np.asarray(a, float)) for a in (pose, twist, accel))
        swing = 3 - stance
        fixed = [stance] + ([0] if phase == "swing_one" else [])
        for p in fixed:
            cols = platform_columns(p)
            if np.any(np.abs(twist[:, cols]) > 1e-12) or np.any(np.abs(accel[:, cols]) > 1e-12):
                name = "hip" if p == 0 else f"foot{p}"
                raise ValueError(f"{name} must be at rest in phase '{phase}' with foot {stance} standing")
        g = self.generalized(pose, twist, accel)
        q, jac = g["Q"], g["J"]
        n = len(q)
        hip, sw, st = platform_columns(0), platform_columns(swing), platform_columns(stance)
        if phase == "swing_both":
            cols = np.r_[np.arange(18)[hip], np.arange(18)[sw]]
            mat = np.swapaxes(jac[:, :, cols], 1, 2)  # (N, 12, 12) = J_free^T
            tau = solve_batched(mat, q[:, cols], "the 12 x 12 inverse Jacobian of hip and swing foot")
        elif phase == "swing_one":
            rows_sw = slice(6 * (swing - 1), 6 * swing)
            rows_st = slice(6 * (stance - 1), 6 * stance)
            tau = np.empty((n, 12))
            a_sw = np.swapaxes(jac[:, rows_sw, sw], 1, 2)
            tau[:, rows_sw] = solve_batched(a_sw, q[:, sw], f"leg {swing}'s inverse Jacobian")
            # locked stance leg: hip equilibrium with the swing leg's forces known
            rhs = q[:, hip] - np.einsum("nji,nj->ni", jac[:, rows_sw, hip], tau[:, rows_sw])
            a_st = np.swapaxes(jac[:, rows_st, hip], 1, 2)
            tau[:, rows_st] = solve_batched(a_st, rhs, f"leg {stance}'s inverse Jacobian")
        else:
            raise ValueError(f"unknown phase '{phase}' (swing_both, swing_one)")
        wrench = q[:, st] - np.einsum("nji,nj->ni", jac[:, :, st], tau)
        rate = g["length_rate"]
        fric = self.friction(rate)
        if phase == "swing_one":
            fric[:, 6 * (stance - 1) : 6 * stance] = 0.0  # braked: no motion, no friction
        return SingleSupport(force=tau, force_friction=tau + fric, ground_wrench=wrench,
                             length_rate=rate, stance=stance)

    def double_support(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray) -> DoubleSupportSystem:
        """The affine system of double support (6.53)-(6.54): both feet at rest.

        Returns
        -------
        DoubleSupportSystem
        """
        pose, twist, accel = (np.atleast_2d(np.asarray(a, float)) for a in (pose, twist, accel))
        for p in (1, 2):
            cols = platform_columns(p)
            if np.any(np.abs(twist[:, cols]) > 1e-12) or np.any(np.abs(accel[:, cols]) > 1e-12):
                raise ValueError(f"foot{p} must be at rest in double support")
        g = self.generalized(pose, twist, accel)
        q, jac = g["Q"], g["J"]
        hip = platform_columns(0)
        a = np.swapaxes(jac[:, :, hip], 1, 2)
        b_mats = np.stack([np.swapaxes(jac[:, :, platform_columns(p)], 1, 2) for p in (1, 2)], 1)
        c = np.stack([q[:, platform_columns(p)] for p in (1, 2)], 1)
        return DoubleSupportSystem(A=a, b=q[:, hip], B=b_mats, c=c, length_rate=g["length_rate"])
