"""The planner keeps a bounded number of NLP structures and warm starts (issue 19 part 6): the
least recently used go first, and a step whose size was dropped plans again, the same."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner.model import load
from planner.optimization.bounded import BoundedDict
from planner.checks import DenseChecker
from planner.optimization.planner import StepPlanner


def test_the_least_recently_used_entry_goes_first():
    d = BoundedDict(3)
    for k in "abc":
        d[k] = k.upper()
    assert d["a"] == "A"  # a read makes it the most recent
    assert d.get("b") == "B" and d.get("z", 0) == 0
    d["d"] = "D"  # c is the least recent now
    assert list(d) == ["a", "b", "d"] and d.dropped == 1
    d["a"] = "A2"
    d["e"] = "E"
    assert list(d) == ["d", "a", "e"] and d.dropped == 2 and "b" not in d
    with pytest.raises(ValueError):
        BoundedDict(0)


def test_a_planner_keeps_a_bounded_number_of_sizes_and_plans_a_dropped_one_again():
    base = load()  # (a model of its own content: its knot functions and structures are not shared)
    model = dataclasses.replace(base, name=base.name + " (bounded-memory test)")
    planner = StepPlanner(model, checker=DenseChecker)
    planner.knots.structures.maxsize = 1
    for d in (planner._warm, planner._warm_problem, planner._checked):
        d.maxsize = 1
    target = {"hip": (np.array([0.08, 0.0, 1.05]), np.zeros(3))}
    first = planner.plan("shift", target=target, duration=1.0)
    planner.plan("shift", target=target, duration=1.4)  # another grid size: the first one's is dropped
    assert len(planner.knots.structures) == 1 and planner.knots.structures.dropped == 1
    assert len(planner._warm) == 1 and len(planner._checked) == 1
    again = planner.plan("shift", target=target, duration=1.0)
    assert again.problem.structure is not first.problem.structure  # built again
    # no warm start of its size was kept: it starts from the last shift mapped onto its grid
    assert first.solver.stats["start"] == "guess" and again.solver.stats["start"] == "retimed"
    assert again.verification.ok
    assert again.solver.objective == pytest.approx(first.solver.objective, rel=1e-3)


def test_shrinking_a_planner_frees_its_structures_and_keeps_its_plans():
    """``shrink(keep)`` (a worker over its memory budget): only the ``keep`` most recent sizes
    stay, nothing else holds the dropped structures (they are freed), and a step planned
    again reaches the same optimum."""
    import gc
    import weakref

    from planner.api import Planner

    base = load()
    model = dataclasses.replace(base, name=base.name + " (shrink test)")
    planner = Planner(model, compiled=False)
    steps = planner.steps
    target = {"hip": [0.08, 0.0, 1.05]}
    shift = {"kind": "shift", "target": {"hip": {"p": target["hip"], "q": [0, 0, 0, 1]}}}
    plans = [planner.plan_step({**shift, "duration": 1.0}), planner.plan_gait({"steps": [{**shift, "duration": 1.4}]})]
    assert all(p["status"] == "ok" for p in plans)
    assert len(steps.structures) == 2 and len(steps._last) == 1 and len(planner._recent) == 1
    refs = [weakref.ref(s) for s in steps.structures.values()]
    planner.shrink(1)
    gc.collect()
    assert len(steps.structures) == 1 and len(steps._warm) <= 1 and len(planner._recent) == 1
    assert refs[0]() is None and refs[1]() is not None  # the older size is gone, the newer kept
    planner.shrink(0)
    gc.collect()
    assert not steps.structures and not steps._warm and not steps._last and not planner._recent
    assert refs[1]() is None
    again = planner.plan_step({**shift, "duration": 1.0})
    assert again["checks"]["ok"]
    assert again["solver"]["objective"] == pytest.approx(plans[0]["solver"]["objective"], rel=1e-3)
