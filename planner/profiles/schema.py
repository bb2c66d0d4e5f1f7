"""The plan record (``centaurob.plan/1``) of a densely sampled, verified trajectory.

Every array of the schema comes from the numeric model at the plan's samples: platform
poses, twists and accelerations from the optimizer-coordinate trajectory
(:func:`planner.trajectory.coordinates.platform_map`); actuator lengths, commanded lengths,
rates, accelerations, forces (with and without friction), passive rotations, FRIs, GCoM,
support polygons, margins and the ``checks`` from the dense verification
(:func:`planner.checks.verify`), which evaluates the kinematics, the inverse
dynamics (single support: the unique forces; double support: the QP load split, or the
source's split when the request's ``options.load_split`` is ``source``) and the stability
measures on every sample.

Conventions:

- ``passive_rotation`` [rad] (4.84) is unwrapped over time (continuous through +-pi) and zero
  at the nominal stance; ``length_cmd = length - passive_rotation * lead / (2 pi)`` [m]: the
  nut must travel the geometric length minus the advance caused by the screw's passive turn.
- ``force`` is rigid-body only, ``force_friction = force + friction(velocity)`` (6.55):
  what the actuator delivers; positive pushes the two ends apart.
- Numbers are rounded to 1e-9 (nm, nrad, nN); a missing value (an FRI without contact, the
  local FRI of a swinging foot) is ``null``.
"""

from __future__ import annotations

import numpy as np

from planner.kinematics.robot import ACTUATOR_NAMES
from planner.model import RobotModel
from planner.trajectory.verification import Verification
from planner.trajectory.dense import DenseTrajectory
from planner.trajectory.platforms import PLATFORMS
from planner.trajectory.segments import PhaseSpan, support_list

__all__ = ["SCHEMA", "CHECK_KEYS", "JERK_CHECK_KEYS", "build_plan", "to_json_array", "unwrapped_passive", "combine_solvers"]

SCHEMA = "centaurob.plan/1"
_DECIMALS = 9
#: the ``checks`` record of the contract (the dense check may measure more; ``ok`` covers all)
CHECK_KEYS = ("ok", "min_length_margin", "max_abs_velocity", "max_abs_force", "min_singularity_indicator",
              "min_flare_angle", "min_fri_margin", "joint_ranges_ok")
#: added to ``checks`` when the model bounds jerk (``actuator.jerk_max`` or
#: ``limits.hip_jerk_max``): the largest actuator |jerk| and hip jerk norm [m/s^3]
JERK_CHECK_KEYS = ("max_abs_jerk", "max_hip_jerk")


def to_json_array(a) -> list:
    """Nested lists of a float array, rounded, NaN as None."""
    arr = np.round(np.asarray(a, float), _DECIMALS)
    if arr.ndim == 0:
        v = float(arr)
        return None if not np.isfinite(v) else v  # type: ignore[return-value]
    obj = arr.astype(object)
    obj[~np.isfinite(arr)] = None
    return obj.tolist()


def unwrapped_passive(model: RobotModel, positions: dict) -> tuple[np.ndarray, np.ndarray]:
    """``(passive_rotation, length_cmd)`` (M, 12) with the rotation unwrapped over the samples
    (the model's ``length_cmd`` corrected by the same whole turns)."""
    wrapped = positions["passive_rotation"]
    unwrapped = np.unwrap(wrapped, axis=0)
    turns = (unwrapped - wrapped) * model.actuator.lead / (2 * np.pi)
    return unwrapped, positions["length_cmd"] - turns


def combine_solvers(records: list[dict]) -> dict:
    """One ``solver`` record for several steps: names and statuses joined (when they
    differ), iterations, times and objectives summed."""
    if not records:
        return {"name": "none", "status": "none", "iterations": 0, "solve_time_s": 0.0, "objective": 0.0}

    def joined(key):
        seen: list[str] = []
        for r in records:
            if r[key] not in seen:
                seen.append(r[key])
        return "+".join(seen)

    return {"name": joined("name"), "status": joined("status"),
            "iterations": int(sum(r["iterations"] for r in records)),
            "solve_time_s": float(sum(r["solve_time_s"] for r in records)),
            "objective": float(sum(r["objective"] for r in records))}


def build_plan(
    model: RobotModel,
    traj: DenseTrajectory,
    ver: Verification,
    phases: list[PhaseSpan],
    *,
    request: dict,
    rate_hz: float,
    solver: dict,
    plan_id: str | None = None,
) -> dict:
    """The plan record.

    Parameters
    ----------
    model
        Robot description (name, sha256, screw lead).
    traj, ver
        The sampled trajectory (uniform grid from t = 0) and its dense verification.
    phases
        Phases on the plan's clock.
    request
        The normalised request (echoed).
    rate_hz
        Sampling rate [Hz].
    solver
        ``{"name", "status", "iterations", "solve_time_s", "objective"}``.
    plan_id
        Echo of the request id.
    """
    pos = ver.positions
    passive, length_cmd = unwrapped_passive(model, pos)
    platforms = {}
    for b, name in enumerate(PLATFORMS):
        platforms[name] = {
            "p": to_json_array(traj.pose[:, 7 * b : 7 * b + 3]),
            "q": to_json_array(traj.pose[:, 7 * b + 3 : 7 * b + 7]),
            "v": to_json_array(traj.twist[:, 6 * b : 6 * b + 6]),
            "a": to_json_array(traj.accel[:, 6 * b : 6 * b + 6]),
        }
    fri_local = [[None if p is None else to_json_array(p) for p in pair] for pair in ver.fri_local]
    return {
        "schema": SCHEMA,
        "id": plan_id,
        "status": "ok",
        "model": {"name": model.name, "sha256": model.sha256},
        "request": request,
        "rate_hz": float(rate_hz),
        "t": to_json_array(traj.t),
        "phases": [{"name": p.name, "support": support_list(p.support), "moving": list(p.moving),
                    "t0": float(np.round(p.t0, _DECIMALS)), "t1": float(np.round(p.t1, _DECIMALS))}
                   for p in phases],
        "platforms": platforms,
        "actuators": {
            "names": list(ACTUATOR_NAMES),
            "length": to_json_array(pos["length"]),
            "length_cmd": to_json_array(length_cmd),
            "velocity": to_json_array(ver.length_rate),
            "acceleration": to_json_array(ver.length_accel),
            "force": to_json_array(ver.force),
            "force_friction": to_json_array(ver.force_friction),
            "passive_rotation": to_json_array(passive),
        },
        "stability": {
            "fri": to_json_array(ver.fri),
            "fri_local": fri_local,
            "gcom": to_json_array(ver.gcom),
            "support_polygon": [to_json_array(p) for p in ver.polygons],
            "margin": to_json_array(ver.margin),
            # per foot where it stands (null elsewhere): its CoP inside its sole [m], its force
            # inside the friction cone (mu - |f_t| / f_n), both in the sole's own plane, and its
            # yaw moment inside the bounds of its sole's contact-wrench cone [N m]
            "cop_margin": to_json_array(ver.cop_margin) if ver.cop_margin is not None else None,
            "friction_margin": to_json_array(ver.friction_margin) if ver.friction_margin is not None else None,
            "yaw_margin": to_json_array(ver.yaw_margin) if ver.yaw_margin is not None else None,
        },
        "checks": {**{k: ver.checks[k] for k in CHECK_KEYS},
                   **{k: ver.checks[k] for k in JERK_CHECK_KEYS if _bounds_jerk(model) and k in ver.checks}},
        "solver": dict(solver),
    }


def _bounds_jerk(model: RobotModel) -> bool:
    """Whether the model bounds actuator or hip jerk (the plan then reports both)."""
    return (getattr(model.actuator, "jerk_max", None) is not None
            or getattr(model.limits, "hip_jerk_max", None) is not None)
