"""The ``walk`` step kind: straight walking with the feet passing each other (7.5.1, Table 7.2),
side walking (7.5.2, Table 7.3), turning in segments (7.5.3), planned in windows stitched
while the hip moves; its requests, problem files, the plan check and the service.

Plans are made on CasADi's VM (as the whole suite); the straight walk is 0.8 m in four swings,
enough for two windows, so that the stitching between windows is exercised.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from planner.api import shared_planner
from planner.optimization.phases import walk_phases
from planner.optimization.planner import nominal_stance
from planner.optimization.walk import default_step_length, walk_parts, walk_reach, windows
from planner.profiles.problem import load_problem
from planner.requests import InvalidRequest, normalize_gait, normalize_step


@pytest.fixture(scope="module")
def planner():
    return shared_planner()


@pytest.fixture(scope="module")
def straight(planner):
    return planner.plan_step({"kind": "walk", "distance": 0.8, "step_length": 0.55, "rate_hz": 100})


def _foot_x(plan, foot: int) -> np.ndarray:
    return np.asarray(plan["platforms"][f"foot{foot}"]["p"])[:, 0]


def _hip_speed_at(plan, t: float) -> float:
    times = np.asarray(plan["t"])
    v = np.asarray(plan["platforms"]["hip"]["v"])[:, :2]
    k = int(np.argmin(np.abs(times - t)))
    return float(np.linalg.norm(v[k]))


# ------------------------------------------------------------------ the phase sequences


def test_straight_sequence_passes_and_ends_side_by_side(model):
    start = nominal_stance(shared_planner().kin)
    d = 0.6
    plan = walk_phases(model, start, distance=3.0, step_length=d)
    feet = {f: np.asarray(start.foot(f)[0], float) for f in (1, 2)}
    moves, passes = [], 0
    for ph in plan.phases:
        if ph.swing_foot is None:
            continue
        f = ph.swing_foot
        other = feet[3 - f][0]
        before, after = feet[f][0], ph.foot_end[0][0]
        passes += before < other - 1e-9 and after > other + 1e-9  # leaps past the stance foot
        moves.append(after - before)
        feet[f] = np.asarray(ph.foot_end[0], float)
    assert max(moves) <= d + 1e-9 and min(moves) > 0.0
    assert passes >= len(moves) - 2  # every swing but the first and the last passes
    assert plan.phases[1].swing_foot == 1  # the small foot leads (7.5.1)
    assert abs(feet[1][0] - feet[2][0]) < 1e-9 and abs(feet[1][0] - 3.0) < 1e-9
    assert plan.phases[-1].hip_end is not None and abs(plan.phases[-1].hip_end[0][0] - 3.0) < 1e-9


def test_side_sequence_never_passes(model):
    start = nominal_stance(shared_planner().kin)
    plan = walk_phases(model, start, lateral=1.5, step_length=0.4)
    feet = {f: np.asarray(start.foot(f)[0], float) for f in (1, 2)}
    assert plan.phases[1].swing_foot == 2  # the foot on the moving side first (Table 7.3)
    for ph in plan.phases:
        if ph.swing_foot is not None:
            step = np.asarray(ph.foot_end[0]) - feet[ph.swing_foot]
            assert 0.0 < step[1] <= 0.4 + 1e-9 and abs(step[0]) < 1e-12
            feet[ph.swing_foot] = np.asarray(ph.foot_end[0], float)
            assert feet[2][1] > feet[1][1]  # foot 2 stays on the left
    assert abs(feet[2][1] - start.foot2[0][1] - 1.5) < 1e-9


def test_windows_cover_the_part_once(model):
    start = nominal_stance(shared_planner().kin)
    plan = walk_phases(model, start, distance=3.0, step_length=0.6)
    cuts = windows(plan)
    kept = [i for first, _, keep in cuts for i in range(first, keep)]
    assert kept == list(range(len(plan.phases)))
    for first, last, keep in cuts[:-1]:
        assert plan.phases[keep].support != "both"  # cut at a lift-off: both feet stand there
        assert first < keep <= last
    assert cuts[-1][1] == len(plan.phases) - 1


def test_default_step_length_comes_from_the_reach(model):
    reach = walk_reach(model)
    step = default_step_length(model)
    assert 0.0 < step["x"] <= 2.0 * reach["x"] and 0.0 < step["y"] <= reach["y"]
    lower = walk_reach(model, hip_height=model.nominal_hip_height - 0.05)
    assert lower["x"] != reach["x"]  # (the reach depends on the hip's height)
    # lower, the sideways default stays the nominal height's (the lengths would allow more)
    low_step = default_step_length(model, hip_height=model.nominal_hip_height - 0.05)
    assert lower["y"] > reach["y"] and low_step["y"] == step["y"] and low_step["x"] >= step["x"]
    assert default_step_length(model, hip_height=model.nominal_hip_height + 0.03)["y"] <= step["y"]


def test_walk_parts_side_part_leads_with_its_moving_side(model):
    start = nominal_stance(shared_planner().kin)
    parts = walk_parts(model, start, distance=0.6, lateral=0.3, lead_foot=1)
    assert [p.phases[1].swing_foot for p in parts] == [1, 2]
    assert np.allclose(parts[1].goal.hip[0][:2], [0.6, 0.3])


def test_walk_parts_turn_after_walking(model):
    start = nominal_stance(shared_planner().kin)
    parts = walk_parts(model, start, distance=0.5, angle=0.5, turn_segment_max=0.45)
    assert [p.kind for p in parts] == ["walk", "turn"]
    assert abs(parts[1].goal.hip[1][2] - 0.5) < 1e-12
    assert np.allclose(parts[1].start.hip[0][:2], parts[0].goal.hip[0][:2])


# ------------------------------------------------------------------ planned walks


def test_feet_pass_each_other_in_a_straight_walk(straight):
    assert straight["checks"]["ok"] is True
    gap = _foot_x(straight, 1) - _foot_x(straight, 2)
    signs = np.sign(gap[np.abs(gap) > 0.05])
    assert np.count_nonzero(np.diff(signs)) >= 2  # the foot order along x swaps, and back


def test_hip_moves_at_every_interior_phase_boundary(straight):
    phases = straight["phases"]
    assert len(phases) == 9  # weight shift, 4 swings, 3 hip shifts between them, centring
    for ph in phases[1:]:
        assert _hip_speed_at(straight, ph["t0"]) > 0.01, ph["name"]


def test_rest_at_both_ends_feet_side_by_side(straight):
    for name in ("hip", "foot1", "foot2"):
        v = np.asarray(straight["platforms"][name]["v"])
        assert np.abs(v[0]).max() < 1e-6 and np.abs(v[-1]).max() < 1e-6, name
    x1, x2 = _foot_x(straight, 1)[-1], _foot_x(straight, 2)[-1]
    assert abs(x1 - x2) < 1e-6 and abs(x1 - 0.8) < 1e-6
    hip = np.asarray(straight["platforms"]["hip"]["p"])[-1]
    assert abs(hip[0] - 0.8) < 1e-6


def test_side_walk_plans_without_passing(planner):
    plan = planner.plan_step({"kind": "walk", "lateral": 0.3, "rate_hz": 100})
    assert plan["checks"]["ok"] is True
    y1 = np.asarray(plan["platforms"]["foot1"]["p"])[:, 1]
    y2 = np.asarray(plan["platforms"]["foot2"]["p"])[:, 1]
    assert np.all(y2 > y1)
    assert abs((y1[-1] + y2[-1]) / 2 - 0.3) < 1e-6
    for ph in plan["phases"][1:]:
        assert _hip_speed_at(plan, ph["t0"]) > 0.005, ph["name"]


def test_turn_walk_plans_and_passes_the_check(planner):
    plan = planner.plan_step({"kind": "walk", "angle": 0.3, "rate_hz": 100})
    assert plan["checks"]["ok"] is True
    q = np.asarray(plan["platforms"]["hip"]["q"])[-1]  # x, y, z, w
    yaw = 2.0 * math.atan2(q[2], q[3])
    assert abs(yaw - 0.3) < 1e-4


def test_walk_round_trip_through_centaurob_check(straight, tmp_path):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(straight))
    out = subprocess.run([sys.executable, "-m", "planner.cli", "check", str(path)], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert straight["request"]["kind"] == "walk" and straight["request"]["distance"] == 0.8


# ------------------------------------------------------------------ requests


@pytest.mark.parametrize("request_, field", [
    ({"kind": "walk", "distance": 1.0, "step_length": -0.3}, "step_length"),
    ({"kind": "walk", "distance": 1.0, "step_length": 0.0}, "step_length"),
    ({"kind": "walk", "distance": 1.0, "length": 1.0}, "length"),
    ({"kind": "walk", "distance": float("nan")}, "distance"),
    ({"kind": "walk", "lateral": float("inf")}, "lateral"),
    ({"kind": "walk", "angle": "half"}, "angle"),
    ({"kind": "walk"}, "distance"),
    ({"kind": "walk", "distance": 0.0, "lateral": 0.0, "angle": 0.0}, "distance"),
    ({"kind": "walk", "distance": 1.0, "target": {"hip": {}}}, "target"),
])
def test_bad_walk_requests_name_the_field(model, request_, field):
    with pytest.raises(InvalidRequest) as err:
        normalize_step(request_, model)
    assert err.value.code == "invalid_request" and err.value.details["field"] == field


def test_walk_request_defaults(model):
    req = normalize_step({"kind": "walk", "distance": -2.0}, model)
    assert req["lateral"] == 0.0 and req["angle"] == 0.0 and req["lead_foot"] == 1
    assert req["step_length"] == default_step_length(model)["x"]
    side = normalize_step({"kind": "walk", "lateral": -1.0}, model)
    assert side["lead_foot"] == 1 and side["step_length"] == default_step_length(model)["y"]
    assert normalize_step(req, model) == req  # normalising again changes nothing


@pytest.mark.parametrize("name", ["walk_3m", "walk_side", "walk_turn"])
def test_walk_problem_files_validate(model, name):
    _, gait = load_problem(name)
    g = normalize_gait(gait, model)
    assert [s["kind"] for s in g["steps"]] == ["walk"]


def test_the_service_accepts_walk_requests():
    from service.client import ServiceError
    from service.testing import ServiceProcess

    svc = ServiceProcess("--planner", "service.testing:EchoPlanner", "--workers", "1", "--queue", "2")
    try:
        svc.wait_until("ok", timeout=60)
        with svc.client() as c:
            plan = c.step({"kind": "walk", "distance": 3.0, "id": "w"})
            assert plan["status"] == "ok" and plan["request"]["kind"] == "walk"
            assert plan["request"]["step_length"] > 0.0
            with pytest.raises(ServiceError) as err:
                c.step({"kind": "walk", "distance": 1.0, "step_length": -1.0})
            assert err.value.code == "invalid_request" and err.value.details["field"] == "step_length"
    finally:
        svc.stop()


def test_request_step_flags_build_a_walk_request(model):
    import argparse

    from service import cli

    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["request", "step", "--kind", "walk", "--distance", "3", "--lateral", "-0.5",
                              "--angle", "0.2", "--step-length", "0.5"])
    req = cli._step_payload(args)
    assert req == {"kind": "walk", "distance": 3.0, "lateral": -0.5, "angle": 0.2, "step_length": 0.5}
    assert normalize_step(req, model)["step_length"] == 0.5


def test_a_walk_part_that_fails_its_check_is_planned_again_slower(planner, monkeypatch):
    """A walk's windows are planned unchecked; the stitched part is checked on the plan's
    grid, and a yaw moment past the sole's cone (no OCP row bounds it) is answered by planning
    the part again with its phases 15 % longer. Planted: the check fails the first part."""
    from dataclasses import replace

    import planner.optimization.walk as walk
    from planner.trajectory.verification import CheckViolation

    steps = planner.steps
    real_plan, real_check = walk._plan_part, steps.check
    planned, checked, segs = [], [], []

    def plan_part(steps_, part_, opt, **kw):
        planned.append((part_.duration, kw["timed"]))
        if not segs:  # (the same path again: what is tested is the loop around it)
            segs.append(real_plan(steps_, part_, opt, **kw))
        return segs[0]

    def check(traj, **kw):
        ver = real_check(traj, **kw)
        if not checked:  # (the first part breaks the yaw cone on its stance sole)
            broken = CheckViolation("yaw_torque", "foot1", 1.0, 21.0, 20.0)
            ver = replace(ver, ok=False, violations=[str(broken)], first=broken, records=[broken])
        checked.append(ver)
        return ver

    monkeypatch.setattr(walk, "_plan_part", plan_part)
    monkeypatch.setattr(steps, "check", check)
    plan = planner.plan_step({"kind": "walk", "distance": 0.8, "step_length": 0.55, "rate_hz": 100})
    assert plan["checks"]["ok"] and len(planned) == 2 and len(checked) == 2 and checked[1].ok
    assert planned[1][0] == pytest.approx(walk.WALK_STRETCH * planned[0][0])
    # a part of a given duration keeps its timing: a limit only slowing down answers is left
    # to the plan's final check to report (one plan, one check)
    planned.clear(), checked.clear()
    part = walk_parts(planner.model, nominal_stance(planner.kin), distance=0.8, step_length=0.55)[0]
    seg = walk.plan_walk_part(steps, part, check_hz=1000.0, timed=True)
    assert len(planned) == 1 and planned[0][1] and len(checked) == 1 and not seg.checked[1].ok


def test_pinocchio_agrees_with_a_planned_walk(planner, straight):
    """The independent Pinocchio model on the whole 0.8 m walk (forces, FRI, forward dynamics)."""
    from test_pinocchio_plans import agrees

    agrees(straight, planner.model, samples=60)
