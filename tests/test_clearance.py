"""Distance between the legs: segment distances against brute force, the nominal stance."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as hs

from planner.kinematics.clearance import LIMB_CLEARANCE, leg_distance, segment_distances
from planner.kinematics.robot import RobotKinematics

coord = hs.floats(-1.0, 1.0, allow_nan=False)
point = hs.tuples(coord, coord, coord).map(np.array)


@settings(max_examples=200, deadline=None)
@given(point, point, point, point)
def test_segment_distance_is_the_minimum_over_both_segments(p0, p1, q0, q1):
    """Closed form against a dense grid of point pairs (never larger; close to it)."""
    s = np.linspace(0.0, 1.0, 201)
    a = p0 + s[:, None] * (p1 - p0)
    b = q0 + s[:, None] * (q1 - q0)
    brute = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1).min()
    exact = float(segment_distances(p0, p1, q0, q1))
    assert exact <= brute + 1e-6  # round-off of nearly parallel segments
    step = max(np.linalg.norm(p1 - p0), np.linalg.norm(q1 - q0)) / 200
    assert brute - exact <= step + 1e-9


def test_parallel_and_crossing_segments():
    z = np.zeros(3)
    ex, ey = np.eye(3)[0], np.eye(3)[1]
    assert np.isclose(segment_distances(z, ex, z + 0.3 * ey, ex + 0.3 * ey), 0.3)  # parallel
    assert np.isclose(segment_distances(-ex, ex, -ey + 0.2 * np.eye(3)[2], ey + 0.2 * np.eye(3)[2]), 0.2)
    assert np.isclose(segment_distances(z, ex, 2 * ex, 3 * ex), 1.0)  # collinear, apart


def test_legs_are_apart_at_the_nominal_stance_and_close_when_a_foot_crosses(model):
    kin = RobotKinematics(model)
    pose = np.repeat(kin.nominal[None], 2, 0)
    pose[1, 8] = 0.0  # foot 1 moved under the hip's centre line, next to foot 2
    gap = leg_distance(kin.positions(pose))
    print(f"nominal limb-to-limb distance between the legs: {1e3 * gap[0]:.0f} mm")
    assert gap[0] > LIMB_CLEARANCE
    assert gap[1] < gap[0]
