"""Whole planned motions of every step kind, a gait and a walk, recomputed by the independent
Pinocchio model (planner.profiles.pinocchio_check: closed loops, no code shared with the
planner): its actuator forces and FRI agree with the plan's, and its constrained forward
dynamics fed the plan's forces reproduce the plan's platform accelerations, to 1e-6 relative
(1e-6 m for the FRI).

The straight and side steps and a three-step gait (a side step, a turn and a straight step)
are checked where they are planned (tests/test_jerk_bounded_ocp.py), a walk in
tests/test_walk.py, samples of a turn in tests/test_checks_pinocchio.py; here the kinds that
move the hip or one foot only."""

from __future__ import annotations

import pytest

from planner.api import shared_planner
from planner.profiles.pinocchio_check import FRI_TOLERANCE_M, RELATIVE_TOLERANCE, pinocchio_check
from planner.verification import PinocchioRobot

HIP = {"q": [0.0, 0.0, 0.0, 1.0]}
REQUESTS = {
    "shift": {"kind": "shift", "target": {"hip": {"p": [0.06, 0.0, 1.05], **HIP}}, "duration": 1.5},
    "stand": {"kind": "stand", "target": {"hip": {"p": [0.0, 0.0, 1.04], **HIP}}, "duration": 1.5},
    "swing": {"kind": "swing", "target": {"foot": 2, "pose": {"p": [0.05, 0.211, 0.07], **HIP}}},
}


def agrees(plan: dict, model, samples: int = 40, robot: PinocchioRobot | None = None) -> None:
    """Assert that Pinocchio agrees with ``plan`` on ``samples`` samples spread over it."""
    report = pinocchio_check(plan, model, max_samples=samples, robot=robot)
    assert report.ok, report.violations
    assert report.samples == samples
    assert report.force < RELATIVE_TOLERANCE and report.fri < FRI_TOLERANCE_M


@pytest.fixture(scope="module")
def robot():
    return PinocchioRobot(shared_planner().model)


@pytest.mark.parametrize("kind", sorted(REQUESTS))
def test_pinocchio_agrees_with_a_planned_step(kind, robot):
    planner = shared_planner()
    plan = planner.plan_step({**REQUESTS[kind], "rate_hz": 100})
    agrees(plan, planner.model, robot=robot)
