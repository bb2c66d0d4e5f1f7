"""The independent Pinocchio model (planner.verification) on samples of a real planned step.

The planner's inverse dynamics (virtual work on planner.kinematics.symbolic) and Pinocchio's
closed-loop multibody model share no code but the model file. On samples of a planned
straight step and a turn (lift-off, swing, touch-down and double support, not states near the
nominal stance), with the standing feet held as the verifier holds them:

- single support: Pinocchio's actuator forces equal the planner's, and its ZMP (from the total
  momentum rate of all 27 bodies) equals the stance foot's FRI;
- double support: the planner's split forces leave no residual in Pinocchio's hip dynamics, and
  the global FRI equals Pinocchio's ZMP;
- forward dynamics: Pinocchio's constrained dynamics fed the planner's forces reproduces the
  plan's platform accelerations.

Tolerance: 1e-6 relative to the largest force (or acceleration) of the sample, 1e-6 m for the
FRI.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.api import shared_planner
from planner.checks import verify
from planner.profiles.pinocchio_check import held_at_rest
from planner.verification import PinocchioRobot

REL = 1e-6
FRI_TOL = 1e-6  # m


STEPS = {"straight": {"kind": "straight", "length": 0.3}, "turn": {"kind": "turn", "angle": 0.3}}


@pytest.fixture(scope="module")
def robot():
    return PinocchioRobot(shared_planner().kin.model)


@pytest.fixture(scope="module", params=sorted(STEPS))
def planned(request, robot):
    """A planned step (straight; a turn, whose feet and hip are yawed), its 1 kHz samples and
    their check."""
    planner = shared_planner()
    timeline, _ = planner.gait_timeline({"steps": [STEPS[request.param]]})
    traj = timeline.sample(1000.0)
    ver = verify(planner.kin, planner.idm, traj)
    assert ver.ok
    return planner, traj, ver, robot


def _samples(traj, support: str, n: int = 8) -> np.ndarray:
    rows = np.flatnonzero(traj.support == support)
    return rows[np.linspace(0, len(rows) - 1, n).round().astype(int)]


@pytest.mark.parametrize("stance", [1, 2])
def test_single_support_forces_fri_and_forward_dynamics(planned, stance):
    planner, traj, ver, robot = planned
    worst = {"force": 0.0, "fri": 0.0, "accel": 0.0}
    for i in _samples(traj, f"foot{stance}"):
        twist, accel = held_at_rest(traj, i)
        tau = robot.actuator_forces(traj.pose[i], twist, accel, stance=stance)
        scale = np.abs(tau).max()
        worst["force"] = max(worst["force"], np.abs(tau - ver.force[i]).max() / scale)
        zmp = robot.zmp(traj.pose[i], twist, accel, stance=stance)
        worst["fri"] = max(worst["fri"], np.abs(zmp - ver.fri[i]).max())
        acc = robot.forward_dynamics(traj.pose[i], twist, ver.force[i], grounded=[f"foot{stance}"])
        free = np.r_[0:6, 6 * (3 - stance) : 6 * (3 - stance) + 6]  # the hip and the swinging foot
        worst["accel"] = max(worst["accel"], np.abs(acc[free] - accel[free]).max() / max(1.0, np.abs(accel[free]).max()))
    print(f"\nsingle support on foot {stance}: worst relative force {worst['force']:.2e}, "
          f"FRI {worst['fri']:.2e} m, relative acceleration {worst['accel']:.2e}")
    assert worst["force"] < REL and worst["fri"] < FRI_TOL and worst["accel"] < REL


def test_double_support_split_and_global_fri(planned):
    planner, traj, ver, robot = planned
    weight = planner.kin.model.total_mass * planner.kin.model.gravity
    worst_res, worst_fri = 0.0, 0.0
    for i in _samples(traj, "both"):
        twist, accel = held_at_rest(traj, i)
        res = robot.double_support_residual(traj.pose[i], twist, accel, ver.force[i])
        worst_res = max(worst_res, np.abs(res).max() / max(weight, np.abs(ver.force[i]).max()))
        zmp = robot.zmp(traj.pose[i], twist, accel, stance=1)
        worst_fri = max(worst_fri, np.abs(zmp - ver.fri[i]).max())
    print(f"\ndouble support: worst relative hip residual {worst_res:.2e}, global FRI {worst_fri:.2e} m")
    assert worst_res < REL and worst_fri < FRI_TOL
