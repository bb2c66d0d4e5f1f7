"""The source's heuristic searches (baselines for the optimizer): faithful to its equations and
its findings."""

from __future__ import annotations

import numpy as np
import pytest

from planner import stability as st
from planner.dynamics import InverseDynamics
from planner.kinematics.robot import RobotKinematics
from planner.model import load
from planner.optimization.baselines import (HipShiftSetup, fold_line_min_period, fold_line_profile, fold_line_search, fri_range, sinusoid_profile, support_polygon, table_6_7_case3)
from planner.optimization.baselines_swing import SwingSetup, balanced_hip, hip_compensation_search, polar_grid
from planner.optimization.minimum_time import rest_to_rest_time
from planner.optimization.search_scan import fold_line_grids, scan_settings, swing_search_settings


@pytest.fixture(scope="module")
def model_fns():
    kin = RobotKinematics(load())
    return kin, InverseDynamics(kin)


def test_fold_line_profile_travels_and_stops():
    t = np.linspace(0.0, 1.5, 3001)
    x, v, a = fold_line_profile(t, 1.5, 0.4, 0.75, 1.1, 0.5)
    assert x[-1] == pytest.approx(0.5)
    assert abs(v[-1]) < 1e-3 * np.abs(v).max()  # (7.25): equal areas, the hip stops
    assert np.all(np.diff(x) >= -1e-12)
    assert np.allclose(np.gradient(x, t), v, atol=2e-3)


def test_fold_line_grid_search_matches_the_source(model_fns):
    """Source 7.4.5 (hip 1 m, 0.5 m, |a| <= g/2): the best FRI range is 318 mm at T = 1.5 s,
    inside the 325 mm polygon; at T = 1.25 s and 1 s no profile stays inside."""
    kin, idm = model_fns
    best = {T: fold_line_search(kin, idm, T, HipShiftSetup()) for T in (1.5, 1.25, 1.0)}
    for T, b in best.items():
        print(f"fold-line grid search T = {T} s: FRI range {1e3 * b.fri_range:.1f} mm "
              f"(t_p, t_0, t_v = {np.round(b.params, 3)}), {b.evaluated} profiles in {b.wall_time_s:.2f} s")
    assert best[1.5].fri_range < 0.325
    assert best[1.25].fri_range > 0.325
    assert best[1.0].fri_range > best[1.25].fri_range


def test_fold_line_beats_the_sinusoid_at_the_same_time(model_fns):
    kin, idm = model_fns
    t = np.linspace(0.0, 1.5, 61)
    sin_range, _ = fri_range(kin, idm, HipShiftSetup(), t, *sinusoid_profile(t, 1.5, 0.5))
    fold = fold_line_search(kin, idm, 1.5, HipShiftSetup())
    assert fold.fri_range < sin_range


def test_table_6_7_case3_motion_goes_out_and_back():
    t = np.linspace(0.0, 4.0, 4001)
    x, v, a = table_6_7_case3(t)
    assert x.max() == pytest.approx(0.5) and x[2000] == pytest.approx(0.5)  # 0.5 m at T / 2
    assert abs(x[-1]) < 1e-12 and abs(v[0]) < 1e-12 and abs(v[-1]) < 1e-9
    assert np.allclose(np.gradient(x, t, edge_order=2), v, atol=1e-5)
    assert np.allclose(np.gradient(v, t, edge_order=2), a, atol=1e-4)
    x1, v1, _ = table_6_7_case3(t, out_and_back=False)
    assert x1[-1] == pytest.approx(0.5) and abs(v1[-1]) < 1e-9 and np.all(np.diff(x1) >= 0)


def test_balanced_hip_puts_the_static_fri_on_the_target(model_fns):
    kin, idm = model_fns
    setup = SwingSetup()
    pose = setup.base_pose(kin)
    pose[0:2] = balanced_hip(kin, idm, pose, setup.stance_foot)
    z = np.zeros(18)
    ss = idm.single_support(pose, z, z, stance=2)
    contacts = st.foot_contacts(kin.model, kin.positions(pose))
    fri = st.fri_from_wrench(ss.ground_wrench, contacts.origin[:, 1], contacts.sole_height[:, 1])
    assert np.linalg.norm(fri[0] - contacts.target[0, 1]) < 1e-6
    assert pose[1] > 0.1  # the hip leans over foot 2 (left)


def test_hip_search_integrates_7_12_and_picks_the_nearest_candidate(model_fns):
    """Short swing (1 s, 5 steps): positions, velocities and accelerations obey Table 7.1,
    every step stays within rho_max, and the chosen FRI is at least as near the target as
    holding the hip where it is."""
    kin, idm = model_fns
    setup = SwingSetup(amp=0.1, period=1.0, out_and_back=False)
    rho = 2e-3
    res = hip_compensation_search(kin, idm, setup, dt=0.2, rho_max=rho)
    dt = np.diff(res.t)
    x, v, a = res.hip, res.hip_velocity, res.hip_acceleration
    assert np.allclose(x[1:], x[:-1] + v[:-1] * dt[:, None] + 0.5 * a[1:] * dt[:, None] ** 2, atol=1e-12)
    assert np.allclose(v[1:], v[:-1] + a[1:] * dt[:, None], atol=1e-12)
    assert np.all(np.linalg.norm(np.diff(x, axis=0), axis=1) <= rho * (1 + 1e-9))
    assert res.evaluated >= len(dt) * len(polar_grid(3, 8))
    dist = np.linalg.norm(res.fri - res.target, axis=1)
    # the dense metric includes the grid points
    assert res.fri_metric >= dist.max() - 1e-12
    # step 1: the search beats staying put (the centre of the first grid)
    pose, twist, accel = setup.base_pose(kin), np.zeros(18), np.zeros(18)
    pose[0:2] = x[0]
    fp, fv, fa = setup.foot_motion(res.t[1:2])
    pose[7:10] += fp[0]
    twist[6:9], accel[6:9] = fv[0], fa[0]
    twist[0:2] = v[0]
    accel[0:2] = -2 * v[0] / dt[0]
    ss = idm.single_support(pose, twist, accel, stance=2)
    contacts = st.foot_contacts(kin.model, kin.positions(pose))
    still = st.fri_from_wrench(ss.ground_wrench, contacts.origin[:, 1], contacts.sole_height[:, 1])[0]
    assert dist[1] <= np.linalg.norm(still - res.target) + 1e-12


def test_hip_search_is_still_with_a_still_foot(model_fns):
    kin, idm = model_fns
    res = hip_compensation_search(kin, idm, SwingSetup(amp=0.0, lift=0.0, period=0.6), dt=0.2)
    assert np.abs(res.hip - res.hip[0]).max() < 1e-12
    assert res.fri_metric < 1e-6 and res.fri_metric_uncompensated < 1e-6


def test_fold_line_limits_and_period_bisection(model_fns):
    """With the actuator and joint limits the admissible profiles are a subset (never a
    smaller FRI range); the bisection brackets the shortest feasible T within its tolerance."""
    kin, idm = model_fns
    setup = HipShiftSetup(amp=0.4)
    scan = fold_line_min_period(kin, idm, setup, t_lo=1.375, t_hi=1.5, tol=0.2)
    free = scan.results[1.5]
    limited = fold_line_search(kin, idm, 1.5, setup, actuator_limits=True)
    assert limited.evaluated <= free.evaluated
    assert limited.fri_range >= free.fri_range and limited.best_margin <= free.best_margin
    print(f"fold-line, 0.4 m shift: shortest feasible T in ({scan.lower:.3f}, {scan.best_period:.3f}] s")
    assert scan.results[scan.best_period].feasible and not scan.results[scan.lower].feasible
    assert scan.best_period - scan.lower <= 0.2
    hull = support_polygon(kin, setup)
    best = scan.results[scan.best_period]
    assert best.best_margin >= 0.0
    assert np.all(st.polygon_margin(best.fri, hull) >= best.margin - 1e-12)


def test_rest_to_rest_time():
    assert rest_to_rest_time(0.4, np.inf, 4.0) == pytest.approx(2 * np.sqrt(0.1))
    # bang-bang below the speed limit, cruise above it; continuous at the switch
    assert rest_to_rest_time(0.25, 0.5, 1.0) == pytest.approx(1.0)
    assert rest_to_rest_time(1.0, 0.5, 1.0) == pytest.approx(2.5)
    assert rest_to_rest_time(0.25 + 1e-9, 0.5, 1.0) == pytest.approx(1.0, abs=1e-6)


def test_hip_search_reports_whether_its_motion_keeps_the_leg_limits(model_fns):
    """The search checks no limit (as in the source); its result says whether the dense
    motion keeps them: a short swing does, the 0.5 m one reaches beyond leg 1's longest
    actuator before touch-down (the hip stays at its height and barely moves)."""
    kin, idm = model_fns
    short = hip_compensation_search(kin, idm, SwingSetup(amp=0.1, period=3.0, out_and_back=False))
    assert short.limits_kept and short.first_limit_break_s is None
    long = hip_compensation_search(kin, idm, SwingSetup(amp=0.5, period=3.0, out_and_back=False))
    assert not long.limits_kept
    assert 1.5 < long.first_limit_break_s <= 3.0


def _fake_search(table: dict[int, tuple[float, float]]):
    """A search whose metric and wall time per setting ``k`` come from ``table``; records
    the settings it ran."""
    ran = []

    def run(setting):
        ran.append(setting["k"])
        return table[setting["k"]]
    return run, ran


def test_scan_settings_spends_its_budget_and_keeps_the_best():
    run, ran = _fake_search({0: (0.05, 0.4), 1: (0.02, 0.4), 2: (0.03, 0.4), 3: (0.001, 0.4)})
    scan = scan_settings(run, [dict(k=k) for k in range(4)], budget_s=1.0)
    assert ran == [0, 1, 2]  # the third crosses the budget, and still counts
    assert scan.best == 1 and scan.best_metric == 0.02 and scan.best_setting == dict(k=1)
    assert scan.best_found_s == pytest.approx(0.8)
    assert scan.elapsed_s == pytest.approx(1.2)
    assert scan.reached_s is None


def test_scan_settings_stops_at_the_target_and_records_when():
    run, ran = _fake_search({0: (0.05, 0.1), 1: (float("nan"), 0.2), 2: (0.01, 0.3), 3: (0.001, 0.1)})
    scan = scan_settings(run, [dict(k=k) for k in range(4)], budget_s=10.0, target=0.02)
    assert ran == [0, 1, 2]
    assert scan.reached_s == pytest.approx(0.6)
    assert scan.best == 2  # a NaN metric (a diverged search) never wins
    with pytest.raises(ValueError, match="budget_s"):
        scan_settings(run, [], budget_s=0.0)
    with pytest.raises(ValueError, match="no setting"):
        _ = scan_settings(run, [], budget_s=1.0).best


def test_search_settings_run_cheapest_first():
    swing = swing_search_settings(3.0, intervals=(2, 5), radii_m=(1e-3, 1e-2), grids=((3, 8),))
    assert [round(s["dt"], 6) for s in swing] == [1.5, 1.5, 0.6, 0.6]
    assert {s["rho_max"] for s in swing} == {1e-3, 1e-2}
    grids = [s["grid"] for s in fold_line_grids()]
    assert grids == sorted(grids) and grids[0] == 9
