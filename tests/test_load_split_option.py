"""``options.load_split``: the double-support forces of a plan come from the split the request
names (the QP of planner.stability, or the source's rule (7.21)-(7.23)), on the same motion."""

from __future__ import annotations

import numpy as np
import pytest

from planner.api import shared_planner

SHIFT = {"kind": "shift", "target": {"hip": {"p": [0.1, 0.0, 1.05], "q": [0, 0, 0, 1]}}, "duration": 1.5}


@pytest.fixture(scope="module")
def plans():
    planner = shared_planner()
    return {split: planner.plan_step({**SHIFT, "options": {"load_split": split}}) for split in ("qp", "source")}


def test_the_split_changes_the_forces_not_the_motion(plans):
    qp, source = plans["qp"], plans["source"]
    assert qp["status"] == source["status"] == "ok" and qp["checks"]["ok"] and source["checks"]["ok"]
    for name in ("hip", "foot1", "foot2"):  # one motion (the second request reuses the solve)
        np.testing.assert_array_equal(np.asarray(qp["platforms"][name]["p"]), np.asarray(source["platforms"][name]["p"]))
    f_qp, f_src = (np.asarray(p["actuators"]["force"]) for p in (qp, source))
    assert np.abs(f_qp - f_src).max() > 1.0  # N: another split of the same load
    # the global FRI depends on the motion alone; the feet's local FRIs on the split
    np.testing.assert_allclose(np.asarray(qp["stability"]["fri"]), np.asarray(source["stability"]["fri"]), atol=1e-6)
    loc = [[np.asarray(p["stability"]["fri_local"][k][0], float) for k in range(len(p["t"]))] for p in (qp, source)]
    assert max(np.abs(a - b).max() for a, b in zip(*loc)) > 1e-3
    print(f"\nmax |force(qp) - force(source)| = {np.abs(f_qp - f_src).max():.1f} N")


def test_an_unknown_split_is_refused():
    from planner.requests import InvalidRequest

    with pytest.raises(InvalidRequest) as err:
        shared_planner().plan_step({**SHIFT, "options": {"load_split": "half"}})
    assert err.value.details["field"] == "options.load_split"
