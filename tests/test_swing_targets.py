"""``swing`` targets on and off the ground: a foot moved to a pose in the air (or tilted) stays
there in single support; a double-support phase after it would have the foot carry load in
the air, which the dense check refuses (standing feet are verified, not assumed)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.optimization.phases import phases_for
from planner.checks import DenseChecker
from planner.optimization.planner import StepPlanner, nominal_stance


@pytest.fixture(scope="module")
def planner(model):
    return StepPlanner(model, checker=DenseChecker)


def _target(start, dz: float = 0.0, roll: float = 0.0) -> dict:
    p = start.foot2[0] + np.array([0.1, 0.0, dz])
    return {"foot": 2, "pose": (p, np.array([roll, 0.0, 0.0]))}


def test_a_target_on_the_ground_ends_in_double_support(planner):
    start = nominal_stance(planner.kin)
    plan = phases_for(planner.model, "swing", start, target=_target(start))
    assert [p.support for p in plan.phases] == ["both", "foot1", "both"]


@pytest.mark.parametrize("dz, roll", [(0.05, 0.0), (0.0, 0.1)])
def test_a_target_off_the_ground_ends_in_single_support(planner, dz, roll):
    start = nominal_stance(planner.kin)
    plan = phases_for(planner.model, "swing", start, target=_target(start, dz, roll), duration=3.0)
    assert [p.support for p in plan.phases] == ["both", "foot1"]
    assert plan.duration == pytest.approx(3.0)


def test_a_raised_foot_is_held_at_rest_and_passes_the_dense_check(planner):
    start = nominal_stance(planner.kin)
    target = _target(start, dz=0.05)
    res = planner.plan("swing", target=target)
    assert res.verification.ok, res.verification.violations[:3]
    traj = res.trajectory
    assert traj.support[-1] == "foot1"
    np.testing.assert_allclose(traj.coords[-1, 12:15], target["pose"][0], atol=1e-9)  # foot 2 at the pose
    assert np.abs(traj.coords[-1, 18:54]).max() < 1e-9  # every platform at rest
