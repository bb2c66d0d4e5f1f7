"""The source's heuristic searches (baselines for the optimizer) reproduce its findings."""

from __future__ import annotations

import numpy as np
import pytest

from planner.dynamics import InverseDynamics
from planner.kinematics.robot import RobotKinematics
from planner.model import load
from planner.optimization.baselines import (
    HipShiftSetup,
    fold_line_profile,
    fold_line_search,
    fri_range,
    sinusoid_profile,
)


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
