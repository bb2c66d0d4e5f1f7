"""Tests of the independent Pinocchio model (planner.verification).

They check physics, not just self-consistency: the statics against the virtual-work (potential
energy) identity, the dynamics against Pinocchio's own constrained forward dynamics and against
the rate of change of the total energy, the ZMP against the ground wrench, the kinematic input
convention against finite differences, and the leg's mirror symmetry.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pinocchio as pin
import pytest

from planner.model import RigidBody, load
from planner.verification import PinocchioRobot, VerificationError, matrix_to_quat, nominal_pose, quat_to_matrix
from planner.verification.urdf_export import urdf_coordinate_map

Z18 = np.zeros(18)


@pytest.fixture(scope="module")
def model():
    return load()


@pytest.fixture(scope="module")
def robot(model):
    return PinocchioRobot(model)


# ------------------------------------------------------------------ motion helpers


def trajectory(model, seed: int, fixed: tuple[str, ...] = (), amp: float = 1.0):
    """A smooth motion of the three platforms (quadratic in t, rotation about a fixed axis).

    Returns ``f(t) -> (pose (21,), twist (18,), accel (18,))`` with exact derivatives:
    p = p0 + c1 t + c2 t^2, R = R0 exp(u theta(t)), theta = d1 t + d2 t^2, so that
    omega = theta' R0 u and omega_dot = theta'' R0 u (world). Platforms named in ``fixed``
    stay at their (perturbed) initial pose.
    """
    rng = np.random.default_rng(seed)
    base = nominal_pose(model)
    blocks = []
    for i, name in enumerate(("hip", "foot1", "foot2")):
        p0 = base[7 * i:7 * i + 3] + rng.uniform(-0.03, 0.03, 3)
        r0 = quat_to_matrix(base[7 * i + 3:7 * i + 7]) @ pin.exp3(rng.uniform(-0.05, 0.05, 3))
        if name in fixed:
            c1 = c2 = np.zeros(3)
            d1 = d2 = 0.0
        else:
            c1, c2 = amp * rng.normal(0, 0.2, 3), amp * rng.normal(0, 0.5, 3)
            d1, d2 = amp * rng.normal(0, 0.3), amp * rng.normal(0, 0.8)
        u = rng.normal(size=3)
        blocks.append((p0, r0, c1, c2, d1, d2, u / np.linalg.norm(u)))

    def at(t: float):
        pose, twist, accel = [], [], []
        for p0, r0, c1, c2, d1, d2, u in blocks:
            th, dth, ddth = d1 * t + d2 * t * t, d1 + 2 * d2 * t, 2 * d2
            pose += [p0 + c1 * t + c2 * t * t, matrix_to_quat(r0 @ pin.exp3(u * th))]
            twist += [c1 + 2 * c2 * t, dth * (r0 @ u)]
            accel += [2 * c2, ddth * (r0 @ u)]
        return np.concatenate(pose), np.concatenate(twist), np.concatenate(accel)

    return at


def limb_lengths(model, pose):
    """Limb lengths (12,) straight from the model data (no Pinocchio)."""
    out = []
    p_h, r_h = pose[:3], quat_to_matrix(pose[3:7])
    for i, leg in enumerate(model.legs):
        p_f, r_f = pose[7 + 7 * i:10 + 7 * i], quat_to_matrix(pose[10 + 7 * i:14 + 7 * i])
        for j in range(6):
            k = (2, 0, 0, 1, 1, 2)[j]
            out.append(np.linalg.norm(p_f + r_f @ leg.foot_joints_in_foot[k] - p_h - r_h @ leg.hip_joints_in_hip[j]))
    return np.array(out)


def displaced_hip(pose, k: int, s: float):
    """Pose with the hip moved by s along world axis k (k < 3) or rotated by s about world
    axis k - 3 through its origin."""
    out = pose.copy()
    if k < 3:
        out[k] += s
    else:
        w = np.zeros(3)
        w[k - 3] = s
        out[3:7] = matrix_to_quat(pin.exp3(w) @ quat_to_matrix(pose[3:7]))
    return out


# ------------------------------------------------------------------ layout / mobility


def test_layout_and_mobility(model, robot):
    pm = robot.pin_model
    assert pm.nv == 90 and pm.nq == 93
    assert len(robot.constraint_models) == 12
    assert pin.computeTotalMass(pm) == pytest.approx(model.total_mass, rel=1e-12)
    assert robot.limb_names == [f"{i}{c}" for i in (1, 2) for c in "ABCDEF"]
    tree = robot._full
    st = robot.state(nominal_pose(model), Z18, Z18)
    assert st.loop_error < 1e-12
    jc = tree.loop_jacobian(st.q)
    assert np.linalg.matrix_rank(jc) == 72
    # with one foot welded to the ground the mechanism has exactly 12 DOF (one per actuator),
    # with both feet welded 6 (the hip), and the 12 prismatic rates parametrise them
    for grounded, dof in ((["foot1"], 12), (["foot1", "foot2"], 6)):
        rows = [jc]
        for g in grounded:
            jg = np.zeros((6, 90))
            jg[np.arange(6), tree.v_platform[g]] = 1.0
            rows.append(jg)
        j_all = np.vstack(rows)
        assert 90 - np.linalg.matrix_rank(j_all) == dof
    jg = np.zeros((6, 90))
    jg[np.arange(6), tree.v_platform["foot1"]] = 1.0
    null = np.linalg.svd(np.vstack([jc, jg]))[2][-12:].T
    assert np.linalg.matrix_rank(null[tree.v_act]) == 12


def test_lengths_and_rates_match_finite_differences(model, robot):
    """The input convention (world twist of the origin, classical accel): prismatic q, v, a of
    the consistent state equal the limb lengths and their FD time derivatives."""
    traj = trajectory(model, 3)
    t, h = 0.2, 1e-4
    pose, twist, accel = traj(t)
    st = robot.state(pose, twist, accel)
    tree = robot._full
    lengths = [limb_lengths(model, traj(t + s * h)[0]) for s in (-1, 0, 1)]
    np.testing.assert_allclose(st.lengths, lengths[1], atol=1e-12)
    np.testing.assert_allclose(st.q[[tree.model.idx_qs[li.slide] for li in tree.limbs]], lengths[1], atol=1e-12)
    np.testing.assert_allclose(st.v[tree.v_act], (lengths[2] - lengths[0]) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(st.a[tree.v_act], (lengths[2] - 2 * lengths[1] + lengths[0]) / h**2, atol=2e-4)
    # all joint velocities against a finite difference of the whole configuration
    q_m = robot.state(traj(t - h)[0], Z18, Z18).q
    q_p = robot.state(traj(t + h)[0], Z18, Z18).q
    v_fd = pin.difference(tree.model, q_m, q_p) / (2 * h)
    np.testing.assert_allclose(st.v, v_fd, atol=1e-6)


# ------------------------------------------------------------------ (a) statics


def test_statics_nominal_double_support(model, robot):
    """What balances what, exactly: at rest with both feet fixed, virtual work for a hip
    displacement delta (feet fixed) gives sum_j tau_j dL_j/d delta = M g dz_G/d delta, where the
    right side is the weight of everything above the feet *weighted by how far each body's
    centre of mass rises* (the hip 1, each sleeve about 0.98, each shaft about 0.025 at the
    nominal stance; the feet 0). For a vertical hip displacement dL_j/dz = -e_j,z, so the
    vertical components of the actuator forces on the hip, sum_j (-tau_j e_j,z), equal
    g (m_hip + sum m_sleeve zeta_sleeve + sum m_shaft zeta_shaft), about 610 N here: close to the
    weight of hip + sleeves (612 N), clearly less than everything above the feet (689 N),
    because the shafts' weight goes mostly straight into the feet. The identity holds for the
    particular solution and for any nullspace combination (internal forces do no work)."""
    pose = nominal_pose(model)
    tau_p, basis = robot.double_support_basis(pose, Z18, Z18)
    st = robot.state(pose, Z18, Z18)
    g, mass = model.gravity, model.total_mass
    h = 1e-6
    zeta = []
    for k in range(6):
        dl = (limb_lengths(model, displaced_hip(pose, k, h)) - limb_lengths(model, displaced_hip(pose, k, -h))) / (2 * h)
        dz = (robot.center_of_mass(displaced_hip(pose, k, h))[2] - robot.center_of_mass(displaced_hip(pose, k, -h))[2]) / (2 * h)
        zeta.append(dz)
        for tau in (tau_p, tau_p + basis @ np.array([30.0, -20.0, 10.0, 5.0, -40.0, 25.0])):
            assert tau @ dl == pytest.approx(mass * g * dz, abs=1e-6 * mass * g)
        if k == 2:
            np.testing.assert_allclose(dl, -st.units[:, 2], atol=1e-8)
    vertical = float(-(tau_p * st.units[:, 2]).sum())
    assert vertical == pytest.approx(mass * g * zeta[2], rel=1e-8)
    w_hip_sleeves = (model.hip.mass + 12 * model.sleeve.mass) * g
    w_above = w_hip_sleeves + 12 * model.shaft.mass * g
    assert abs(vertical - w_hip_sleeves) < 0.01 * w_hip_sleeves
    assert vertical < 0.95 * w_above
    # symmetric stance loads: all forces compress nothing in tension (limbs push the hip up)
    assert np.all(tau_p > 0)


def test_single_support_ground_wrench_is_total_weight(model, robot):
    pose = nominal_pose(model)
    sol = robot.single_support(pose, Z18, Z18, 2)
    w = sol.wrenches["foot2"]
    np.testing.assert_allclose(w[:3], [0, 0, model.total_mass * model.gravity], atol=1e-8)
    # the moment about the foot origin is that of the total weight at the CoM
    com = robot.center_of_mass(pose)
    lever = com - pose[14:17]
    np.testing.assert_allclose(w[3:], -np.cross(lever, [0, 0, -model.total_mass * model.gravity]), atol=1e-8)


# ------------------------------------------------------------------ (b) forward dynamics


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("stance", [1, 2])
def test_forward_dynamics_single_support(model, robot, seed, stance):
    traj = trajectory(model, seed + 10 * stance, fixed=(f"foot{stance}",))
    pose, twist, accel = traj(0.3)
    tau = robot.actuator_forces(pose, twist, accel, stance)
    assert np.abs(tau).max() > 10.0
    acc = robot.forward_dynamics(pose, twist, tau, [f"foot{stance}"])
    np.testing.assert_allclose(acc, accel, atol=1e-8)
    # a perturbed force visibly changes the motion (the check is not vacuous)
    acc2 = robot.forward_dynamics(pose, twist, tau + 1.0, [f"foot{stance}"])
    assert np.abs(acc2 - accel).max() > 1e-3


@pytest.mark.parametrize("seed", [0, 1])
def test_forward_dynamics_double_support(model, robot, seed):
    traj = trajectory(model, 100 + seed, fixed=("foot1", "foot2"))
    pose, twist, accel = traj(0.25)
    tau_p, basis = robot.double_support_basis(pose, twist, accel)
    np.testing.assert_allclose(basis.T @ basis, np.eye(6), atol=1e-10)
    rng = np.random.default_rng(seed)
    for tau in (tau_p, tau_p + basis @ rng.normal(0, 80, 6)):
        assert np.abs(robot.double_support_residual(pose, twist, accel, tau)).max() < 1e-8
        acc = robot.forward_dynamics(pose, twist, tau, ["foot1", "foot2"])
        np.testing.assert_allclose(acc, accel, atol=1e-8)
    # inconsistent forces leave a residual, and it is the missing hip wrench
    tau_bad = tau_p + rng.normal(0, 5, 12)
    res = robot.double_support_residual(pose, twist, accel, tau_bad)
    assert np.abs(res).max() > 1e-2
    # adding the residual as an external hip wrench would make the motion consistent: check
    # with the single-support solver's linearity instead: residual is affine in tau
    res2 = robot.double_support_residual(pose, twist, accel, 2 * tau_bad - tau_p)
    np.testing.assert_allclose(res2, 2 * res, atol=1e-8)


@pytest.mark.parametrize("swing", [1, 2])
def test_hip_fixed_swing_leg(model, robot, swing):
    stance = 3 - swing
    traj = trajectory(model, 7 + swing, fixed=("hip", f"foot{stance}"))
    pose, twist, accel = traj(0.4)
    f_swing = robot.swing_leg_forces_hip_fixed(pose, twist, accel, swing)
    f_all = robot.actuator_forces(pose, twist, accel, stance)
    np.testing.assert_allclose(f_swing, f_all[6 * (swing - 1):6 * swing], atol=1e-8)
    forces = np.zeros(12)
    forces[6 * (swing - 1):6 * swing] = f_swing
    acc = robot.forward_dynamics(pose, twist, forces, ["hip", f"foot{stance}"])
    np.testing.assert_allclose(acc, accel, atol=1e-8)


def test_power_equals_energy_rate(model, robot):
    """Single support: actuator power sum tau_j dL_j/dt equals d(kinetic + potential)/dt of all
    27 bodies (central difference along a smooth motion); ground and joints do no work."""
    traj = trajectory(model, 42, fixed=("foot1",), amp=2.0)
    t, h = 0.3, 1e-4
    pm, pd = robot.pin_model, robot.pin_model.createData()

    def energy(s: float) -> float:
        pose, twist, _ = traj(s)
        st = robot.state(pose, twist, Z18)
        return pin.computeKineticEnergy(pm, pd, st.q, st.v) + pin.computePotentialEnergy(pm, pd, st.q)

    pose, twist, accel = traj(t)
    st = robot.state(pose, twist, accel)
    tau = robot.actuator_forces(pose, twist, accel, 1)
    power = float(tau @ st.length_rates)
    rate = (energy(t + h) - energy(t - h)) / (2 * h)
    assert abs(power) > 5.0
    assert power == pytest.approx(rate, rel=1e-6, abs=1e-5)


# ------------------------------------------------------------------ (c) ZMP


@pytest.mark.parametrize("stance", [1, 2])
def test_zmp_at_rest_is_com_projection(model, robot, stance):
    pose = trajectory(model, 5 + stance, fixed=("hip", "foot1", "foot2"))(0.0)[0]
    zmp = robot.zmp(pose, Z18, Z18, stance)
    np.testing.assert_allclose(zmp, robot.center_of_mass(pose)[:2], atol=1e-12)


@pytest.mark.parametrize("stance", [1, 2])
def test_zmp_is_cop_of_ground_wrench(model, robot, stance):
    """In motion, the ZMP from the total momentum rate equals the centre of pressure of the
    ground wrench on the stance foot obtained from the closed-loop inverse dynamics."""
    traj = trajectory(model, 20 + stance, fixed=(f"foot{stance}",))
    pose, twist, accel = traj(0.2)
    zmp = robot.zmp(pose, twist, accel, stance)
    sol = robot.single_support(pose, twist, accel, stance)
    f, n = sol.wrenches[f"foot{stance}"][:3], sol.wrenches[f"foot{stance}"][3:]
    p_f = pose[7 * stance:7 * stance + 3]
    rot = quat_to_matrix(pose[7 * stance + 3:7 * stance + 7])
    normal = rot[:, 2]
    sole = p_f - model.leg(stance).sole_offset * normal  # the sole plane's point under the origin
    # the CoP p = sole + u of the sole plane (u . normal = 0): the moment n + (p_f - p) x f has
    # no component along the plane; three equations in u, solved by least squares
    def moment(u):
        return n + np.cross(p_f - sole - u, f)
    basis = np.linalg.svd(normal[None])[2][1:]  # two axes of the plane
    m0 = moment(np.zeros(3))
    a = np.array([[-(np.cross(e, f) @ t) for e in basis] for t in basis])
    coef = np.linalg.solve(a, -np.array([m0 @ t for t in basis]))
    cop = sole + coef @ basis
    assert np.abs([moment(cop - sole) @ t for t in basis]).max() < 1e-9
    np.testing.assert_allclose(zmp, cop[:2], atol=1e-9)
    assert np.linalg.norm(zmp - robot.center_of_mass(pose)[:2]) > 1e-3  # dynamics matter here


# ------------------------------------------------------------------ (d) mirror symmetry


def _roll_motion(model, phi=0.12, dphi=0.6, ddphi=-1.5):
    pose = nominal_pose(model)
    pose[10:14] = matrix_to_quat(pin.exp3(np.array([phi, 0.0, 0.0])))
    twist, accel = np.zeros(18), np.zeros(18)
    twist[9], accel[9] = dphi, ddphi
    return pose, twist, accel


def test_geometry_is_mirror_symmetric(model):
    leg = model.leg(1)
    flip = np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(leg.hip_joints_in_hip[::-1] * flip, leg.hip_joints_in_hip, atol=1e-12)
    np.testing.assert_allclose(leg.cardan_yaw, leg.cardan_yaw[::-1])
    np.testing.assert_allclose(leg.foot_joints_in_foot[[1, 0, 2]] * flip, leg.foot_joints_in_foot, atol=1e-12)
    assert leg.foot.com[0] == 0 and leg.foot.inertia[0, 1] == 0 and leg.foot.inertia[0, 2] == 0
    assert model.shaft.com[1] == 0 and model.shaft.inertia[0, 1] == 0 and model.shaft.inertia[1, 2] == 0
    # the sleeve is NOT mirror symmetric: its centre of mass is 28.8 mm off its axis along x_sleeve
    assert model.sleeve.com[0] != 0


def test_mirror_symmetry_foot_roll_hip_fixed(model):
    """Foot-1 roll about x with the hip fixed: 1A, 1B, 1C equal 1F, 1E, 1D. Holds exactly for a
    sleeve whose mass data are mirror symmetric (com on its axis, no products of inertia); the
    real sleeve's 28.8 mm com offset along x_sleeve (the same world direction, +x, for A, B, E,
    F, instead of mirrored) breaks it by several newtons on these small swing-leg forces."""
    sym_sleeve = RigidBody(mass=model.sleeve.mass, com=np.array([0.0, 0.0, model.sleeve.com[2]]),
                           inertia=np.diag(np.diag(model.sleeve.inertia)))
    sym = PinocchioRobot(dataclasses.replace(model, sleeve=sym_sleeve))
    pose, twist, accel = _roll_motion(model)
    f = sym.swing_leg_forces_hip_fixed(pose, twist, accel, 1)
    assert np.abs(f).max() > 1.0
    np.testing.assert_allclose(f[:3], f[::-1][:3], rtol=1e-9, atol=1e-9)
    # same through the two-leg model standing on foot 2
    f_all = sym.actuator_forces(pose, twist, accel, 2)
    np.testing.assert_allclose(f_all[:6], f, atol=1e-8)
    # a yaw acceleration of the foot is mirror-antisymmetric: the check can fail
    accel_y = np.zeros(18)
    accel_y[11] = 1.5
    f_yaw = sym.swing_leg_forces_hip_fixed(nominal_pose(model), np.zeros(18), accel_y, 1)
    assert np.abs(f_yaw[:3] - f_yaw[::-1][:3]).max() > 1e-3
    # with the real sleeve data the symmetry is broken (here 1A..1F = -10.6 -11.3 -9.3 -3.9
    # -16.7 -18.3 N against -14.4 -10.1 -10.3 -10.3 -10.1 -14.4 N for the symmetric sleeve)
    real = PinocchioRobot(model).swing_leg_forces_hip_fixed(pose, twist, accel, 1)
    assert np.abs(real[:3] - real[::-1][:3]).max() > 1.0


# ------------------------------------------------------------------ errors, export


def test_input_errors(model, robot):
    pose = nominal_pose(model)
    moving = np.zeros(18)
    moving[8] = 0.1  # foot 1 z velocity
    with pytest.raises(VerificationError):
        robot.actuator_forces(pose, moving, Z18, 1)
    robot.actuator_forces(pose, moving, Z18, 2)  # foot 1 may swing when standing on foot 2
    with pytest.raises(VerificationError):
        robot.double_support_basis(pose, moving, Z18)
    hip_moving = np.zeros(18)
    hip_moving[0] = 0.1
    with pytest.raises(VerificationError):
        robot.swing_leg_forces_hip_fixed(pose, hip_moving, Z18, 1)
    with pytest.raises(VerificationError):
        robot.actuator_forces(pose[:20], Z18, Z18, 1)
    with pytest.raises(VerificationError):
        robot.actuator_forces(pose, Z18, Z18, 3)
    bad = pose.copy()
    bad[6] = 2.0
    with pytest.raises(VerificationError):
        robot.actuator_forces(bad, Z18, Z18, 1)
    with pytest.raises(ValueError):
        robot.double_support_residual(pose, Z18, Z18, np.zeros(11))


def test_urdf_export_round_trip(model, robot, tmp_path):
    urdf, side = robot.export_urdf(str(tmp_path / "centaurob.urdf"))
    um = pin.buildModelFromUrdf(urdf)
    assert um.nv == robot.pin_model.nv
    assert pin.computeTotalMass(um) == pytest.approx(model.total_mass, rel=1e-12)
    loops = json.loads(open(side).read())
    assert len(loops["closures"]) == 12 and loops["zero_configuration_assembled"] is False
    # same open-tree dynamics: map a consistent state onto the URDF model by joint names
    traj = trajectory(model, 77, fixed=("foot2",))
    st = robot.state(*traj(0.1))
    cmap = urdf_coordinate_map(robot._full)
    q_u, v_u, a_u = pin.neutral(um), np.zeros(um.nv), np.zeros(um.nv)
    vmap = np.zeros(um.nv, dtype=int)
    for jid in range(1, um.njoints):
        iq, iv = cmap[um.names[jid]]
        nq, nv = um.nqs[jid], um.nvs[jid]
        q_u[um.idx_qs[jid]:um.idx_qs[jid] + nq] = st.q[iq:iq + nq]
        vmap[um.idx_vs[jid]:um.idx_vs[jid] + nv] = np.arange(iv, iv + nv)
    v_u, a_u = st.v[vmap], st.a[vmap]
    ud = um.createData()
    tau_u = pin.rnea(um, ud, q_u, v_u, a_u)
    tau = pin.rnea(robot.pin_model, robot.pin_model.createData(), st.q, st.v, st.a)
    np.testing.assert_allclose(tau_u, tau[vmap], atol=1e-9)
    # the welds close in the URDF model too
    pin.framesForwardKinematics(um, ud, q_u)
    for c in loops["closures"]:
        ma, mb = ud.oMf[um.getFrameId(c["link_a"])], ud.oMf[um.getFrameId(c["link_b"])]
        assert np.abs(pin.log6(ma.actInv(mb)).vector).max() < 1e-9
