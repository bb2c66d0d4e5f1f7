"""Distance between the two legs: closest approach of their limbs (actuator axes).

A limb is the segment from its hip Cardan centre (the sleeve origin) to its foot DCJ centre
(the shaft origin). The two legs must not touch: the smallest distance between any limb of
leg 1 and any limb of leg 2 is compared with :data:`LIMB_CLEARANCE`. (Limbs of the same leg
share joints by design and are kept apart by the joint ranges, Ch. 5.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["LIMB_CLEARANCE", "segment_distances", "leg_distance"]

#: smallest allowed distance between a limb axis of leg 1 and one of leg 2 [m]: two actuator
#: housings of up to 25 mm radius (the model file gives no housing size)
LIMB_CLEARANCE = 0.05


def segment_distances(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Smallest distances between segments ``[p0, p1]`` and ``[q0, q1]`` (broadcast, (..., 3)) [m].

    The closest points minimise ``|p0 + s u - q0 - t v|`` over ``s, t`` in ``[0, 1]``: the
    unconstrained minimiser clamped to the square, then each parameter re-optimised with the
    other one fixed and clamped again (exact for the convex quadratic).
    """
    u, v, w0 = p1 - p0, q1 - q0, p0 - q0
    a, b, c = np.sum(u * u, -1), np.sum(u * v, -1), np.sum(v * v, -1)
    d, e = np.sum(u * w0, -1), np.sum(v * w0, -1)
    den = a * c - b * b
    tiny = 1e-12
    s = np.where(den > tiny, (b * e - c * d) / np.maximum(den, tiny), 0.0)
    s = np.clip(s, 0.0, 1.0)
    t = np.clip((b * s + e) / np.maximum(c, tiny), 0.0, 1.0)
    s = np.clip((b * t - d) / np.maximum(a, tiny), 0.0, 1.0)
    t = np.clip((b * s + e) / np.maximum(c, tiny), 0.0, 1.0)
    diff = w0 + s[..., None] * u - t[..., None] * v
    return np.linalg.norm(diff, axis=-1)


def leg_distance(positions: dict[str, np.ndarray]) -> np.ndarray:
    """(N,) smallest distance between a limb of leg 1 and a limb of leg 2 [m].

    Parameters
    ----------
    positions
        Output of :meth:`planner.kinematics.robot.RobotKinematics.positions` (``body_origin``:
        sleeves 1A..2F at 3..14, shafts at 15..26).
    """
    origin = positions["body_origin"]
    hip, foot = origin[:, 3:15], origin[:, 15:27]
    p0, p1 = hip[:, :6, None, :], foot[:, :6, None, :]
    q0, q1 = hip[:, None, 6:, :], foot[:, None, 6:, :]
    return segment_distances(p0, p1, q0, q1).reshape(len(origin), -1).min(axis=1)
