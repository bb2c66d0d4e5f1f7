"""Inverse dynamics by virtual work, friction, FRI and load split: physical properties.

The comparison with the independent Pinocchio model lives in test_dynamics_vs_pinocchio.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner import stability as st
from planner.dynamics import InverseDynamics
from planner.errors import SingularConfigurationError
from planner.kinematics.robot import RobotKinematics
from planner.model import RigidBody, load
from planner.optimization.baselines import HipShiftSetup, sinusoid_profile
from planner.rotations import quat_from_axis_angle


@pytest.fixture(scope="module")
def model():
    return load()


@pytest.fixture(scope="module")
def kin(model):
    return RobotKinematics(model)


@pytest.fixture(scope="module")
def idm(kin):
    return InverseDynamics(kin)


def _variant(model, **bodies):
    return dataclasses.replace(model, **bodies)


def _foot1_motion(kin, case: int, n: int = 81, period: float = 4.0):
    """Table 6.7-like foot-1 motions (source 6.4): out and back over ``period``:
    1 yaw, 2 roll, 3 x 0.5 m, 4 z 0.4 m; displacement amp (1 - cos(2 pi t / T)) / 2."""
    t = np.linspace(0.0, period, n)
    w = 2 * np.pi / period
    s, sd, sdd = (1 - np.cos(w * t)) / 2, w * np.sin(w * t) / 2, w * w * np.cos(w * t) / 2
    amp = {1: 0.25 * np.pi / 2, 2: 0.25 * np.pi / 4, 3: 0.5, 4: 0.15}[case]
    pose = np.repeat(kin.nominal[None], n, 0)
    twist = np.zeros((n, 18))
    accel = np.zeros((n, 18))
    if case in (1, 2):
        axis = np.array([0.0, 0.0, 1.0]) if case == 1 else np.array([1.0, 0.0, 0.0])
        pose[:, 7:10] += [0.0, 0.0, 0.1]  # lifted so that the foot can turn
        pose[:, 10:14] = [quat_from_axis_angle(axis, amp * v) for v in s]
        twist[:, 9:12] = np.outer(amp * sd, axis)
        accel[:, 9:12] = np.outer(amp * sdd, axis)
    else:
        k = 0 if case == 3 else 2
        pose[:, 7 + k] += amp * s
        twist[:, 6 + k] = amp * sd
        accel[:, 6 + k] = amp * sdd
    return t, pose, twist, accel


def _hip_shift_724(kin, period: float, n: int):
    """Source 7.4.4 scene at the nominal hip height: foot 2 ahead of foot 1 by 0.5 m, the hip
    moving 0.5 m along x with the (7.24) profile over ``period``."""
    setup = HipShiftSetup(amp=0.5, hip_height=kin.model.nominal_hip_height)
    t = np.linspace(0.0, period, n)
    x, v, a = sinusoid_profile(t, period, setup.amp)
    pose = np.repeat(setup.base_pose(kin)[None], n, 0)
    twist = np.zeros((n, 18))
    accel = np.zeros((n, 18))
    pose[:, 0] += x
    twist[:, 0] = v
    accel[:, 0] = a
    return t, pose, twist, accel


def test_statics_ground_reaction_balances_weight(model, kin, idm):
    """At rest every consistent split gives a total ground force equal to the weight and a
    global FRI at the GCoM."""
    z = np.zeros(18)
    ds = idm.double_support(kin.nominal, z, z)
    pos = kin.positions(kin.nominal)
    contacts = st.foot_contacts(model, pos)
    masses = np.array([b[0] for b in kin.body_mass_data()])
    rng = np.random.default_rng(0)
    tau0 = np.linalg.lstsq(ds.A[0], ds.b[0], rcond=None)[0]
    null = np.linalg.svd(ds.A[0])[2][6:]
    for _ in range(5):
        tau = tau0 + rng.normal(scale=50.0, size=6) @ null
        w = ds.ground_wrenches(tau[None])[0]
        assert np.allclose(w[:, :3].sum(0), [0, 0, model.total_mass * model.gravity], atol=1e-8)
        w_world = sum(st.transport_wrench(w[i], contacts.origin[0, i], np.zeros(3)) for i in range(2))
        fri = st.fri_from_wrench(w_world[None], np.zeros((1, 3)), contacts.sole_height[:, 0])
        assert np.allclose(fri, st.gcom(pos["body_com"], masses), atol=1e-9)


def test_statics_massless_limbs_actuators_carry_the_hip(model):
    """With massless limbs (two-force members) the actuators' vertical forces on the hip sum to
    its weight, and the stance leg's alone to the weight of hip and hanging foot."""
    tiny = RigidBody(mass=1e-9, com=np.zeros(3), inertia=np.eye(3) * 1e-12)
    light = _variant(model, sleeve=tiny, shaft=tiny)
    kin = RobotKinematics(light)
    idm = InverseDynamics(kin)
    z = np.zeros(18)
    ss = idm.single_support(kin.nominal, z, z, stance=2)
    e = kin.basic(kin.nominal)["unit"][0]
    up = -(ss.force[0] * e[:, 2])  # pushing apart pushes the hip along -e
    assert up.sum() == pytest.approx(light.hip.mass * light.gravity, rel=1e-9)
    hanging = light.legs[0].foot.mass
    assert up[6:].sum() == pytest.approx((light.hip.mass + hanging) * light.gravity, rel=1e-9)


def _symmetric_limbs(model):
    """The model with the limb bodies' off-axis mass data removed (centres of mass on the
    limb axis, principal axes along the body frame): then the robot is symmetric about the
    legs' y-z planes and, but for the feet, about the x-z plane."""
    def sym(body):
        i = np.diag(np.diag(body.inertia))
        return RigidBody(mass=body.mass, com=np.array([0.0, 0.0, body.com[2]]), inertia=i)

    return _variant(model, sleeve=sym(model.sleeve), shaft=sym(model.shaft))


def test_symmetry_of_foot1_roll(model):
    """Foot-1 roll (Table 6.7 case 2) is symmetric about leg 1's y-z plane: forces on A, B, C
    equal those on F, E, D, exactly when the limb bodies' mass data are symmetric too."""
    sym_model = _symmetric_limbs(model)
    for m, tol in ((sym_model, 1e-6), (model, None)):
        kin = RobotKinematics(m)
        idm = InverseDynamics(kin)
        _, pose, twist, accel = _foot1_motion(kin, 2, n=21)
        f = idm.single_support(pose, twist, accel, stance=2).force[:, :6]
        diff = np.abs(f[:, :3] - f[:, [5, 4, 3]]).max() / np.abs(f).max()
        if tol is None:
            print(f"foot-1 roll asymmetry with the real (off-axis) limb mass data: {diff:.3%}")
        else:
            assert diff < tol, diff


def test_swing_variants_agree_when_hip_is_still(kin, idm):
    _, pose, twist, accel = _foot1_motion(kin, 3, n=11)
    a = idm.single_support(pose, twist, accel, stance=2, phase="swing_both")
    b = idm.single_support(pose, twist, accel, stance=2, phase="swing_one")
    assert np.allclose(a.force, b.force, rtol=1e-9, atol=1e-8)
    assert np.allclose(b.force_friction[:, 6:], b.force[:, 6:])  # braked leg: no friction
    twist2 = twist.copy()
    twist2[:, 0] = 0.1
    with pytest.raises(ValueError, match="hip must be at rest"):
        idm.single_support(pose, twist2, accel, stance=2, phase="swing_one")


def test_friction_dominates_the_swinging_leg(kin, idm):
    """Source 6.4: with friction, the swinging leg's forces are dominated by the friction."""
    _, pose, twist, accel = _foot1_motion(kin, 4, n=81)
    ss = idm.single_support(pose, twist, accel, stance=2)
    fric = ss.force_friction[:, :6] - ss.force[:, :6]
    moving = np.abs(ss.length_rate[:, :6]) > 0.01
    assert moving.mean() > 0.5
    assert np.median(np.abs(fric[moving]) / np.abs(ss.force[:, :6][moving])) > 1.0


def test_friction_reversal_is_a_smoothed_coulomb_jump(model, idm):
    """Through a direction reversal the friction changes by 2 x Coulomb (times the breakaway
    bump) within a few smoothing speeds, and is odd and monotone outside the bump."""
    fr = model.actuator.friction
    v = np.linspace(-0.05, 0.05, 2001)
    f = idm.friction(v)
    assert np.allclose(f, -f[::-1])
    vs = fr.smooth_velocity
    jump = idm.friction(np.array([5 * vs]))[0] - idm.friction(np.array([-5 * vs]))[0]
    assert jump == pytest.approx(2 * (fr.coulomb + fr.viscous * 5 * vs), rel=0.01)
    far = v > 4 * vs
    assert np.all(np.diff(f[far]) > 0)
    assert f.max() <= fr.static_factor * fr.coulomb + fr.viscous * 0.05 + 1e-9


def test_singular_jacobian_is_reported(kin, idm):
    """Foot 1 yawed by 90 deg is a singular 6-3 configuration: a clear error, not garbage."""
    pose = kin.nominal.copy()
    pose[7:10] += [0.0, 0.0, 0.1]
    pose[10:14] = quat_from_axis_angle([0, 0, 1], np.pi / 2)
    det = np.linalg.det(kin.leg_jacobian_in_hip(pose)[0, 0])
    assert abs(det) < 1e-12
    z = np.zeros(18)
    with pytest.raises(SingularConfigurationError, match="singular at sample 0"):
        idm.single_support(pose, z, z, stance=2)


def test_qp_split_feasible_symmetric_and_cheaper(model, kin, idm):
    z = np.zeros(18)
    pose = kin.nominal
    ds = idm.double_support(pose, z, z)
    contacts = st.foot_contacts(model, kin.positions(pose))
    tau_qp = st.split("qp", ds, contacts, model)
    tau_src = st.split("source", ds, contacts, model)
    for tau in (tau_qp, tau_src):
        assert np.abs(ds.residual(tau)).max() < 1e-6
    w = ds.ground_wrenches(tau_qp)
    for i in range(2):
        fri = st.fri_from_wrench(w[:, i], contacts.origin[:, i], contacts.sole_height[:, i])
        assert st.polygon_margin(fri, contacts.polygon[i])[0] >= model.limits.fri_margin - 1e-6
    effort = lambda t: np.sum((t / model.actuator.force_max) ** 2)
    assert effort(tau_qp) <= effort(tau_src) + 1e-9


def test_qp_split_at_rest_is_symmetric_where_the_robot_is(model):
    """With symmetric limb bodies the robot is mirror-symmetric in y but for the feet (which
    no actuator carries at rest in double support, and whose soles differ): the QP split of
    leg 1 equals leg 2's limb by limb (the real model's C/D sleeves are not mirrored, so it
    is not symmetric there)."""
    m = _symmetric_limbs(model)
    kin = RobotKinematics(m)
    idm = InverseDynamics(kin)
    z = np.zeros(18)
    ds = idm.double_support(kin.nominal, z, z)
    contacts = st.foot_contacts(m, kin.positions(kin.nominal))
    tau = st.split("qp", ds, contacts, m)
    assert np.allclose(tau[0, :6], tau[0, 6:], rtol=1e-4, atol=1e-3), tau


def test_qp_split_infeasible_names_the_condition(model, kin, idm):
    """Hip far behind both feet: the local FRIs cannot be kept in the soles."""
    pose = kin.nominal.copy()
    pose[0] -= 0.3
    z = np.zeros(18)
    ds = idm.double_support(pose, z, z)
    contacts = st.foot_contacts(model, kin.positions(pose))
    with pytest.raises(st.LoadSplitInfeasible) as err:
        st.split("qp", ds, contacts, model)
    assert "local FRI" in err.value.details["condition"]


def test_swing_of_foot1_moves_the_fri_by_about_a_decimetre(model, kin, idm):
    """Source 7.3.2: foot 1 swinging 0.5 m along x with the hip still moves the stance-foot
    FRI by 98 mm from its target; our magnitude must be of that order (printed)."""
    _, pose, twist, accel = _foot1_motion(kin, 3, n=161)
    pose[:, 9] += 0.05  # foot lifted clear of the ground
    ss = idm.single_support(pose, twist, accel, stance=2)
    pos = kin.positions(pose)
    contacts = st.foot_contacts(model, pos)
    fri = st.fri_from_wrench(ss.ground_wrench, contacts.origin[:, 1], contacts.sole_height[:, 1])
    dev = np.linalg.norm(fri - contacts.target[:, 1], axis=1)
    print(f"7.3.2 swing without hip compensation: max FRI deviation {1e3 * dev.max():.1f} mm "
          f"(source: 98 mm)")
    assert 0.03 < dev.max() < 0.3


def test_hip_shift_24_stable_at_2s_not_at_1s(model, kin, idm):
    """Source 7.4.4: the hip moving 0.5 m along x in double support with (7.24) keeps the
    global FRI in the support polygon for T = 2 s and leaves it for T = 1 s. The feet stand
    0.5 m apart along x (foot 2 ahead), the hip starts over foot 1 and ends over foot 2."""
    results = {}
    for period in (2.0, 1.0):
        t, pose, twist, accel = _hip_shift_724(kin, period, 201)
        ds = idm.double_support(pose, twist, accel)
        pos = kin.positions(pose)
        contacts = st.foot_contacts(model, pos)
        taus = np.einsum("nij,nj->ni", np.linalg.pinv(ds.A), ds.b)
        w = ds.ground_wrenches(taus)
        zero = np.zeros((len(t), 3))
        w_world = sum(st.transport_wrench(w[:, i], contacts.origin[:, i], zero) for i in range(2))
        fri = st.fri_from_wrench(w_world, zero, contacts.sole_height[:, 0])
        hull = st.convex_hull(np.vstack([contacts.polygon[0][0], contacts.polygon[1][0]]))
        margin = st.polygon_margin(fri, hull)
        results[period] = margin.min()
        print(f"7.4.4 hip shift T = {period} s: min global FRI margin {1e3 * margin.min():.1f} mm")
    assert results[2.0] > 0.0
    assert results[1.0] < 0.0


def test_qp_split_keeps_local_fris_in_whenever_source_does(model, kin, idm):
    """Over the 7.4.4 hip shift (T = 2 s): at every sample where the source's split keeps both
    local FRIs inside their soles, the QP split does too, with no more effort."""
    t, pose, twist, accel = _hip_shift_724(kin, 2.0, 81)
    ds = idm.double_support(pose, twist, accel)
    contacts = st.foot_contacts(model, kin.positions(pose))
    tau_src = st.split("source", ds, contacts, model)

    def inside(tau):
        w = ds.ground_wrenches(tau)
        ok = np.ones(len(t), bool)
        for i in range(2):
            fri = st.fri_from_wrench(w[:, i], contacts.origin[:, i], contacts.sole_height[:, i])
            ok &= st.polygon_margin(fri, contacts.polygon[i]) >= -1e-9
        return ok

    src_ok = inside(tau_src)
    assert src_ok.any()
    rows = np.flatnonzero(src_ok)
    sub = st.FootContacts(contacts.origin[rows], contacts.sole_height[rows],
                          (contacts.polygon[0][rows], contacts.polygon[1][rows]), contacts.target[rows],
                          contacts.foot_mass, contacts.foot_com[rows])
    ds_sub = dataclasses.replace(ds, A=ds.A[rows], b=ds.b[rows], B=ds.B[rows], c=ds.c[rows],
                                 length_rate=ds.length_rate[rows])
    tau_qp = st.split_qp(ds_sub, sub, model, fri_margin=0.0, fz_min=0.0)
    w = ds_sub.ground_wrenches(tau_qp)
    for i in range(2):
        fri = st.fri_from_wrench(w[:, i], sub.origin[:, i], sub.sole_height[:, i])
        assert np.all(st.polygon_margin(fri, sub.polygon[i]) >= -1e-6)
    effort = lambda x: np.sum((x / model.actuator.force_max) ** 2, axis=1)
    assert np.all(effort(tau_qp) <= effort(tau_src[rows]) + 1e-9)
    print(f"source split keeps local FRIs inside at {src_ok.sum()}/{len(t)} samples; the QP at all of "
          f"those, with {np.mean(effort(tau_qp) / effort(tau_src[rows])):.2f} of the source's effort on average")


def test_support_hulls_share_one_hull_per_stance():
    """Samples whose sole corners differ by round-off share a hull; another stance gets its
    own; every hull is the convex hull of its samples' corners."""
    rng = np.random.default_rng(3)
    square = np.array([[0.1, 0.05], [-0.1, 0.05], [-0.1, -0.05], [0.1, -0.05]])
    stance_a = np.vstack([square + [0.0, 0.2], square - [0.0, 0.2]])
    stance_b = np.vstack([square + [0.3, 0.2], square - [0.0, 0.2]])
    corners = np.array([stance_a + rng.normal(0, 1e-13, stance_a.shape) for _ in range(5)]
                       + [stance_b] + [stance_a])
    hulls, which = st.support_hulls(corners)
    assert len(hulls) == 2 and list(which) == [which[0]] * 5 + [1 - which[0], which[0]]
    for i, c in enumerate(corners):
        np.testing.assert_allclose(hulls[which[i]], st.convex_hull(c), atol=1e-12)
    assert len(hulls[which[5]]) == 6 and len(hulls[which[0]]) == 4  # the offset foot: a hexagon
