"""The yaw-moment rows of the contact-wrench cone (planner.stability.wrench_cone), the
optimizer's and the load split's, against the dense check's closed form."""

from __future__ import annotations

import numpy as np
import pytest

from planner.kinematics.robot import RobotKinematics
from planner.optimization import verify as vmod
from planner.stability import wrench_cone
from planner.stability.contacts import foot_contacts
from planner.stability.load_split import _yaw_rows
from planner.trajectory.coordinates import batch_platform_map


@pytest.mark.parametrize("x, y, mu", [(0.13, 0.075, 0.42), (0.156, 0.09, 0.3)])
def test_rows_are_the_closed_form(x, y, mu):
    """``r . w >= 0`` for all eight rows iff ``tau_min <= tau_z <= tau_max`` (random wrenches,
    both kinds drawn), and the rows' slack is the distance to the nearer bound."""
    rng = np.random.default_rng(7)
    rows = wrench_cone.yaw_rows(x, y, mu)
    w = np.column_stack([rng.normal(0, 0.25, (2000, 2)), np.ones(2000), rng.normal(0, [0.05, 0.1], (2000, 2)),
                         rng.normal(0, 0.06, 2000)])
    lo, hi = vmod.yaw_torque_bounds(w, x, y, mu)
    inside_rows = (w @ rows.T >= 0.0).all(axis=1)
    assert np.array_equal(inside_rows, (lo <= w[:, 5]) & (w[:, 5] <= hi))
    assert 200 < inside_rows.sum() < 1800
    slack = (w @ rows.T).min(axis=1)
    assert slack == pytest.approx(np.minimum(hi - w[:, 5], w[:, 5] - lo), abs=1e-12)


def test_rows_on_the_origin_wrench_match_the_check(model):
    """The load split's rows act on the ground wrench about the foot origin in world axes;
    the check transports it to the rectangle's centre in the foot's axes itself. Both agree on
    yawed and tilted feet."""
    kin = RobotKinematics(model)
    rng = np.random.default_rng(11)
    n = 200
    x = np.zeros((n, 18))
    x[:, 2] = 1.05
    x[:, 6:12] = [0.0, -0.211, 0.07, 0.0, 0.0, 0.0]
    x[:, 12:18] = [0.0, 0.211, 0.07, 0.0, 0.0, 0.0]
    x[:, 9:12] += rng.normal(0, [0.1, 0.1, 0.4], (n, 3))  # foot 1 tilted and yawed
    pose = batch_platform_map()(x, np.zeros_like(x), np.zeros_like(x))["pose"]
    pos = kin.positions(pose)
    contacts = foot_contacts(model, pos)
    leg = model.legs[0]
    centre, half = wrench_cone.sole_rectangle(leg.sole)
    mu = model.limits.friction_mu / np.sqrt(2.0)
    w = np.column_stack([rng.normal(0, 150, (n, 2)), np.full(n, 1000.0), rng.normal(0, 60, (n, 3))])
    by_rows = (np.einsum("nmj,nj->nm", _yaw_rows(contacts, 0, wrench_cone.yaw_rows(*half, mu)), w) >= 0).all(axis=1)
    found = []
    vmod._contact_violations(model, 1, np.arange(n), w, pos, contacts, None, 0.0, lambda *a: found.append(a), yaw=True)
    # (the check reports the first 20 violations of each kind: compare on its first 20 yaw ones)
    named = [f[2] for f in found if f[0] == "yaw_torque"]
    assert named == list(np.flatnonzero(~by_rows)[:20])
    assert 0 < (~by_rows).sum() < n
