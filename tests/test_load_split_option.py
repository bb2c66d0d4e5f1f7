"""``options.load_split``: the double-support forces of a plan come from the split the request
names (the QP of planner.stability, or the source's rule (7.21)-(7.23)), on the same motion.

The dense check verifies the contacts of both splits (issue 19): the source's rule measures the
distances of (7.21) along x, so with the feet side by side it gives the whole load to one foot,
whose local FRI then lies outside its sole; a request for it is answered ``infeasible``."""

from __future__ import annotations

import numpy as np
import pytest

from planner.api import shared_planner

SHIFT = {"kind": "shift", "target": {"hip": {"p": [0.1, 0.0, 1.05], "q": [0, 0, 0, 1]}}, "duration": 1.5}


@pytest.fixture(scope="module")
def plans():
    from planner.checks import verify

    planner = shared_planner()
    timeline, _ = planner.gait_timeline({"steps": [SHIFT]})
    traj = timeline.sample(200.0)
    return {"plan": planner.plan_step({**SHIFT, "options": {"load_split": "qp"}}),
            **{split: verify(planner.kin, planner.idm, traj, load_split=split) for split in ("qp", "source")}}


def test_the_split_changes_the_forces_not_the_motion(plans):
    qp, source = plans["qp"], plans["source"]
    assert plans["plan"]["status"] == "ok" and plans["plan"]["checks"]["ok"] and qp.ok
    # (the plan and this timeline are two solves of one step, equal to the solver's tolerance)
    np.testing.assert_allclose(np.asarray(plans["plan"]["actuators"]["force"]), qp.force, atol=1e-3)
    f_qp, f_src = qp.force, source.force
    assert np.abs(f_qp - f_src).max() > 1.0  # N: another split of the same load
    # the global FRI depends on the motion alone; the feet's local FRIs on the split
    np.testing.assert_allclose(qp.fri, source.fri, atol=1e-6)
    loc = [np.array([p[0] for p in v.fri_local], float) for v in (qp, source)]
    assert np.abs(loc[0] - loc[1]).max() > 1e-3
    print(f"\nmax |force(qp) - force(source)| = {np.abs(f_qp - f_src).max():.1f} N")


def test_the_source_split_is_refused_where_a_local_fri_leaves_its_sole(plans):
    """At rest with the feet side by side the source's rule loads one foot alone: the other's
    local FRI is outside its sole, and the plan is refused naming the limit, foot and time."""
    from planner.errors import PlannerError

    first = plans["source"].first
    assert first.limit == "fri_margin" and first.platform in ("foot1", "foot2") and first.time == 0.0
    with pytest.raises(PlannerError) as err:
        shared_planner().plan_step({**SHIFT, "options": {"load_split": "source"}})
    assert err.value.code == "infeasible"
    assert err.value.details["limit"] == "fri_margin" and err.value.details["platform"] == first.platform


def test_an_unknown_split_is_refused():
    from planner.requests import InvalidRequest

    with pytest.raises(InvalidRequest) as err:
        shared_planner().plan_step({**SHIFT, "options": {"load_split": "half"}})
    assert err.value.details["field"] == "options.load_split"
