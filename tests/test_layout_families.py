"""The step NLP's layout and constraint families (issue 20): every variable and parameter has
one named place, each family's bounds match its rows one for one, and each tightens the
margins of the dense-check limits it answers for."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from planner.model import load
from planner.optimization.families import families
from planner.optimization.layout import KNOT_BLOCKS, WEIGHTS, ParameterLayout, VariableLayout
from planner.optimization.phases import phases_for
from planner.checks import DenseChecker
from planner.optimization.planner import StepPlanner, nominal_stance
from planner.optimization.transcription import build


@pytest.mark.parametrize("n_int", [3, 17])
def test_the_blocks_partition_the_decision_vector(n_int):
    layout = VariableLayout(n_int)
    every = np.concatenate([layout.indices(b).ravel() for b in (*KNOT_BLOCKS, "jerk", "r")])
    assert np.array_equal(np.sort(every), np.arange(layout.n_w))
    assert layout.indices("x").shape == (n_int + 1, 54) and layout.indices("jerk").shape == (n_int, 18)
    rng = np.random.default_rng(n_int)
    w = rng.normal(size=layout.n_w)
    blocks = layout.unpack(w)
    assert np.array_equal(layout.pack(**blocks), w)
    sym = ca.MX.sym("w", layout.n_w)
    symbols = layout.symbols(sym)  # the symbolic blocks gather what unpack returns, one column a knot
    got = ca.Function("f", [sym], [symbols[b] for b in (*KNOT_BLOCKS, "jerk")])(w)
    for b, value in zip((*KNOT_BLOCKS, "jerk"), got):
        assert np.array_equal(np.asarray(value).T, blocks[b]), b


def test_the_parameters_have_their_names():
    layout = ParameterLayout(5, 40)
    rng = np.random.default_rng(1)
    h, contact, height = rng.uniform(0.05, 0.2, 5), rng.normal(size=(6, 40)), rng.uniform(1.0, 1.1, 6)
    weights = {name: float(i + 1) for i, name in enumerate(WEIGHTS)}
    p = layout.pack(h, contact, height, weights)
    assert len(p) == layout.n_p
    sym = ca.MX.sym("p", layout.n_p)
    named = layout.symbols(sym)
    got = ca.Function("f", [sym], [named["h"], named["contact"], named["hip_height"], *[named[k] for k in WEIGHTS]])(p)
    assert np.array_equal(np.asarray(got[0]).ravel(), h) and np.array_equal(np.asarray(got[1]).T, contact)
    assert np.array_equal(np.asarray(got[2]).ravel(), height)
    assert [float(v) for v in got[3:]] == [weights[k] for k in WEIGHTS]


@pytest.fixture(scope="module")
def planner():
    return StepPlanner(load(), checker=DenseChecker)


@pytest.mark.parametrize("kind, fields", [("side", {"length": 0.25}), ("turn", {"angle": 0.4})])
def test_each_familys_bounds_match_its_rows(planner, kind, fields):
    plan = phases_for(planner.model, kind, nominal_stance(planner.kin), **fields)
    opt = dataclasses.replace(planner.options, midpoints="all", leg_separation=0.03)
    problem = build(planner.model, planner.knots, plan, opt, {})
    s = problem.structure
    assert [f.name for f in s.families] == ["gaps", "dynamics", "contacts", "kinematics", "separation", "pyramids",
                                            "jerk"]
    at = 0
    owner = {}
    for family in s.families:
        lo, hi = family.bounds(problem.index["step"])
        assert len(lo) == len(hi)
        rows = slice(at, at + len(lo))
        assert np.array_equal(problem.lbg[rows], lo) and np.array_equal(problem.ubg[rows], hi)
        for group in set(s.row_group[rows]):
            assert owner.setdefault(group, family.name) == family.name  # a row group has one family
        at += len(lo)
    assert at == s.n_g


def test_each_family_tightens_its_own_margins(planner):
    model = planner.model
    base = planner.options
    cases = {"force": ("force_max", 0.97 * model.actuator.force_max), "fri_margin": ("fri_margin", model.limits.fri_margin + 0.005),
             "jerk": ("jerk_safety", 0.8 * base.jerk_safety), "leg_collision": ("leg_separation", 0.025),
             "velocity": ("rate_safety", 0.96 * base.rate_safety), "flare": ("angle_margin", base.angle_margin + 0.01),
             "length": ("length_margin_extra", base.length_margin_extra + 0.002),
             "sole_above_ground": ("sole_margin", base.sole_margin + 0.002)}
    for limit, (attr, want) in cases.items():
        opt = dataclasses.replace(base)
        changed = [f.name for f in families() if f.tighten(opt, model, {limit})]
        assert len(changed) == 1 and limit in next(f for f in families() if f.name == changed[0]).checked_by, limit
        assert getattr(opt, attr) == pytest.approx(want), limit
        others = {k: v for k, v in vars(opt).items() if k != attr}
        assert others == {k: v for k, v in vars(base).items() if k != attr}, limit
    opt = dataclasses.replace(base)
    assert not any(f.tighten(opt, model, {"no_such_limit"}) for f in families()) and opt == base
