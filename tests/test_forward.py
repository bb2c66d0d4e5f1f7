"""Tests of the forward kinematics of a 6-3 leg (planner.kinematics.forward).

The lengths of the round trips come from the symbolic inverse kinematics
(:class:`planner.kinematics.robot.RobotKinematics`) for the robot, and from the plain formula
``|p + R f_k - h_j|`` written again here for raw layouts; the completeness checks compare
with an independent dense scan of the first circle angle (the 1-D search of the source,
4.5.4, done on a fine grid with sign changes).
"""

from __future__ import annotations

import numpy as np
import pytest

from planner.errors import PlannerError
from planner.kinematics.forward import (
    LENGTH_TOL,
    TrackingError,
    forward_all,
    forward_leg,
    leg_lengths,
    length_jacobian,
    track,
)
from planner.kinematics.robot import RobotKinematics, nominal_pose
from planner.model import load

PAIRS = ((1, 2), (3, 4), (5, 0))  # hip limbs of the foot joints BC, DE, FA
LIMB_JOINT = (2, 0, 0, 1, 1, 2)  # foot joint of limbs A..F


# ------------------------------------------------------------------------------ helpers


def rotvec(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues)."""
    phi = np.asarray(phi, float)
    angle = np.linalg.norm(phi)
    if angle < 1e-15:
        return np.eye(3)
    k = np.array([[0, -phi[2], phi[1]], [phi[2], 0, -phi[0]], [-phi[1], phi[0], 0]]) / angle
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def transform(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, pos
    return t


def lengths_of(hip: np.ndarray, foot: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Limb lengths A..F of a foot pose (4, 4) in the hip frame, written independently."""
    points = pose[:3, 3] + foot @ pose[:3, :3].T
    return np.array([np.linalg.norm(points[LIMB_JOINT[j]] - hip[j]) for j in range(6)])


def joints_of(foot: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Foot-joint positions (3, 3) of a foot pose."""
    return pose[:3, 3] + foot @ pose[:3, :3].T


def closest(foot: np.ndarray, solutions: list[np.ndarray], target: np.ndarray) -> float:
    """Largest foot-joint position error [m] of the solution closest to ``target`` joints."""
    if not solutions:
        return np.inf
    return min(float(np.abs(joints_of(foot, s) - target).max()) for s in solutions)


def check_solutions(hip: np.ndarray, foot: np.ndarray, lengths: np.ndarray,
                    solutions: list[np.ndarray]) -> None:
    """Every solution is a proper rigid transform reproducing the lengths; the list is
    sorted by the height of the foot origin and holds no duplicates."""
    assert isinstance(solutions, list) and len(solutions) <= 16
    for s in solutions:
        assert s.shape == (4, 4)
        np.testing.assert_allclose(s[3], [0, 0, 0, 1], atol=0)
        rot = s[:3, :3]
        assert np.abs(rot.T @ rot - np.eye(3)).max() < 1e-12
        assert np.linalg.det(rot) > 0
        assert np.abs(lengths_of(hip, foot, s) - lengths).max() < LENGTH_TOL
    heights = [s[2, 3] for s in solutions]
    assert heights == sorted(heights)
    joints = np.array([joints_of(foot, s).ravel() for s in solutions])
    for i in range(len(joints)):
        for j in range(i):
            assert np.abs(joints[i] - joints[j]).max() > 1e-8


def random_layout(rng: np.random.Generator, coplanar: bool = True) -> tuple[np.ndarray, np.ndarray]:
    hip = rng.uniform(-0.4, 0.4, (6, 3))
    foot = rng.uniform(-0.2, 0.2, (3, 3))
    if coplanar:
        hip[:, 2] = 0.0
        foot[:, 2] = 0.0
    return hip, foot


def random_pose(rng: np.random.Generator, centre=(0.0, 0.0, -0.8), spread=0.3,
                turn=1.2) -> np.ndarray:
    position = np.asarray(centre) + rng.uniform(-spread, spread, 3)
    return transform(rotvec(rng.uniform(-turn, turn, 3)), position)


def quat(phi: np.ndarray) -> np.ndarray:
    """Quaternion [x, y, z, w] of a rotation vector."""
    angle = np.linalg.norm(phi)
    axis = phi / angle if angle > 0 else np.array([1.0, 0.0, 0.0])
    return np.r_[axis * np.sin(angle / 2), np.cos(angle / 2)]


def quat_rot(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


# independent reference: dense scan of the first circle angle


def _scan_circles(hip, lengths):
    out = []
    for a, b in PAIRS:
        u = hip[b] - hip[a]
        span = np.linalg.norm(u)
        u = u / span
        x = (lengths[a] ** 2 - lengths[b] ** 2 + span**2) / (2 * span)
        r2 = lengths[a] ** 2 - x * x
        if r2 < 0:
            return None
        v = np.cross(u, [0.31, -0.52, 0.79])
        v /= np.linalg.norm(v)
        out.append((hip[a] + x * u, np.sqrt(r2), v, np.cross(u, v)))
    return out


def _on_circle(c, psi):
    centre, r, v, w = c
    return centre + r * (np.cos(psi)[:, None] * v + np.sin(psi)[:, None] * w)


def _meet(c, points, d):
    """Angles (n, 2) on circle c at distance d from points (n, 3), and where they exist."""
    centre, r, v, w = c
    g = centre - points
    a, b = 2 * r * (g @ v), 2 * r * (g @ w)
    rhs = d * d - np.einsum("ij,ij->i", g, g) - r * r
    rho = np.hypot(a, b)
    ok = np.abs(rhs) <= rho
    half = np.arccos(np.clip(rhs / np.where(rho > 0, rho, 1), -1, 1))
    mid = np.arctan2(b, a)
    return np.stack([mid + half, mid - half], 1), ok


def scan_solutions(hip, foot, lengths, n=20000) -> np.ndarray:
    """Foot-joint triples (m, 3, 3) found by sign changes along the four branches."""
    cs = _scan_circles(hip, lengths)
    if cs is None:
        return np.empty((0, 3, 3))
    d01, d12, d02 = (np.linalg.norm(foot[i] - foot[j]) for i, j in ((0, 1), (1, 2), (0, 2)))

    def branch(psi, s2, s3):
        p1 = _on_circle(cs[0], psi)
        a2, ok2 = _meet(cs[1], p1, d01)
        a3, ok3 = _meet(cs[2], p1, d02)
        p2, p3 = _on_circle(cs[1], a2[:, s2]), _on_circle(cs[2], a3[:, s3])
        g = np.einsum("ij,ij->i", p2 - p3, p2 - p3) - d12**2
        return g, ok2 & ok3, np.stack([p1, p2, p3], 1)

    grid = np.linspace(-np.pi, np.pi, n + 1)
    found = []
    for s2 in (0, 1):
        for s3 in (0, 1):
            g, ok, _ = branch(grid, s2, s3)
            k = np.flatnonzero(ok[:-1] & ok[1:] & (np.sign(g[:-1]) != np.sign(g[1:])))
            lo, hi, glo = grid[k], grid[k + 1], g[k]
            for _ in range(55):
                mid = 0.5 * (lo + hi)
                gm = branch(mid, s2, s3)[0]
                left = np.sign(gm) == np.sign(glo)
                lo, glo = np.where(left, mid, lo), np.where(left, gm, glo)
                hi = np.where(left, hi, mid)
            found.extend(branch(0.5 * (lo + hi), s2, s3)[2])
    return np.array(found).reshape(-1, 3, 3)


# ------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def model():
    return load()


@pytest.fixture(scope="module")
def kinematics(model):
    return RobotKinematics(model)


def reachable_states(model, kinematics, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random states around the nominal stance whose 12 lengths are inside the actuator
    range: poses (count, 21) and lengths (count, 12)."""
    rng = np.random.default_rng(seed)
    base = nominal_pose(model)
    n = 4 * count
    pose = np.tile(base, (n, 1))
    pose[:, 0:3] += rng.uniform(-1, 1, (n, 3)) * [0.05, 0.05, 0.08]
    pose[:, 3:7] = [quat(rng.uniform(-1, 1, 3) * [0.08, 0.08, 0.3]) for _ in range(n)]
    for b in (1, 2):
        pose[:, 7 * b : 7 * b + 3] += rng.uniform(-1, 1, (n, 3)) * [0.2, 0.15, 0.1]
        pose[:, 7 * b + 3 : 7 * b + 7] = [quat(rng.uniform(-0.3, 0.3, 3)) for _ in range(n)]
    length = kinematics.basic(pose)["length"]
    act = model.actuator
    ok = np.all((length >= act.length_min) & (length <= act.length_max), axis=1)
    assert ok.sum() >= count, "not enough reachable samples"
    return pose[ok][:count], length[ok][:count]


def foot_in_hip(pose: np.ndarray, leg_index: int) -> np.ndarray:
    """Foot frame of leg ``leg_index`` (0 or 1) in {H} from a 21-state."""
    rh, ph = quat_rot(pose[3:7]), pose[0:3]
    b = 7 * (leg_index + 1)
    rf, pf = quat_rot(pose[b + 3 : b + 7]), pose[b : b + 3]
    return transform(rh.T @ rf, rh.T @ (pf - ph))


# ------------------------------------------------------------------------------ round trips


@pytest.mark.parametrize("leg_index", [0, 1])
def test_round_trip_default_model(model, kinematics, leg_index):
    leg = model.legs[leg_index]
    hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
    poses, lengths = reachable_states(model, kinematics, 1000, seed=10 + leg_index)
    counts = []
    for pose, length12 in zip(poses, lengths):
        true = foot_in_hip(pose, leg_index)
        length = length12[6 * leg_index : 6 * leg_index + 6]
        assert np.abs(lengths_of(hip, foot, true) - length).max() < 1e-12  # IK agrees
        solutions = forward_leg(model, leg.id, length)
        check_solutions(hip, foot, length, solutions)
        assert closest(foot, solutions, joints_of(foot, true)) < 1e-9
        counts.append(len(solutions))
    counts = np.array(counts)
    assert np.all(counts % 2 == 0) and counts.max() <= 16
    print(f"leg {leg.id}: solution counts {dict(zip(*np.unique(counts, return_counts=True)))}")


def test_forward_leg_is_forward_all_with_the_model_geometry(model):
    leg = model.leg(2)
    true = transform(rotvec([0.1, -0.05, 0.2]), leg.origin_in_hip + [0.05, 0.02, -0.98])
    length = lengths_of(leg.hip_joints_in_hip, leg.foot_joints_in_foot, true)
    a = forward_leg(model, 2, length)
    b = forward_all(leg.hip_joints_in_hip, leg.foot_joints_in_foot, length)
    assert len(a) == len(b) > 0
    np.testing.assert_allclose(np.array(a), np.array(b))


def test_round_trip_random_coplanar_and_general_layouts():
    rng = np.random.default_rng(3)
    for i in range(400):
        hip, foot = random_layout(rng, coplanar=i % 2 == 0)
        true = random_pose(rng)
        length = lengths_of(hip, foot, true)
        solutions = forward_all(hip, foot, length)
        check_solutions(hip, foot, length, solutions)
        assert closest(foot, solutions, joints_of(foot, true)) < 1e-8, i
        assert len(solutions) <= 16


def test_octahedral_layouts_round_trip():
    """Hip joints of different pairs coincide: the 3-3 (octahedral) leg A=B, C=D, E=F and a
    partial one (A=B only)."""
    rng = np.random.default_rng(4)
    for kind in ("full", "partial"):
        for i in range(150):
            corners = np.c_[rng.uniform(-0.4, 0.4, (3, 2)), np.zeros(3)]
            if kind == "full":
                hip = corners[[0, 0, 1, 1, 2, 2]]
            else:
                hip, _ = random_layout(rng)
                hip[1] = hip[0]
            foot = np.c_[rng.uniform(-0.2, 0.2, (3, 2)), np.zeros(3)]
            true = random_pose(rng)
            length = lengths_of(hip, foot, true)
            solutions = forward_all(hip, foot, length)
            check_solutions(hip, foot, length, solutions)
            assert closest(foot, solutions, joints_of(foot, true)) < 1e-8, (kind, i)
            assert len(solutions) % 2 == 0


# ------------------------------------------------------------------------------ completeness


def mirror_points(points: np.ndarray, origin: np.ndarray, normal: np.ndarray) -> np.ndarray:
    return points - 2 * ((points - origin) @ normal)[..., None] * normal


def test_mirror_pairs_through_the_hip_plane(model):
    """Coplanar hip joints: the mirror image of every solution is a solution. Also for a
    hip plane that is not z = 0 (the layout turned and shifted)."""
    rng = np.random.default_rng(5)
    leg = model.legs[0]
    for i in range(200):
        if i < 100:
            hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
            true = transform(rotvec(rng.uniform(-0.3, 0.3, 3)),
                             leg.origin_in_hip + [0, 0, -1.0] + rng.uniform(-0.2, 0.2, 3))
            origin, normal = np.zeros(3), np.array([0.0, 0.0, 1.0])
        else:
            hip, foot = random_layout(rng)
            turn, shift = rotvec(rng.uniform(-1, 1, 3)), rng.uniform(-0.3, 0.3, 3)
            hip = hip @ turn.T + shift
            true = random_pose(rng, centre=shift - 0.8 * turn[:, 2])
            origin, normal = shift, turn[:, 2]
        length = lengths_of(hip, foot, true)
        solutions = forward_all(hip, foot, length)
        assert solutions and len(solutions) % 2 == 0
        joints = np.array([joints_of(foot, s) for s in solutions])
        for j in joints:
            m = mirror_points(j, origin, normal)
            assert np.abs(joints - m).reshape(len(joints), -1).max(axis=1).min() < 1e-8


def test_nearly_coplanar_hips_find_both_mirror_images_unaided():
    """With the hip joints lifted 1e-7 m off their plane the solver gets no help from the
    mirror symmetry, yet finds the same solutions as for the plane (to the perturbation)."""
    rng = np.random.default_rng(6)
    for i in range(100):
        hip, foot = random_layout(rng)
        true = random_pose(rng)
        length = lengths_of(hip, foot, true)
        flat = forward_all(hip, foot, length)
        lifted = hip.copy()
        lifted[:, 2] += rng.uniform(-1e-7, 1e-7, 6)
        near = forward_all(lifted, foot, length)
        assert len(near) == len(flat), i
        a = np.array([joints_of(foot, s) for s in flat])
        b = np.array([joints_of(foot, s) for s in near])
        for j in a:
            assert np.abs(b - j).reshape(len(b), -1).max(axis=1).min() < 1e-4, i


def test_no_solution_missed_against_a_dense_scan():
    """Every assembly mode that a fine 1-D scan finds is returned (random layouts,
    coplanar and not, lengths from random poses and perturbed ones)."""
    rng = np.random.default_rng(7)
    total = 0
    for i in range(40):
        hip, foot = random_layout(rng, coplanar=i % 2 == 0)
        length = lengths_of(hip, foot, random_pose(rng))
        if i % 4 == 3:
            length = length * rng.uniform(0.97, 1.03, 6)
        solutions = forward_all(hip, foot, length)
        check_solutions(hip, foot, length, solutions)
        reference = scan_solutions(hip, foot, length)
        assert len(solutions) >= len(reference), i
        for r in reference:
            assert closest(foot, solutions, r) < 1e-6, i
        total += len(reference)
    assert total > 80


def _moved(pose: np.ndarray, xi: np.ndarray) -> np.ndarray:
    return transform(rotvec(xi[3:]) @ pose[:3, :3], pose[:3, 3] + xi[:3])


def test_near_singular_configurations(model):
    """Poses 1e-3 and 1e-4 (m, rad) from a singular configuration (det J = 0), where two
    assembly modes are about to merge and the roots of R cluster: the true pose is still
    found (to the accuracy the lengths allow there)."""
    rng = np.random.default_rng(14)
    leg = model.legs[0]
    tried = 0
    for i in range(60):
        if i % 2 == 0:
            hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
            start = transform(rotvec(rng.uniform(-0.5, 0.5, 3)),
                              leg.origin_in_hip + [0, 0, -1.0] + rng.uniform(-0.3, 0.3, 3))
        else:
            hip, foot = random_layout(rng, coplanar=i % 4 == 1)
            start = random_pose(rng)
        xi = rng.normal(size=6)
        xi /= np.linalg.norm(xi)
        s = np.linspace(0.0, 2.0, 201)
        det = np.array([np.linalg.det(length_jacobian(hip, foot, _moved(start, t * xi))[1])
                        for t in s])
        k = np.flatnonzero(np.sign(det[:-1]) != np.sign(det[1:]))
        if len(k) == 0:
            continue
        lo, hi, dlo = s[k[0]], s[k[0] + 1], det[k[0]]
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            dm = np.linalg.det(length_jacobian(hip, foot, _moved(start, mid * xi))[1])
            lo, dlo, hi = (mid, dm, hi) if np.sign(dm) == np.sign(dlo) else (lo, dlo, mid)
        for delta in (1e-3, 1e-4):
            for side in (-1, 1):
                true = _moved(start, (lo + side * delta) * xi)
                length = lengths_of(hip, foot, true)
                solutions = forward_all(hip, foot, length)
                check_solutions(hip, foot, length, solutions)
                assert closest(foot, solutions, joints_of(foot, true)) < 1e-6, (i, delta, side)
        tried += 1
    assert tried >= 20


# A general (non-coplanar) layout 1e-3 from a singular configuration whose roots of R
# cluster: the companion eigenvalues alone miss the true pose by about 1e-4 m, the search
# around uncertain roots finds it (from the near-singular search with seed 42).
CLUSTER_HIP = np.array([
    [0.31869323788922865, 0.2100257176565219, -0.18357204727185944],
    [-0.1086463857823568, -0.14844801583658968, -0.2739106811000003],
    [-0.2817733019662467, 0.34890197070059525, -0.04967677024099737],
    [-0.09334414177807215, 0.18374856694190234, 0.042394452202319965],
    [0.34891198947076985, 0.22424119512751373, -0.01650434870036771],
    [-0.09891242121533905, 0.38930523593945765, 0.17420818880291478],
])
CLUSTER_FOOT = np.array([
    [0.18047786400153648, -0.15260856911318346, 0.14021347167631304],
    [0.054829553596483005, -0.15123132866595498, 0.03530319998768827],
    [0.07443854604217953, -0.19507892564455886, -0.01827281526330138],
])
CLUSTER_POSE = np.array([
    [0.28664898691544055, -0.7911991276825722, -0.540218750743334, 0.2730170471240039],
    [0.8788428099537468, 0.44164825082843717, -0.18050522965494448, -0.5205096756175581],
    [0.3814022465756514, -0.4230257236794457, 0.821937688278453, -1.4752167670085097],
    [0.0, 0.0, 0.0, 1.0],
])


def test_clustered_roots():
    length = lengths_of(CLUSTER_HIP, CLUSTER_FOOT, CLUSTER_POSE)
    solutions = forward_all(CLUSTER_HIP, CLUSTER_FOOT, length)
    check_solutions(CLUSTER_HIP, CLUSTER_FOOT, length, solutions)
    assert closest(CLUSTER_FOOT, solutions, joints_of(CLUSTER_FOOT, CLUSTER_POSE)) < 1e-9
    reference = scan_solutions(CLUSTER_HIP, CLUSTER_FOOT, length, n=100000)
    for r in reference:
        assert closest(CLUSTER_FOOT, solutions, r) < 1e-6


def test_pair_exactly_at_its_reach(model):
    """Limbs B and C collinear (the circle of BC shrinks to a point): no exception, and the
    pose is found."""
    rng = np.random.default_rng(15)
    hip, foot = random_layout(rng)
    rot = rotvec([1.2, 0.3, 0.4])
    true = transform(rot, hip[1] + 1.5 * (hip[2] - hip[1]) - rot @ foot[0])
    length = lengths_of(hip, foot, true)
    solutions = forward_all(hip, foot, length)
    check_solutions(hip, foot, length, solutions)
    assert closest(foot, solutions, joints_of(foot, true)) < 1e-8


def test_solution_count_is_even_bounded_and_can_exceed_four(model):
    rng = np.random.default_rng(8)
    counts = []
    for _ in range(300):
        hip, foot = random_layout(rng)
        counts.append(len(forward_all(hip, foot, lengths_of(hip, foot, random_pose(rng)))))
    counts = np.array(counts)
    assert np.all(counts % 2 == 0) and np.all(counts <= 16) and np.all(counts >= 2)
    # the robot's own leg: a pose with more than four assembly modes
    leg = model.legs[0]
    hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
    rng = np.random.default_rng(9)
    for _ in range(200):
        true = transform(rotvec(rng.uniform(-0.3, 0.3, 3)),
                         leg.origin_in_hip + [0, 0, -1.0] + rng.uniform(-0.2, 0.2, 3))
        length = lengths_of(hip, foot, true)
        solutions = forward_all(hip, foot, length)
        if len(solutions) > 4:
            break
    assert len(solutions) > 4
    print(f"\nleg 1, lengths {np.round(length, 6).tolist()} m: {len(solutions)} assembly modes")
    for s in solutions:
        print("  foot origin", np.round(s[:3, 3], 4).tolist())


# A layout with all 16 assembly modes real, 8 on each side of the hip plane (found by a
# random search over coplanar layouts; the dense scan confirms the 16).
MANY_HIP = np.array([
    [-0.32012429329855896, 0.42712701197939906, 0.0],
    [-0.2831365598976821, 0.39189330607048356, 0.0],
    [-0.13707207381997044, -0.1412690684792649, 0.0],
    [-0.13424455472029773, 0.40372235805249457, 0.0],
    [0.3286272626471417, 0.1979947892839552, 0.0],
    [-0.3239743635359341, 0.41934468790784885, 0.0],
])
MANY_FOOT = np.array([
    [0.03280403356888179, 0.27510028372646933, 0.0],
    [-0.10026563699438834, -0.2832548728516578, 0.0],
    [0.3704531625313128, 0.08870062576832538, 0.0],
])
MANY_LENGTHS = np.array([0.4686512849834584, 0.6104933953175481, 0.8371604463378551,
                         0.6571866822819111, 0.9617287251237238, 0.4681915761037252])


def test_sixteen_real_assembly_modes():
    """The upper bound is reached, in the original frame, in a moved hip frame and with the
    hip joints lifted off their plane (no mirror symmetry to lean on)."""
    solutions = forward_all(MANY_HIP, MANY_FOOT, MANY_LENGTHS)
    check_solutions(MANY_HIP, MANY_FOOT, MANY_LENGTHS, solutions)
    assert len(solutions) == 16
    assert sum(s[2, 3] < 0 for s in solutions) == 8
    reference = scan_solutions(MANY_HIP, MANY_FOOT, MANY_LENGTHS, n=100000)
    assert len(reference) == 16
    for r in reference:
        assert closest(MANY_FOOT, solutions, r) < 1e-8
    rng = np.random.default_rng(13)
    turn, shift = rotvec(rng.uniform(-2, 2, 3)), rng.uniform(-1, 1, 3)
    assert len(forward_all(MANY_HIP @ turn.T + shift, MANY_FOOT, MANY_LENGTHS)) == 16
    lifted = MANY_HIP + np.c_[np.zeros((6, 2)), rng.uniform(-1e-7, 1e-7, 6)]
    assert len(forward_all(lifted, MANY_FOOT, MANY_LENGTHS)) == 16


# ------------------------------------------------------------------------------ no assembly


def test_unreachable_lengths_give_an_empty_list(model):
    leg = model.legs[0]
    hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
    nominal = lengths_of(hip, foot, transform(np.eye(3), leg.origin_in_hip + [0, 0, -1.0]))
    # a pair violating the triangle inequality: |l_B - l_C| > |h_B - h_C|
    bad = nominal.copy()
    bad[1] += 1.05 * np.linalg.norm(hip[1] - hip[2])
    assert forward_all(hip, foot, bad) == []
    # ... and l_F + l_A < |h_F - h_A|
    short = np.full(6, 0.4 * np.linalg.norm(hip[5] - hip[0]))
    assert forward_all(hip, foot, short) == []
    # circles that exist but lie too far apart for the foot triangle
    far = np.array([0.45, 3.0, 3.0, 0.45, 0.45, 0.45])
    assert forward_all(hip, foot, far) == []
    # (all six lengths 10 m longer is not such a case: the foot simply hangs 10 m lower)
    longer = forward_all(hip, foot, nominal + 10.0)
    check_solutions(hip, foot, nominal + 10.0, longer)
    assert longer and min(s[2, 3] for s in longer) < -10.5
    # random gross perturbations: no exception, and whatever comes back is exact
    rng = np.random.default_rng(11)
    empty = 0
    for _ in range(200):
        length = nominal * rng.uniform(0.5, 1.5, 6)
        solutions = forward_all(hip, foot, length)
        check_solutions(hip, foot, length, solutions)
        empty += not solutions
    assert empty > 20


def test_bad_input_raises_value_error(model):
    leg = model.legs[0]
    hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
    length = np.full(6, 1.0)
    with pytest.raises(ValueError):
        forward_all(hip[:5], foot, length)
    with pytest.raises(ValueError):
        forward_all(hip, foot[:, :2], length)
    with pytest.raises(ValueError):
        forward_all(hip, foot, length[:5])
    with pytest.raises(ValueError):
        forward_all(hip, foot, np.r_[length[:5], np.nan])
    with pytest.raises(ValueError):
        forward_all(np.where(np.arange(18).reshape(6, 3) == 4, np.inf, hip), foot, length)
    with pytest.raises(ValueError):
        forward_all(hip, foot, np.r_[length[:5], -1.0])
    with pytest.raises(ValueError):  # B and C share foot joint BC and a hip joint
        forward_all(np.vstack([hip[:2], hip[1], hip[3:]]), foot, length)
    with pytest.raises(ValueError):  # collinear foot joints
        forward_all(hip, np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0.0]]), length)
    with pytest.raises(ValueError):
        forward_all(hip, foot, "abcdef")


# ------------------------------------------------------------------------------ tracking


def test_track_converges_to_the_true_pose(model):
    rng = np.random.default_rng(12)
    leg = model.legs[0]
    hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
    for i in range(300):
        true = transform(rotvec(rng.uniform(-0.3, 0.3, 3)),
                         leg.origin_in_hip + [0, 0, -1.0] + rng.uniform(-0.2, 0.2, 3))
        length = lengths_of(hip, foot, true)
        size = 1e-3 if i < 200 else 2e-2  # one control cycle / a coarse guess
        prev = transform(rotvec(rng.normal(scale=size, size=3)) @ true[:3, :3],
                         true[:3, 3] + rng.normal(scale=size, size=3))
        pose = track(hip, foot, length, prev)
        assert np.abs(pose - true).max() < 1e-9
        assert np.abs(lengths_of(hip, foot, pose) - length).max() < 1e-10
        rot = pose[:3, :3]
        assert np.abs(rot.T @ rot - np.eye(3)).max() < 1e-12


def test_track_follows_a_trajectory_and_stays_on_its_branch(model):
    leg = model.legs[1]
    hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
    pose = transform(np.eye(3), leg.origin_in_hip + [0, 0, -1.0])
    for k in range(500):  # 0.5 s at 1 kHz
        t = k * 1e-3
        true = transform(rotvec([0.1 * np.sin(4 * t), 0.05 * t, 0.2 * t]),
                         leg.origin_in_hip + [0.1 * np.sin(3 * t), 0.05 * t, -1.0 + 0.05 * t])
        pose = track(hip, foot, lengths_of(hip, foot, true), pose)
        assert np.abs(pose - true).max() < 1e-9


def test_track_failures(model):
    leg = model.legs[0]
    hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
    true = transform(np.eye(3), leg.origin_in_hip + [0, 0, -1.0])
    length = lengths_of(hip, foot, true)
    bad = length.copy()
    bad[1] += 1.0  # B and C can no longer meet
    with pytest.raises(TrackingError) as info:  # no assembly at all
        track(hip, foot, bad, true)
    assert isinstance(info.value, PlannerError) and "residual" in info.value.details
    far = transform(rotvec([0.5, 0.2, 0.3]), true[:3, 3] + [0.2, 0.1, 0.1])
    with pytest.raises(TrackingError):  # too few iterations
        track(hip, foot, length, far, max_iter=1)
    bad = true.copy()
    bad[:3, :3] *= 1.1
    with pytest.raises(ValueError):
        track(hip, foot, length, bad)
    with pytest.raises(ValueError):
        track(hip, foot, length, true[:3])


def test_length_jacobian_matches_finite_differences(model):
    leg = model.legs[0]
    hip, foot = leg.hip_joints_in_hip, leg.foot_joints_in_foot
    pose = transform(rotvec([0.1, -0.2, 0.15]), leg.origin_in_hip + [0.05, -0.03, -0.97])
    length, jac = length_jacobian(hip, foot, pose)
    np.testing.assert_allclose(length, leg_lengths(hip, foot, pose), atol=1e-15)
    np.testing.assert_allclose(length, lengths_of(hip, foot, pose), atol=1e-15)
    h = 1e-6
    for k in range(6):
        step = np.zeros(6)
        step[k] = h
        plus = transform(rotvec(step[3:]) @ pose[:3, :3], pose[:3, 3] + step[:3])
        minus = transform(rotvec(-step[3:]) @ pose[:3, :3], pose[:3, 3] - step[:3])
        fd = (lengths_of(hip, foot, plus) - lengths_of(hip, foot, minus)) / (2 * h)
        np.testing.assert_allclose(jac[:, k], fd, atol=1e-8)
