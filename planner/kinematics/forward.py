"""Forward kinematics of one 6-3 leg: every real assembly mode from six limb lengths.

A leg of CENTAUROB is a 6-3 Gough-Stewart platform: six hip Cardan centres ``h_A..h_F`` on
the hip, three double-Cardan centres ``f_BC, f_DE, f_FA`` on the foot, and limb ``j`` runs
from ``h_j`` to the foot joint of its pair (A, F -> FA; B, C -> BC; D, E -> DE).

Method (``docs/forward_kinematics.md`` gives the completeness argument and the figures)
--------------------------------------------------------------------------------------
1. *Circles.* With the two lengths of a pair fixed, its foot joint lies on the circle in
   which the spheres about the pair's two hip joints meet: the revolute joints R1..R3 of
   the equivalent 2-RS+RSR mechanism, (4.87). Circle ``k`` has centre ``c_k``, radius
   ``r_k`` and an orthonormal basis ``(v_k, w_k)`` of its plane, and its point is
   ``P_k(psi_k) = c_k + r_k (cos psi_k v_k + sin psi_k w_k)``. A pair whose lengths violate
   the triangle inequality has no circle: the leg cannot be assembled.
2. *Distance equations.* The foot is rigid: ``|P_i - P_j|^2 = d_ij^2`` for the three pairs
   of foot joints ((4.88)-(4.89) for the first pair, (4.97) for the closing one). In the
   tangent half-angles ``t_k = tan(psi_k / 2)`` each is a biquadratic
   ``q(t_i)^T B_ij q(t_j) = 0`` with ``q(t) = [1, t, t^2]``.
3. *Elimination.* The resultant in ``t3`` of the (2, 3) and (1, 3) equations has bidegree
   (4, 4) in ``(t1, t2)``; its 6x6 Sylvester resultant in ``t2`` with the (1, 2) equation
   is a polynomial ``R(t1)`` of degree at most 4*2 + 2*4 = 16. Its coefficients come from
   ``R`` at 32 points of the unit circle and one FFT (exact for a degree below 32; the
   coefficients 17..31 and the imaginary parts measure the rounding noise). The circle of
   smallest radius is taken as ``t1`` (a small circle as ``t2`` or ``t3`` makes the
   eliminants cancel), and every angle origin is turned by a fixed generic offset so that
   no root sits at ``t = inf``.
4. *Back-substitution.* Each real root, and each complex root close enough to the real axis
   to be a real one moved by rounding, gives ``psi1``; the (1, 2) and (1, 3) equations then
   give two angles each (the closed forms (4.90) and (4.95)): four candidates per root.
   Where the first-order error bound of a root is large (a cluster of close roots, near a
   singular configuration) the neighbourhood of the root is also searched along the four
   branches for sign changes of the closing equation (the 1-D search of 4.5.4, (4.97)).
5. *Refinement.* Newton on the three distance equations in ``(psi1, psi2, psi3)``,
   vectorised over the candidates. Converged candidates are completed with their mirror
   images when the hip joints are coplanar, de-duplicated, turned into poses (the frame of
   the three foot joints), polished by Newton on the six lengths and checked against
   :data:`LENGTH_TOL`.

A circle of (almost) zero radius, a pair exactly at its reach, is handled as a point: the
other two foot joints then lie where their circles meet a sphere about it.

Nothing assumes coplanar hip joints; when they are coplanar (the robot's hip plane
``z = 0``) the solutions come in mirror pairs through that plane. Hip joints of different
pairs may coincide (octahedral 3-3 layouts); the two of one pair may not.

:func:`track` is the control-rate solve: Newton on the 6-D foot pose from the previous one
with the 6x6 length Jacobian of :func:`length_jacobian`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from planner.errors import ErrorCode, PlannerError, SingularConfigurationError
from planner.model import DCJ_LIMBS, LIMB_DCJ, LIMB_NAMES, RobotModel

__all__ = [
    "LENGTH_TOL",
    "DEDUPE_TOL",
    "TrackingError",
    "forward_all",
    "forward_leg",
    "track",
    "leg_lengths",
    "length_jacobian",
]

#: Every pose returned by :func:`forward_all` reproduces the six lengths to this [m].
LENGTH_TOL: float = 1e-9
#: Two solutions whose foot joints all agree to this fraction of the largest length are
#: one solution [-].
DEDUPE_TOL: float = 1e-8

_LIMB_DCJ = np.array(LIMB_DCJ)
_PAIRS = np.array(DCJ_LIMBS)  # hip limbs (p, s) of the circles BC, DE, FA
#: The foot-joint pairs of the distance equations, in the order (1,2), (2,3), (1,3).
_EDGES = ((0, 1), (1, 2), (0, 2))
_EI, _EJ = np.array(_EDGES).T
#: Generic rotations of the angle origins of the circles taken as t1, t2, t3 [rad]; the
#: next set (with the next variable order) is used only if a polynomial degenerates.
_OFFSETS = ((0.9387, 2.2166, 4.0491), (1.7311, 0.4172, 3.1977), (2.6083, 5.1342, 0.7258))

# resultant sampling
_N_FFT = 32  # evaluation points on the unit circle (> 16)
_T = np.array([[1.0, 0.0, -1.0], [0.0, 2.0, 0.0], [1.0, 0.0, 1.0]])  # [cos, sin, 1](1+t^2) = T q
_Z = np.exp(2j * np.pi * np.arange(_N_FFT) / _N_FFT)
_Q1 = np.stack([np.ones(_N_FFT), _Z, _Z * _Z], axis=1)  # q(t1) at the sample points
_CONV = np.zeros((9, 5))  # (a outer b).ravel() @ _CONV = coefficients of the product
for _i in range(3):
    for _j in range(3):
        _CONV[3 * _i + _j, _i + _j] = 1.0
#: Index into ``[p0, p1, p2, r0, ..., r4, 0]`` that builds the 6x6 Sylvester matrix of a
#: quadratic p and a quartic r (rows: p shifted four times, r twice; descending powers).
_SYLVESTER = np.full((6, 6), 8)
for _i in range(4):
    _SYLVESTER[_i, _i : _i + 3] = [2, 1, 0]
for _i in range(2):
    _SYLVESTER[4 + _i, _i : _i + 5] = [7, 6, 5, 4, 3]
_DEGENERATE = 1e4  # coefficients within this factor of their noise: R vanishes identically

# candidate selection and Newton on the angles (lengths scaled by the largest length)
_NEAR_REAL = 1e3  # safety factor on the first-order rounding error of a root
_IMAG_MAX = 0.02  # largest |Im psi1| of a root kept as a candidate [rad]
_CLUSTER = 1e-5  # a root with a larger error bound [rad] gets its neighbourhood searched
_FAN, _FAN_MAX = 4.0, 0.2  # half-width of that neighbourhood: _FAN error bounds, at most [rad]
_FAN_POINTS = 128  # samples of psi1 per neighbourhood
_START_MAX = 0.05  # largest starting residual of a candidate [scaled m^2]
_COMBO_RATIO, _COMBO_ABS = 1e3, 1e-6  # a candidate's start residual vs the best of its root
_ANGLE_MAX_ITER = 40
_ANGLE_STEP_MAX = 0.5  # largest angle step [rad]
_ANGLE_DONE = 1e-13  # residual at or below this: converged [scaled m^2]
_PROGRESS = 0.5  # from iteration 3 on, a residual must shrink by this factor per iteration
_ANGLE_ACCEPT = 1e-11  # residual at or below this after the last iteration: accepted
_POINT_RADIUS = 1e-6  # a circle smaller than this is a point (scaled m)


class TrackingError(PlannerError):
    """:func:`track` did not converge, or met a singular length Jacobian.

    ``details`` holds ``iterations`` and ``residual`` (largest length error [m]).
    """

    code = ErrorCode.INFEASIBLE


# --------------------------------------------------------------------------------------
# small numeric helpers

_NEXT, _PREV = np.array([1, 2, 0]), np.array([2, 0, 1])
_EYE3 = np.eye(3)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (``numpy.cross`` is slow on small arrays)."""
    return a.take(_NEXT, -1) * b.take(_PREV, -1) - a.take(_PREV, -1) * b.take(_NEXT, -1)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """Vectors along the last axis scaled to unit length."""
    return v / np.sqrt(np.einsum("...i,...i->...", v, v))[..., None]


def _triangle_frames(points: np.ndarray) -> np.ndarray:
    """Orthonormal frames of triangles (..., 3, 3) (rows: vertices) -> (..., 3, 3) with
    columns ``[edge 0-1, in-plane normal of it, triangle normal]``."""
    e1 = points[..., 1, :] - points[..., 0, :]
    n = _unit_rows(_cross(e1, points[..., 2, :] - points[..., 0, :]))
    e1 = _unit_rows(e1)
    return np.stack([e1, _cross(n, e1), n], axis=-1)


def _rotation_vectors(phi: np.ndarray) -> np.ndarray:
    """``exp(skew(phi))`` (Rodrigues) for rotation vectors (n, 3) [rad] -> (n, 3, 3)."""
    angle2 = np.einsum("ij,ij->i", phi, phi)
    angle = np.sqrt(angle2)
    small = angle2 < 1e-16
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1.0 - angle2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - angle2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    k = np.zeros((len(phi), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -phi[:, 2], phi[:, 1], -phi[:, 0]
    k -= k.transpose(0, 2, 1)
    return np.eye(3) + a[:, None, None] * k + b[:, None, None] * (k @ k)


def _rodrigues(phi: np.ndarray) -> np.ndarray:
    """``exp(skew(phi))`` of one rotation vector (3,) [rad] -> (3, 3), in plain floats."""
    x, y, z = float(phi[0]), float(phi[1]), float(phi[2])
    angle2 = x * x + y * y + z * z
    if angle2 < 1e-16:
        a, b = 1.0 - angle2 / 6.0, 0.5 - angle2 / 24.0
    else:
        angle = math.sqrt(angle2)
        a, b = math.sin(angle) / angle, (1.0 - math.cos(angle)) / angle2
    return np.array(
        [
            [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
            [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
            [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)],
        ]
    )


# --------------------------------------------------------------------------------------
# input checks and the per-layout constants (cached: a robot has two layouts)


@dataclass(frozen=True, eq=False)
class _Geometry:
    """Constants of one leg layout, in metres.

    Attributes
    ----------
    hip, foot
        The joints, (6, 3) and (3, 3).
    base, axis, span
        Per circle BC, DE, FA: first hip joint of the pair (3, 3), unit vector to the second
        (3, 3), distance between them (3,).
    basis
        Orthonormal bases ``[v_k; w_k]`` of the circle planes, (3, 2, 3).
    edge
        Foot-joint distances of the edges (BC, DE), (DE, FA), (BC, FA), (3,).
    foot_frame, foot_centroid
        Triangle frame (:func:`_triangle_frames`) and centroid of the foot joints.
    foot_by_limb
        The foot joint of each limb A..F, (6, 3).
    mirror
        Reflection through the plane of the hip joints, None when they are not coplanar.
    """

    hip: np.ndarray
    foot: np.ndarray
    base: np.ndarray
    axis: np.ndarray
    span: np.ndarray
    basis: np.ndarray
    edge: np.ndarray
    foot_frame: np.ndarray
    foot_centroid: np.ndarray
    foot_by_limb: np.ndarray
    mirror: Callable[[np.ndarray], np.ndarray] | None


def _shaped(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``value`` as a float array of the given shape (finiteness is checked by the caller)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array of shape {shape}") from None
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def _geometry(hip_joints: object, foot_joints: object) -> _Geometry:
    """Validated layout constants (cached on the bytes of the two arrays)."""
    hip = _shaped(hip_joints, (6, 3), "hip_joints")
    foot = _shaped(foot_joints, (3, 3), "foot_joints")
    return _geometry_from_bytes(hip.tobytes() + foot.tobytes())


@lru_cache(maxsize=64)
def _geometry_from_bytes(key: bytes) -> _Geometry:
    flat = np.frombuffer(key, dtype=float)
    hip, foot = flat[:18].reshape(6, 3).copy(), flat[18:].reshape(3, 3).copy()
    if not np.all(np.isfinite(hip)):
        raise ValueError("hip_joints must contain only finite numbers")
    if not np.all(np.isfinite(foot)):
        raise ValueError("foot_joints must contain only finite numbers")
    size = max(float(np.abs(hip).max()), float(np.abs(foot).max()), 1e-300)
    base, other = hip[_PAIRS[:, 0]], hip[_PAIRS[:, 1]]
    span = np.linalg.norm(other - base, axis=1)
    for k, (p, s) in enumerate(DCJ_LIMBS):
        if span[k] <= 1e-9 * size:
            raise ValueError(
                f"hip joints {LIMB_NAMES[p]} and {LIMB_NAMES[s]} share a foot joint and must "
                "not coincide"
            )
    if np.linalg.norm(_cross(foot[1] - foot[0], foot[2] - foot[0])) <= 1e-12 * size**2:
        raise ValueError("the three foot joints are collinear (the foot pose is not defined)")
    axis = (other - base) / span[:, None]
    ref = np.eye(3)[np.argmin(np.abs(axis), axis=1)]  # coordinate axis least aligned
    v = _unit_rows(_cross(axis, ref))
    basis = np.stack([v, _cross(axis, v)], axis=1)
    edge = np.linalg.norm(foot[_EI] - foot[_EJ], axis=1)
    centre = hip.mean(axis=0)
    _, sv, vt = np.linalg.svd(hip - centre)
    mirror = None
    if sv[2] <= 1e-12 * sv[0]:
        normal = vt[2]

        def mirror(points: np.ndarray) -> np.ndarray:
            return points - 2.0 * ((points - centre) @ normal)[..., None] * normal

    geo = _Geometry(hip, foot, base, axis, span, basis, edge, _triangle_frames(foot),
                    foot.mean(axis=0), foot[_LIMB_DCJ], mirror)
    for arr in (hip, foot, base, axis, span, basis, edge, geo.foot_frame, geo.foot_centroid,
                geo.foot_by_limb):
        arr.setflags(write=False)
    return geo


def _lengths(value: object) -> np.ndarray:
    lengths = _shaped(value, (6,), "lengths")
    if not (lengths.min() > 0.0 and math.isfinite(lengths.sum())):
        raise ValueError(f"lengths must be finite and positive, got {lengths}")
    return lengths


# --------------------------------------------------------------------------------------
# lengths and length Jacobian (the polish and track use them)


def leg_lengths(hip_joints: np.ndarray, foot_joints: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Limb lengths of foot poses: ``l_j = |p + R f_k(j) - h_j|`` (4.9)-(4.10).

    Parameters
    ----------
    hip_joints
        Cardan centres A..F in {H} [m], (6, 3).
    foot_joints
        Joints BC, DE, FA in the foot frame [m], (3, 3).
    pose
        Foot frame in {H}: a (4, 4) homogeneous transform or a stack (n, 4, 4).

    Returns
    -------
    numpy.ndarray
        Lengths of limbs A..F [m], (6,) or (n, 6).
    """
    pose = np.asarray(pose, dtype=float)
    points = pose[..., None, :3, 3] + np.einsum("...ij,kj->...ki", pose[..., :3, :3], foot_joints)
    return np.linalg.norm(points[..., _LIMB_DCJ, :] - np.asarray(hip_joints, float), axis=-1)


def length_jacobian(
    hip_joints: np.ndarray, foot_joints: np.ndarray, pose: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Lengths and 6x6 length Jacobian of one foot pose (the leg block of (5.5)).

    Row ``j`` is ``[e_j^T, ((R f_k) x e_j)^T]`` with ``e_j`` the unit vector of limb ``j``,
    so that ``dl = J [dp; omega]`` for a translation ``dp`` of the foot origin and a small
    rotation ``omega`` (``R -> exp(skew(omega)) R``), both in {H}.

    Parameters
    ----------
    hip_joints, foot_joints
        As in :func:`leg_lengths` [m].
    pose
        Foot frame in {H}, (4, 4).

    Returns
    -------
    lengths : numpy.ndarray
        (6,) [m].
    jacobian : numpy.ndarray
        (6, 6), columns ``[dp (m), omega (rad)]``.
    """
    pose = np.asarray(pose, dtype=float)
    rf = (pose[:3, :3] @ np.asarray(foot_joints, float).T).T[_LIMB_DCJ]  # R f_k per limb
    limb = pose[:3, 3] + rf - np.asarray(hip_joints, float)
    length = np.sqrt(np.einsum("ij,ij->i", limb, limb))
    e = limb / length[:, None]
    return length, np.hstack([e, _cross(rf, e)])


def _polish(
    rot: np.ndarray, pos: np.ndarray, geo: _Geometry, lengths: np.ndarray, tol: float,
    max_iter: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton on the six lengths for poses rot (n, 3, 3), pos (n, 3), until every length
    error is at most ``tol`` [m]. Returns the poses and their largest length errors."""
    err = np.full(len(pos), np.inf)
    for it in range(max_iter + 1):
        rf = np.einsum("nij,kj->nki", rot, geo.foot)[:, _LIMB_DCJ]  # (n, 6, 3)
        limb = pos[:, None, :] + rf - geo.hip
        length = np.sqrt(np.einsum("nij,nij->ni", limb, limb))
        res = lengths - length
        err = np.abs(res).max(axis=1)
        todo = np.flatnonzero(err > tol)
        if it == max_iter or len(todo) == 0:
            break
        e = limb[todo] / length[todo, :, None]
        jac = np.concatenate([e, _cross(rf[todo], e)], axis=2)
        ok = np.abs(np.linalg.det(jac)) > 1e-14
        todo, jac = todo[ok], jac[ok]
        if len(todo) == 0:
            break
        step = np.linalg.solve(jac, res[todo][..., None])[..., 0]
        pos = pos.copy()
        pos[todo] += step[:, :3]
        rot = rot.copy()
        rot[todo] = _rotation_vectors(step[:, 3:]) @ rot[todo]
    return rot, pos, err


# --------------------------------------------------------------------------------------
# circles and the univariate polynomial


def _circles(
    geo: _Geometry, lengths: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The circle of each foot joint BC, DE, FA (step 1), in the units of ``lengths``
    divided by ``lengths.max()``.

    Returns
    -------
    (centre, radius, scale) or None
        Centres (3, 3), radii (3,) and the scale [m]; None when a pair violates the triangle
        inequality.
    """
    scale = float(lengths.max())
    la, lb = lengths[_PAIRS[:, 0]] / scale, lengths[_PAIRS[:, 1]] / scale
    span = geo.span / scale
    x = (la * la - lb * lb + span * span) / (2.0 * span)
    r2 = la * la - x * x
    if np.any(r2 < -1e-12 * la * la):
        return None
    return geo.base / scale + x[:, None] * geo.axis, np.sqrt(np.maximum(r2, 0.0)), scale


def _edge_matrices(
    centre: np.ndarray, radius: np.ndarray, q: np.ndarray, d: np.ndarray
) -> np.ndarray:
    """``M_e`` (3, 3, 3) with ``|P_i - P_j|^2 - d_e^2 = a_i^T M_e a_j`` for the edges (i, j)
    of ``_EDGES``, ``a = [cos psi, sin psi, 1]``: (4.88) for general circle axes.

    ``q`` are the scaled bases ``r_k [v_k; w_k]`` (3, 2, 3) of the circles.
    """
    g = centre[_EI] - centre[_EJ]
    qi, qj = q[_EI], q[_EJ]
    m = np.empty((3, 3, 3))
    m[:, :2, :2] = -2.0 * np.einsum("eak,ebk->eab", qi, qj)
    m[:, :2, 2] = 2.0 * np.einsum("eak,ek->ea", qi, g)
    m[:, 2, :2] = -2.0 * np.einsum("eak,ek->ea", qj, g)
    m[:, 2, 2] = np.einsum("ek,ek->e", g, g) + radius[_EI] ** 2 + radius[_EJ] ** 2 - d * d
    return m


def _polynomial(mats: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Coefficients of ``R(t1)`` (steps 2-3) from the edge matrices of :func:`_edge_matrices`.

    Returns
    -------
    (coefficients, noise) or None
        Coefficients (17,) in ascending powers of ``t1`` and the size of their rounding
        noise; None when ``R`` vanishes identically (degenerate elimination).
    """
    b12, b23, b13 = _T.T @ mats @ _T  # E_ij = q(t_i)^T b_ij q(t_j)
    p = _Q1 @ b12  # E12 as a quadratic in t2 at each sample of t1, ascending, (N, 3)
    beta = _Q1 @ b13  # E13 as a quadratic in t3
    # resultant in t3 of E23 (coefficients b23[:, k] of t3^k, quadratics in t2) and E13:
    # (a2 b0 - a0 b2)^2 - (a2 b1 - a1 b2)(a1 b0 - a0 b1), a quartic in t2
    ab = b23[:, :, None] * beta[:, None, None, :]  # (N, i, k, l) = b23[i, k] beta_l
    minor = ab - ab.transpose(0, 1, 3, 2)  # b23[i, k] beta_l - b23[i, l] beta_k
    qa, qb, qc = minor[:, :, 2, 0], minor[:, :, 2, 1], minor[:, :, 1, 0]
    outer = qa[:, :, None] * qa[:, None, :] - qb[:, :, None] * qc[:, None, :]
    r = outer.reshape(_N_FFT, 9) @ _CONV
    # Sylvester matrix of p (degree 2) and r (degree 4) in t2, descending powers
    entries = np.concatenate([p, r, np.zeros((_N_FFT, 1))], axis=1)
    samples = np.linalg.det(entries[:, _SYLVESTER])
    spectrum = np.fft.fft(samples) / _N_FFT
    # the terms 17..31 vanish and the coefficients are real: what is there is noise
    noise = max(float(np.abs(spectrum[17:]).max()), float(np.abs(spectrum[:17].imag).max()))
    coeffs = spectrum.real[:17].copy()
    if not np.abs(coeffs).max() > _DEGENERATE * noise:
        return None
    return coeffs, noise


def _poly_roots(coeffs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roots of a polynomial (ascending coefficients) with ``Im >= 0`` and the derivative
    there; the companion-matrix eigenvalues of :func:`numpy.roots` without its overhead."""
    nz = np.flatnonzero(coeffs)
    if len(nz) == 0 or nz[-1] == 0:
        return np.empty(0, complex), np.empty(0, complex)
    c = coeffs[: nz[-1] + 1]
    n = len(c) - 1
    comp = np.zeros((n, n))
    comp[0] = -c[-2::-1] / c[-1]
    comp[np.arange(1, n), np.arange(n - 1)] = 1.0
    roots = np.linalg.eigvals(comp)
    roots = roots[roots.imag >= 0.0]
    with np.errstate(over="ignore", invalid="ignore"):
        powers = roots[:, None] ** np.arange(n)
        slope = powers @ (np.arange(1, n + 1) * c[1:])
    return roots, slope


def _two_angles(k: np.ndarray) -> np.ndarray:
    """Both solutions of ``k0 cos psi + k1 sin psi + k2 = 0`` ((4.90), (4.95)), k (n, 3) ->
    (n, 2) [rad]. Where there is no real solution the nearest angle (tangency) is returned
    twice, as a starting point for Newton."""
    rho = np.hypot(k[:, 0], k[:, 1])
    centre = np.arctan2(k[:, 1], k[:, 0])
    ratio = np.divide(-k[:, 2], rho, out=np.zeros_like(rho), where=rho > 0.0)
    half = np.arccos(np.clip(ratio, -1.0, 1.0))
    return np.stack([centre + half, centre - half], axis=1)


def _four(psi1: np.ndarray, mats: np.ndarray) -> np.ndarray:
    """The four candidates (4 n, 3) of each first angle psi1 (n,): the two ``psi2`` of the
    (1, 2) equation times the two ``psi3`` of the (1, 3) equation, in groups of four."""
    a1 = np.stack([np.cos(psi1), np.sin(psi1), np.ones_like(psi1)], axis=1)
    psi2 = _two_angles(a1 @ mats[0])
    psi3 = _two_angles(a1 @ mats[2])
    out = np.empty((len(psi1), 2, 2, 3))
    out[..., 0] = psi1[:, None, None]
    out[..., 1] = psi2[:, :, None]
    out[..., 2] = psi3[:, None, :]
    return out.reshape(-1, 3)


def _candidates(
    coeffs: np.ndarray, noise: float, mats: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Starting angles from the roots of ``R(t1)`` (step 4).

    Kept are the real roots and the complex ones (one of each conjugate pair) that rounding
    may have pushed off the real axis: ``Im t <= _NEAR_REAL * dt``, with ``dt = eta / |R'|``
    the first-order root error caused by the coefficient noise, and ``|Im psi1| <=
    _IMAG_MAX``. A kept complex root ``a + ib`` starts from ``a`` and from ``a +- b`` (it
    may stand for two close real roots); ``psi1 = pi`` (``t1 = inf``) is added when the
    leading coefficient is within the noise. Each ``psi1`` gives four candidates
    (:func:`_four`).

    Returns
    -------
    candidates : numpy.ndarray
        (4 n, 3) [rad], in groups of four.
    intervals : numpy.ndarray
        (m, 2) ranges of ``psi1`` [rad] around the roots whose error bound exceeds
        ``_CLUSTER`` (clusters of close roots); :func:`_bracket` searches them.
    """
    roots, slope = _poly_roots(coeffs)
    size = np.abs(roots)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        eta = noise * (size ** 17 - 1.0) / np.where(size == 1.0, 1.0, size - 1.0)
        eta = np.where(size == 1.0, 17.0 * noise, eta)  # bound on the error of R at |t|
        dt = eta / np.abs(slope)
        near = (roots.imag == 0.0) | (roots.imag <= _NEAR_REAL * dt)
        dpsi = np.nan_to_num(2.0 * dt / (1.0 + size * size), nan=np.inf)
    angle = 2.0 * np.arctan(roots[near])
    dpsi = dpsi[near]
    keep = np.abs(angle.imag) <= _IMAG_MAX
    angle, dpsi = angle[keep], dpsi[keep]
    split = angle[angle.imag > 0.0]
    extra = [np.pi] if abs(coeffs[16]) <= _NEAR_REAL * noise else []
    psi1 = np.concatenate([angle.real, split.real - split.imag, split.real + split.imag, extra])
    wide = dpsi > _CLUSTER
    half = np.minimum(_FAN * np.maximum(dpsi[wide], np.abs(angle.imag[wide])), _FAN_MAX)
    intervals = np.stack([angle.real[wide] - half, angle.real[wide] + half], axis=1)
    return _four(psi1, mats), intervals


def _bracket(intervals: np.ndarray, mats: np.ndarray) -> np.ndarray:
    """Starting angles (n, 3) from a 1-D search over ``psi1`` in the given ranges (m, 2).

    On each of the four branches ``(psi2 +-, psi3 +-)`` of :func:`_four` the closing
    equation ``E23`` is sampled at ``_FAN_POINTS`` points per range; sign changes and
    local minima of ``|E23|`` become candidates (the search of 4.5.4, restricted to where
    the polynomial roots are uncertain).
    """
    s = np.linspace(0.0, 1.0, _FAN_POINTS)
    psi1 = (intervals[:, :1] + (intervals[:, 1:] - intervals[:, :1]) * s).ravel()
    cand = _four(psi1, mats).reshape(len(intervals), _FAN_POINTS, 4, 3)
    cs, sn = np.cos(cand), np.sin(cand)
    a2 = np.stack([cs[..., 1], sn[..., 1], np.ones_like(cs[..., 1])], axis=-1)
    a3 = np.stack([cs[..., 2], sn[..., 2], np.ones_like(cs[..., 2])], axis=-1)
    f = np.einsum("...i,ij,...j->...", a2, mats[1], a3)  # (m, points, 4)
    absf = np.abs(f)
    change = np.zeros(f.shape, dtype=bool)
    change[:, :-1] = np.sign(f[:, :-1]) != np.sign(f[:, 1:])
    change[:, :-1] &= absf[:, :-1] <= absf[:, 1:]
    change[:, 1:] |= (np.sign(f[:, :-1]) != np.sign(f[:, 1:])) & (absf[:, 1:] < absf[:, :-1])
    minimum = np.zeros(f.shape, dtype=bool)
    minimum[:, 1:-1] = (absf[:, 1:-1] <= absf[:, :-2]) & (absf[:, 1:-1] <= absf[:, 2:])
    return cand[change | minimum]


def _circle_points(psi: np.ndarray, centre: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Points (4.87) on the three circles, psi (n, 3) -> (n, 3, 3)."""
    return centre + np.cos(psi)[..., None] * q[:, 0] + np.sin(psi)[..., None] * q[:, 1]


def _refine_angles(
    psi: np.ndarray, centre: np.ndarray, q: np.ndarray, d: np.ndarray, grouped: bool = True
) -> np.ndarray:
    """Newton on the three distance equations, vectorised over candidates (step 5).

    A candidate is dropped when its starting residual exceeds ``_START_MAX`` or, if
    ``grouped`` (groups of four per root, :func:`_four`), ``_COMBO_RATIO`` times the
    smallest of its group plus ``_COMBO_ABS`` (the right combination of a well computed
    root starts at the rounding level, the wrong ones at the size of the foot); or when,
    from the third iteration on, an iteration fails to shrink its residual by
    ``_PROGRESS``. It is kept when it converges (residual ``<= _ANGLE_DONE``) or stalls at
    ``<= _ANGLE_ACCEPT``.

    Returns
    -------
    numpy.ndarray
        Foot-joint points (m, 3, 3) of the kept candidates, circles in elimination order.
    """
    half_d2 = 0.5 * d * d
    done: list[np.ndarray] = []
    prev = np.full(len(psi), np.inf)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for it in range(_ANGLE_MAX_ITER + 1):
            cs, sn = np.cos(psi)[..., None], np.sin(psi)[..., None]
            p = centre + cs * q[:, 0] + sn * q[:, 1]
            dp = cs * q[:, 1] - sn * q[:, 0]
            diff = p[:, _EI] - p[:, _EJ]  # edges (1,2), (2,3), (1,3): (n, 3, 3)
            f = 0.5 * np.einsum("nek,nek->ne", diff, diff) - half_d2
            res = 2.0 * np.abs(f).max(axis=1)
            conv = res <= _ANGLE_DONE
            if it == 0:
                keep = ~conv & (res <= _START_MAX)
                if grouped:  # of the four candidates of a root keep those near the best one
                    best = res.reshape(-1, 4).min(axis=1).repeat(4)
                    keep &= res <= _COMBO_RATIO * best + _COMBO_ABS
            else:
                progress = res < (_PROGRESS if it >= 3 else np.inf) * prev
                if it == _ANGLE_MAX_ITER:
                    progress[:] = False
                conv |= ~progress & (res <= _ANGLE_ACCEPT)  # stalled at rounding level
                keep = ~conv & progress
            if conv.any():
                done.append(p[conv])
            if not keep.all():
                psi, f, diff, dp, res = psi[keep], f[keep], diff[keep], dp[keep], res[keep]
            if len(psi) == 0:
                break
            prev = res
            # Jacobian [[a, b, 0], [0, c, g], [e, 0, h]] of f w.r.t. (psi1, psi2, psi3)
            a, c, e = np.einsum("nek,nek->en", diff, dp[:, _EI])
            b, g, h = -np.einsum("nek,nek->en", diff, dp[:, _EJ])
            inv = 1.0 / (a * c * h + b * g * e)
            r0, r1, r2 = -f.T
            step = np.stack(
                [
                    (c * h * r0 - b * h * r1 + b * g * r2) * inv,
                    (g * e * r0 + a * h * r1 - a * g * r2) * inv,
                    (a * c * r2 + b * e * r1 - c * e * r0) * inv,
                ],
                axis=1,
            )
            big = np.abs(step).max(axis=1)
            psi = psi + step * np.minimum(1.0, _ANGLE_STEP_MAX / big)[:, None]
    return np.concatenate(done) if done else np.empty((0, 3, 3))


def _point_circle(
    centre: np.ndarray, radius: np.ndarray, q: np.ndarray, d: np.ndarray, k: int
) -> np.ndarray:
    """Foot-joint candidates (m, 3, 3) when circle ``k`` is a point: each other joint is
    where its circle meets the sphere of the right radius about that point (the closed
    form (4.89)-(4.90)); the four combinations are checked by the polish."""
    others = [i for i in range(3) if i != k]
    dmat = np.zeros((3, 3))
    dmat[_EI, _EJ] = dmat[_EJ, _EI] = d
    angles = []
    for i in others:
        g = centre[i] - centre[k]
        # |g + q_i^T [cos, sin]|^2 = d^2
        kk = np.array([[2.0 * q[i, 0] @ g, 2.0 * q[i, 1] @ g,
                        g @ g + radius[i] ** 2 - dmat[i, k] ** 2]])
        angles.append(_two_angles(kk)[0])
    psi = np.zeros((4, 3))
    psi[:, others[0]] = np.repeat(angles[0], 2)
    psi[:, others[1]] = np.tile(angles[1], 2)
    return _circle_points(psi, centre, q)


# --------------------------------------------------------------------------------------
# from foot-joint points to poses


def _dedupe(points: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the first of each group of equal foot-joint triples, points (n, 3, 3)."""
    flat = points.reshape(len(points), 9)
    gap = np.abs(flat[:, None, :] - flat[None, :, :]).max(axis=2)
    return np.flatnonzero(~np.tril(gap <= tol, k=-1).any(axis=1))


def _poses(points: np.ndarray, geo: _Geometry) -> tuple[np.ndarray, np.ndarray]:
    """Rigid motions taking the foot joints to ``points`` (n, 3, 3): rot (n, 3, 3), pos (n, 3)."""
    rot = _triangle_frames(points) @ geo.foot_frame.T
    return rot, points.mean(axis=1) - rot @ geo.foot_centroid


def _solve_points(geo: _Geometry, lengths: np.ndarray) -> np.ndarray | None:
    """Foot-joint triples (n, 3, 3) [m] of all assembly modes before the polish, or None
    when the lengths admit none."""
    circles = _circles(geo, lengths)
    if circles is None:
        return None
    centre0, radius0, scale = circles
    # the smallest circle is t1: a small radius as t2 or t3 makes the eliminants cancel
    first = np.argsort(radius0, kind="stable")
    for shift, offsets in enumerate(_OFFSETS):
        order = np.roll(first, -shift)
        off = np.asarray(offsets)
        co, so = np.cos(off)[:, None], np.sin(off)[:, None]
        v, w = geo.basis[order, 0], geo.basis[order, 1]
        centre, radius = centre0[order], radius0[order]
        q = radius[:, None, None] * np.stack([co * v + so * w, co * w - so * v], axis=1)
        d = geo.edge[_edge_positions(tuple(order))] / scale
        mats = _edge_matrices(centre, radius, q, d)
        if radius[0] < _POINT_RADIUS:
            points = _point_circle(centre, radius, q, d, 0)
            break
        poly = _polynomial(mats)
        if poly is not None:
            starts, intervals = _candidates(poly[0], poly[1], mats)
            points = _refine_angles(starts, centre, q, d)
            if len(intervals):  # ill-conditioned roots: search their neighbourhood too
                extra = _refine_angles(_bracket(intervals, mats), centre, q, d, grouped=False)
                points = np.concatenate([points, extra])
            break
    else:
        raise SingularConfigurationError(
            "forward kinematics: the elimination degenerates in every variable order "
            "(a continuum of assembly modes?)"
        )
    if len(points) == 0:
        return None
    points = points[:, np.argsort(order)] * scale  # circles back to BC, DE, FA; metres
    if geo.mirror is not None:  # coplanar hip joints: solutions come in mirror pairs
        points = np.concatenate([points, geo.mirror(points)])
    return points[_dedupe(points, DEDUPE_TOL * scale)]


@lru_cache(maxsize=8)
def _edge_positions(order: tuple[int, ...]) -> np.ndarray:
    """Positions in ``_EDGES`` of the edges between circles ``order[i]``, ``order[j]``."""
    out = np.array([_EDGES.index(tuple(sorted((order[i], order[j])))) for i, j in _EDGES])
    out.setflags(write=False)
    return out


def forward_all(
    hip_joints: np.ndarray, foot_joints: np.ndarray, lengths: np.ndarray
) -> list[np.ndarray]:
    """Every real assembly mode of a 6-3 leg for six limb lengths.

    Parameters
    ----------
    hip_joints
        Cardan centres of limbs A..F in the hip frame [m], (6, 3). They need not be
        coplanar; hip joints of different pairs may coincide (octahedral 3-3 legs), the two
        of one pair (A-F, B-C, D-E) may not.
    foot_joints
        Joints BC, DE, FA in the foot frame [m], (3, 3), not collinear. Limbs A and F end
        at FA, B and C at BC, D and E at DE.
    lengths
        Limb lengths A..F [m], (6,), positive.

    Returns
    -------
    list of numpy.ndarray
        Homogeneous transforms (4, 4) of the foot frame in the hip frame, one per real
        assembly mode (at most 16; in mirror pairs through the hip plane when the hip joints
        are coplanar), each reproducing the six lengths to :data:`LENGTH_TOL`, without
        duplicates, sorted by the height of the foot origin (lowest first). Empty when the
        lengths admit no assembly: a pair violating the triangle inequality, or three
        circles that cannot carry the foot triangle.

    Raises
    ------
    ValueError
        Bad shapes, non-finite or non-positive values, coinciding hip joints of one pair,
        collinear foot joints.
    planner.errors.SingularConfigurationError
        When the elimination degenerates in every variable order (a leg with a continuum
        of assembly modes, an architecture singularity).

    Notes
    -----
    Method: module docstring; completeness argument and tolerances:
    ``docs/forward_kinematics.md``.
    """
    geo = _geometry(hip_joints, foot_joints)
    lengths = _lengths(lengths)
    points = _solve_points(geo, lengths)
    if points is None:
        return []
    rot, pos = _poses(points, geo)
    rot, pos, err = _polish(rot, pos, geo, lengths, tol=1e-3 * LENGTH_TOL, max_iter=30)
    good = np.flatnonzero(err <= LENGTH_TOL)
    rot, pos = rot[good], pos[good]
    if len(pos) > 1:  # the polish may have brought two near-duplicates together
        foot_points = pos[:, None, :] + np.einsum("nij,kj->nki", rot, geo.foot)
        keep = _dedupe(foot_points, DEDUPE_TOL * float(lengths.max()))
        rot, pos = rot[keep], pos[keep]
    out = np.zeros((len(pos), 4, 4))
    out[:, :3, :3], out[:, :3, 3], out[:, 3, 3] = rot, pos, 1.0
    return list(out[np.lexsort((pos[:, 1], pos[:, 0], pos[:, 2]))])


def forward_leg(model: RobotModel, leg_id: int, lengths: np.ndarray) -> list[np.ndarray]:
    """:func:`forward_all` with the geometry of one leg of a robot model.

    Parameters
    ----------
    model
        Robot description (:func:`planner.model.load`).
    leg_id
        1 or 2.
    lengths
        Limb lengths A..F of that leg [m], (6,).

    Returns
    -------
    list of numpy.ndarray
        Transforms (4, 4) of the foot frame {Fi} in the hip frame {H}, as from
        :func:`forward_all`.
    """
    leg = model.leg(leg_id)
    return forward_all(leg.hip_joints_in_hip, leg.foot_joints_in_foot, lengths)


# --------------------------------------------------------------------------------------
# tracking


def track(
    hip_joints: np.ndarray,
    foot_joints: np.ndarray,
    lengths: np.ndarray,
    previous_pose: np.ndarray,
    tol: float = 1e-10,
    max_iter: int = 20,
) -> np.ndarray:
    """The assembly mode next to a previous pose: Newton on the 6-D foot pose.

    Each iteration solves ``J [dp; omega] = l - l(pose)`` with the length Jacobian of
    :func:`length_jacobian` and updates ``p += dp``, ``R = exp(skew(omega)) R``. From the
    pose of the previous control cycle it converges quadratically, in two or three
    iterations, and stays on the assembly mode of ``previous_pose`` as long as the motion
    between calls is small compared with the distance to a singular configuration.

    Parameters
    ----------
    hip_joints, foot_joints, lengths
        As in :func:`forward_all` [m].
    previous_pose
        Foot frame in {H} at the previous call, (4, 4); its rotation must be orthonormal.
    tol
        Largest admissible length error of the result [m].
    max_iter
        Largest number of Newton iterations.

    Returns
    -------
    numpy.ndarray
        Foot frame in {H}, (4, 4), reproducing the lengths to ``tol``.

    Raises
    ------
    ValueError
        Bad shapes or values, or a rotation that is not orthonormal.
    TrackingError
        No convergence within ``max_iter`` iterations, or a singular length Jacobian.
    """
    geo = _geometry(hip_joints, foot_joints)
    target = _lengths(lengths)
    pose = _shaped(previous_pose, (4, 4), "previous_pose")
    rot, pos = pose[:3, :3], pose[:3, 3].copy()
    if not (np.abs(rot.T @ rot - _EYE3).max() <= 1e-6 and math.isfinite(pos.sum())):
        raise ValueError("previous_pose must be finite with an orthonormal rotation")
    offset = -geo.hip  # limb = p + R f_k - h_j
    foot = geo.foot_by_limb
    jac = np.empty((6, 6))
    err = math.inf
    for it in range(max_iter + 1):
        rf = foot @ rot.T  # R f_k of each limb, (6, 3)
        limb = rf + (pos + offset)
        length = np.sqrt(np.einsum("ij,ij->i", limb, limb))
        res = target - length
        err = float(np.abs(res).max())
        if err <= tol:
            out = np.eye(4)
            out[:3, :3], out[:3, 3] = rot, pos
            return out
        if it == max_iter or not math.isfinite(err):
            break
        e = limb / length[:, None]
        jac[:, :3] = e
        jac[:, 3:] = _cross(rf, e)
        try:
            step = np.linalg.solve(jac, res)
        except np.linalg.LinAlgError:
            raise TrackingError("track: singular length Jacobian", iterations=it,
                                residual=err) from None
        pos += step[:3]
        rot = _rodrigues(step[3:]) @ rot
    raise TrackingError(
        f"track: no convergence in {max_iter} iterations (length error {err:.3g} m)",
        iterations=max_iter, residual=err,
    )
