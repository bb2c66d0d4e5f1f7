"""The source's walking motions (7.5) planned by the OCP from the nominal stance with default
parameters: the 0.7 m straight step (7.5.1), the 0.5 m side step (7.5.2) and the 90 deg turn
(7.5.3), each through the dense check.

These are the longest solves of the suite (a minute or two each on the CasADi VM); they sit
in a file of their own so that the test workers run them beside the rest.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.kinematics import limits
from planner.model import load
from planner.checks import DenseChecker
from planner.optimization.planner import StepPlanner


@pytest.fixture(scope="module")
def planner():
    return StepPlanner(load(), checker=DenseChecker)


def test_straight_step_of_seven_tenths_of_a_metre(planner):
    """7.5.1: 0.7 m forward, default timing, both feet together at the end. The leg alone
    reaches about 0.49 m ahead of a hip at 1.07 m: the hip has to move during the swings, so
    it is moving forward when the lead foot lands and the weight passes over it dynamically."""
    res = planner.plan("straight", length=0.7)
    assert res.verification.ok, res.verification.violations[:3]
    x, _, _ = res.problem.unpack(res.solver.w)
    for f in (1, 2):
        assert np.allclose(x[-1, 6 * f : 6 * f + 3] - x[0, 6 * f : 6 * f + 3], [0.7, 0.0, 0.0], atol=1e-9)
    swing1 = res.trajectory.support == "foot2"
    t_land = res.trajectory.t[np.flatnonzero(swing1)[-1]]
    v_land = res.trajectory.twist[np.flatnonzero(swing1)[-1], 0]
    assert v_land > 0.1  # m/s: the hip is on its way when foot 1 lands
    print(f"\nstraight 0.7 m: duration {res.plan.duration:.2f} s, {res.solver.iterations} iterations, "
          f"{res.solver.solve_time_s:.1f} s; hip at {v_land:.2f} m/s when foot 1 lands at {t_land:.2f} s, "
          f"largest hip yaw {np.degrees(np.abs(res.trajectory.coords[:, 5]).max()):.1f} deg")


def test_side_step_of_half_a_metre(planner):
    """7.5.2: 0.5 m to the left, default timing. The smooth I_s row on its numerator and
    denominator has no jump where I_s passes through infinity (the three limb-pair planes of a
    leg parallel, no singularity); with the row on I_s itself this step ended at the solver's
    iteration limit on those rows. The plan keeps its distance from the singularity above
    ``singularity_min`` on every sample."""
    res = planner.plan("side", length=0.5)
    assert res.verification.ok, res.verification.violations[:3]
    x, _, _ = res.problem.unpack(res.solver.w)
    for f in (1, 2):
        assert np.allclose(x[-1, 6 * f : 6 * f + 3] - x[0, 6 * f : 6 * f + 3], [0.0, 0.5, 0.0], atol=1e-9)
    pos = planner.kin.positions(res.trajectory.pose)
    dist = limits.singularity_distance(pos)
    assert dist.min() >= planner.model.limits.singularity_min
    print(f"\nside 0.5 m: duration {res.plan.duration:.2f} s, {res.solver.iterations} iterations, "
          f"{res.solver.solve_time_s:.1f} s; I_s from {pos['singularity_indicator'].min():.1f} m, "
          f"distance from the singularity >= {dist.min():.2f} m")


@pytest.fixture(scope="module")
def turn(planner):
    return planner.plan("turn", angle=np.radians(90.0))


def test_turn_of_ninety_degrees(planner, turn):
    """7.5.3: 90 deg to the left in segments no larger than the leg's joint ranges admit,
    each hip, foot 2, foot 1; every platform ends turned by 90 deg, the yaw rate within its limit."""
    res = turn
    assert res.verification.ok, res.verification.violations[:3]
    x, _, _ = res.problem.unpack(res.solver.w)
    for b in range(3):
        assert x[-1, 6 * b + 5] == pytest.approx(np.radians(90.0), abs=1e-9)
    n_seg = int(np.ceil(90.0 / np.degrees(planner.turn_segment_max) - 1e-9))
    swings = [p for p in res.plan.phases if p.swing_foot is not None]
    assert len(swings) == 2 * n_seg
    assert np.abs(res.trajectory.twist[:, 5]).max() <= planner.model.limits.hip_yaw_rate_max * (1 + 1e-6)
    print(f"\nturn 90 deg: {n_seg} segments, duration {res.plan.duration:.1f} s, "
          f"{res.solver.iterations} iterations, {res.solver.solve_time_s:.1f} s")


def test_a_turn_is_retimed(retiming_model):
    """TOPP-RA retimes a 30 deg turn's path, densely checked, some 30 % shorter than the
    optimizer's timing (on the model without jerk bounds, which TOPP-RA's laws do not keep;
    the ``s'^2 >= 0`` row TOPP-RA's LPs need is tested in tests/test_timing.py)."""
    from planner.optimization.segment import OptimizedSegment
    from planner.timing import toppra

    free = StepPlanner(retiming_model, checker=DenseChecker)
    path = OptimizedSegment.from_result(free.plan("turn", angle=np.radians(30.0), check=False, jerk_limits=False))
    rt = toppra.retime(free.kin, free.idm, path, check=free.check)
    assert rt.verification.ok and rt.duration < 0.8 * path.duration
    print(f"\nturn 30 deg: optimizer {path.duration:.2f} s, retimed {rt.duration:.2f} s "
          f"({rt.compute_time_s:.1f} s)")
