"""Actuator friction (6.55): Coulomb with a breakaway bump at rest, plus viscous.

The source's model is piecewise: a constant current near zero speed in each direction, a
higher starting current when the actuator breaks away, and a part proportional to speed.
We use a smooth version so the optimizer can differentiate it:

    f(v) = s(v) * F_c * (1 + (k_s - 1) exp(-(v / v_s)^2)) + b v,   s(v) = tanh(v / v_s)

with ``F_c`` the Coulomb force [N], ``k_s`` the static (breakaway) factor, ``b`` the viscous
coefficient [N s/m] and ``v_s`` the smoothing speed [m/s] of the model file. ``f`` opposes the
motion, so the actuator must deliver ``tau + f(v)``; far from zero speed ``f`` is
``sign(v) F_c + b v``; at exactly zero speed it is 0 (static friction is then indeterminate).
"""

from __future__ import annotations

import numpy as np

from planner.model import Friction

__all__ = ["friction_force"]


def friction_force(friction: Friction, length_rate, xp=np):
    """Friction force to add to the rigid-body actuator force [N].

    Parameters
    ----------
    friction
        Friction parameters of the model.
    length_rate
        Actuator length rates [m/s], any shape (numpy array or CasADi expression).
    xp
        Array namespace: ``numpy`` (default) or ``casadi``.

    Returns
    -------
    Same type and shape as ``length_rate``.
    """
    v = length_rate
    x = v / friction.smooth_velocity
    bump = 1.0 + (friction.static_factor - 1.0) * xp.exp(-(x * x))
    return xp.tanh(x) * friction.coulomb * bump + friction.viscous * v
