"""A plan file re-verified by the independent Pinocchio model (``centaurob check --pinocchio``).

The planner computes a plan's actuator forces and FRI with its own virtual-work dynamics on
:mod:`planner.kinematics.symbolic`; :class:`planner.verification.PinocchioRobot` is a closed-loop
multibody model of the same robot that shares nothing with it but the model file. This module
reads a plan's samples (poses, twists, accelerations, the recorded actuator forces and FRI) and
recomputes, sample by sample:

- single support on foot ``s``: Pinocchio's actuator forces (rigid-body part, friction
  excluded as in the plan's ``force``) against the plan's, its ZMP of all 27 bodies against the
  stance foot's FRI, and its constrained forward dynamics fed the plan's forces against the
  plan's accelerations of the hip and the swinging foot;
- double support: the residual the plan's (split) forces leave in Pinocchio's dynamics of the
  hip, relative to the robot's weight, and its ZMP against the global FRI.

Standing feet are held at rest, as the planner holds them (the dense check verifies that they
are). The instants of a support change are left out: both feet are on the ground there, and
the load's split between them is not unique. A plan file holds its numbers to 9 decimals, so agreement is judged to
:data:`RELATIVE_TOLERANCE` and :data:`FRI_TOLERANCE_M`, far above that rounding and far below
any modelling error.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.model import RobotModel
from planner.profiles.readback import array, finite_array, trajectory_of
from planner.verification.pinocchio_model import PinocchioRobot

__all__ = ["PinocchioReport", "pinocchio_check", "held_at_rest", "RELATIVE_TOLERANCE", "FRI_TOLERANCE_M"]

#: relative agreement of forces (to the sample's largest), accelerations and residuals
RELATIVE_TOLERANCE = 1e-5
#: agreement of the FRI with Pinocchio's ZMP [m]
FRI_TOLERANCE_M = 1e-5


@dataclass
class PinocchioReport:
    """Worst disagreements over the samples re-verified.

    Attributes
    ----------
    samples
        Number of samples recomputed.
    force, fri, acceleration, residual
        Largest relative force difference, FRI difference [m], relative acceleration difference
        (single support) and relative hip residual (double support).
    violations
        One line per quantity beyond its tolerance, with the time of its worst sample.
    """

    samples: int
    force: float = 0.0
    fri: float = 0.0
    acceleration: float = 0.0
    residual: float = 0.0
    violations: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.violations


def held_at_rest(traj, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Twist and acceleration (18,) of sample ``i`` with its standing feet at rest."""
    twist, accel = traj.twist[i].copy(), traj.accel[i].copy()
    for f in (1, 2):
        if traj.support[i] in ("both", f"foot{f}"):
            twist[6 * f : 6 * f + 6] = 0.0
            accel[6 * f : 6 * f + 6] = 0.0
    return twist, accel


def pinocchio_check(plan: dict, model: RobotModel, *, max_samples: int | None = 400,
                    robot: PinocchioRobot | None = None) -> PinocchioReport:
    """Recompute a plan's forces and FRI with Pinocchio (see the module docstring).

    Parameters
    ----------
    plan
        A ``centaurob.plan/1`` record (as read from ``plan.json``).
    model
        The model file the plan was made for.
    max_samples
        At most this many samples, evenly spread (None: every sample; Pinocchio is called
        a few times per sample, some milliseconds each).
    robot
        A Pinocchio model of ``model`` already built (built here when None).

    Raises
    ------
    planner.profiles.readback.PlanFormatError
        A field the recomputation needs is missing or malformed.
    """
    traj = trajectory_of(plan)
    m = len(traj.t)
    force = finite_array(plan, "actuators.force", (m, 12))
    fri = array(plan, "stability.fri", (m, 2))  # (NaN where double support is not on one plane)
    robot = robot if robot is not None else PinocchioRobot(model)
    weight = model.total_mass * model.gravity
    # (at a support change the load is being handed over: both feet are on the ground at rest,
    # and the plan's forces there are its split's, one of many that hold the robot; Pinocchio's
    # single-support solution is another)
    handover = np.r_[False, traj.support[1:] != traj.support[:-1]]
    rows = np.flatnonzero(~handover)
    if max_samples is not None and len(rows) > max_samples:
        rows = rows[np.unique(np.linspace(0, len(rows) - 1, max_samples).round().astype(int))]
    worst = {"force": (0.0, 0.0), "fri": (0.0, 0.0), "acceleration": (0.0, 0.0), "residual": (0.0, 0.0)}

    def note(key: str, value: float, t: float) -> None:
        if value > worst[key][0]:
            worst[key] = (float(value), float(t))

    for i in rows:
        twist, accel = held_at_rest(traj, i)
        support, t = str(traj.support[i]), float(traj.t[i])
        if support == "both":
            res = robot.double_support_residual(traj.pose[i], twist, accel, force[i])
            note("residual", np.abs(res).max() / max(weight, np.abs(force[i]).max()), t)
            if not np.all(np.isfinite(fri[i])):
                continue  # (feet on two planes: no global FRI; the residual is the check)
            zmp = robot.zmp(traj.pose[i], twist, accel, stance=1)
        else:
            stance = int(support[-1])
            tau = robot.actuator_forces(traj.pose[i], twist, accel, stance=stance)
            note("force", np.abs(tau - force[i]).max() / max(1.0, np.abs(tau).max()), t)
            zmp = robot.zmp(traj.pose[i], twist, accel, stance=stance)
            acc = robot.forward_dynamics(traj.pose[i], twist, force[i], grounded=[support])
            free = np.r_[0:6, 6 * (3 - stance) : 6 * (3 - stance) + 6]  # the hip and the swinging foot
            note("acceleration", np.abs(acc[free] - accel[free]).max() / max(1.0, np.abs(accel[free]).max()), t)
        note("fri", np.abs(zmp - fri[i]).max(), t)
    report = PinocchioReport(samples=len(rows), **{k: v[0] for k, v in worst.items()})
    for key, tol, unit in (("force", RELATIVE_TOLERANCE, ""), ("fri", FRI_TOLERANCE_M, " m"),
                           ("acceleration", RELATIVE_TOLERANCE, ""), ("residual", RELATIVE_TOLERANCE, "")):
        value, t = worst[key]
        if value > tol:
            report.violations.append(f"pinocchio {key} (at t = {t:.3f} s): {value:.3g}{unit} vs tolerance {tol:g}{unit}")
    return report
