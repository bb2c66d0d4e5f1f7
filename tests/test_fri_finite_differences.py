"""The recorded FRI is the ZMP of the delivered motion (issue 18).

The plan's FRI (global in double support, the stance foot's in single support) comes from the
motion's own accelerations. Here the accelerations are instead taken from the delivered
platform coordinates alone, by central differences at the output rate, and the whole-body
ZMP of all 27 bodies is computed from them with the same dynamics. A time law whose
accelerations jump (TOPP-RA's) misses this by centimetres; the optimizer's constant-jerk
motion, delivered under the revised envelope's jerk bounds, must meet it within 5 mm at every
sample of 100 Hz, except within 3 samples of a support change (where the support polygon, and
with it the FRI's definition, changes).
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.api import shared_planner
from planner.checks import verify
from planner.trajectory.dense import to_dense

RATE_HZ = 100.0
TOLERANCE_M = 0.005
GUARD = 3  # samples either side of a support change


@pytest.fixture(scope="module")
def planner():
    planner = shared_planner()
    if planner.model.actuator.jerk_max is None:
        pytest.fail("the default model carries the revised envelope's jerk bounds (docs/model.md)")
    return planner


def _finite_difference_fri(planner, request: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The recorded FRI (M, 2), the FRI from finite differences (M, 2) [m] and the mask of the
    samples compared."""
    timeline, _ = planner.gait_timeline({"steps": [request], "rate_hz": RATE_HZ})
    traj = timeline.sample(RATE_HZ)
    recorded = verify(planner.kin, planner.idm, traj)
    assert recorded.ok, recorded.violations[:3]
    h = 1.0 / RATE_HZ
    c = traj.coords[:, :18]
    cd = np.zeros_like(c)
    cdd = np.zeros_like(c)
    cd[1:-1] = (c[2:] - c[:-2]) / (2.0 * h)
    cdd[1:-1] = (c[2:] - 2.0 * c[1:-1] + c[:-2]) / h**2
    fd = to_dense(traj.t, np.hstack([c, cd, cdd]), traj.support, traj.phase)
    from_fd = verify(planner.kin, planner.idm, fd)
    keep = np.ones(len(traj.t), bool)
    keep[: GUARD + 1] = keep[-GUARD - 1 :] = False
    for k in np.flatnonzero(traj.support[1:] != traj.support[:-1]):
        keep[max(0, k - GUARD) : k + GUARD + 2] = False
    return np.asarray(recorded.fri), np.asarray(from_fd.fri), keep


@pytest.mark.parametrize("request_", [
    {"kind": "side", "length": 0.3},
    {"kind": "turn", "angle": 0.3},
    {"kind": "walk", "distance": 0.6},
], ids=["side", "turn", "walk"])
def test_recorded_fri_is_the_zmp_of_the_delivered_samples(planner, request_):
    recorded, from_fd, keep = _finite_difference_fri(planner, request_)
    error = np.linalg.norm(recorded - from_fd, axis=1)[keep]
    assert keep.sum() > 100 and np.isfinite(error).all()
    assert error.max() <= TOLERANCE_M, f"largest FRI difference {1e3 * error.max():.1f} mm"
    print(f"\n{request_['kind']}: largest FRI difference {1e3 * error.max():.2f} mm over {keep.sum()} samples")


def test_a_toppra_law_misses_it(retiming_model):
    """The measure can fail: TOPP-RA's smoothed law on the model without jerk bounds (its path
    speed's second derivative jumps) is centimetres off at some samples."""
    from planner.api import Planner

    recorded, from_fd, keep = _finite_difference_fri(Planner(retiming_model), {"kind": "side", "length": 0.3})
    error = np.linalg.norm(recorded - from_fd, axis=1)[keep]
    assert error.max() > 2 * TOLERANCE_M
    print(f"\nTOPP-RA's smoothed law, side 0.3 m: largest FRI difference {1e3 * error.max():.1f} mm")
