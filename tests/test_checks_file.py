"""``centaurob check`` (planner.profiles.check.check_plan) on a real plan file: the support is
taken from the motion, not the file's phases, and a file too coarse to show its motion fails
unless a coarse check is asked for."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner.api import shared_planner
from planner.profiles.check import FINE_RATE_MIN_HZ, check_plan

STEP = {"kind": "straight", "length": 0.3}


@pytest.fixture(scope="module")
def plan():
    planner = shared_planner()
    timeline, g = planner.gait_timeline({"steps": [STEP]})
    return planner, planner.record(timeline, g)


def _copy(plan: dict) -> dict:
    return json.loads(json.dumps(plan))


def test_a_real_plan_passes(plan):
    planner, p = plan
    res = check_plan(p, planner.kin.model, kin=planner.kin, idm=planner.idm)
    assert res.ok, res.violations[:5]


def test_a_swing_relabelled_as_double_support_names_the_foot_and_time(plan):
    planner, p = plan
    bad = _copy(p)
    k = next(i for i, ph in enumerate(bad["phases"]) if ph["support"] == ["foot1"])  # foot 2 swings
    bad["phases"][k]["support"] = ["foot1", "foot2"]
    t0 = bad["phases"][k]["t0"]
    res = check_plan(bad, planner.kin.model, kin=planner.kin, idm=planner.idm)
    assert not res.ok
    first = next(line for line in res.violations if "(foot2)" in line and line.startswith("foot_"))
    t = float(first.split("t = ")[1].split(" s")[0])
    assert t0 <= t <= t0 + 0.02, first  # the first samples where the swinging foot moves


def test_a_file_below_100_hz_fails_unless_a_coarse_check_is_asked_for(plan):
    planner, p = plan
    coarse = _copy(p)
    keep = np.arange(0, len(p["t"]), 4)  # 200 Hz -> 50 Hz
    coarse["rate_hz"] = p["rate_hz"] / 4

    def thin(node, depth=0):
        if isinstance(node, dict):
            return {k: thin(v, depth + 1) for k, v in node.items()}
        if isinstance(node, list) and len(node) == len(p["t"]):
            return [node[i] for i in keep]
        return node

    for key in ("t", "platforms", "actuators", "stability"):
        coarse[key] = thin(p[key]) if key != "actuators" else {
            k: (v if k == "names" else [v[i] for i in keep]) for k, v in p["actuators"].items()}
    assert coarse["rate_hz"] < FINE_RATE_MIN_HZ
    res = check_plan(coarse, planner.kin.model, kin=planner.kin, idm=planner.idm)
    assert not res.ok and any("below 100 Hz" in line for line in res.violations)
    res = check_plan(coarse, planner.kin.model, kin=planner.kin, idm=planner.idm, coarse=True)
    assert res.ok, res.violations[:5]
    assert any("below 100 Hz" in w for w in res.warnings)


def test_a_broken_clock_is_named(plan):
    planner, p = plan
    bad = _copy(p)
    k = 40
    bad["t"][k] += 1e-3  # one sample 1 ms late
    res = check_plan(bad, planner.kin.model, kin=planner.kin, idm=planner.idm)
    assert not res.ok and any(line.startswith(f"t[{k}] = ") for line in res.violations), res.violations[:3]
