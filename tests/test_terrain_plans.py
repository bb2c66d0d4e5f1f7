"""Planning on terrain (issue 21): the flat-ground reduction, a curb step through the planner,
the independent checks on it, planted violations, and bad terrain input."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from planner.api import shared_planner
from planner.model import load
from planner.optimization.footholds import on_terrain
from planner.optimization.phases import phases_for
from planner.optimization.planner import nominal_stance
from planner.optimization.transcription import build
from planner.checks import verify
from planner.profiles.check import check_plan
from planner.profiles.pinocchio_check import pinocchio_check
from planner.profiles.readback import trajectory_of
from planner.requests import InvalidRequest
from planner.terrain import Terrain

CURB_Z = 0.10
CURB_STEP = 0.4  # [m]: both feet end wholly on the curb, whose edge is at x = 0.22 m
CURB = {"patches": [{"polygon": [[0.22, -1.5], [0.85, -1.5], [0.85, 1.5], [0.22, 1.5]], "z": CURB_Z}]}
LEVEL = {"patches": [{"polygon": [[-1, -1], [1, -1], [1, 1], [-1, 1]], "z": 0.0},
                     {"polygon": [[1, -1], [3, -1], [3, 1], [1, 1]], "z": 0.0}]}


@pytest.fixture(scope="module")
def planner():
    return shared_planner()


@pytest.fixture(scope="module")
def curb_plan(planner):
    return planner.plan_step({"kind": "straight", "length": CURB_STEP, "terrain": CURB, "rate_hz": 100})


@pytest.mark.parametrize("kind, fields", [("straight", {"length": 0.3}), ("side", {"length": 0.25}),
                                          ("turn", {"angle": 0.4})])
def test_level_patches_give_the_flat_ground_problem_exactly(planner, kind, fields):
    """Level patches at z = 0 reduce every terrain row to the flat ground's: the same NLP, number
    for number (so the same plan, whatever the solver)."""
    steps = planner.steps
    start = nominal_stance(steps.kin)
    flat = phases_for(steps.model, kind, start, **fields)
    level = on_terrain(steps.model, flat, Terrain.from_dict(LEVEL))
    assert level.terrain is not None and level.terrain.is_flat
    a = build(steps.model, steps.knots, flat, steps.options, steps.structures)
    b = build(steps.model, steps.knots, level, steps.options, steps.structures)
    for name in ("p", "lbx", "ubx", "lbg", "ubg", "x0"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_a_curb_step_plans_and_puts_the_feet_and_the_hip_on_it(planner, curb_plan):
    model = planner.model
    assert curb_plan["status"] == "ok"
    assert curb_plan["terrain"]["patches"][0]["z"] == CURB_Z  # echoed
    for foot, leg in zip(("foot1", "foot2"), model.legs):
        end = np.asarray(curb_plan["platforms"][foot]["p"][-1])
        assert end[0] == pytest.approx(CURB_STEP, abs=1e-6)
        assert end[2] == pytest.approx(CURB_Z + leg.sole_offset, abs=1e-6)
    hip = np.asarray(curb_plan["platforms"]["hip"]["p"])
    assert hip[-1, 2] - hip[0, 2] == pytest.approx(CURB_Z, abs=1e-6)  # hip_height above the feet's ground
    # the swinging soles cleared the curb: both feet rose above it while crossing its edge
    for foot in ("foot1", "foot2"):
        p = np.asarray(curb_plan["platforms"][foot]["p"])
        crossing = (p[:, 0] > 0.05) & (p[:, 0] < CURB_STEP)
        assert p[crossing, 2].min() > CURB_Z


def test_the_curb_plan_passes_the_independent_checks_on_its_terrain_only(planner, curb_plan):
    model = planner.model
    res = check_plan(curb_plan, model, planner.kin, planner.idm)
    assert res.ok, res.violations[:3]
    report = pinocchio_check(curb_plan, model, max_samples=60)
    assert report.ok, report.violations
    # on the flat ground it was not planned for, the same motion stands in the air
    flat = copy.deepcopy(curb_plan)
    del flat["terrain"]
    res = check_plan(flat, model, planner.kin, planner.idm)
    assert not res.ok and any("foot_height" in v for v in res.violations)


def _limits(ver) -> set[tuple[str, str]]:
    return {(r.limit, r.where) for r in ver.records}


def test_planted_terrain_violations_are_found(planner, curb_plan):
    terrain = Terrain.from_dict(CURB)
    traj = trajectory_of(curb_plan)
    ver = verify(planner.kin, planner.idm, traj, terrain=terrain)
    assert ver.ok, ver.violations[:3]
    # a standing foot 5 mm into the curb (the last 0.3 s, both feet standing on it)
    sunk = copy.deepcopy(traj)
    rows = traj.t > traj.t[-1] - 0.3
    sunk.pose[rows, 7 + 2] -= 0.005
    assert ("foot_height", "foot1") in _limits(verify(planner.kin, planner.idm, sunk, terrain=terrain))
    # a swing that clips the curb's edge: foot 1 lowered 6 cm while it swings
    low = copy.deepcopy(traj)
    swing = traj.support == "foot2"
    low.pose[swing, 7 + 2] -= 0.06
    assert ("sole_above_ground", "foot1") in _limits(verify(planner.kin, planner.idm, low, terrain=terrain))


@pytest.mark.parametrize("terrain, field", [
    ({"patches": [{"polygon": [[0, 0], [1, 1], [1, 0], [0, 1]], "z": 0.1}]}, "terrain.patches[0].polygon"),
    ({"patches": [{"polygon": [[0, 0], [1, 0], [1, 1]], "z": 0, "normal": [0, 0.2, 0.9]}]}, "terrain.patches[0].normal"),
    ({"patches": [{"polygon": [[0, -1], [1, -1], [1, 1], [0, 1]], "z": 0.0},
                  {"polygon": [[0.5, -1], [2, -1], [2, 1]], "z": 0.2}]}, "terrain.patches[1]"),
    ({"patches": [], "default": "low"}, "terrain.default"),
])
def test_bad_terrain_in_a_request_is_invalid_naming_the_field(planner, terrain, field):
    with pytest.raises(InvalidRequest) as err:
        planner.plan_step({"kind": "straight", "length": 0.3, "terrain": terrain})
    assert err.value.details["field"] == field


def test_a_foothold_across_an_edge_is_invalid_naming_the_step_field(planner):
    with pytest.raises(Exception) as err:
        planner.plan_step({"kind": "straight", "length": 0.3, "terrain": CURB})
    assert err.value.code == "invalid_request" and err.value.details["field"] == "length"
    assert "across an edge" in str(err.value)


def test_a_gait_gives_its_terrain_once():
    from planner.requests import normalize_gait

    model = load()
    other = {"patches": [{"polygon": [[0.3, -1.5], [0.85, -1.5], [0.85, 1.5], [0.3, 1.5]], "z": CURB_Z}]}
    with pytest.raises(InvalidRequest) as err:
        normalize_gait({"terrain": CURB, "steps": [{"kind": "straight", "length": 0.5},
                                                    {"kind": "straight", "length": 0.5, "terrain": other}]}, model)
    assert err.value.details["field"] == "steps[1].terrain"
    # a normalised gait (every step carrying the gait's terrain) normalises to itself
    once = normalize_gait({"terrain": CURB, "steps": [{"kind": "straight", "length": 0.5}] * 2}, model)
    assert all(step["terrain"] == once["terrain"] for step in once["steps"])
    assert normalize_gait(once, model) == once


def test_the_hip_height_is_measured_above_the_start_feet_ground():
    from planner.requests import normalize_step

    model = load()
    start = {"hip": {"p": [0.0, 0.0, 1.17], "q": [0, 0, 0, 1]},
             "foot1": {"p": [0.5, -0.211, CURB_Z + 0.07], "q": [0, 0, 0, 1]},
             "foot2": {"p": [0.5, 0.211, CURB_Z + 0.07], "q": [0, 0, 0, 1]}}
    req = normalize_step({"kind": "straight", "length": 0.2, "terrain": CURB, "start": start}, model)
    assert req["hip_height"] == pytest.approx(1.07)


TILTED = {"patches": [{"polygon": [[-1.0, 0.32], [1.0, 0.32], [1.0, 1.5], [-1.0, 1.5]], "z": 0.0,
                       "normal": [0.0, -float(np.sin(np.radians(10.0))), float(np.cos(np.radians(10.0)))]}]}


@pytest.fixture(scope="module")
def tilted_plan(planner):
    """A side step of foot 2 onto a patch tilted 10 deg about x, then foot 1 beside it: foot 2
    stands on the inclined patch while foot 1 swings."""
    return planner.plan_step({"kind": "side", "length": 0.3, "terrain": TILTED, "rate_hz": 100})


def stance2_rows(plan) -> np.ndarray:
    """The samples of a plan at which foot 2 alone stands."""
    t = np.asarray(plan["t"], float)
    rows = np.zeros(len(t), bool)
    for ph in plan["phases"]:
        if ph["support"] == ["foot2"]:
            rows |= (t > ph["t0"] + 1e-9) & (t < ph["t1"] - 1e-9)
    return rows


def test_a_side_step_onto_a_tilted_patch_adapts_the_foot(planner, tilted_plan):
    from planner.rotations import quat_from_rpy

    assert tilted_plan["status"] == "ok"
    q = np.asarray(tilted_plan["platforms"]["foot2"]["q"][-1])
    roll = np.degrees(2.0 * np.arctan2(q[0], q[3]))  # (a rotation about x only)
    assert roll == pytest.approx(10.0, abs=1e-6)
    assert np.abs(q[1:3]).max() < 1e-9 and quat_from_rpy(np.radians(10.0), 0.0, 0.0) == pytest.approx(q, abs=1e-9)
    # the stance on the inclined patch: the CoP in its sole (margin >= 0), no global FRI while
    # the feet stand on two planes
    stance2 = np.array([ph["support"] == ["foot2"] for ph in tilted_plan["phases"]])
    assert stance2.any()
    margin = np.asarray(tilted_plan["stability"]["margin"], float)
    assert np.nanmin(margin) >= 0.0
    fri = tilted_plan["stability"]["fri"]
    assert fri[-1] is None or fri[-1][0] is None  # both feet down at the end, on two planes
    # each standing foot's margins to its cones (null where it swings): the friction cone and
    # its sole's contact-wrench cone (the yaw moment [N m]), both kept
    for key in ("friction_margin", "yaw_margin"):
        cone = np.array(tilted_plan["stability"][key], dtype=float)
        cop = np.array(tilted_plan["stability"]["cop_margin"], dtype=float)
        assert cone.shape == cop.shape and (np.isnan(cone) == np.isnan(cop)).all()
        assert np.isnan(cone[stance2_rows(tilted_plan), 0]).all() and np.nanmin(cone) >= -1e-6
    res = check_plan(tilted_plan, planner.model, planner.kin, planner.idm)
    assert res.ok, res.violations[:3]


def test_pinocchio_agrees_on_an_inclined_contact(planner, tilted_plan):
    report = pinocchio_check(tilted_plan, planner.model, max_samples=80)
    assert report.ok, report.violations
    assert report.samples > 0 and report.fri < 1e-5


def test_a_cop_pushed_out_of_an_inclined_sole_is_found(planner, tilted_plan):
    terrain = Terrain.from_dict(TILTED)
    traj = trajectory_of(tilted_plan)
    on_tilt = traj.support == "foot2"
    assert on_tilt.any()
    pushed = copy.deepcopy(traj)
    pushed.accel[on_tilt, 1] += 3.0  # the hip thrown sideways: the CoP leaves the sole
    found = _limits(verify(planner.kin, planner.idm, pushed, terrain=terrain))
    assert ("fri_margin", "foot2") in found


@pytest.mark.parametrize("rise", [1.0, -1.0], ids=["up", "down"])
def test_a_walk_up_a_slope_stands_each_foothold_flat_on_it(planner, rise):
    """A ``walk`` on terrain (issue 21): 0.35 m onto a 10 deg slope, rising or falling, that
    begins 0.175 m ahead of the start feet (problems/terrain_walk_slope.toml and
    terrain_walk_down.toml walk 1.4 m on it). Each foot swings onto the slope and ends pitched
    with it; the plan passes ``centaurob check`` on its terrain and fails it on flat ground
    (its feet would stand in the air or in the ground)."""
    slope = rise * np.radians(10.0)
    normal = [-np.sin(slope), 0.0, np.cos(slope)]
    terrain = {"patches": [{"polygon": [[0.175, -1.5], [3.0, -1.5], [3.0, 1.5], [0.175, 1.5]], "z": 0.0,
                            "normal": normal}]}
    plan = planner.plan_gait({"rate_hz": 100, "steps": [{"kind": "walk", "distance": 0.35, "step_length": 0.7,
                                                         "terrain": terrain}]})
    assert plan["status"] == "ok" and plan["checks"]["ok"]
    (echoed,) = plan["terrain"]["patches"]
    assert echoed["polygon"] == terrain["patches"][0]["polygon"] and echoed["normal"] == pytest.approx(normal)
    for foot in ("foot1", "foot2"):
        assert plan["platforms"][foot]["p"][-1][0] == pytest.approx(0.35, abs=1e-6)  # (on the slope)
        qx, qy, qz, qw = plan["platforms"][foot]["q"][-1]
        assert abs(qx) < 1e-6 and abs(qz) < 1e-6
        assert 2.0 * np.arctan2(qy, qw) == pytest.approx(-slope, abs=1e-6)  # pitched with the slope
    assert check_plan(plan, planner.model).ok
    flat = copy.deepcopy(plan)
    flat.pop("terrain")
    assert not check_plan(flat, planner.model).ok


def test_a_step_up_a_fifteen_centimetre_curb(planner):
    """Issue 21's higher curb (problems/terrain_curb_15.toml goes up and down it): a 0.4 m
    step onto a 0.15 m curb whose edge is 0.22 m ahead; the feet end on it, the hip 0.15 m
    higher, each sole above the curb's top while it crosses the edge, and the plan passes
    ``centaurob check`` on its terrain."""
    z = 0.15
    curb = {"patches": [{"polygon": [[0.22, -1.5], [0.85, -1.5], [0.85, 1.5], [0.22, 1.5]], "z": z}]}
    plan = planner.plan_step({"kind": "straight", "length": 0.4, "terrain": curb, "rate_hz": 100})
    assert plan["status"] == "ok" and plan["checks"]["ok"]
    for foot, leg in zip(("foot1", "foot2"), planner.model.legs):
        p = np.asarray(plan["platforms"][foot]["p"])
        assert p[-1, 2] == pytest.approx(z + leg.sole_offset, abs=1e-6)
        front = np.max(np.asarray(leg.sole)[:, 0])
        crossing = (p[:, 0] + front > 0.22) & (p[:, 0] < 0.4 - 1e-6)  # (its sole's front past the edge)
        assert crossing.any() and p[crossing, 2].min() - leg.sole_offset > z - 1e-6  # (above the curb)
    hip = np.asarray(plan["platforms"]["hip"]["p"])
    assert hip[-1, 2] - hip[0, 2] == pytest.approx(z, abs=1e-6)
    assert check_plan(plan, planner.model).ok
