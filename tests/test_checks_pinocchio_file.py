"""``centaurob check --pinocchio PLAN``: a plan file's forces and FRI recomputed by the
independent Pinocchio model (planner.profiles.pinocchio_check), which shares no code with the
planner's dynamics. A real plan agrees to far below the tolerances; a force or an FRI planted
off by a little more than them is named with its time."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from planner.api import shared_planner
from planner.cli import main
from planner.profiles.pinocchio_check import FRI_TOLERANCE_M, RELATIVE_TOLERANCE, pinocchio_check
from planner.verification import PinocchioRobot


@pytest.fixture(scope="module")
def plan():
    return shared_planner().plan_step({"kind": "straight", "length": 0.25})


@pytest.fixture(scope="module")
def robot():
    return PinocchioRobot(shared_planner().model)


def _single_support_samples(plan: dict) -> np.ndarray:
    """The samples of the first swing, 0.1 s clear of its ends."""
    t = np.asarray(plan["t"])
    swing = next(p for p in plan["phases"] if len(p["support"]) == 1)
    return np.flatnonzero((t > swing["t0"] + 0.1) & (t < swing["t1"] - 0.1))


def test_a_real_plan_agrees_with_pinocchio(plan, robot):
    report = pinocchio_check(plan, shared_planner().model, max_samples=120, robot=robot)
    assert report.ok, report.violations
    assert report.samples == 120
    assert report.force < 1e-2 * RELATIVE_TOLERANCE and report.fri < 1e-2 * FRI_TOLERANCE_M
    print(f"\nPinocchio on {report.samples} samples: force {report.force:.1e}, FRI {report.fri:.1e} m, "
          f"acceleration {report.acceleration:.1e}, residual {report.residual:.1e}")


@pytest.mark.parametrize("what", ["force", "fri"])
def test_a_planted_disagreement_is_named(plan, robot, what):
    """Planted on every sample of a swing's middle (so that the spread samples the check
    takes meet some of them): the check names it, at a planted sample's time."""
    rows = _single_support_samples(plan)
    planted = copy.deepcopy(plan)
    for i in rows:
        if what == "force":
            row = planted["actuators"]["force"][i]
            j = int(np.argmax(np.abs(row)))
            row[j] *= 1.0 + 10 * RELATIVE_TOLERANCE
        else:
            planted["stability"]["fri"][i][0] += 10 * FRI_TOLERANCE_M
    report = pinocchio_check(planted, shared_planner().model, max_samples=60, robot=robot)
    assert not report.ok
    assert any(line.startswith(f"pinocchio {what} (at t = ") for line in report.violations)
    times = {f"{plan['t'][i]:.3f}" for i in rows}
    assert all(line.split("at t = ")[1].split(" s)")[0] in times for line in report.violations)


def test_the_command_line_flag(plan, tmp_path, capsys):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan))
    assert main(["check", str(path), "--pinocchio"]) == 0
    out = capsys.readouterr().out
    assert "Pinocchio on" in out and "every limit holds" in out
