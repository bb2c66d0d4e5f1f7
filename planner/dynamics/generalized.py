"""Generalized forces of the 27 bodies by virtual work (6.44)-(6.46), in CasADi.

For a state ``(pose, twist, accel)`` (layout of :mod:`planner.kinematics.robot`) every body
b contributes its inertial-minus-gravity wrench

    F_b = m_b (a_cb - g),        N_b = I_b omega_dot_b + omega_b x (I_b omega_b)

(centre-of-mass acceleration, world inertia ``I_b = R_b I_b,local R_b^T``). Their virtual
power over the 18 platform twist coordinates gives the generalized force

    Q = sum_b  J_cb^T F_b + J_wb^T N_b                     (18,)

with ``J_cb = d c_b_dot / d twist`` and ``J_wb = d omega_b / d twist`` obtained by
differentiating the one kinematic model (no hand-written Jacobian). With ``J_l`` the
12 x 18 inverse Jacobian of the actuator lengths, the principle of virtual work reads, for
the platforms that move freely,

    J_l[:, free]^T tau = Q[free]                                             (6.46)

and, for a platform held by the ground, ``W = Q[fixed] - J_l[:, fixed]^T tau`` is the wrench
the ground applies to it (force, moment about the platform origin, world frame): the
generalized force conjugate to that platform's twist ``[v_origin, omega]``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from planner.casadi_tools import BatchFunction, compile_function
from planner.kinematics.robot import RobotKinematics

__all__ = ["GeneralizedForces"]


class GeneralizedForces:
    """Batched generalized forces, length Jacobian and rates of a robot.

    Parameters
    ----------
    kin
        Kinematics of the robot (the one symbolic model).
    compiled
        Compile the function to C (cached on disk).

    Notes
    -----
    :meth:`__call__` returns, per sample: ``Q`` (18,) [N, N m] generalized inertial-minus-
    gravity force; ``J`` (12, 18) the length Jacobian; ``length_rate``, ``length_accel``
    (12,); ``com`` (3,) and ``mass`` of the whole robot are available from
    :meth:`RobotKinematics.positions` and :attr:`total_mass`.
    """

    def __init__(self, kin: RobotKinematics, compiled: bool = False) -> None:
        self.kin = kin
        self.model = kin.model
        self.total_mass = self.model.total_mass
        self._fn = self._build(compiled)

    def _build(self, compiled: bool) -> BatchFunction:
        kin = self.kin
        s = kin._sym
        ex = kin.expr
        g = ca.DM([0.0, 0.0, -self.model.gravity])
        coms = kin.com_expressions(ex)
        _, rots = kin.body_frames(ex)
        vel_terms, wrenches = [], []
        for c, r, (mass, _, inertia) in zip(coms, rots, kin.body_mass_data()):
            c_dot, c_ddot = kin.derivatives(c)
            w, w_dot = kin.angular_velocity(r)
            i_world = r @ ca.DM(inertia) @ r.T
            force = mass * (c_ddot - g)
            torque = i_world @ w_dot + ca.cross(w, i_world @ w)
            vel_terms += [c_dot, w]
            wrenches += [force, torque]
        vel = ca.vertcat(*vel_terms)  # linear in twist
        wrench = ca.vertcat(*wrenches)
        q_gen = ca.jtimes(vel, s.twist, wrench, True)  # sum_b J_b^T F_b
        pos = kin.position_outputs(ex)
        length = pos["length"]
        jac = ca.jacobian(length, s.delta)
        rate, accel = kin.derivatives(length)
        outs = {
            "Q": kin.at_rest_point(q_gen),
            "J": kin.at_rest_point(ca.reshape(jac.T, 216, 1)),
            "length_rate": kin.at_rest_point(rate),
            "length_accel": kin.at_rest_point(accel),
        }
        outs = {k: ca.densify(v) for k, v in outs.items()}  # BatchFunction needs dense outputs
        f = ca.Function(
            "centaurob_generalized", [s.pose, s.twist, s.accel], list(outs.values()),
            ["pose", "twist", "accel"], list(outs), {"cse": True},
        )
        if compiled:
            f = compile_function(f)
        return BatchFunction(f, {"J": (12, 18)})

    @property
    def fn(self) -> ca.Function:
        """The one-sample CasADi function ``(pose, twist, accel) -> (Q, J, length_rate,
        length_accel)`` (J flattened row-major), for composing into other functions."""
        return self._fn.fn

    def __call__(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray) -> dict[str, np.ndarray]:
        """Evaluate on a batch.

        Parameters
        ----------
        pose, twist, accel
            (N, 21), (N, 18), (N, 18) or 1-D for one state.

        Returns
        -------
        dict
            ``Q`` (N, 18), ``J`` (N, 12, 18), ``length_rate`` (N, 12) [m/s],
            ``length_accel`` (N, 12) [m/s^2].
        """
        return self._fn(pose, twist, accel)
