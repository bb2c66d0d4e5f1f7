"""Random gaits within the request envelope (planner.analysis.random_gaits; issue 19).

The generator is checked on many draws (cheap); a few of its gaits are planned here, each of
which must plan and pass, or be refused naming a limit the request breaks. The benchmark
(benchmarks/bench_random_gaits.py) plans hundreds.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.analysis.random_gaits import KINDS, RANGES, plan_random_gaits, random_gait
from planner.api import shared_planner
from planner.requests import normalize_gait


def test_the_generator_is_seeded_and_stays_in_its_envelope(model):
    a = [random_gait(np.random.default_rng(7)) for _ in range(3)]
    b = [random_gait(np.random.default_rng(7)) for _ in range(3)]
    assert a == b
    rng = np.random.default_rng(0)
    kinds = set()
    for _ in range(300):
        gait = random_gait(rng)
        assert 1 <= len(gait["steps"]) <= 5 and 50 <= gait["rate_hz"] <= 1000
        for i, step in enumerate(gait["steps"]):
            kinds.add(step["kind"])
            if step["kind"] in ("straight", "side"):
                lo, hi = RANGES[step["kind"]]
                assert lo <= abs(step["length"]) <= hi
            if step["kind"] == "swing":
                assert i == len(gait["steps"]) - 1  # (a raised foot ends the gait)
        normalize_gait(gait, model)  # every drawn gait is a valid request (raises otherwise)
    assert kinds == set(KINDS)


def test_the_swing_target_is_near_the_foot_where_the_robot_stands():
    """After a turn the target lies near the turned foot, not near where the foot started."""
    rng = np.random.default_rng(3)
    for _ in range(400):
        gait = random_gait(rng)
        kinds = [s["kind"] for s in gait["steps"]]
        if kinds[:2] == ["turn", "swing"]:
            angle = gait["steps"][0]["angle"]
            foot = gait["steps"][1]["target"]["foot"]
            y = -0.211 if foot == 1 else 0.211
            turned = np.array([-np.sin(angle) * y, np.cos(angle) * y])
            p = np.asarray(gait["steps"][1]["target"]["pose"]["p"][:2])
            assert np.linalg.norm(p - turned) <= 0.3
            return
    pytest.fail("no turn followed by a swing drawn")


def test_random_gaits_plan_or_name_the_limit():
    outcomes = plan_random_gaits(shared_planner(), 2, seed=11)
    for o in outcomes:
        assert o.verdict in ("ok", "infeasible"), (o.verdict, o.message, o.gait)
        if o.verdict == "infeasible":
            assert o.details.get("limit"), o.message
    print("\n" + "\n".join(f"{o.verdict} in {o.wall_s:.1f} s: {[s['kind'] for s in o.gait['steps']]}" for o in outcomes))
