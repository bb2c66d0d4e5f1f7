"""The transcribed step NLP: its assembled constraint Jacobian against finite differences, the
rows imposed at the interval midpoints, and the planner's fallback to every midpoint row.

No solves here: the NLP is evaluated at the initial guess (perturbed), which is where a
wrong Jacobian would send the solver astray first.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.model import load
from planner.optimization.phases import phases_for
from planner.checks import DenseChecker
from planner.optimization.planner import StepPlanner, nominal_stance
from planner.optimization.refine import tighten as _tighten
from planner.optimization.transcription import OcpOptions, build, midpoint_rows, state_at
from planner.trajectory.verification import CheckViolation, Verification


@pytest.fixture(scope="module")
def planner():
    return StepPlanner(load(), checker=DenseChecker)


@pytest.fixture(scope="module")
def plan(planner):
    return phases_for(planner.model, "straight", nominal_stance(planner.kin), length=0.3, duration=3.5,
                      turn_segment_max=planner.turn_segment_max)


def _problem(planner, plan, midpoints):
    return build(planner.model, planner.knots, plan, OcpOptions(midpoints=midpoints), planner.structures)


@pytest.mark.parametrize("midpoints", ["rates", "all"])
def test_constraint_jacobian_matches_finite_differences(planner, plan, midpoints):
    """The Jacobian assembled from the per-point Jacobians (rows selected at the midpoints)
    is the derivative of the constraints: directional derivatives against central differences."""
    problem = _problem(planner, plan, midpoints)
    s = problem.structure
    rng = np.random.default_rng(3)
    w = problem.x0 + 1e-3 * rng.standard_normal(len(problem.x0))
    g0, jac = s.jacobian_function()(w, problem.p)
    jac = jac.sparse()
    assert np.allclose(np.asarray(g0).ravel(), s.constraint_values(w, problem.p))
    eps = 1e-6
    for _ in range(3):
        d = rng.standard_normal(len(w))
        fd = (s.constraint_values(w + eps * d, problem.p) - s.constraint_values(w - eps * d, problem.p)) / (2 * eps)
        ad = jac @ d
        scale = np.maximum(1.0, np.abs(ad))
        assert np.max(np.abs(fd - ad) / scale) < 1e-5


def test_midpoints_carry_the_asked_rows(planner, plan):
    """``rates`` imposes the actuator velocities and accelerations at every midpoint, ``all``
    every kinematic row; the midpoint rows are the kinematics at the midpoint state."""
    rates, full = _problem(planner, plan, "rates"), _problem(planner, plan, "all")
    n = rates.n_knots
    for problem, expected in ((rates, {"velocity", "acceleration"}), (full, set(full.structure.kin_names))):
        s = problem.structure
        at_mid = s.row_point > n - 1
        assert set(s.row_group[at_mid]) == expected
        assert np.count_nonzero(at_mid) == (n - 1) * len(s.mid_rows)
    assert rates.structure.n_g < full.structure.n_g
    # the rows outside the midpoints are the same rows with the same bounds
    keep = full.structure.row_point < n
    assert np.array_equal(full.lbg[keep], rates.lbg[rates.structure.row_point < n])
    # a midpoint velocity row is the actuator rate at the cubic's midpoint state
    w = rates.x0
    g = rates.structure.constraint_values(w, rates.p)
    x, _, j = rates.unpack(w)
    k = n // 2
    mid = state_at(x[k], j[k], rates.steps[k] / 2)
    rate = np.asarray(planner.knots.kinematic(mid[0:18], mid[18:36], mid[36:54])[1]).ravel()
    rows = np.flatnonzero((rates.structure.row_point == n + k) & (rates.structure.row_group == "velocity"))
    assert np.allclose(g[rows], rate, atol=1e-9)


def test_unknown_midpoints_option_is_named():
    with pytest.raises(ValueError, match="OcpOptions.midpoints"):
        midpoint_rows("some", ["length", "velocity"])


def _verification(*violations: CheckViolation) -> Verification:
    """A failed check with these typed records (what the planner's re-solve rule reads)."""
    empty = np.zeros((0, 12))
    return Verification(ok=not violations, violations=[str(v) for v in violations],
                        first=violations[0] if violations else None, checks={}, force=empty,
                        force_friction=empty, fri=np.zeros((0, 2)), fri_local=[], gcom=np.zeros((0, 3)),
                        margin=np.zeros(0), polygons=[], records=list(violations))


def test_a_joint_limit_failed_between_knots_brings_in_every_midpoint_row(planner):
    """A limit imposed at the knots only (with ``rates``) that fails between them: the first
    refinement imposes every kinematic row at the midpoints, later ones tighten the margin."""
    opt = OcpOptions()
    ver = _verification(CheckViolation("cardan_sum", "1A", 1.0, 0.61, 0.6))
    assert _tighten(opt, ver, planner.model) and opt.midpoints == "all"
    assert opt.angle_margin == OcpOptions().angle_margin
    assert _tighten(opt, ver, planner.model) and opt.angle_margin > OcpOptions().angle_margin
    # a rate limit is imposed at the midpoints already: its margin is tightened at once
    opt = OcpOptions()
    assert _tighten(opt, _verification(CheckViolation("velocity", "2B", 1.0, 0.2504, 0.25)), planner.model)
    assert opt.midpoints == "rates" and opt.rate_safety < OcpOptions().rate_safety
    # ... unless the option left it out of the midpoints
    opt = OcpOptions(midpoints="none")
    assert _tighten(opt, _verification(CheckViolation("velocity", "2B", 1.0, 0.2504, 0.25)), planner.model)
    assert opt.midpoints == "all" and opt.rate_safety == OcpOptions().rate_safety
    # with "motion" the lengths are imposed at the midpoints: their margin is tightened at once
    opt = OcpOptions(midpoints="motion")
    assert _tighten(opt, _verification(CheckViolation("length", "1F", 1.0, 1.2, 1.19)), planner.model)
    assert opt.midpoints == "motion" and opt.length_margin_extra > 0.0


def test_fatrop_form_has_the_planner_derivatives_in_stage_blocks(planner, plan):
    """The stage-wise form for fatrop: CasADi's derivatives of it are the planner's (its
    Jacobian, permuted, and the Gauss-Newton Hessian: the custom Jacobian declares no
    curvature), and they fit fatrop's blocks (gap rows on ``x_k, u_k`` and the identity on
    ``x_k+1``, path rows on ``x_k, u_k``, Hessian block diagonal by stage)."""
    from planner.optimization.fatrop_form import fatrop_form
    import casadi as ca

    problem = _problem(planner, plan, "rates")
    s = problem.structure
    form = fatrop_form(s)
    assert sum(form.nx) + sum(form.nu) == form.n_w and sum(form.nx[1:]) + sum(form.ng) == s.n_g
    x, p = form.nlp["x"], form.nlp["p"]
    lam = ca.MX.sym("lam", s.n_g)
    jac = ca.Function("j", [x, p], [ca.jacobian(form.nlp["g"], x)])
    hess = ca.Function("h", [x, p, lam], [ca.hessian(form.nlp["f"] + ca.dot(lam, form.nlp["g"]), x)[0]])
    rng = np.random.default_rng(5)
    w = problem.x0 + 1e-3 * rng.standard_normal(len(problem.x0))
    w[-1] = 0.0
    j_form = jac(w[:-1], problem.p).sparse()
    j_planner = s.jacobian_function()(w, problem.p)[1].sparse()[form.perm][:, :-1]
    assert abs(j_form - j_planner).max() == 0.0
    h_form = hess(w[:-1], problem.p, rng.standard_normal(s.n_g)).sparse()
    gn = s.gauss_newton_hessian()(w, problem.p, 1.0, np.zeros(s.n_g)).sparse()[:-1, :-1]
    h_gn = gn + gn.T - np.diag(gn.diagonal())
    assert abs(h_form - h_gn).max() < 1e-12
    # blocks: stage k's variables start at k * STAGE
    from planner.optimization.transcription import STAGE

    stage_of_col = np.minimum(np.arange(form.n_w) // STAGE, form.N)
    rows, cols = j_form.nonzero()
    row_start = np.cumsum([0] + [(form.nx[k + 1] if k < form.N else 0) + form.ng[k] for k in range(form.N + 1)])
    stage_of_row = np.searchsorted(row_start, rows, side="right") - 1
    is_gap = rows - row_start[stage_of_row] < np.array([form.nx[k + 1] if k < form.N else 0 for k in stage_of_row])
    own = stage_of_col[cols] == stage_of_row
    nxt = (stage_of_col[cols] == stage_of_row + 1) & is_gap
    assert np.all(own | nxt)
    hr, hc = np.nonzero(h_form.toarray())
    assert np.all(stage_of_col[hr] == stage_of_col[hc])


def test_placed_nonzeros_equal_the_products_they_replace():
    """The Jacobian's assembly places the per-point blocks' nonzeros where the product with a
    selection of decision variables and the stacking of row blocks would put them."""
    import casadi as ca

    from planner.optimization.sparse import placement as _placement
    from planner.optimization.sparse import stacked as _stacked

    rng = np.random.default_rng(3)
    width, m, n_w = 4, 3, 20
    pattern = ca.Sparsity.triplet(3, width, [0, 1, 1, 2, 2, 0], [0, 0, 1, 1, 3, 3])  # 3 x 4, structural zeros
    blocks_sp = ca.horzcat(*[pattern] * m)
    values = rng.normal(size=blocks_sp.nnz())
    cols = rng.permutation(n_w)[: width * m]  # distinct entries of w
    select = ca.DM(ca.Sparsity.triplet(width * m, n_w, list(range(width * m)), cols.tolist()), 1.0)
    sp, perm = _placement(blocks_sp, width, select)
    blocks = ca.DM(blocks_sp, values)
    expected = ca.diagcat(*ca.horzsplit(blocks, width)) @ select
    assert sp == expected.sparsity()
    assert np.allclose(values[perm], np.asarray(expected.nonzeros()))
    # an entry of w picked twice, or a weighted pick, is no placement
    twice = ca.DM(ca.Sparsity.triplet(width * m, n_w, list(range(width * m)), [0] * 2 + cols[2:].tolist()), 1.0)
    assert _placement(blocks_sp, width, twice) is None
    assert _placement(blocks_sp, width, 2.0 * select) is None
    # stacking: the same matrix as vertcat
    x = ca.MX.sym("x", 5)
    parts = [ca.jacobian(ca.vertcat(x[0] * x[1], ca.sin(x[2])), x), ca.MX(2, 5), ca.jacobian(x[3:5] ** 3, x)]
    f_new, f_old = (ca.Function("j", [x], [e]) for e in (_stacked(parts), ca.vertcat(*parts)))
    x0 = rng.normal(size=5)
    assert f_new.sparsity_out(0) == f_old.sparsity_out(0)
    assert np.allclose(np.asarray(f_new(x0)), np.asarray(f_old(x0)))
