"""A plan record read back into arrays: the sampled trajectory of its platforms.

The inverse of the platform part of :func:`planner.profiles.schema.build_plan`: poses, twists
and accelerations per sample, the support of each sample from the phases, and the optimizer
coordinates ``[p, rpy]`` (the dense check reads the hip's roll and pitch from them). Only what
the file says is used; nothing is taken from the planner that wrote it.
"""

from __future__ import annotations

import math

import numpy as np

from planner.errors import ErrorCode, PlannerError
from planner.trajectory.dense import DenseTrajectory
from planner.trajectory.platforms import PLATFORMS
from planner.trajectory.poses import rpy_from_quats, rpy_rate_matrices

__all__ = ["PlanFormatError", "trajectory_of", "support_of", "array", "finite_array", "QUATERNION_NORM_TOL", "MOTION_BOUNDS"]


class PlanFormatError(PlannerError, ValueError):
    """A plan file that lacks a field or whose arrays have the wrong shape; names the field.

    A :class:`ValueError` too (the readers' contract since before the error family).
    """

    code = ErrorCode.INVALID_REQUEST

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"plan field '{field}': {problem}", field=field)
        self.field = field


def array(plan: dict, path: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """The float array at a dotted ``path`` of the plan, checked against ``shape`` (None: any
    length); ``null`` entries become NaN."""
    obj = plan
    for key in path.split("."):
        if not isinstance(obj, dict) or key not in obj:
            raise PlanFormatError(path, "missing")
        obj = obj[key]
    try:
        a = np.array(obj, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise PlanFormatError(path, "not an array of numbers") from None
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        raise PlanFormatError(path, f"shape {a.shape}, expected {tuple('M' if s is None else s for s in shape)}")
    return a


def support_of(plan: dict, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Support label (``both``/``foot1``/``foot2``) and phase index of each sample time (a
    boundary instant belongs to the phase that starts there)."""
    phases = plan.get("phases")
    if not isinstance(phases, list) or not phases:
        raise PlanFormatError("phases", "missing or empty")
    labels = []
    for i, ph in enumerate(phases):
        sup = ph.get("support") if isinstance(ph, dict) else None
        if sup in (["foot1", "foot2"], ["foot2", "foot1"]):
            labels.append("both")
        elif sup in (["foot1"], ["foot2"]):
            labels.append(sup[0])
        else:
            raise PlanFormatError(f"phases[{i}].support", f"expected ['foot1'], ['foot2'] or both, got {sup!r}")
    starts = np.array([_number(ph, "t0", f"phases[{i}].t0") for i, ph in enumerate(phases)])
    idx = np.clip(np.searchsorted(starts, t + 1e-9, side="right") - 1, 0, len(phases) - 1)
    return np.array(labels)[idx], idx


def _number(obj: dict, key: str, path: str) -> float:
    """A finite number ``obj[key]``."""
    value = obj.get(key)
    try:
        ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(float(value))
    except OverflowError:
        ok = False
    if not ok:
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:40] + "..."
        raise PlanFormatError(path, f"expected a finite number, got {shown}")
    return float(value)


def finite_array(plan: dict, path: str, shape: tuple[int | None, ...], bound: float = np.inf) -> np.ndarray:
    """:func:`array`, every entry finite and of magnitude at most ``bound`` (the motion a plan
    is checked by)."""
    a = array(plan, path, shape)
    bad = ~(np.abs(a) <= bound)
    if bad.any():
        where = tuple(np.argwhere(bad)[0])
        what = "non-finite value" if not np.isfinite(a[where]) else f"value beyond {bound:g} (not a motion of this robot)"
        raise PlanFormatError(path, f"{what} ({a[where]:.6g}) at sample {int(where[0])}")
    return a


#: largest magnitudes of a platform's recorded position [m], twist [m/s, rad/s] and
#: acceleration [m/s^2, rad/s^2]: far beyond any limit of the robot (larger values make no
#: physical sense, and the load split's QP spins on forces of 1e300 N)
MOTION_BOUNDS = {"p": 1e3, "v": 1e3, "a": 1e5}


#: largest deviation of a recorded quaternion's norm from 1 (the file rounds to 1e-9)
QUATERNION_NORM_TOL = 1e-6


def trajectory_of(plan: dict) -> DenseTrajectory:
    """The plan's samples as a :class:`DenseTrajectory`.

    Raises
    ------
    PlanFormatError
        A field missing, of the wrong shape, not finite or beyond :data:`MOTION_BOUNDS`, or a
        quaternion not of unit norm.
    """
    t = finite_array(plan, "t", (None,))
    m = len(t)
    pose, twist, accel, coords = np.zeros((m, 21)), np.zeros((m, 18)), np.zeros((m, 18)), np.zeros((m, 54))
    for b, name in enumerate(PLATFORMS):
        p = finite_array(plan, f"platforms.{name}.p", (m, 3), MOTION_BOUNDS["p"])
        q = finite_array(plan, f"platforms.{name}.q", (m, 4))
        norm = np.linalg.norm(q, axis=1)
        off = np.flatnonzero(~(np.abs(norm - 1.0) <= QUATERNION_NORM_TOL))
        if off.size:
            raise PlanFormatError(f"platforms.{name}.q", f"not a unit quaternion at sample {int(off[0])} "
                                                         f"(norm {norm[off[0]]:.9g})")
        q = q / norm[:, None]
        v = finite_array(plan, f"platforms.{name}.v", (m, 6), MOTION_BOUNDS["v"])
        a = finite_array(plan, f"platforms.{name}.a", (m, 6), MOTION_BOUNDS["a"])
        pose[:, 7 * b : 7 * b + 3], pose[:, 7 * b + 3 : 7 * b + 7] = p, q
        twist[:, 6 * b : 6 * b + 6], accel[:, 6 * b : 6 * b + 6] = v, a
        rpy = rpy_from_quats(q) if m else np.zeros((0, 3))
        coords[:, 6 * b : 6 * b + 3], coords[:, 6 * b + 3 : 6 * b + 6] = p, rpy
        coords[:, 18 + 6 * b : 18 + 6 * b + 3] = v[:, :3]
        if m:
            coords[:, 18 + 6 * b + 3 : 18 + 6 * b + 6] = np.linalg.solve(rpy_rate_matrices(rpy), v[:, 3:, None])[..., 0]
    support, phase = support_of(plan, t)
    return DenseTrajectory(t=t, coords=coords, pose=pose, twist=twist, accel=accel, support=support, phase=phase)
