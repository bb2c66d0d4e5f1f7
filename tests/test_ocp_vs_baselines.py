"""The step optimizer against the source's heuristic searches, on the same problems (issue 4).

- 7.3.2: foot 1 swings 0.5 m along x while foot 2 stands; the source searches a hip
  compensation trajectory time step by time step (:func:`hip_compensation_search`; 98 -> 36
  mm in the source). The optimizer plans the ``swing`` step from the same feet and hip
  height. Both are measured by the largest distance of the stance foot's FRI from its sole
  centroid during single support (7.10).
- 7.4.5: the double-support hip shift at hip height 1 m, against the fold-line grid search
  (:func:`fold_line_search`): the "FRI range" at T = 1.5 s, and the shortest feasible
  duration (FRI inside the support polygon, hip acceleration <= g/2).

The hip shift is the source's scene with 0.4 m instead of 0.5 m (foot 2 0.4 m ahead, the hip
from over foot 1 to over foot 2): in this reconstructed geometry the 0.5 m end pose breaks
the (5.1) motor-collision curve of limb 1F, and with the assumed 0.25 m/s actuators even
0.45 m cannot be shifted in 1.5 s (docs/optimization.md, "Baselines"). The baselines run on
the same 0.4 m scene.

Solves dominate the run time: one planner per module, every solve a module fixture, the
minimum-time trials on the grid of the 1.5 s shift (one NLP, warm starts).
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import reconstruction_2026
from planner.optimization.baselines import (HipShiftSetup, fold_line_min_period, fold_line_search, plan_fri_range, plan_stance_fri_metric)
from planner.optimization.baselines_swing import SwingSetup, hip_compensation_search
from planner.optimization.minimum_time import minimum_time_shift, shift_time_lower_bound
from planner.optimization.phases import Stance, phases_for
from planner.checks import DenseChecker
from planner.optimization.planner import StepPlanner, nominal_stance
from planner.optimization.transcription import OcpOptions

#: 7.3.2 swing request: total duration [s] (weight shift, swing, weight back = 1 : 2 : 1),
#: grid density [1/s], swing length along x [m]
SWING_DURATION = 6.0
SWING_KNOTS_PER_SECOND = 6.0
SWING_LENGTH = 0.5
#: (the optimizer's separating plane between the legs is off by default: the dense check
#: measures the real distance between the legs' limbs)
SWING_OPTIONS = OcpOptions(knots_per_second=SWING_KNOTS_PER_SECOND)
#: the same OCP weighted for the compared metric (the stance FRI's distance from its target)
SWING_FRI_OPTIONS = OcpOptions(knots_per_second=SWING_KNOTS_PER_SECOND, w_fri=100.0)
#: search settings around the best a budgeted scan finds (benchmarks/bench_optimizer.py):
#: three to four time steps of the 3 s swing, radii of 20-100 mm
TUNED_SEARCHES = [dict(dt=dt, rho_max=rho) for dt in (0.75, 1.0) for rho in (0.02, 0.05, 0.1)]
#: 7.4.5 hip shift (see the module docstring for 0.4 m)
SHIFT = HipShiftSetup(amp=0.4, hip_height=1.0)
SHIFT_PERIOD = 1.5
SHIFT_OPTIONS = OcpOptions(objective="fri_range")
#: grid intervals of every minimum-time trial: those of the 1.5 s shift
SHIFT_INTERVALS = 12
MIN_TIME_TOL = 0.1
MIN_TIME_MAX_ITER = 60


@pytest.fixture(scope="module")
def planner() -> StepPlanner:
    # the source's searches bound no jerk: the optimizer is compared under the same limits,
    # on the model they were tuned on (the frozen reconstruction with the first envelope)
    return StepPlanner(reconstruction_2026(), checker=DenseChecker)


def _swing_request(planner: StepPlanner) -> dict:
    start = nominal_stance(planner.kin)
    target = {"foot": 1, "pose": (start.foot1[0] + [SWING_LENGTH, 0.0, 0.0], np.zeros(3))}
    return {"start": start, "target": target, "duration": SWING_DURATION}


def _shift_request(planner: StepPlanner) -> tuple[Stance, tuple[np.ndarray, np.ndarray]]:
    """Start stance and goal hip pose of ``SHIFT``."""
    base = SHIFT.base_pose(planner.kin)
    zero = np.zeros(3)
    start = Stance((base[0:3].copy(), zero), (base[7:10].copy(), zero), (base[14:17].copy(), zero))
    return start, (base[0:3] + [SHIFT.amp, 0.0, 0.0], zero)


@pytest.fixture(scope="module")
def swing_ocp(planner):
    """Foot 1 by 0.5 m along x from the nominal stance (the optimizer shifts the weight onto
    foot 2 itself; the metric is taken in single support only)."""
    return planner.plan("swing", options=SWING_OPTIONS, **_swing_request(planner))


@pytest.fixture(scope="module")
def swing_fri_ocp(planner):
    """The swing with the FRI's distance from its target weighted 10x the default."""
    return planner.plan("swing", options=SWING_FRI_OPTIONS, **_swing_request(planner))


def _swing_setup(planner: StepPlanner) -> SwingSetup:
    req = _swing_request(planner)
    plan = phases_for(planner.model, "swing", req["start"], target=req["target"], duration=req["duration"])
    single = sum(p.duration for p in plan.phases if p.support != "both")
    return SwingSetup(amp=SWING_LENGTH, period=single, out_and_back=False)


@pytest.fixture(scope="module")
def swing_baseline(planner):
    """The source's search on the same swing: foot 1 0.5 m forward in the optimizer's
    single-support time (the forward half of Table 6.7's case 3)."""
    req = _swing_request(planner)
    plan = phases_for(planner.model, "swing", req["start"], target=req["target"], duration=req["duration"])
    single = sum(p.duration for p in plan.phases if p.support != "both")
    setup = SwingSetup(amp=SWING_LENGTH, period=single, out_and_back=False)
    return hip_compensation_search(planner.kin, planner.idm, setup)


@pytest.fixture(scope="module")
def shift_ocp(planner):
    start, hip = _shift_request(planner)
    return planner.plan("shift", start=start, target={"hip": hip}, duration=SHIFT_PERIOD,
                        options=SHIFT_OPTIONS)


def test_swing_ocp_keeps_the_fri_nearer_its_target_than_the_hip_search(planner, swing_ocp, swing_baseline):
    ver = swing_ocp.verification
    assert ver.ok, ver.violations[:3]
    ocp = plan_stance_fri_metric(planner.kin, ver, swing_ocp.trajectory.support)
    base = swing_baseline
    source = hip_compensation_search(planner.kin, planner.idm, SwingSetup())  # Table 6.7 case 3, 4 s
    print(f"\n7.3.2 swing of foot 1 by {SWING_LENGTH} m in {base.t[-1]:.1f} s, max stance-FRI distance "
          f"from its target: hip still {1e3 * base.fri_metric_uncompensated:.1f} mm, source's search "
          f"{1e3 * base.fri_metric:.1f} mm ({base.evaluated} candidates, {base.wall_time_s:.2f} s), "
          f"optimizer {1e3 * ocp:.1f} mm ({swing_ocp.solver.iterations} iterations, "
          f"{swing_ocp.solver.solve_time_s:.1f} s); source 98 -> 36 mm")
    print(f"Table 6.7 case 3 (out and back, 4 s): hip still {1e3 * source.fri_metric_uncompensated:.1f} mm, "
          f"search {1e3 * source.fri_metric:.1f} mm in {source.wall_time_s:.2f} s")
    assert ocp <= base.fri_metric
    # the metric is that of single support, where the stance FRI must stay in the sole
    single = swing_ocp.trajectory.support != "both"
    assert single.sum() >= 0.4 * len(single)
    assert np.all(ver.margin[single] >= 0.0)
    # the searched hip actually compensates at first (it tracks the target), then fails
    assert np.abs(base.hip - base.hip[0]).max() > 1e-3


def test_swing_ocp_weighted_for_the_fri_beats_the_tuned_search(planner, swing_ocp, swing_fri_ocp):
    """Tuned, the search does far better than at the source-like setting (a few coarse time
    steps with large radii: 6-7 mm against 64 mm) and better than the optimizer at its default
    weights; the optimizer weighted for the same metric does better still, with every limit
    held, while the tuned searches' motions break a leg limit (the search checks none)."""
    ver = swing_fri_ocp.verification
    assert ver.ok, ver.violations[:3]
    ocp = plan_stance_fri_metric(planner.kin, ver, swing_fri_ocp.trajectory.support)
    default = plan_stance_fri_metric(planner.kin, swing_ocp.verification, swing_ocp.trajectory.support)
    setup = _swing_setup(planner)
    tuned = [hip_compensation_search(planner.kin, planner.idm, setup, **kw) for kw in TUNED_SEARCHES]
    best = min(tuned, key=lambda r: r.fri_metric)
    print(f"\n7.3.2 swing: tuned search {1e3 * best.fri_metric:.1f} mm (dt {best.t[1]:.2f} s), optimizer "
          f"{1e3 * ocp:.1f} mm weighted for the FRI, {1e3 * default:.1f} mm at the default weights")
    assert best.fri_metric < default  # the weights matter, as the search's settings do
    assert ocp < best.fri_metric
    assert not any(r.limits_kept for r in tuned)


def test_shift_ocp_fri_range_is_at_most_the_fold_line_search(planner, shift_ocp):
    ver = shift_ocp.verification
    assert ver.ok, ver.violations[:3]
    ocp = plan_fri_range(planner.kin, ver, shift_ocp.trajectory.support)
    fold = fold_line_search(planner.kin, planner.idm, SHIFT_PERIOD, SHIFT)
    print(f"\n7.4.5 hip shift {SHIFT.amp} m at {SHIFT.hip_height} m in {SHIFT_PERIOD} s, FRI range: "
          f"fold-line search {1e3 * fold.fri_range:.1f} mm ({fold.evaluated} profiles, "
          f"{fold.wall_time_s:.2f} s), optimizer {1e3 * ocp:.1f} mm ({shift_ocp.solver.iterations} "
          f"iterations, {shift_ocp.solver.solve_time_s:.1f} s)")
    assert ocp <= fold.fri_range
    a_hip = np.linalg.norm(shift_ocp.trajectory.accel[:, 0:3], axis=1)
    assert a_hip.max() <= planner.model.gravity / 2 * (1 + 1e-6)


def test_minimum_time_shift_is_shorter_than_the_fold_line_search(planner, shift_ocp):
    """Both under the same constraints: hip acceleration <= g/2, the FRI inside the support
    polygon, and the actuator and joint limits that every plan must keep (the fold-line
    search discards profiles that break them)."""
    model = planner.model
    assert model.limits.hip_acceleration_max == pytest.approx(model.gravity / 2)
    start, hip = _shift_request(planner)
    best = minimum_time_shift(planner, start, hip, t_hi=SHIFT_PERIOD, tol=MIN_TIME_TOL,
                              intervals=SHIFT_INTERVALS, options=SHIFT_OPTIONS,
                              max_iter=MIN_TIME_MAX_ITER)
    assert best.result.verification.ok
    assert best.duration - best.lower <= MIN_TIME_TOL + 1e-12
    assert best.lower >= shift_time_lower_bound(planner.kin, start, hip) - 1e-12
    fold = fold_line_min_period(planner.kin, planner.idm, SHIFT, t_lo=best.duration, t_hi=1.6,
                                tol=MIN_TIME_TOL, actuator_limits=True)
    trials = ", ".join(f"{t.duration:.3f} s {'ok' if t.feasible else t.limit}" for t in best.trials)
    print(f"\nminimum-time hip shift {SHIFT.amp} m at {SHIFT.hip_height} m: optimizer {best.duration:.3f} s "
          f"(infeasible at {best.lower:.3f} s; {trials}; {best.wall_time_s:.0f} s), fold-line search "
          f"{fold.best_period:.3f} s (infeasible at {fold.lower:.3f} s, {fold.wall_time_s:.1f} s); source 1.5 s")
    # the grid search has no feasible profile at the optimizer's time: its best is longer
    assert not fold.results[best.duration].feasible
    assert best.duration < fold.best_period
