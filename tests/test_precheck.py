"""The reachability pre-check (planner.optimization.reachability): requests that no motion can
meet are answered ``infeasible`` in milliseconds, naming the limit and the limb or foot; the
requests the planner plans (the shipped problems, the suite's usual steps) all pass it."""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
import pytest

from planner.api import request_target, shared_planner
from planner.errors import PlannerError
from planner.optimization.footholds import on_terrain
from planner.optimization.phases import phases_for
from planner.optimization.reachability import PrecheckFailed, precheck
from planner.optimization.stances import stance_of
from planner.profiles.problem import load_problem, shipped_problems
from planner.requests import hip_height_range, normalize_gait, normalize_step
from planner.terrain import Terrain
from planner.trajectory.poses import state_from_request
from service.config import ServiceConfig

Q0 = [0.0, 0.0, 0.0, 1.0]


@pytest.fixture(scope="module")
def planner(model):
    return shared_planner(model)


def _check(planner, req: dict, stance=None):
    """The pre-check of one normalised step as Planner.plan_step runs it; returns its phases."""
    stance = stance if stance is not None else stance_of(state_from_request(req["start"]).c)
    terrain = Terrain.from_dict(req["terrain"]) if req.get("terrain") else None
    step_plan = None
    if terrain is not None and req["kind"] != "walk":  # (footholds on the ground, as plan_step puts them)
        step_plan = on_terrain(planner.model, phases_for(
            planner.model, req["kind"], stance, length=req.get("length"), angle=req.get("angle"),
            target=request_target(req["kind"], req.get("target")), duration=req.get("duration"),
            hip_height=req.get("hip_height"), lead_foot=req.get("lead_foot"),
            turn_segment_max=planner.steps.turn_segment_max), terrain)
    return precheck(planner.kin, req["kind"], stance, length=req.get("length"), angle=req.get("angle"),
                    target=request_target(req["kind"], req.get("target")), duration=req.get("duration"),
                    hip_height=req.get("hip_height"), lead_foot=req.get("lead_foot"),
                    turn_segment_max=planner.steps.turn_segment_max, rate_hz=req["rate_hz"],
                    distance=req.get("distance"), lateral=req.get("lateral"), step_length=req.get("step_length"),
                    step_plan=step_plan, terrain=terrain)


def _usual(model) -> list[dict]:
    lo, hi = hip_height_range(model)
    swing2 = lambda dx, dz=0.0, q=Q0: {"kind": "swing", "target": {"foot": 2, "pose": {"p": [dx, 0.211, 0.07 + dz], "q": q}}}
    yaw10 = [0.0, 0.0, math.sin(math.radians(5.0)), math.cos(math.radians(5.0))]
    out = [{"kind": "straight", "length": L} for L in (0.25, 0.3, 0.4, 0.5, 0.7, -0.3, -0.7)]
    out += [{"kind": "straight", "length": 0.3, "duration": 3.5}, {"kind": "straight", "length": 0.25, "duration": 3.0},
            {"kind": "straight", "length": 0.3, "lead_foot": 2}, {"kind": "straight", "length": 0.3, "hip_height": lo + 0.01},
            {"kind": "straight", "length": 0.3, "hip_height": hi - 0.01}]
    out += [{"kind": "side", "length": L} for L in (0.1, 0.2, 0.3, 0.5, -0.3, -0.5)]
    out += [{"kind": "side", "length": 0.1, "duration": 1.0}, {"kind": "side", "length": 0.2, "duration": 1.5},
            {"kind": "side", "length": 0.3, "duration": 20.0}]
    out += [{"kind": "turn", "angle": a} for a in (0.4363, 0.5, -0.5, math.radians(25.0), math.pi / 2, -math.pi / 2, math.pi)]
    out += [{"kind": "turn", "angle": 0.5, "duration": 6.0}, {"kind": "turn", "angle": math.pi / 2, "duration": 20.0}]
    out += [swing2(0.05), swing2(0.05, 0.05), swing2(-0.05, 0.03), swing2(0.0, 0.08, yaw10), swing2(0.1, 0.0)]
    out += [{"kind": "swing", "target": {"foot": 1, "pose": {"p": [0.05, -0.211, 0.12], "q": Q0}}, "duration": 3.0}]
    out += [{"kind": "shift", "target": {"hip": {"p": [0.1, 0.0, 1.05], "q": Q0}}, "duration": 1.5},
            {"kind": "shift", "target": {"hip": {"p": [0.0, 0.09, 1.07], "q": Q0}}},
            {"kind": "stand", "target": {"hip": {"p": [0.0, 0.0, 1.05], "q": Q0}}},
            {"kind": "stand", "target": {"hip": {"p": [0.0, 0.0, lo + 0.01], "q": Q0}}},
            {"kind": "custom", "target": {"phases": [{"name": "sway", "support": "both", "duration": 1.0,
                                                      "hip_pose": {"p": [0.03, 0.0, 1.07], "q": Q0}}]}}]
    return out


def test_the_usual_requests_pass_the_precheck(planner, model):
    for request in _usual(model):
        req = normalize_step(request, model)
        try:
            _check(planner, req)
        except PrecheckFailed as exc:  # pragma: no cover - the failure message is the point
            pytest.fail(f"{request} refused: {exc.message}")


@pytest.mark.parametrize("name", shipped_problems())
def test_the_shipped_problems_pass_the_precheck(planner, model, name):
    """Every step of every shipped problem, each from the previous step's goal stance."""
    _, payload = load_problem(name)
    gait = normalize_gait(payload, model)
    stance = None
    for i, req in enumerate(gait["steps"]):
        try:
            plan = _check(planner, req, stance)
        except PrecheckFailed as exc:  # pragma: no cover
            pytest.fail(f"{name} steps[{i}] refused: {exc.message}")
        stance = plan.goal


def _far_swing(dx: float) -> dict:
    return {"kind": "swing", "target": {"foot": 2, "pose": {"p": [dx, 0.211, 0.07], "q": Q0}}}


IMPOSSIBLE = {
    "straight 3 m": ({"kind": "straight", "length": 3.0}, "length", "foot1", "beyond the legs' reach"),
    "straight -3 m": ({"kind": "straight", "length": -3.0}, "length", "foot1", "beyond the legs' reach"),
    "side 3 m": ({"kind": "side", "length": 3.0}, "length", "foot2", "beyond the legs' reach"),
    "swing 5 m": (_far_swing(5.0), "length", "foot2", "beyond the legs' reach"),
    "swing 3 m up": ({"kind": "swing", "target": {"foot": 1, "pose": {"p": [0.0, -0.211, 3.2], "q": Q0}}},
                     "length", "foot1", "beyond the legs' reach"),
    "swing into the ground": ({"kind": "swing", "target": {"foot": 1, "pose": {"p": [0.0, -0.211, -0.2], "q": Q0}}},
                              "sole_above_ground", "foot1", "below the ground"),
    "turn 90 deg in 2 s": ({"kind": "turn", "angle": math.pi / 2, "duration": 2.0}, "hip_yaw_rate", "hip",
                           "hip_yaw_rate_max"),
    "shift 0.5 m": ({"kind": "shift", "target": {"hip": {"p": [0.5, 0.0, 1.07], "q": Q0}}}, "length", None,
                    "length_max"),
}


@pytest.mark.parametrize("name", list(IMPOSSIBLE))
def test_impossible_requests_are_infeasible_at_once_naming_limit_and_limb(planner, model, name):
    request, limit, platform, words = IMPOSSIBLE[name]
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        with pytest.raises(PlannerError) as err:
            planner.plan_step(request)
        times.append(time.perf_counter() - t0)
    exc = err.value
    assert exc.code == "infeasible" and isinstance(exc, PrecheckFailed), exc.message
    d = exc.details
    assert d["limit"] == limit and d["precheck"] is True and words in exc.message
    assert exc.message.startswith("infeasible: ")
    if platform is not None:
        assert d["platform"] == platform
        assert platform in exc.message or platform.replace("foot", "foot ") in exc.message
    if limit == "length":
        assert d["limb"] in exc.message and d["value"] != d["bound"]
    assert "time" in d and d["bound"] is not None
    assert statistics.median(times) < 0.1, times


def test_the_precheck_itself_takes_milliseconds(planner, model):
    req = normalize_step({"kind": "straight", "length": 3.0}, model)
    _check(planner, normalize_step({"kind": "straight", "length": 0.3}, model))  # (warm)
    times = []
    for _ in range(7):
        t0 = time.perf_counter()
        with pytest.raises(PrecheckFailed):
            _check(planner, req)
        times.append(time.perf_counter() - t0)
    assert statistics.median(times) < 0.02, times


def test_the_reach_bound_is_the_models(planner, model):
    """The straight-step bound follows length_max: 2 x length_max + the hip joints' spacing."""
    req = normalize_step({"kind": "straight", "length": 3.0}, model)
    with pytest.raises(PrecheckFailed) as err:
        _check(planner, req)
    d = err.value.details
    assert d["bound"] > 2 * model.actuator.length_max
    assert d["bound"] < 2 * model.actuator.length_max + 2 * max(np.linalg.norm(leg.hip_joints_in_hip, axis=1).max()
                                                                for leg in model.legs)
    assert f"length_max {model.actuator.length_max:g} m" in err.value.message


def test_a_hip_height_outside_the_range_is_refused_at_once_and_named(planner, model):
    lo, hi = hip_height_range(model)
    for h in (lo - 0.05, hi + 0.05):
        t0 = time.perf_counter()
        with pytest.raises(PlannerError) as err:
            planner.plan_step({"kind": "straight", "length": 0.3, "hip_height": h})
        assert time.perf_counter() - t0 < 0.1
        assert err.value.code == "invalid_request" and err.value.details["field"] == "hip_height"
        assert err.value.details["bound"] in (lo, hi) and "the heights the legs can reach" in err.value.message


def test_the_service_default_time_limit_is_what_an_operator_waits_for():
    assert ServiceConfig().time_limit_s <= 30.0


def test_the_yaw_rate_test_needs_dense_samples(planner, model):
    """At a sparse output rate the dense check could miss a yaw rate between its samples: the
    pre-check leaves such a turn to the optimizer."""
    fast = {"kind": "turn", "angle": math.pi / 2, "duration": 2.0}
    with pytest.raises(PrecheckFailed):
        _check(planner, normalize_step(fast, model))
    _check(planner, normalize_step({**fast, "rate_hz": 10}, model))
