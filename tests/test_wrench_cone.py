"""The yaw moment of the sole's contact-wrench cone as rows (issue 21): the rows against the
check's closed form, and the double-support load split that keeps them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from planner import stability as st
from planner.checks.contacts import yaw_torque_bounds
from planner.dynamics.inverse import InverseDynamics
from planner.optimization.families.contacts import contact_function, foot_fields, sole_edges
from planner.stability.wrench_cone import YAW_ROWS, sole_rectangle, yaw_rows


def test_yaw_rows_hold_exactly_when_the_closed_form_does():
    """Random wrenches about the rectangle's centre: the eight rows are all >= 0 iff
    ``tau_min <= tau_z <= tau_max`` of the check's closed form (Caron et al. 2015, Prop. 1),
    and the smallest row is zero on the bounds themselves."""
    rng = np.random.default_rng(5)
    x, y, mu = 0.156, 0.09, 0.42
    rows = yaw_rows(x, y, mu)
    assert rows.shape == (YAW_ROWS, 6)
    w = np.column_stack([rng.normal(0, 0.2, (2000, 2)), np.ones(2000), rng.normal(0, [0.04, 0.08], (2000, 2)),
                         rng.normal(0, 0.05, 2000)])
    lo, hi = yaw_torque_bounds(w, x, y, mu)
    by_rows = (w @ rows.T >= 0.0).all(axis=1)
    closed = (lo <= w[:, 5]) & (w[:, 5] <= hi)
    assert (by_rows == closed).all()
    assert 200 < closed.sum() < 1800  # (both kinds drawn)
    for bound in (lo, hi):
        on = w.copy()
        on[:, 5] = bound
        ok = lo <= hi
        assert np.abs((on[ok] @ rows.T).min(axis=1)).max() < 1e-12


def _yaw_margin(model, pos, wrench, foot):
    """Distance of each sample's yaw moment inside the check's bounds (N,) [N m]."""
    leg = model.legs[foot - 1]
    centre_xy, half_x, half_y = sole_rectangle(leg.sole)
    rot, origin = pos["body_rotation"][:, foot], pos["body_origin"][:, foot]
    centre = origin + np.einsum("nij,j->ni", rot, np.append(centre_xy, -leg.sole_offset))
    about = st.transport_wrench(wrench, origin, centre)
    local = np.concatenate([np.einsum("nji,nj->ni", rot, about[:, :3]), np.einsum("nji,nj->ni", rot, about[:, 3:])], 1)
    lo, hi = yaw_torque_bounds(local, half_x, half_y, model.limits.friction_mu / np.sqrt(2.0))
    return np.minimum(local[:, 5] - lo, hi - local[:, 5])


def test_the_split_keeps_the_yaw_moment_the_least_effort_split_breaks(model, kin):
    """The hip at the nominal stance yawing faster and faster (0 .. 20 rad/s^2) in double
    support: the least-effort split without the yaw rows twists a sole out of its cone at
    20 rad/s^2; with them every foot keeps inside it, and at 30 rad/s^2 no split can, which
    the split names."""
    idm = InverseDynamics(kin)
    accels = np.array([0.0, 10.0, 20.0])
    pose = np.repeat(kin.nominal[None], len(accels), 0)
    acc = np.zeros((len(accels), 18))
    acc[:, 5] = accels
    ds = idm.double_support(pose, np.zeros_like(acc), acc)
    pos = kin.positions(pose)
    contacts = st.foot_contacts(model, pos)
    free = st.split_qp(ds, dataclasses.replace(contacts, sole_axes=None), model)
    kept = st.split_qp(ds, contacts, model)
    w_free, w_kept = ds.ground_wrenches(free), ds.ground_wrenches(kept)
    assert min(_yaw_margin(model, pos, w_free[:, f - 1], f)[-1] for f in (1, 2)) < -1.0  # [N m]
    for f in (1, 2):
        assert (_yaw_margin(model, pos, w_kept[:, f - 1], f) >= -1e-6).all()
    np.testing.assert_allclose(kept[0], free[0], atol=1e-4)  # (at rest the rows do not bind)
    acc[-1, 5] = 30.0
    ds = idm.double_support(pose, np.zeros_like(acc), acc)
    with pytest.raises(st.LoadSplitInfeasible) as err:
        st.split_qp(ds, contacts, model)
    assert "yaw moment" in err.value.details["condition"] and err.value.details["sample"] == 2


def test_the_optimizers_contact_rows_bound_the_yaw_moment(model, kin):
    """The OCP's contact function of one knot (foot 2 standing, yawed 30 deg and pitched on a
    slope, foot 1 likewise): its yaw rows are >= 0 exactly when the check's closed form holds,
    on random wrenches about the foot origins in world axes."""
    n_edges = sole_edges(model)
    mu = model.limits.friction_mu / np.sqrt(2.0)
    rectangles = [sole_rectangle(leg.sole)[1:] for leg in model.legs]
    fn, names, n_p = contact_function(n_edges, mu, rectangles)
    fields = foot_fields(n_edges)
    n_foot = sum(fields.values())
    pose = kin.nominal.copy()
    for b, rpy in ((1, (0.1, -0.15, 0.5)), (2, (-0.05, 0.17, -0.4))):
        pose[7 * b + 3 : 7 * b + 7] = Rotation.from_euler("xyz", rpy).as_quat()
    pos = kin.positions(pose[None])
    p = np.zeros(n_p)
    for f in (1, 2):
        at = (f - 1) * n_foot
        offs = {}
        for name, size in fields.items():
            offs[name] = slice(at, at + size)
            at += size
        leg = model.legs[f - 1]
        rot, origin = pos["body_rotation"][0, f], pos["body_origin"][0, f]
        p[offs["origin"]] = origin
        p[offs["frame"]] = np.eye(3).ravel(order="F")
        p[offs["axes"]] = rot.ravel(order="F")
        p[offs["centre"]] = origin + rot @ np.append(sole_rectangle(leg.sole)[0], -leg.sole_offset)
    rng = np.random.default_rng(8)
    yaw = np.array([n.endswith("_yaw_torque") for n in names])
    agree = 0
    for _ in range(300):
        w = np.zeros((1, 12))
        for f in (1, 2):
            w[0, 6 * (f - 1) : 6 * f] = np.concatenate([rng.normal(0, 0.15, 2), [0.5], rng.normal(0, 0.03, 3)])
        rows = np.asarray(fn(w[0], 0.0, p)[0]).ravel()
        for f in (1, 2):
            mine = yaw & np.char.startswith(np.array(names), f"foot{f}_")
            margin = _yaw_margin(model, pos, w[:, 6 * (f - 1) : 6 * f], f)[0]
            assert (rows[mine].min() >= 0.0) == (margin >= 0.0), (f, rows[mine].min(), margin)
            agree += margin >= 0.0
    assert 30 < agree < 570
