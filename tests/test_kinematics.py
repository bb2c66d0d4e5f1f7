"""Whole-robot kinematics (planner.kinematics.robot / symbolic) against independent checks.

Derivatives are compared with finite differences of positions, symmetries with mirrored
states, the passive rotation with a construction from the body frames. Reference numbers are
copied from MODEL.md (sections cited); no test reads that file.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from planner.kinematics import limits
from planner.kinematics.robot import RobotKinematics

# ----------------------------------------------------------------------------- helpers

SLEEVES = slice(3, 15)  # bodies 3..14: sleeves 1A..2F
SHAFTS = slice(15, 27)  # bodies 15..26: shafts 1A..2F
M = np.diag([1.0, -1.0, 1.0])  # mirror y -> -y
N_X = np.diag([-1.0, 1.0, 1.0])  # mirror x -> -x


def rotations(x: np.ndarray) -> np.ndarray:
    """(n, 3, 3, 3) rotation matrices of hip, foot 1, foot 2."""
    return np.stack([Rotation.from_quat(x[:, 7 * b + 3 : 7 * b + 7]).as_matrix() for b in range(3)], axis=1)


def with_rotations(x: np.ndarray, rots: np.ndarray) -> np.ndarray:
    out = x.copy()
    for b in range(3):
        out[:, 7 * b + 3 : 7 * b + 7] = Rotation.from_matrix(rots[:, b]).as_quat()
    return out


def vee(m: np.ndarray) -> np.ndarray:
    return 0.5 * np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1)


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """max over samples of ||a - b|| / ||b|| (norms over everything but the first axis)."""
    a = a.reshape(len(a), -1)
    b = b.reshape(len(b), -1)
    return float(np.max(np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)))


def rz(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def ry(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rx(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


class Trajectory:
    """Smooth platform motions with analytic twists and accelerations.

    Platform b: ``p(t) = p0 + A sin(w t + ph)`` (per axis) and
    ``R(t) = Rz(a(t)) Ry(b(t)) Rx(c(t)) R0`` with sinusoidal a, b, c; the world angular velocity
    and acceleration follow from the chain rule:
    ``omega = a' z + b' Rz y + c' Rz Ry x`` and ``omega_dot = a'' z + b'' Rz y + b' (a' z) x (Rz y)
    + c'' Rz Ry x + c' (a' z + b' Rz y) x (Rz Ry x)``.
    """

    def __init__(self, x0: np.ndarray, rng: np.random.Generator, amp_p: float = 0.04, amp_r: float = 0.15):
        self.x0 = x0
        self.r0 = rotations(x0[None])[0]
        self.ap = rng.uniform(-amp_p, amp_p, (3, 3))
        self.wp = rng.uniform(1.0, 3.0, (3, 3))
        self.php = rng.uniform(0, 2 * np.pi, (3, 3))
        self.ar = rng.uniform(-amp_r, amp_r, (3, 3))  # per platform: a, b, c
        self.wr = rng.uniform(1.0, 3.0, (3, 3))
        self.phr = rng.uniform(0, 2 * np.pi, (3, 3))

    def angles(self, t: np.ndarray, order: int) -> np.ndarray:
        """(n, 3 platforms, 3 angles) order-th time derivative of (a, b, c)."""
        arg = self.wr[None] * t[:, None, None] + self.phr[None]
        return self.ar[None] * self.wr[None] ** order * np.sin(arg + order * np.pi / 2)

    def pose(self, t: np.ndarray) -> np.ndarray:
        x = np.repeat(self.x0[None], len(t), axis=0)
        arg = self.wp[None] * t[:, None, None] + self.php[None]
        ang = self.angles(t, 0)
        rots = np.empty((len(t), 3, 3, 3))
        for b in range(3):
            x[:, 7 * b : 7 * b + 3] += self.ap[b] * np.sin(arg[:, b])
            rots[:, b] = rz(ang[:, b, 0]) @ ry(ang[:, b, 1]) @ rx(ang[:, b, 2]) @ self.r0[b]
        return with_rotations(x, rots)

    def rotation(self, t: np.ndarray) -> np.ndarray:
        ang = self.angles(t, 0)
        return np.stack([rz(ang[:, b, 0]) @ ry(ang[:, b, 1]) @ rx(ang[:, b, 2]) @ self.r0[b] for b in range(3)], 1)

    def twist_accel(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(t)
        arg = self.wp[None] * t[:, None, None] + self.php[None]
        v = self.ap[None] * self.wp[None] * np.cos(arg)
        a = -self.ap[None] * self.wp[None] ** 2 * np.sin(arg)
        q0, q1, q2 = self.angles(t, 0), self.angles(t, 1), self.angles(t, 2)
        ex, ey, ez = np.eye(3)
        twist, accel = np.empty((n, 18)), np.empty((n, 18))
        for b in range(3):
            zax = np.broadcast_to(ez, (n, 3))
            yax = rz(q0[:, b, 0]) @ ey  # Rz y
            xax = rz(q0[:, b, 0]) @ ry(q0[:, b, 1]) @ ex  # Rz Ry x
            w_zy = q1[:, b, :1] * zax + q1[:, b, 1:2] * yax
            w = w_zy + q1[:, b, 2:3] * xax
            wd = (q2[:, b, :1] * zax + q2[:, b, 1:2] * yax + q1[:, b, 1:2] * np.cross(q1[:, b, :1] * zax, yax)
                  + q2[:, b, 2:3] * xax + q1[:, b, 2:3] * np.cross(w_zy, xax))
            twist[:, 6 * b : 6 * b + 6] = np.hstack([v[:, b], w])
            accel[:, 6 * b : 6 * b + 6] = np.hstack([a[:, b], wd])
        return twist, accel


# 6th-order central stencils, offsets -3..3
D1 = np.array([-1, 9, -45, 0, 45, -9, 1]) / 60.0
D2 = np.array([2, -27, 270, -490, 270, -27, 2]) / 180.0
OFFS = np.arange(-3, 4)


def fd_time(values: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivative at the centre of values (7, ...) sampled at t + k h."""
    d1 = np.tensordot(D1, values, axes=(0, 0)) / h
    d2 = np.tensordot(D2, values, axes=(0, 0)) / h**2
    return d1, d2


# ----------------------------------------------------------------------------- basic geometry


def test_lengths_units_and_cardan_angles_from_geometry(model, kin, random_states) -> None:
    """Lengths, unit vectors and Cardan angles against a plain numpy construction (4.9), (4.32)-(4.35)."""
    x = random_states(50, seed=11)
    p = kin.positions(x)
    rots = rotations(x)
    for i, leg in enumerate(model.legs):
        hip = x[:, None, 0:3] + np.einsum("nij,kj->nki", rots[:, 0], leg.hip_joints_in_hip)
        foot = x[:, None, 7 + 7 * i : 10 + 7 * i] + np.einsum("nij,kj->nki", rots[:, 1 + i], leg.foot_joints_in_foot)
        limb = foot[:, [2, 0, 0, 1, 1, 2]] - hip  # A..F -> FA, BC, BC, DE, DE, FA
        length = np.linalg.norm(limb, axis=-1)
        cols = slice(6 * i, 6 * i + 6)
        np.testing.assert_allclose(p["length"][:, cols], length, rtol=0, atol=1e-13)
        np.testing.assert_allclose(p["unit"][:, cols], limb / length[..., None], rtol=0, atol=1e-13)
        # e = R_H Rz(psi) Rx(alpha) Ry(beta) [0, 0, -1]
        a, b = p["cardan_alpha"][:, cols], p["cardan_beta"][:, cols]
        for j in range(6):
            e = (rots[:, 0] @ rz(np.full(len(x), leg.cardan_yaw[j])) @ rx(a[:, j]) @ ry(b[:, j]))[:, :, 2] * -1
            np.testing.assert_allclose(e, p["unit"][:, 6 * i + j], rtol=0, atol=1e-12)
        assert np.all(np.abs(b) <= np.pi / 2)


def test_body_frames(model, kin, random_states) -> None:
    """Sleeve and shaft frames: orthonormal, right-handed, z = -e at the joint centres; shaft
    x is the DCJ common axis normalize(e_s x e_p) (4.17) and is orthogonal to both limbs."""
    x = random_states(40, seed=12)
    p = kin.positions(x)
    r = p["body_rotation"]
    eye = np.broadcast_to(np.eye(3), r.shape)
    np.testing.assert_allclose(np.swapaxes(r, -1, -2) @ r, eye, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    e = p["unit"]
    np.testing.assert_allclose(r[:, SLEEVES, :, 2], -e, atol=1e-12)
    np.testing.assert_allclose(r[:, SHAFTS, :, 2], -e, atol=1e-12)
    pairs = [(1, 2), (3, 4), (5, 0)]  # (p, s) of BC, DE, FA
    dcj_of = [2, 0, 0, 1, 1, 2]
    for i in range(2):
        for k, (pp, ss) in enumerate(pairs):
            c = np.cross(e[:, 6 * i + ss], e[:, 6 * i + pp])
            c /= np.linalg.norm(c, axis=1, keepdims=True)
            np.testing.assert_allclose(p["common_axis"][:, 3 * i + k], c, atol=1e-12)
        for j in range(6):
            np.testing.assert_allclose(r[:, 15 + 6 * i + j, :, 0], p["common_axis"][:, 3 * i + dcj_of[j]], atol=1e-12)
    # origins: sleeves at the hip joints, shafts at the foot joints (limb end points)
    o = p["body_origin"]
    np.testing.assert_allclose(o[:, SHAFTS] - o[:, SLEEVES], e * p["length"][..., None], atol=1e-12)
    # coms: origin + R c
    com = o[:, SLEEVES] + np.einsum("nbij,j->nbi", r[:, SLEEVES], model.sleeve.com)
    np.testing.assert_allclose(p["body_com"][:, SLEEVES], com, atol=1e-12)


def test_dcj_angles_reproduce_the_axes(model, kin, random_states) -> None:
    """(4.19)-(4.20): in D_k, Ry(gy) Rz(gz) [1,0,0] is the common axis and
    Ry(gy) Rz(gz) Rx(gx) [0,0,-1] is each shaft's limb direction; D_k is the foot frame turned
    about z (z = foot z) with x the horizontal common axis of the nominal stance."""
    x = np.vstack([kin.nominal, random_states(40, seed=13)])
    p = kin.positions(x)
    rots = rotations(x)
    pairs = [(1, 2), (3, 4), (5, 0)]
    for i in range(2):
        frames = kin.dcj_frames_in_foot[i]
        for k, (pp, ss) in enumerate(pairs):
            d = frames[k]
            np.testing.assert_allclose(d.T @ d, np.eye(3), atol=1e-12)
            np.testing.assert_allclose(d[:, 2], [0, 0, 1], atol=1e-15)
            dw = rots[:, 1 + i] @ d
            gy, gz = p["dcj_gamma_y"][:, 3 * i + k], p["dcj_gamma_z"][:, 3 * i + k]
            base = ry(gy) @ rz(gz)
            u = np.einsum("nji,nj->ni", dw, p["common_axis"][:, 3 * i + k])
            np.testing.assert_allclose(base[:, :, 0], u, atol=1e-12)
            for j in (pp, ss):
                gx = p["shaft_gamma_x"][:, 6 * i + j]
                ed = np.einsum("nji,nj->ni", dw, p["unit"][:, 6 * i + j])
                np.testing.assert_allclose(-(base @ rx(gx))[:, :, 2], ed, atol=1e-12)
    # at the nominal stance the common axes are horizontal in D_k: gamma_z = 0
    np.testing.assert_allclose(p["dcj_gamma_z"][0], 0.0, atol=1e-12)


# ----------------------------------------------------------------------------- Jacobians


def test_jacobian_matches_central_differences(kin, random_states) -> None:
    """l_dot = J twist: columns from central differences, positions +-h, rotations exp(+-h w) R."""
    x = random_states(20, seed=1)
    jac = kin.jacobian(x)
    assert jac.shape == (20, 12, 18)
    h = 1e-5
    stencil = []
    for sign in (1.0, -1.0):
        for b in range(3):
            for k in range(6):
                y = x.copy()
                if k < 3:
                    y[:, 7 * b + k] += sign * h
                else:
                    w = np.zeros(3)
                    w[k - 3] = sign * h
                    q = y[:, 7 * b + 3 : 7 * b + 7]
                    y[:, 7 * b + 3 : 7 * b + 7] = (Rotation.from_rotvec(w) * Rotation.from_quat(q)).as_quat()
                stencil.append(y)
    lengths = kin.basic(np.vstack(stencil))["length"].reshape(2, 18, len(x), 12)
    fd = np.transpose((lengths[0] - lengths[1]) / (2 * h), (1, 2, 0))  # (n, 12, 18)
    assert rel_err(fd, jac) < 1e-6
    assert np.max(np.abs(fd - jac)) < 1e-6 * np.max(np.abs(jac))
    # leg 1 lengths do not depend on foot 2 and vice versa
    np.testing.assert_array_equal(jac[:, :6, 12:], 0.0)
    np.testing.assert_array_equal(jac[:, 6:, 6:12], 0.0)


def test_leg_jacobian_in_hip_matches_central_differences(kin, random_states) -> None:
    """Per-leg J: foot i moved relative to a still hip, twist expressed in {H}."""
    x = random_states(10, seed=2)
    jl = kin.leg_jacobian_in_hip(x)
    rh = rotations(x)[:, 0]
    h = 1e-5
    for i in range(2):
        b = 1 + i
        fd = np.empty((len(x), 6, 6))
        for k in range(6):
            ys = []
            for sign in (1.0, -1.0):
                y = x.copy()
                d = sign * h * rh[:, :, k % 3]  # {H} axis k in the world
                if k < 3:
                    y[:, 7 * b : 7 * b + 3] += d
                else:
                    q = y[:, 7 * b + 3 : 7 * b + 7]
                    y[:, 7 * b + 3 : 7 * b + 7] = (Rotation.from_rotvec(d) * Rotation.from_quat(q)).as_quat()
                ys.append(y)
            lp, lm = (kin.basic(y)["length"][:, 6 * i : 6 * i + 6] for y in ys)
            fd[:, :, k] = (lp - lm) / (2 * h)
        assert rel_err(fd, jl[:, i]) < 1e-6


# ----------------------------------------------------------------------------- time derivatives


@pytest.fixture(scope="module")
def trajectory_check(kin, random_states):
    """Motion outputs and 6th-order finite differences in time along smooth trajectories."""
    rng = np.random.default_rng(5)
    starts = random_states(6, seed=3, scale=0.5)
    h = 2e-3
    t_eval = np.array([0.3, 1.1])
    out = {"code": [], "fd": []}
    for x0 in starts:
        traj = Trajectory(x0, rng)
        # the analytic twist agrees with finite differences of R(t) (tests the test)
        tt = (t_eval[:, None] + OFFS[None, :] * h).T.ravel()
        rot = traj.rotation(tt).reshape(7, len(t_eval), 3, 3, 3)
        r1, r2 = fd_time(rot, h)
        r0 = rot[3]
        rt = np.swapaxes(r0, -1, -2)
        tw, ac = traj.twist_accel(t_eval)
        np.testing.assert_allclose(vee(r1 @ rt), tw.reshape(-1, 3, 6)[:, :, 3:], atol=1e-8)
        np.testing.assert_allclose(vee(r2 @ rt + r1 @ np.swapaxes(r1, -1, -2)), ac.reshape(-1, 3, 6)[:, :, 3:], atol=1e-7)

        pos = kin.positions(traj.pose(tt))
        mot = kin.motion(traj.pose(t_eval), tw, ac)
        fd = {}
        shape = lambda v: v.reshape(7, len(t_eval), *v.shape[1:])
        fd["com_velocity"], fd["com_accel"] = fd_time(shape(pos["body_com"]), h)
        br = shape(pos["body_rotation"])
        b1, b2 = fd_time(br, h)
        brt = np.swapaxes(br[3], -1, -2)
        fd["omega"] = vee(b1 @ brt)
        fd["omega_dot"] = vee(b2 @ brt + b1 @ np.swapaxes(b1, -1, -2))
        fd["length_rate"], fd["length_accel"] = fd_time(shape(pos["length"]), h)
        fd["length_cmd_rate"], fd["length_cmd_accel"] = fd_time(shape(pos["length_cmd"]), h)
        passive = np.unwrap(shape(pos["passive_rotation"]), axis=0)
        fd["passive_rate"], _ = fd_time(passive, h)
        out["code"].append(mot)
        out["fd"].append(fd)
    return {
        k: (np.concatenate([m[k] for m in out["code"]]), np.concatenate([f[k] for f in out["fd"]]))
        for k in out["fd"][0]
    }


@pytest.mark.parametrize(
    "name",
    ["com_velocity", "com_accel", "omega", "omega_dot", "length_rate", "length_accel",
     "length_cmd_rate", "length_cmd_accel", "passive_rate"],
)
def test_motion_matches_time_differences(trajectory_check, name: str) -> None:
    code, fd = trajectory_check[name]
    assert np.linalg.norm(fd) > 1e-3 * fd.size**0.5 or name == "passive_rate"
    err = rel_err(code, fd)
    print(f"\n{name}: relative error {err:.2e}")
    assert err < 1e-6, f"{name}: relative error {err:.2e}"


def test_motion_of_a_platform_equals_its_twist(kin, random_states) -> None:
    """The hip and feet (bodies 0..2) move with the given twist: omega and omega_dot are the
    inputs, and the COM velocity is v + omega x (R c)."""
    x = random_states(8, seed=4)
    rng = np.random.default_rng(4)
    tw, ac = rng.normal(size=(8, 18)), rng.normal(size=(8, 18))
    mot = kin.motion(x, tw, ac)
    pos = kin.positions(x)
    for b in range(3):
        w = tw[:, 6 * b + 3 : 6 * b + 6]
        np.testing.assert_allclose(mot["omega"][:, b], w, atol=1e-12)
        np.testing.assert_allclose(mot["omega_dot"][:, b], ac[:, 6 * b + 3 : 6 * b + 6], atol=1e-12)
        rc = pos["body_com"][:, b] - pos["body_origin"][:, b]
        np.testing.assert_allclose(mot["com_velocity"][:, b], tw[:, 6 * b : 6 * b + 3] + np.cross(w, rc), atol=1e-12)
    # the length rate is the Jacobian times the twist
    np.testing.assert_allclose(mot["length_rate"], np.einsum("nij,nj->ni", kin.jacobian(x), tw), atol=1e-12)


# ----------------------------------------------------------------------------- symmetries


def mirror_state(x: np.ndarray) -> np.ndarray:
    """Mirror in y: p -> M p, R -> M R M, and feet 1 and 2 swap roles."""
    rots = rotations(x)
    y = x.copy()
    new = np.empty_like(rots)
    for dst, src in ((0, 0), (1, 2), (2, 1)):
        y[:, 7 * dst : 7 * dst + 3] = x[:, 7 * src : 7 * src + 3] @ M
        new[:, dst] = M @ rots[:, src] @ M
    return with_rotations(y, new)


def test_mirror_symmetry(model, kin, random_states) -> None:
    """Leg-1 quantities of a state equal leg-2 quantities of its mirror image, and vice versa."""
    x = np.vstack([random_states(30, seed=6), random_states(30, seed=7, scale=1.8)[:30]])
    x = np.vstack([x, kin.nominal])
    xm = mirror_state(x)
    p, pm = kin.positions(x), kin.positions(xm)
    swap = lambda a: np.concatenate([a[:, a.shape[1] // 2 :], a[:, : a.shape[1] // 2]], axis=1)
    for key, f in [
        ("length", None), ("cardan_alpha", np.abs), ("cardan_beta", np.abs), ("dcj_gamma_y", np.abs),
        ("dcj_gamma_z", np.abs), ("shaft_gamma_x", np.abs), ("flare", None), ("singularity_indicator", None),
    ]:
        a, b = p[key], pm[key]
        if f is not None:
            a, b = f(a), f(b)
        np.testing.assert_allclose(b, swap(a), rtol=1e-12, atol=1e-12, err_msg=key)
    mg, mgm = limits.margins(model, p), limits.margins(model, pm)
    assert set(mg) >= {"length_min", "length_max", "cardan_sum", "cardan_af_curve", "dcj_section", "flare"}
    for key in mg:
        np.testing.assert_allclose(mgm[key], swap(mg[key]), rtol=1e-12, atol=1e-12, err_msg=key)
    # the mirror of a valid state is valid, sample by sample
    bad = {v.sample for v in limits.check(model, p)}
    bad_m = {v.sample for v in limits.check(model, pm)}
    assert bad == bad_m


def test_leg_symmetry_about_its_yz_plane(model, kin) -> None:
    """Leg 1 is symmetric under x -> -x (hip level at x = 0): limbs A<->F, B<->E, C<->D."""
    rng = np.random.default_rng(8)
    n = 40
    x = np.repeat(kin.nominal[None], n, axis=0)
    x[:, 1:3] += rng.uniform(-0.05, 0.05, (n, 2))  # hip y, z; hip x = 0
    x[:, 7:10] += rng.uniform(-1, 1, (n, 3)) * [0.2, 0.1, 0.1]
    rots = rotations(x)
    rots[:, 0] = Rotation.from_euler("x", rng.uniform(-0.1, 0.1, (n, 1))).as_matrix()  # roll commutes with N_X
    rots[:, 1] = Rotation.from_rotvec(rng.normal(0, 0.15, (n, 3))).as_matrix()
    x = with_rotations(x, rots)
    xr = x.copy()
    xr[:, 7:10] = x[:, 7:10] @ N_X
    rr = rots.copy()
    rr[:, 1] = N_X @ rots[:, 1] @ N_X
    xr = with_rotations(xr, rr)
    p, pr = kin.positions(x), kin.positions(xr)
    perm = [5, 4, 3, 2, 1, 0]
    np.testing.assert_allclose(pr["length"][:, perm], p["length"][:, :6], rtol=0, atol=1e-12)
    assert np.max(np.abs(p["length"][:, 0] - p["length"][:, 5])) > 1e-2  # not trivially equal
    np.testing.assert_allclose(pr["flare"][:, [1, 0, 2]], p["flare"][:, :3], atol=1e-12)  # BC<->DE
    np.testing.assert_allclose(pr["singularity_indicator"][:, 0], p["singularity_indicator"][:, 0], rtol=1e-10)


# ----------------------------------------------------------------------------- singularities


def test_zero_rotation_is_never_singular(model, kin) -> None:
    """Level hip, level feet: over a grid of foot translations with all six lengths in range,
    I_s > 0 and det(J_leg) keeps the sign of the nominal stance, well away from zero."""
    lo, hi = model.actuator.length_min, model.actuator.length_max
    g = np.array(np.meshgrid(np.linspace(-0.8, 0.8, 25), np.linspace(-0.5, 0.5, 15),
                             np.linspace(-1.35, -0.75, 19), indexing="ij")).reshape(3, -1).T
    x = np.repeat(kin.nominal[None], len(g), axis=0)
    for i, leg in enumerate(model.legs):
        x[:, 7 + 7 * i : 10 + 7 * i] = x[:, 0:3] + leg.origin_in_hip + g * [1, 1 - 2 * i, 1]
    length = kin.basic(x)["length"]
    inside = np.all((length >= lo) & (length <= hi), axis=1)
    x, g = x[inside], g[inside]
    assert len(x) > 500 and np.ptp(g[:, 0]) > 1.0 and np.ptp(g[:, 2]) > 0.3  # a real workspace
    ind = kin.positions(x)["singularity_indicator"]
    det = np.linalg.det(kin.leg_jacobian_in_hip(x))
    det0 = np.linalg.det(kin.leg_jacobian_in_hip(kin.nominal))[0]
    print(f"\nzero rotation, {len(x)} poses: min I_s {ind.min():.3f} m, min det/det_nominal {np.min(det / det0):.3f}")
    assert np.all(ind > 0)
    assert np.all(det / det0 > 0.05)


@pytest.mark.parametrize("leg", [1, 2])
def test_foot_yaw_singularity(kin, leg: int) -> None:
    """Turning a foot about z at the nominal position: det(J) and I_s change sign together."""
    yaw = np.radians(np.arange(0.05, 180.0, 0.2))
    x = np.repeat(kin.nominal[None], len(yaw), axis=0)
    sign = 1.0 if leg == 1 else -1.0
    x[:, 7 * leg + 3 : 7 * leg + 7] = Rotation.from_euler("z", sign * yaw[:, None]).as_quat()
    ind = kin.positions(x)["singularity_indicator"][:, leg - 1]
    det = np.linalg.det(kin.leg_jacobian_in_hip(x)[:, leg - 1])

    def crossings(f):
        k = np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0]
        return np.degrees(yaw[k] - f[k] * (yaw[k + 1] - yaw[k]) / (f[k + 1] - f[k]))

    cd, ci = crossings(det), crossings(ind)
    print(f"\nleg {leg}: det(J) crosses zero at yaw {np.round(cd, 3)} deg, I_s at {np.round(ci, 3)} deg")
    assert len(cd) >= 1 and len(cd) == len(ci)
    np.testing.assert_allclose(cd, ci, atol=0.5)
    assert ind[0] > 0 and det[0] * det[-1] < 0


# ----------------------------------------------------------------------------- source cases


@pytest.mark.parametrize(
    "case, source_rate, source_shift",
    # MODEL.md section 6, 4.6.1: max |length rate| 26.65 / 151.63 mm/s, shift 0.518 / 0.13 mm
    [("yaw", 26.65, 0.518), ("x", 151.63, 0.13)],
)
def test_source_ik_cases(model, kin, case: str, source_rate: float, source_shift: float) -> None:
    t = np.linspace(0.0, 2.0, 801)
    x = np.repeat(kin.nominal[None], len(t), axis=0)
    tw, ac = np.zeros((len(t), 18)), np.zeros((len(t), 18))
    w = np.pi
    if case == "yaw":  # hip yaw 0.1 pi sin(pi t)
        amp = 0.1 * np.pi
        x[:, 3:7] = Rotation.from_euler("z", amp * np.sin(w * t)[:, None]).as_quat()
        tw[:, 5], ac[:, 5] = amp * w * np.cos(w * t), -amp * w**2 * np.sin(w * t)
    else:  # hip x 0.2 sin(pi t) m
        amp = 0.2
        x[:, 0] = amp * np.sin(w * t)
        tw[:, 0], ac[:, 0] = amp * w * np.cos(w * t), -amp * w**2 * np.sin(w * t)
    mot = kin.motion(x, tw, ac)
    pos = kin.positions(x)
    rate = np.max(np.abs(mot["length_rate"][:, :6])) * 1e3
    shift = np.max(np.abs(pos["passive_shift"][:, :6])) * 1e3
    shift_rate = np.max(np.abs(mot["length_cmd_rate"][:, :6] - mot["length_rate"][:, :6])) * 1e3
    print(f"\n4.6.1 hip {case}: max |length rate| leg 1 {rate:.2f} mm/s (source {source_rate}), "
          f"max |passive shift| {shift:.4f} mm (source {source_shift}), max |shift rate| {shift_rate:.3f} mm/s")
    assert source_rate / 3 < rate < source_rate * 3
    # both feet stand still on the ground: their bodies do not move
    np.testing.assert_allclose(mot["com_velocity"][:, 1:3], 0.0, atol=1e-15)


# ----------------------------------------------------------------------------- passive rotation


def frame_angle_about_e(pos: dict) -> np.ndarray:
    """Angle about e = -z from the sleeve x axis to the shaft x axis, from the body frames."""
    r = pos["body_rotation"]
    rel = np.swapaxes(r[:, SLEEVES], -1, -2) @ r[:, SHAFTS]  # R_sleeve^T R_shaft
    np.testing.assert_allclose(rel[..., :, 2], np.broadcast_to([0, 0, 1.0], rel.shape[:-1]), atol=1e-12)
    np.testing.assert_allclose(rel[..., 2, :2], 0.0, atol=1e-12)  # a rotation about the common z
    return -np.arctan2(rel[..., 1, 0], rel[..., 0, 0])  # about +z -> about -z


def test_passive_rotation_from_body_frames(kin, random_states) -> None:
    x = random_states(60, seed=9, scale=1.5)
    nominal = frame_angle_about_e(kin.positions(kin.nominal))[0]
    pos = kin.positions(x)
    got = pos["passive_rotation"]
    want = np.angle(np.exp(1j * (frame_angle_about_e(pos) - nominal)))
    np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_allclose(kin.positions(kin.nominal)["passive_rotation"], 0.0, atol=1e-12)
    assert np.max(np.abs(got)) > 1e-3


def test_passive_rotation_integrates_relative_spin(kin, random_states) -> None:
    """d/dt passive = (omega_shaft - omega_sleeve) . e; integrated over a trajectory (trapezoid)."""
    rng = np.random.default_rng(10)
    x0 = random_states(1, seed=10)[0]
    traj = Trajectory(x0, rng, amp_p=0.05, amp_r=0.4)
    t = np.linspace(0.0, 2.0, 4001)
    x = traj.pose(t)
    tw, ac = traj.twist_accel(t)
    mot = kin.motion(x, tw, ac)
    pos = kin.positions(x)
    rate = np.einsum("nbi,nbi->nb", mot["omega"][:, SHAFTS] - mot["omega"][:, SLEEVES], pos["unit"])
    dt = t[1] - t[0]
    integral = np.concatenate([np.zeros((1, 12)), np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt, axis=0)])
    change = np.unwrap(pos["passive_rotation"], axis=0) - pos["passive_rotation"][0]
    assert np.max(np.ptp(change, axis=0)) > 0.02  # the trajectory really turns the screws
    np.testing.assert_allclose(integral, change, atol=1e-6)


def test_length_cmd_and_passive_shift(model, kin, random_states) -> None:
    """MODEL.md section 3: shift = passive * lead / (2 pi); length_cmd = length - shift."""
    x = random_states(50, seed=14, scale=1.5)
    p = kin.positions(x)
    lead = 0.010  # m/rev, MODEL.md section 3 (assumed default)
    assert model.actuator.lead == lead
    np.testing.assert_allclose(p["passive_shift"], p["passive_rotation"] * lead / (2 * np.pi), rtol=0, atol=1e-15)
    np.testing.assert_allclose(p["length_cmd"] - p["length"], -p["passive_shift"], rtol=0, atol=1e-15)
    assert np.max(np.abs(p["passive_shift"])) > 1e-6


# ----------------------------------------------------------------------------- batches


def test_batch_equals_one_by_one(kin, random_states) -> None:
    x = random_states(7, seed=15)
    rng = np.random.default_rng(15)
    tw, ac = rng.normal(size=(7, 18)), rng.normal(size=(7, 18))
    batch = (kin.positions(x), {"j": kin.jacobian(x), "lj": kin.leg_jacobian_in_hip(x)}, kin.motion(x, tw, ac))
    for i in range(len(x)):
        one = (kin.positions(x[i]), {"j": kin.jacobian(x[i]), "lj": kin.leg_jacobian_in_hip(x[i])},
               kin.motion(x[i], tw[i], ac[i]))
        for b, o in zip(batch, one):
            for k in b:
                assert o[k].shape == (1, *b[k].shape[1:])
                np.testing.assert_allclose(b[k][i], o[k][0], rtol=1e-14, atol=1e-14, err_msg=k)


def test_batch_across_chunks(kin, random_states) -> None:
    """Batches longer than one mapped chunk (4096) and with a padded last chunk."""
    base = random_states(64, seed=16)
    x = base[np.arange(4100) % 64]
    x[:, 0] += np.linspace(0, 0.01, 4100)  # every row different
    out = kin.basic(x)
    for i in (0, 4095, 4096, 4099):
        one = kin.basic(x[i])
        for k in out:
            np.testing.assert_allclose(out[k][i], one[k][0], rtol=1e-14, atol=1e-14)
