"""The step OCP: phases per kind, solves that pass the dense check, infeasibility, constraints
that bind.

Solves take seconds each (building the expanded NLP dominates), so this file keeps to a few
representative problems.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import reconstruction_2026, without_jerk_bounds
from planner.model import load
from planner.optimization.phases import InvalidStep, phases_for
from planner.checks import DenseChecker
from planner.optimization.planner import Infeasible, StepPlanner, nominal_stance
from planner.optimization.transcription import OcpOptions
from planner.checks import verify
from planner.optimization.segment import sample


@pytest.fixture(scope="module")
def planner():
    return StepPlanner(load(), checker=DenseChecker)


@pytest.fixture(scope="module")
def shift(planner):
    return planner.plan("shift", target={"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))}, duration=1.5)


@pytest.fixture(scope="module")
def straight(planner):
    return planner.plan("straight", length=0.3, duration=4.0)


def test_every_kind_maps_to_phases(planner):
    model = planner.model
    start = nominal_stance(planner.kin)
    straight = phases_for(model, "straight", start, length=0.7)
    assert [p.support for p in straight.phases] == ["both", "foot2", "both", "foot1", "both"]
    assert straight.phases[0].fri_target == "foot2"  # weight onto the stance foot first
    side = phases_for(model, "side", start, length=0.5)
    assert side.phases[1].support == "foot1"  # moving left: the left foot (2) leads
    turn = phases_for(model, "turn", start, angle=np.radians(90))
    segments = [p for p in turn.phases if p.name.startswith("turn_hip")]
    assert len(segments) == 3  # 30 deg segments (turn_segment_max)
    # every lift-off is preceded by double support
    for plan in (straight, side, turn):
        for a, b in zip(plan.phases, plan.phases[1:]):
            if b.support != "both":
                assert a.support == "both"
    assert np.allclose(turn.goal.hip[1][2], np.radians(90))
    with pytest.raises(InvalidStep) as err:
        phases_for(model, "straight", start)
    assert err.value.details["field"] == "length"
    with pytest.raises(InvalidStep):
        phases_for(model, "hop", start)


def test_shift_solves_and_passes_the_dense_check(shift, planner):
    assert shift.solver.success
    assert shift.verification.ok, shift.verification.violations[:3]
    x, _, _ = shift.problem.unpack(shift.solver.w)
    assert np.allclose(x[-1, 0:3], [0.1, 0.0, 1.05], atol=1e-6)  # the requested hip pose
    assert np.allclose(x[-1, 18:54], 0.0, atol=1e-6)  # ends at rest
    # dense grid at 200 Hz, not just the knots
    assert len(shift.trajectory.t) >= 200 * 1.5


def test_ipopt_sees_the_bounded_rows_and_every_row_holds(straight):
    """Ipopt solves with the rows that have a bound in this step only; mapped back, the
    values of those rows are the structure's constraint values at the solution, the others
    carry no multiplier, and every row of the full NLP holds."""
    from planner.optimization.solve import bounded_rows

    problem, res = straight.problem, straight.solver
    rows = bounded_rows(problem)
    left_out = np.setdiff1d(np.arange(len(problem.lbg)), rows)
    assert 0 < len(left_out) < len(problem.lbg)
    assert np.all(np.isneginf(problem.lbg[left_out]) & np.isposinf(problem.ubg[left_out]))
    labels = {problem.row_label(i).partition("@")[0] for i in left_out}
    assert "gap" in labels  # a standing foot's states are fixed: its gap rows bound nothing
    g_full = problem.structure.constraint_values(res.w, problem.p)
    # the values Ipopt returned for the rows it saw are the structure's at those rows
    assert res.stats["g_seen_mismatch"] < 1e-9
    assert np.all(res.lam_g[left_out] == 0.0)
    assert np.all(g_full >= problem.lbg - 1e-6) and np.all(g_full <= problem.ubg + 1e-6)


def test_multipliers_land_on_their_rows():
    """With the multipliers placed back among the structure's rows (Ipopt saw a subset:
    bounded, screened), the Lagrangian is stationary in every variable inside its bounds; one
    row off, it is not. (On a model without jerk bounds: with them the shift stops at Ipopt's
    acceptable level, whose multipliers are not stationary to this tolerance.)"""
    import casadi as ca

    shift = StepPlanner(reconstruction_2026(), checker=DenseChecker).plan(
        "shift", target={"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))}, duration=1.5)
    problem, res = shift.problem, shift.solver
    s = problem.structure
    assert res.stats["n_rows"] < len(problem.lbg)
    x, p = s.nlp["x"], s.nlp["p"]
    grad_f = np.asarray(ca.Function("grad_f", [x, p], [ca.gradient(s.nlp["f"], x)])(res.w, problem.p)).ravel()
    jac = np.asarray(ca.DM(s.jacobian_function()(res.w, problem.p)[1]))
    inside = (res.w > problem.lbx + 1e-4) & (res.w < problem.ubx - 1e-4)

    def stationarity(lam):
        return np.abs((grad_f + jac.T @ lam)[inside]).max()

    scale = np.abs(grad_f[inside]).max()
    assert stationarity(res.lam_g) < 1e-3 * scale
    assert stationarity(np.roll(res.lam_g, 1)) > 0.1 * scale


def test_screened_rows_are_far_joint_angle_and_force_rows_and_hold_at_the_solution(straight):
    """The rows a solve leaves out are joint-angle and force rows more than ``screen_slack``
    inside their bounds at its start (never a singularity row), and every one of them holds at
    the solution; the solver saw only the others."""
    from planner.optimization.solve import SCREENED_GROUPS, bounded_rows, screened_rows

    problem, res = straight.problem, straight.solver
    slack = problem.options.screen_slack
    s = problem.structure
    rows = screened_rows(problem, problem.x0, slack)  # (problem.x0: the start of that solve)
    left_out = np.setdiff1d(bounded_rows(problem), rows)
    assert len(left_out) > 0.2 * len(bounded_rows(problem))  # a straight step: about a third
    assert res.stats["n_rows"] == len(rows)
    assert set(s.row_group[left_out]) <= set(SCREENED_GROUPS)
    g0 = s.constraint_values(problem.x0, problem.p)
    room = np.minimum(g0 - problem.lbg, problem.ubg - g0)
    assert np.all(room[left_out] > slack)
    lim = np.flatnonzero(s.row_group == "joint_limits")
    singular = lim[s.knots.angle_rows[s.row_sub[lim]] == 0]
    assert len(singular) > 0 and not np.isin(singular, left_out).any()
    g = s.constraint_values(res.w, problem.p)
    assert np.all(g[left_out] >= problem.lbg[left_out]) and np.all(g[left_out] <= problem.ubg[left_out])


def _crossed_problem(shift):
    """The shift with one joint-angle row's bound moved inside the solution's value of it,
    and a screening slack that leaves that row out at the start."""
    from dataclasses import replace

    problem = shift.problem
    s = problem.structure
    g_sol = s.constraint_values(shift.solver.w, problem.p)
    g0 = s.constraint_values(problem.x0, problem.p)
    lim = np.flatnonzero((s.row_group == "joint_limits") & np.isfinite(problem.ubg))
    lim = lim[s.knots.angle_rows[s.row_sub[lim]] > 0]
    # the angle row the solution moved furthest towards its (upper) bound
    rise = g_sol[lim] - g0[lim]
    row = int(lim[np.argmax(rise)])
    assert rise.max() > 1e-3
    ubg = problem.ubg.copy()
    ubg[row] = g_sol[row] - 0.5 * (g_sol[row] - g0[row])  # the solution now crosses it
    slack = 0.5 * (ubg[row] - g0[row])  # ... and the start is more than this inside it
    return replace(problem, ubg=ubg, options=replace(problem.options, screen_slack=slack)), row


def test_a_left_out_row_crossed_at_the_solution_is_brought_back(shift):
    """A joint-angle row left out at the start (far inside its bound there) whose bound the
    unscreened solution crosses: the solve goes on with it and ends inside it."""
    from planner.optimization.solve import screened_rows, solve

    tight, row = _crossed_problem(shift)
    slack = tight.options.screen_slack
    assert row not in screened_rows(tight, tight.x0, slack)
    res = solve(tight)
    assert res.success
    first = res.stats["screen_rounds"][0]
    assert first["violated"] >= 1 and res.iterations > first["iterations"]
    assert res.stats["n_rows"] > first["rows"]  # the crossed row is back
    assert res.g[row] <= tight.ubg[row] + 1e-6 and res.max_violation <= 1e-6


def test_a_crossed_left_out_row_with_no_iterations_left_is_no_solution(shift):
    """Out of iterations with a left-out row crossed: not a success, whatever the first part
    said, and the violation is reported."""
    from planner.optimization.solve import solve

    tight, row = _crossed_problem(shift)
    first = solve(tight, screen=True)
    cap = first.stats["screen_rounds"][0]["iterations"]
    res = solve(tight, max_iter=cap)
    assert not res.success and res.status == "Maximum_Iterations_Exceeded"
    assert res.stats["screen_rounds"][0]["violated"] >= 1
    assert res.max_violation > 1e-6 and res.g[row] > tight.ubg[row]


def test_a_solve_far_from_feasible_at_the_checkpoint_gives_up_and_a_near_one_goes_on(shift):
    """From the guess, 4 iterations in: with a threshold no row can meet, the solve stops there
    (not a success, marked ``gave_up``); with one every row meets, it goes on to the same
    optimum as a solve without a checkpoint."""
    from planner.optimization.solve import solve

    problem = shift.problem
    plain = solve(problem, give_up=None)
    stopped = solve(problem, give_up=(4, -1.0))
    assert not stopped.success and stopped.stats.get("gave_up") and stopped.iterations == 4
    assert stopped.status == "Maximum_Iterations_Exceeded"
    on = solve(problem, give_up=(4, 1e9))
    assert on.success and not on.stats.get("gave_up") and on.iterations > 4
    assert on.objective == pytest.approx(plain.objective, rel=1e-3) and on.max_violation <= 1e-6


def test_screening_changes_nothing_at_the_solution(shift):
    """The same problem solved with and without screening: the same optimum (the left-out
    rows are inactive there)."""
    from planner.optimization.solve import solve

    problem = shift.problem
    with_screen, without = solve(problem), solve(problem, screen=False)
    assert with_screen.success and without.success
    assert with_screen.stats["n_rows"] < without.stats["n_rows"]
    # (both may stop at Ipopt's acceptable level, an objective change below 1e-4 per iteration
    # but a dual residual up to 1e-2: the same optimum to about 1e-3 of the objective)
    assert with_screen.objective == pytest.approx(without.objective, rel=2e-3)
    assert with_screen.max_violation <= 1e-6 and without.max_violation <= 1e-6


def test_a_step_retimed_starts_from_the_last_solution_on_its_new_grid(planner):
    """The same shift asked with another duration (another grid): it starts from the last
    solution mapped onto the new grid, converges to the optimum the guess reaches, in fewer
    iterations; a target 2 cm away too (within RETIME_POSE_TOLERANCE), to its own optimum;
    one 10 cm away starts from the guess."""
    target = {"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))}
    # (without jerk bounds: a shorter shift's jerk-bounded optimum is not near the longer
    # one's mapped solution, and the comparison of starts says nothing)
    model = without_jerk_bounds(planner.model)
    walker = StepPlanner(model, checker=DenseChecker)
    walker.plan("shift", target=target, duration=2.0)
    retimed = walker.plan("shift", target=target, duration=1.5)
    fresh = StepPlanner(model, checker=DenseChecker).plan("shift", target=target, duration=1.5)
    assert retimed.solver.stats["start"] == "retimed" and fresh.solver.stats["start"] == "guess"
    assert retimed.verification.ok
    assert retimed.solver.objective == pytest.approx(fresh.solver.objective, rel=1e-3)
    assert retimed.solver.iterations < fresh.solver.iterations  # (12 against 15)
    near_target = {"hip": (np.array([0.12, 0.0, 1.05]), np.zeros(3))}
    near = walker.plan("shift", target=near_target, duration=1.7)
    near_fresh = StepPlanner(model, checker=DenseChecker).plan("shift", target=near_target, duration=1.7)
    assert near.solver.stats["start"] == "retimed" and near.verification.ok
    assert near.solver.objective == pytest.approx(near_fresh.solver.objective, rel=1e-3)
    far = walker.plan("shift", target={"hip": (np.array([0.1, 0.0, 0.95]), np.zeros(3))}, duration=1.6)
    assert far.solver.stats["start"] == "guess"


def test_pose_distance_compares_plans_where_they_start():
    """The distance between two plans: zero for the same step started elsewhere once moved
    back by the offset of the start hips, the offset itself when not moved, the step's own
    change otherwise, infinite for plans of other phases."""
    from planner.optimization.phases import Stance
    from planner.optimization.transcription import pose_distance

    model = load()
    kin = StepPlanner(model, checker=DenseChecker).kin
    start = nominal_stance(kin)
    offset = np.array([0.5, -0.2, 0.0])
    moved = Stance(*((p + offset, r) for p, r in (start.hip, start.foot1, start.foot2)))
    a = phases_for(model, "straight", start, length=0.3, duration=3.5)
    b = phases_for(model, "straight", moved, length=0.3, duration=3.5)
    assert pose_distance(a, b, offset[:2]) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert pose_distance(a, b)[0] == pytest.approx(0.5)
    longer = phases_for(model, "straight", start, length=0.4, duration=3.5)
    assert pose_distance(a, longer)[0] == pytest.approx(0.1, abs=1e-9)
    turned = phases_for(model, "turn", start, angle=0.3)
    assert pose_distance(a, turned) == (np.inf, np.inf)
    assert pose_distance(turned, phases_for(model, "turn", start, angle=-0.3))[1] == pytest.approx(0.6)
    # angles compare wrapped: yaws of 3.1 and -3.1 rad are 0.083 rad apart
    yawed = [phases_for(model, "shift", start, duration=1.5,
                        target={"hip": (np.array([0.0, 0.0, 1.05]), np.array([0.0, 0.0, yaw]))}) for yaw in (3.1, -3.1)]
    assert pose_distance(*yawed)[1] == pytest.approx(2 * np.pi - 6.2)


def test_a_far_step_of_the_same_grid_starts_from_the_guess(planner):
    """A shift whose hip turns the other way (0.5 rad apart, beyond PREVIOUS_POSE_TOLERANCE)
    does not start from the previous shift's solution; a near one does."""
    from planner.optimization.planner import PREVIOUS_POSE_TOLERANCE

    def target(yaw: float) -> dict:
        return {"hip": (np.array([0.05, 0.0, 1.05]), np.array([0.0, 0.0, yaw]))}

    assert PREVIOUS_POSE_TOLERANCE[1] < 0.5
    walker = StepPlanner(planner.model, checker=DenseChecker)
    walker.plan("shift", target=target(0.25), duration=1.5)
    far = walker.plan("shift", target=target(-0.25), duration=1.5)
    assert [s[0] for s in far.solver.stats["starts"]] == ["guess"] and far.verification.ok
    near = walker.plan("shift", target=target(-0.2), duration=1.5)
    assert near.solver.stats["start"] == "previous with multipliers" and near.verification.ok


def test_the_previous_multipliers_come_along_only_for_a_near_timing(planner):
    """A shift of the same grid 20 ms shorter starts from the previous solution with its
    multipliers (within MULTIPLIER_TIME_TOLERANCE) and needs fewer iterations; then one 80 ms
    shorter still starts from the solution alone."""
    from planner.optimization.planner import MULTIPLIER_TIME_TOLERANCE

    assert 0.04 < MULTIPLIER_TIME_TOLERANCE < 0.1
    walker = StepPlanner(planner.model, checker=DenseChecker)
    target = {"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))}
    first = walker.plan("shift", target=target, duration=1.5)
    near = walker.plan("shift", target=target, duration=1.48)
    assert len(near.problem.x0) == len(first.problem.x0)  # the same grid
    assert near.solver.stats["start"] == "previous with multipliers" and near.verification.ok
    assert near.solver.iterations < first.solver.iterations  # (8 against 12)
    far = walker.plan("shift", target=target, duration=1.40)
    assert len(far.problem.x0) == len(first.problem.x0)
    assert far.solver.stats["starts"][0][0] == "previous" and far.verification.ok


def test_retimed_solution_keeps_the_motion_and_its_rates(shift):
    """A solution mapped onto a grid of other durations: at the phase boundaries the poses
    are the same, rates scale with the ratio of the durations, and the same grid gives the
    solution back."""
    from planner.optimization.phases import phases_for
    from planner.optimization.transcription import build

    problem, w = shift.problem, shift.solver.w
    assert np.allclose(problem.retimed(problem, w), np.clip(w, problem.lbx, problem.ubx))
    plan = phases_for(problem.structure.model, "shift", problem.plan.start,
                      target={"hip": problem.plan.goal.hip}, duration=2.0 * problem.plan.duration)
    slow = build(problem.structure.model, problem.structure.knots, plan, problem.options)
    x_fast, _, _ = problem.unpack(w)
    x_slow, _, _ = slow.unpack(slow.retimed(problem, w))
    # knots at the same fraction of the step: the hip's pose equal, its rate halved
    for frac in (0.0, 0.5, 1.0):
        i_f = int(np.argmin(np.abs(problem.times - frac * problem.times[-1])))
        i_s = int(np.argmin(np.abs(slow.times - frac * slow.times[-1])))
        assert abs(problem.times[i_f] / problem.times[-1] - slow.times[i_s] / slow.times[-1]) < 1e-9
        assert np.allclose(x_slow[i_s, 0:6], x_fast[i_f, 0:6], atol=1e-9)
        assert np.allclose(x_slow[i_s, 18:24], 0.5 * x_fast[i_f, 18:24], atol=1e-9)
    other = phases_for(problem.structure.model, "shift", problem.plan.start,
                       target={"hip": (problem.plan.goal.hip[0] + [0.01, 0, 0], problem.plan.goal.hip[1])},
                       duration=problem.plan.duration)
    assert build(problem.structure.model, problem.structure.knots, other, problem.options).retimed(problem, w) is None


def test_straight_step_lifts_and_lands_and_keeps_every_limit(straight, planner):
    ver = straight.verification
    assert ver.ok, ver.violations[:3]
    traj = straight.trajectory
    foot1_z = traj.coords[:, 6 + 2]
    sole = planner.model.legs[0].sole_offset
    assert foot1_z.max() - sole >= planner.model.limits.swing_clearance - 1e-6
    # the FRI stays in its support polygon by half the planner's margin at every sample
    # (the full margin is imposed at the knots)
    assert np.nanmin(ver.margin) >= 0.5 * planner.model.limits.fri_margin - 1e-6
    x, _, _ = straight.problem.unpack(straight.solver.w)
    assert np.allclose(x[-1, 6:9] - x[0, 6:9], [0.3, 0.0, 0.0], atol=1e-9)
    assert np.allclose(x[-1, 12:15] - x[0, 12:15], [0.3, 0.0, 0.0], atol=1e-9)
    print(f"straight 0.3 m: {straight.solver.iterations} iterations, {straight.solver.solve_time_s:.1f} s, "
          f"max |velocity| {ver.checks['max_abs_velocity']:.3f} m/s, max |force| {ver.checks['max_abs_force']:.0f} N")


def test_dense_check_catches_a_violation(shift, planner):
    """Pushing the solution's hip 0.3 m down makes actuator lengths leave their range: the
    dense check must say so (it is not a restatement of the solver's status)."""
    w = shift.solver.w.copy()
    x, tau, j = shift.problem.unpack(w)
    x[:, 2] -= 0.3
    traj = sample(shift.problem, shift.problem.pack(x, tau, j), 100.0)
    ver = verify(planner.kin, planner.idm, traj)
    assert not ver.ok
    assert any(v.startswith("length") for v in ver.violations)


def test_tightening_fri_margin_changes_the_solution_or_fails(planner, shift):
    """Constraints are active: with a large FRI margin the same shift must change (or be
    infeasible), never silently violate the margin."""
    tight = OcpOptions(fri_margin=0.05)
    try:
        res = planner.plan("shift", target={"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))},
                           duration=1.5, options=tight)
    except Infeasible as exc:
        assert exc.details["limit"]
        return
    # the margin holds at the knots, half of it between them (the dense check's bound)
    assert np.nanmin(res.verification.margin) >= 0.025 - 1e-6
    assert np.abs(res.solver.w - shift.solver.w).max() > 1e-4


def test_infeasible_step_names_the_limit(planner):
    """A 3 m step is beyond the workspace: infeasible, naming a kinematic limit of a limb."""
    with pytest.raises(Infeasible) as err:
        planner.plan("straight", length=3.0, duration=6.0, max_iter=15)
    d = err.value.details
    assert d["limit"] in ("length", "joint_limits"), d
    assert d["limb"] if d["limit"] == "length" else True
    print("3 m step:", err.value.message, d)


def test_side_step_solves_and_passes_the_dense_check(planner):
    """A 0.3 m side step to the left with default timing (the left foot leads)."""
    res = planner.plan("side", length=0.3)
    assert res.verification.ok, res.verification.violations[:3]
    assert res.plan.phases[1].support == "foot1"
    x, _, _ = res.problem.unpack(res.solver.w)
    assert np.allclose(x[-1, 12:15] - x[0, 12:15], [0.0, 0.3, 0.0], atol=1e-9)
    print(f"side 0.3 m: duration {res.plan.duration:.2f} s, {res.solver.iterations} iterations, "
          f"{res.solver.solve_time_s:.1f} s, max |velocity| {res.verification.checks['max_abs_velocity']:.3f} m/s")


def test_turn_segment_solves_and_turns_everything(planner):
    """A 25 deg turn (one segment): hip turns, foot 2 then foot 1 follow (7.5.3)."""
    res = planner.plan("turn", angle=np.radians(25.0))
    assert res.verification.ok, res.verification.violations[:3]
    x, _, _ = res.problem.unpack(res.solver.w)
    for b in range(3):
        assert x[-1, 6 * b + 5] == pytest.approx(np.radians(25.0), abs=1e-9)
    assert np.abs(res.trajectory.twist[:, 5]).max() <= planner.model.limits.hip_yaw_rate_max * (1 + 1e-6)
    print(f"turn 25 deg: {res.solver.iterations} iterations, {res.solver.solve_time_s:.1f} s; "
          f"segments of at most {np.degrees(planner.turn_segment_max):.2f} deg in this geometry")


def test_turn_honours_the_lead_foot(planner):
    """A turn swings foot 2 first (7.5.3) unless the request names foot 1."""
    start = nominal_stance(planner.kin)
    default = phases_for(planner.model, "turn", start, angle=np.radians(20))
    led = phases_for(planner.model, "turn", start, angle=np.radians(20), lead_foot=1)
    # (turn the hip, shift the weight, swing, shift, swing)
    assert [p.support for p in default.phases[:5]] == ["both", "both", "foot1", "both", "foot2"]
    assert [p.support for p in led.phases[:5]] == ["both", "both", "foot2", "both", "foot1"]
    assert np.allclose(led.goal.foot1[0], default.goal.foot1[0])  # same footholds either way
    assert np.allclose(led.goal.foot2[0], default.goal.foot2[0])


def test_fatrop_solves_the_shift_like_ipopt(planner, shift):
    """fatrop on the stage-wise form of the same NLP: it converges, its solution keeps every
    row of the planner's NLP and passes the dense check, and it reaches Ipopt's objective."""
    res = StepPlanner(planner.model, checker=DenseChecker).plan("shift", target={"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))},
                                          duration=1.5, solver="fatrop")
    assert res.solver.name == "fatrop" and res.solver.success and res.solver.status == "Solve_Succeeded"
    assert res.solver.max_violation < 1e-6
    assert res.verification.ok
    assert abs(res.solver.objective - shift.solver.objective) < 1e-2 * shift.solver.objective
    print(f"shift: fatrop {res.solver.iterations} it., objective {res.solver.objective:.5f}; "
          f"ipopt {shift.solver.iterations} it., {shift.solver.objective:.5f}")


def test_fatrop_stopped_at_its_iteration_cap_says_so(planner):
    """fatrop's own return code at its iteration cap is reported in Ipopt's words, so the
    planner treats it like Ipopt's (a feasible stop is checked densely, an infeasible one named)."""
    with pytest.raises(Infeasible, match="Maximum_Iterations_Exceeded"):
        StepPlanner(planner.model, checker=DenseChecker).plan("shift", target={"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))},
                                        duration=1.5, solver="fatrop", max_iter=3)


def test_fatrop_with_the_fri_range_objective_is_refused_at_once(planner):
    """fatrop serves the track objective only (see solve.check_solver): a request for the FRI
    range is refused before anything is built, as an invalid request naming options.solver."""
    from planner.optimization.solve import SolverUnavailable

    built = len(planner.structures)
    with pytest.raises(SolverUnavailable) as err:
        planner.plan("straight", length=0.43, solver="fatrop", options=OcpOptions(objective="fri_range"))
    assert len(planner.structures) == built
    assert err.value.code == "invalid_request" and err.value.details["field"] == "options.solver"
    with pytest.raises(SolverUnavailable, match="unknown solver"):
        planner.plan("straight", length=0.43, solver="snopt")


def test_the_same_request_again_is_answered_from_its_checked_solution(planner):
    """An unchanged re-plan returns the solution and the dense check it already has (no solve,
    no second check); at another output rate the same solution is sampled and checked anew."""
    fresh = StepPlanner(planner.model, checker=DenseChecker)
    request = dict(target={"hip": (np.array([0.06, 0.02, 1.04]), np.zeros(3))}, duration=1.5)
    first = fresh.plan("shift", **request)
    again = fresh.plan("shift", **request)
    assert again.solver is first.solver and again.verification is first.verification
    assert again.verification.ok
    other = fresh.plan("shift", rate_hz=100.0, **request)
    assert other.solver is first.solver and other.verification is not first.verification
    assert other.verification.ok
    assert len(other.trajectory.t) < 0.6 * len(first.trajectory.t)
    moved = fresh.plan("shift", target={"hip": (np.array([0.07, 0.02, 1.04]), np.zeros(3))}, duration=1.5)
    assert moved.solver is not first.solver and moved.verification.ok


def test_a_knot_only_limit_failed_densely_re_solves_with_every_midpoint_row(planner, monkeypatch):
    """When the dense check finds a limit violated that the OCP imposed at the knots only, the
    planner re-solves with every kinematic row at the midpoints too (a structure with more
    rows: the last solution is the start, its multipliers do not apply) and checks again."""
    from dataclasses import replace

    from planner.trajectory.verification import CheckViolation

    checks = []

    def fails_once(kin, idm):
        real = DenseChecker(kin, idm)

        def check(traj, **kwargs):
            ver = real(traj, **kwargs)
            if not checks:  # (a typed record: the planner reads no string)
                broken = CheckViolation("cardan_sum", "1A", 0.5, 0.61, 0.6)
                ver = replace(ver, ok=False, violations=[str(broken)], first=broken, records=[broken])
            checks.append(ver)
            return ver

        return check

    res = StepPlanner(planner.model, checker=fails_once).plan(
        "shift", target={"hip": (np.array([0.08, 0.0, 1.05]), np.zeros(3))}, duration=1.5)
    assert len(checks) == 2 and res.verification.ok and res.solver.success
    structure = res.problem.structure
    assert len(structure.mid_rows) == len(structure.kin_names)  # every row at the midpoints


def test_the_next_step_of_a_walk_starts_from_the_last_one_moved(planner, straight):
    """The same step again from where the last one ended is the last problem moved: it starts
    from the last solution moved along, multipliers included, and converges at once to it."""
    from planner.optimization.phases import Stance

    goal = straight.plan.goal
    nxt = planner.plan("straight", Stance(goal.hip, goal.foot1, goal.foot2), length=0.3, duration=4.0)
    assert nxt.verification.ok
    assert straight.problem.is_moved(nxt.problem, np.array([0.3, 0.0]))
    assert nxt.solver.iterations <= 8, nxt.solver.iterations  # (a cold start takes some 20)
    x0, _, _ = straight.problem.unpack(straight.solver.w)
    x1, _, _ = nxt.problem.unpack(nxt.solver.w)
    x0[:, [0, 6, 12]] += 0.3  # every platform 0.3 m further along x
    assert np.abs(x1[:, :18] - x0[:, :18]).max() < 1e-3  # m, rad: the same motion, 0.3 m on
    print(f"\nnext step: {nxt.solver.iterations} iterations, {nxt.solver.solve_time_s:.2f} s "
          f"(first: {straight.solver.iterations})")


def test_a_shift_too_short_names_the_limit_that_holds_it_off(planner):
    """0.1 m of hip shift in 0.3 s needs about 6.7 m/s^2 of hip acceleration (bound 4.9) and
    would throw the FRI some 0.5 m out of the feet: Ipopt ends infeasible with the equations
    of motion unmet, and the error names the active limit with the largest multiplier (a
    limit, with its time and platform), not the equations."""
    fresh = StepPlanner(planner.model, checker=DenseChecker)  # (the module's planner would start from its earlier shift)
    with pytest.raises(Infeasible) as err:
        fresh.plan("shift", target={"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))}, duration=0.3)
    d = err.value.details
    assert d["limit"] in {"hip_acceleration", "foot1_fri_in_sole", "foot2_fri_in_sole", "velocity",
                          "acceleration"}, err.value.message
    assert "time" in d and ("platform" in d or "limb" in d)
    assert set(d["violated"]) <= {"dynamics", "gap"}
    print("\n" + err.value.message)


def test_a_re_solve_after_a_failed_dense_check_gets_a_share_of_the_first_solves_time(planner, monkeypatch):
    """When the dense check fails, the re-solves with tighter margins run under a wall-time
    limit of REFINE_TIME (twice the first solve, at least 10 s; what is left of the request's
    limit if smaller), so that a step at the edge of the workspace is answered in bounded time."""
    from dataclasses import replace as dc_replace

    import planner.optimization.planner as step_planner

    from planner.trajectory.verification import CheckViolation

    calls, limits = [], []

    def failing_once(kin, idm):
        real = DenseChecker(kin, idm)

        def check(traj, **kwargs):
            ver = real(traj, **kwargs)
            calls.append(ver)
            if len(calls) == 1:  # the first plan "breaks" the force limit between its knots
                broken = CheckViolation("force", "1A", 0.5, 1.0, 1.0)
                return dc_replace(ver, ok=False, violations=[str(broken)], first=broken, records=[broken])
            return ver

        return check

    walker = StepPlanner(planner.model, checker=failing_once)
    target = {"hip": (np.array([0.08, 0.0, 1.05]), np.zeros(3))}
    real_solve = step_planner.StepPlanner._solve

    def recording(self, problem, opt, warm, key, solver, time_limit_s, *args, **kwargs):
        limits.append(time_limit_s)
        return real_solve(self, problem, opt, warm, key, solver, time_limit_s, *args, **kwargs)

    monkeypatch.setattr(step_planner.StepPlanner, "_solve", recording)
    res = walker.plan("shift", target=target, duration=1.5)
    assert res.verification.ok and len(limits) == 2
    assert limits[0] is None and limits[1] >= step_planner.REFINE_TIME[1]
    limits.clear()
    calls.clear()
    walker.plan("shift", target={"hip": (np.array([0.09, 0.0, 1.05]), np.zeros(3))}, duration=1.5, time_limit_s=4.0)
    # the request's limit is the smaller, and it covers the building and both solves: each
    # gets what is left (rounded down to LIMIT_STEP)
    assert 3.0 <= limits[0] <= 4.0 and 0.0 < limits[1] < limits[0]
    assert all(limit % step_planner.LIMIT_STEP == 0.0 for limit in limits)


def test_a_guess_ruckig_cannot_make_falls_back_to_the_default():
    """A swing target 100 m away: Ruckig finds no motion within the coordinate limits; the
    planner starts from the default guess instead of failing (the solver then judges it).
    (On the first envelope, whose limits Ruckig cannot synchronise in the phase's time.)"""
    from ruckig import RuckigError

    from planner.optimization.ruckig_guess import ruckig_initial_guess
    from planner.optimization.transcription import build, initial_guess

    planner = StepPlanner(reconstruction_2026(), checker=DenseChecker)
    model = planner.model
    start = nominal_stance(planner.kin)
    target = {"foot": 1, "pose": (start.foot1[0] + [100.0, 0.0, 0.0], np.zeros(3))}
    plan = phases_for(model, "swing", start, target=target)
    opt = OcpOptions()
    problem = build(model, planner.knots, plan, opt, planner.structures)
    default = initial_guess(model, problem)
    with pytest.raises(RuckigError):
        ruckig_initial_guess(model, planner.kin, problem, default=default)
    assert np.array_equal(planner._initial_guess(problem, opt), default)


def test_running_out_of_the_requests_time_limit_is_a_timeout_not_infeasible(planner):
    """A 0.3 m straight step is feasible (tests above); cut off after 50 ms the solver has no
    plan yet: the error says so (code ``timeout``, the limit given), not that the step is
    infeasible."""
    from planner.optimization.planner import TimeLimitReached

    with pytest.raises(TimeLimitReached) as err:
        StepPlanner(planner.model, checker=DenseChecker).plan("straight", length=0.3, duration=4.0, time_limit_s=0.05)
    assert err.value.code == "timeout"
    assert err.value.details["time_limit_s"] == 0.05
    assert err.value.details["solver_status"] == "Maximum_WallTime_Exceeded"
    assert "limit" in err.value.details


def test_a_step_planner_without_a_dense_check_returns_no_checked_plan(planner):
    """The optimizer is handed its dense check (it never imports planner.checks): one built
    without a checker refuses to return a plan as checked, before it builds anything."""
    bare = StepPlanner(planner.model)
    assert bare.check is None
    with pytest.raises(ValueError, match="checker=planner.checks.DenseChecker"):
        bare.plan("shift", target={"hip": (np.array([0.05, 0.0, 1.05]), np.zeros(3))}, duration=1.0)
