"""Re-verification of a plan record against a model's limits, sample by sample.

``centaurob check PLAN.json`` runs :func:`check_plan`. It trusts nothing the plan says about
itself (``checks`` is ignored):

1. the recorded actuator profiles against the limits: lengths in their range, rates,
   accelerations and forces with friction within their bounds, every FRI margin >= 0;
2. the recorded actuator lengths, commanded lengths, rates and accelerations against the
   kinematics of the recorded platform poses, twists and accelerations (a profile that does
   not belong to the motion it claims is a violation too);
3. the platform motion itself through the dense check of the planner
   (:func:`planner.optimization.verify.verify`): lengths, joint ranges, flare, singularity,
   rates, accelerations, hip comfort bounds, forces from the inverse dynamics (the QP split
   in double support), FRI in the support polygon and the swing sole above the ground.

Each violation is one line naming the quantity, the actuator or platform, the time, the value
and the bound.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.dynamics import InverseDynamics
from planner.kinematics.robot import ACTUATOR_NAMES, RobotKinematics
from planner.model import RobotModel
from planner.optimization.verify import verify
from planner.profiles.readback import array, trajectory_of
from planner.profiles.schema import SCHEMA, unwrapped_passive

__all__ = ["CheckResult", "check_plan"]

#: agreement demanded between recorded and recomputed actuator profiles (the file rounds
#: to 1e-9; rates and accelerations follow from rounded poses and twists)
_AGREE = {"length": 1e-6, "length_cmd": 1e-6, "velocity": 1e-5, "acceleration": 1e-4}
_MAX_PER_KIND = 20


@dataclass
class CheckResult:
    """Outcome of :func:`check_plan`.

    Attributes
    ----------
    ok
        No violation.
    violations
        One line each.
    warnings
        Remarks that are not violations (e.g. the plan was made for another model file).
    samples
        Number of samples checked.
    """

    ok: bool
    violations: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    samples: int = 0


def _bound_violations(name: str, values: np.ndarray, t: np.ndarray, lo: float | None, hi: float | None,
                      unit: str) -> list[str]:
    out = []
    bad = np.zeros(values.shape, bool)
    if lo is not None:
        bad |= values < lo * (1 + 1e-9) if lo < 0 else values < lo - 1e-9
    if hi is not None:
        bad |= values > hi * (1 + 1e-9)
    for s, c in np.argwhere(bad)[:_MAX_PER_KIND]:
        rng = f"[{lo:g}, {hi:g}]" if lo is not None and hi is not None else (f">= {lo:g}" if lo is not None else f"<= {hi:g}")
        out.append(f"actuators.{name} of {ACTUATOR_NAMES[c]} at t = {t[s]:.3f} s: {values[s, c]:.6g} {unit} "
                   f"outside {rng} {unit}")
    return out


def check_plan(plan: dict, model: RobotModel, kin: RobotKinematics | None = None,
               idm: InverseDynamics | None = None) -> CheckResult:
    """Re-verify a plan record (see the module docstring).

    Raises
    ------
    planner.profiles.readback.PlanFormatError
        A field is missing or has the wrong shape (the plan cannot be checked at all).
    """
    kin = kin or RobotKinematics(model)
    idm = idm or InverseDynamics(kin)
    res = CheckResult(ok=True)
    if plan.get("schema") != SCHEMA:
        res.warnings.append(f"schema is {plan.get('schema')!r}, not {SCHEMA!r}")
    sha = (plan.get("model") or {}).get("sha256")
    if sha != model.sha256:
        res.warnings.append(f"the plan was made for model sha256 {sha}, checking against {model.sha256}")
    traj = trajectory_of(plan)
    t = traj.t
    m = len(t)
    res.samples = m
    act = model.actuator
    rec = {k: array(plan, f"actuators.{k}", (m, 12)) for k in
           ("length", "length_cmd", "velocity", "acceleration", "force", "force_friction", "passive_rotation")}
    v = res.violations
    # 1. recorded profiles against the limits
    v += _bound_violations("length", rec["length"], t, act.length_min, act.length_max, "m")
    v += _bound_violations("velocity", rec["velocity"], t, -act.velocity_max, act.velocity_max, "m/s")
    v += _bound_violations("acceleration", rec["acceleration"], t, -act.acceleration_max, act.acceleration_max, "m/s^2")
    v += _bound_violations("force_friction", rec["force_friction"], t, -act.force_max, act.force_max, "N")
    margin = array(plan, "stability.margin", (m,))
    for s in np.flatnonzero(~(margin >= -1e-9))[:_MAX_PER_KIND]:
        v.append(f"stability.margin at t = {t[s]:.3f} s: {margin[s]:.6g} m, the FRI is outside its support polygon")
    # 2. recorded profiles against the kinematics of the recorded motion
    pos = kin.positions(traj.pose)
    mot = kin.motion(traj.pose, traj.twist, traj.accel)
    _, length_cmd = unwrapped_passive(model, pos)
    model_values = {"length": pos["length"], "length_cmd": length_cmd, "velocity": mot["length_rate"],
                    "acceleration": mot["length_accel"]}
    for name, tol in _AGREE.items():
        diff = np.abs(rec[name] - model_values[name])
        for s, c in np.argwhere(~(diff <= tol * max(1.0, np.abs(model_values[name]).max())))[:_MAX_PER_KIND]:
            v.append(f"actuators.{name} of {ACTUATOR_NAMES[c]} at t = {t[s]:.3f} s: recorded {rec[name][s, c]:.6g}, "
                     f"the platform motion gives {model_values[name][s, c]:.6g}")
    # 3. the motion itself
    ver = verify(kin, idm, traj)
    v += ver.violations
    res.ok = not v
    return res
