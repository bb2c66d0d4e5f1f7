"""Ruckig initial guesses of the step optimizer: jerk-limited motions within the limits they
were calculated with, through the keyframes, at rest at both ends, checked against the leg
limits; Ipopt converges from them.

The NLP structures are built once (module fixtures; the straight steps share one grid size);
the one solve pair takes most of the file's time.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from planner.model import load
from planner.optimization.phases import phases_for
from planner.checks import DenseChecker
from planner.optimization.planner import StepPlanner, nominal_stance
from planner.optimization.ruckig_guess import (SWING_LIFT_EXTRA_M, GuessResult, hip_keyframes,
                                               ruckig_initial_guess)
from planner.optimization.solve import solve
from planner.optimization.transcription import StepProblem, build, state_at

DT = 1e-3  # dense sampling of the Ruckig trajectories [s]
SHIFT_TARGET = {"hip": (np.array([0.1, 0.0, 1.05]), np.zeros(3))}


@pytest.fixture(scope="module")
def planner() -> StepPlanner:
    return StepPlanner(load(), checker=DenseChecker)


def _problem(planner: StepPlanner, kind: str, **fields) -> StepProblem:
    plan = phases_for(planner.model, kind, nominal_stance(planner.kin), turn_segment_max=planner.turn_segment_max,
                      **fields)
    return build(planner.model, planner.knots, plan, planner.options, planner.structures)


@pytest.fixture(scope="module")
def straight(planner) -> tuple[StepProblem, GuessResult]:
    problem = _problem(planner, "straight", length=0.3, duration=4.0)
    return problem, ruckig_initial_guess(planner.model, planner.kin, problem)


@pytest.fixture(scope="module")
def shift(planner) -> tuple[StepProblem, GuessResult]:
    problem = _problem(planner, "shift", target=SHIFT_TARGET, duration=1.5)
    return problem, ruckig_initial_guess(planner.model, planner.kin, problem)


def _differences(motion) -> list[np.ndarray]:
    """Velocity, acceleration and jerk by first, second and third differences of the positions
    sampled every DT (each a weighted mean of the true derivative: bounded by its maximum)."""
    n = int(np.floor((motion.t1 - motion.t0) / DT)) + 1
    p = motion.at(motion.t0 + DT * np.arange(n))[0]
    return [np.diff(p, k, axis=0) / DT**k for k in (1, 2, 3)]


@pytest.mark.parametrize("case", ["straight", "shift"])
def test_motions_keep_the_limits_they_used(case, request):
    problem, guess = request.getfixturevalue(case)
    platforms = {m.platform for m in guess.motions}
    assert platforms == ({"hip", "foot1", "foot2"} if case == "straight" else {"hip"})
    for m in guess.motions:
        v, a, j = _differences(m)
        lim = m.limits
        assert np.all(np.abs(v) <= lim.velocity * (1 + 1e-6) + 1e-9), (m.platform, m.t0)
        assert np.all(np.abs(a) <= lim.acceleration * (1 + 1e-6) + 1e-8), (m.platform, m.t0)
        assert np.all(np.abs(j) <= lim.jerk * (1 + 1e-6) + 1e-5), (m.platform, m.t0)
        # a nominal step needs no more than the model-derived limits ...
        base = guess.limits.select(m.dofs)
        assert m.scale <= 1.0
        for used, derived in ((lim.velocity, base.velocity), (lim.acceleration, base.acceleration),
                              (lim.jerk, base.jerk)):
            assert np.all(used <= derived * (1 + 1e-12))
        # ... and the time-scaled time-optimal motion uses its whole time: some bound is reached
        reached = max(np.max(np.abs(v) / lim.velocity), np.max(np.abs(a) / lim.acceleration),
                      np.max(np.abs(j) / lim.jerk))
        assert reached > 0.95, (m.platform, m.t0, reached)
        # Ruckig's own velocities agree with the differences of its positions
        _, vel, _ = m.at(m.t0 + DT * (np.arange(len(v)) + 0.5))
        assert np.allclose(vel, v, atol=1e-4)
    assert not guess.notes and not guess.scaled_up


@pytest.mark.parametrize("case", ["straight", "shift"])
def test_guess_hits_the_keyframes_and_starts_and_ends_at_rest(case, request, planner):
    problem, guess = request.getfixturevalue(case)
    plan = problem.plan
    x, tau, jerk = problem.unpack(guess.x0)
    assert len(guess.x0) == len(problem.x0)
    assert np.all(guess.x0 >= problem.lbx) and np.all(guess.x0 <= problem.ubx)
    assert np.allclose(x, guess.sample(problem.times), atol=1e-12)  # nothing clipped: within bounds
    # start and goal at rest
    coords = lambda st: np.concatenate([np.r_[st.hip[0], st.hip[1]], np.r_[st.foot1[0], st.foot1[1]],
                                        np.r_[st.foot2[0], st.foot2[1]]])
    assert np.allclose(x[0, :18], coords(plan.start), atol=1e-12)
    assert np.allclose(x[-1, :18], coords(plan.goal), atol=1e-9)
    assert np.abs(x[0, 18:]).max() < 1e-12 and np.abs(x[-1, 18:]).max() < 1e-9
    # the phase boundaries: fixed hip poses, footholds at lift-off and touch-down, at rest
    fh = problem.index["footholds"]
    for (k0, k1), ph in zip(problem.index["phase_knots"], plan.phases):
        if ph.hip_end is not None:
            assert np.allclose(x[k1, 0:6], np.r_[ph.hip_end[0], ph.hip_end[1]], atol=1e-9)
            assert np.abs(x[k1, [*range(18, 24), *range(36, 42)]]).max() < 1e-9
        for k in (k0, k1):
            for f, c in fh[k].items():
                assert np.allclose(x[k, 6 * f : 6 * f + 6], c, atol=1e-9)
                assert np.abs(x[k, [*range(18 + 6 * f, 24 + 6 * f), *range(36 + 6 * f, 42 + 6 * f)]]).max() < 1e-9
        if ph.swing_foot is not None:  # the lift at mid swing, no vertical rate, decelerating
            f = ph.swing_foot
            t_mid = 0.5 * (problem.times[k0] + problem.times[k1])
            mid = guess.sample(np.array([t_mid]))[0]
            apex = 0.5 * (fh[k0][f][2] + fh[k1][f][2]) + planner.model.limits.swing_clearance + SWING_LIFT_EXTRA_M
            assert mid[6 * f + 2] == pytest.approx(apex, abs=1e-9)
            assert abs(mid[18 + 6 * f + 2]) < 1e-9 and mid[36 + 6 * f + 2] < 0.0
    for t, c in hip_keyframes(planner.model, problem):
        assert np.allclose(guess.sample(np.array([t]))[0, :6], c, atol=1e-9)
    # the knots' jerk is the Ruckig trajectory's mean jerk: the acceleration gaps close exactly
    assert np.allclose(state_at(x[:-1], jerk, problem.steps)[:, 36:] - x[1:, 36:], 0.0, atol=1e-9)
    assert guess.gap_residual < 0.05
    assert np.all(tau == 0.0)


@pytest.mark.parametrize("case", ["straight", "shift"])
def test_nominal_guesses_pass_the_leg_limit_check(case, request):
    problem, guess = request.getfixturevalue(case)
    assert guess.ok, guess.violations[:3]
    assert guess.violations == [] and guess.first is None
    assert all(v >= 0.0 for v in guess.min_margin.values()), guess.min_margin
    # the check covers the knots, the midpoints and a dense grid between them
    assert set(np.round(problem.point_times, 9)) <= set(np.round(guess.check_times, 9))
    assert len(guess.check_times) >= 100 * problem.times[-1]


def test_unreachable_step_is_reported(planner):
    """A 3 m step in 3.5 s: Ruckig needs more than the model-derived limits (noted), and the
    guessed poses put the legs out of reach (named: limit, limb, time)."""
    problem = _problem(planner, "straight", length=3.0, duration=3.5)
    guess = ruckig_initial_guess(planner.model, planner.kin, problem)
    assert not guess.ok
    assert guess.violations
    limit, limb, t, value, bound = guess.first
    assert limit in ("length", "cardan_sum", "cardan_af_curve", "dcj_section", "flare", "singularity_indicator")
    assert 0.0 <= t <= problem.times[-1]
    assert re.match(rf"{limit} \({limb}\) at t = {t:.3f} s: ", guess.violations[0])
    assert any(v.startswith("length (") for v in guess.violations)
    assert guess.min_margin["length_max"] < 0.0
    assert guess.scaled_up and any("scaled by" in n for n in guess.notes)
    print(f"3 m step: {len(guess.violations)} violations, first: {guess.violations[0]}")


def test_ipopt_converges_from_the_ruckig_guess(straight):
    problem, guess = straight
    default_x0 = problem.x0.copy()
    try:
        from_default = solve(problem)
        problem.x0 = guess.x0
        from_ruckig = solve(problem)
    finally:
        problem.x0 = default_x0
    print(f"straight 0.3 m / 3.5 s: default guess {from_default.iterations} iterations "
          f"({from_default.solve_time_s:.2f} s, {from_default.status}), Ruckig guess "
          f"{from_ruckig.iterations} iterations ({from_ruckig.solve_time_s:.2f} s, {from_ruckig.status}); "
          f"objectives {from_default.objective:.4f} / {from_ruckig.objective:.4f}")
    assert from_ruckig.success, from_ruckig.status
    assert from_ruckig.max_violation <= 1e-6
    x, _, _ = problem.unpack(from_ruckig.w)
    assert np.allclose(x[-1, 6:9] - x[0, 6:9], [0.3, 0.0, 0.0], atol=1e-9)
