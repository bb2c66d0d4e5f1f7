"""Forward kinematics of one 6-3 leg: every real assembly mode from six limb lengths.

A leg of CENTAUROB is a 6-3 Gough-Stewart platform: six hip Cardan centres ``h_A..h_F`` on
the hip, three double-Cardan centres ``f_BC, f_DE, f_FA`` on the foot, and limb ``j`` runs
from ``h_j`` to the foot joint of its pair (A, F -> FA; B, C -> BC; D, E -> DE).

Method (see ``docs/forward_kinematics.md`` for the full argument)
------------------------------------------------------------------
1. *Circles.* With the two lengths of a pair fixed, its foot joint lies on the circle in which
   the two spheres about the pair's hip joints meet (the revolute joints R1..R3 of the
   equivalent 2-RS+RSR mechanism, (4.87)). Circle ``k`` has centre ``c_k``, radius ``r_k``
   and an orthonormal basis ``(v_k, w_k)`` of its plane; its point is
   ``P_k(psi_k) = c_k + r_k (cos psi_k v_k + sin psi_k w_k)``. A pair whose lengths violate
   the triangle inequality has no circle and the leg cannot be assembled.
2. *Distance equations.* The foot is rigid, so ``|P_i - P_j| = d_ij`` for the three pairs of
   foot joints ((4.88)-(4.89) for one pair, (4.97) for the closing one). In the tangent
   half-angles ``t_k = tan(psi_k / 2)`` each equation is a biquadratic ``q(t_i)^T B_ij
   q(t_j) = 0`` with ``q(t) = [1, t, t^2]``.
3. *Elimination.* The resultant in ``t3`` of the (2, 3) and (1, 3) equations is a
   polynomial of bidegree (4, 4) in ``(t1, t2)``; its 6x6 Sylvester resultant in ``t2`` with
   the (1, 2) equation is a polynomial ``R(t1)`` of degree at most 16. Its coefficients come
   from evaluating ``R`` at 32 points of the unit circle and one FFT (exact for degree < 32).
   A fixed generic rotation of every angle origin keeps the roots away from ``t = inf``; the
   angle ``psi1 = pi`` (``t1 = inf``) is tried as an extra candidate anyway.
4. *Back-substitution.* Every root (real or not, one of each conjugate pair) gives an angle
   ``psi1 = Re(2 atan t1)``; for it the (1, 2) and (1, 3) equations give two angles each
   (the closed forms (4.90) and (4.95)), so four candidates per root.
5. *Refinement.* Newton on the three distance equations in ``(psi1, psi2, psi3)``,
   vectorised over all candidates; converged candidates become poses (the frame of the
   three foot joints), are polished by Newton on the six lengths, checked against the
   lengths to :data:`LENGTH_TOL` and de-duplicated.

Nothing here assumes that the hip joints are coplanar; when they are (as on the robot, hip
plane ``z = 0``) the solutions come in mirror pairs through that plane. Hip joints of
different pairs may coincide (octahedral 3-3 layouts).

:func:`track` is the control-rate solve: Newton on the 6-D foot pose from the previous one,
using the 6x6 length Jacobian of :func:`length_jacobian`.
"""

from __future__ import annotations

import math

import numpy as np

from planner.errors import PlannerError, SingularConfigurationError
from planner.model import DCJ_LIMBS, LIMB_DCJ, RobotModel

__all__ = [
    "LENGTH_TOL",
    "TrackingError",
    "forward_all",
    "forward_leg",
    "track",
    "leg_lengths",
    "length_jacobian",
]

#: Every pose returned by :func:`forward_all` reproduces the six lengths to this [m].
LENGTH_TOL: float = 1e-9

#: Foot-joint positions of two solutions closer than this (relative to the largest
#: length) are the same solution [-].
DEDUPE_TOL: float = 1e-8

_LIMB_DCJ = np.array(LIMB_DCJ)
#: Hip limbs (p, s) of the circles BC, DE, FA.
_PAIRS = np.array(DCJ_LIMBS)
#: The three foot-joint pairs (i, j) of the distance equations, in the order (1,2), (2,3), (1,3).
_EDGES = ((0, 1), (1, 2), (0, 2))
#: Generic rotations of the angle origins of the circles taken as t1, t2, t3 [rad], one set
#: per elimination attempt (the next is used only when the previous polynomial degenerates).
_OFFSETS = ((0.9387, 2.2166, 4.0491), (1.7311, 0.4172, 3.1977), (2.6083, 5.1342, 0.7258))
#: Number of evaluation points of the resultant on the unit circle (> 16).
_N_FFT = 32
#: ``[cos, sin, 1] * (1 + t^2) = _T @ [1, t, t^2]``.
_T = np.array([[1.0, 0.0, -1.0], [0.0, 2.0, 0.0], [1.0, 0.0, 1.0]])
_Z = np.exp(2j * np.pi * np.arange(_N_FFT) / _N_FFT)
_Q1 = np.stack([np.ones(_N_FFT), _Z, _Z * _Z], axis=1)  # q(t1) at the sample points

# Newton on the angles (scaled units: lengths divided by the largest length)
_EI, _EJ = np.array(_EDGES).T
_IMAG_MAX = 0.02  # largest |Im psi1| of a root kept as a candidate [rad]
_NEAR_REAL = 1e3  # safety factor on the rounding error of a root
_START_MAX = 0.05  # largest starting residual of a candidate [scaled m^2]
_ANGLE_MAX_ITER = 40
_ANGLE_STEP_MAX = 0.5  # largest angle step [rad]
_ANGLE_DONE = 1e-13  # residual below this: converged [scaled m^2]
_PROGRESS = 0.5  # from iteration 3 on a residual must shrink by this factor per iteration
_ANGLE_ACCEPT = 1e-11  # residual below this at the end: accepted [scaled m^2]
_DEGENERATE = 1e-12  # max |R| relative to the Hadamard bound: identically zero


class TrackingError(PlannerError):
    """:func:`track` did not converge (or met a singular length Jacobian).

    ``details`` holds ``iterations`` and ``residual`` (largest length error [m]).
    """

    code = "infeasible"


# --------------------------------------------------------------------------------------
# input checks


def _as_array(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array of shape {shape}") from None
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite numbers")
    return arr


def _check_geometry(
    hip_joints: object, foot_joints: object, lengths: object
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validated float copies of the three inputs (see :func:`forward_all`)."""
    hip = _as_array(hip_joints, (6, 3), "hip_joints")
    foot = _as_array(foot_joints, (3, 3), "foot_joints")
    lengths = _as_array(lengths, (6,), "lengths")
    if np.any(lengths <= 0.0):
        raise ValueError(f"lengths must be positive, got {lengths}")
    scale = max(float(np.abs(hip).max()), float(np.abs(foot).max()), float(lengths.max()))
    for p, s in DCJ_LIMBS:
        if np.linalg.norm(hip[p] - hip[s]) <= 1e-9 * scale:
            raise ValueError(
                f"hip joints {p} and {s} share a foot joint and must not coincide"
            )
    if np.linalg.norm(np.cross(foot[1] - foot[0], foot[2] - foot[0])) <= 1e-12 * scale**2:
        raise ValueError("the three foot joints are collinear (the foot pose is not defined)")
    return hip, foot, lengths


# --------------------------------------------------------------------------------------
# small numeric helpers


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """Rows (last axis) scaled to unit length."""
    return v / np.sqrt(np.einsum("...i,...i->...", v, v))[..., None]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (``numpy.cross`` is slow on small arrays)."""
    return a.take(_NEXT, -1) * b.take(_PREV, -1) - a.take(_PREV, -1) * b.take(_NEXT, -1)


_NEXT, _PREV = np.array([1, 2, 0]), np.array([2, 0, 1])


def _rotation_vectors(phi: np.ndarray) -> np.ndarray:
    """Rotation matrices ``exp(skew(phi))`` (Rodrigues), phi (n, 3) [rad] -> (n, 3, 3)."""
    angle = np.linalg.norm(phi, axis=1)
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1.0 - angle**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - angle**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    x, y, z = phi[:, 0], phi[:, 1], phi[:, 2]
    zero = np.zeros_like(x)
    k = np.stack(
        [np.stack([zero, -z, y], 1), np.stack([z, zero, -x], 1), np.stack([-y, x, zero], 1)], 1
    )
    return np.eye(3) + a[:, None, None] * k + b[:, None, None] * (k @ k)


def _triangle_frames(points: np.ndarray) -> np.ndarray:
    """Orthonormal frames of triangles, points (n, 3, 3) -> (n, 3, 3) with columns
    ``[edge 01, in-plane normal to it, triangle normal]``."""
    e1 = _unit_rows(points[:, 1] - points[:, 0])
    n = _unit_rows(_cross(points[:, 1] - points[:, 0], points[:, 2] - points[:, 0]))
    return np.stack([e1, _cross(n, e1), n], axis=2)


# --------------------------------------------------------------------------------------
# the leg's lengths and length Jacobian (used by the polish and by track)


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
    rot, pos = pose[..., :3, :3], pose[..., :3, 3]
    points = pos[..., None, :] + np.einsum("...ij,kj->...ki", rot, foot_joints)
    return np.linalg.norm(points[..., _LIMB_DCJ, :] - hip_joints, axis=-1)


def length_jacobian(
    hip_joints: np.ndarray, foot_joints: np.ndarray, pose: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Lengths and the 6x6 length Jacobian of one foot pose (inverse Jacobian of (5.5)).

    Row ``j`` is ``[e_j^T, ((R f_k) x e_j)^T]`` with ``e_j`` the unit limb vector, so that
    ``dl = J [dp; omega]`` for a translation ``dp`` of the foot origin and a small rotation
    ``omega`` (``R -> exp(skew(omega)) R``), both in {H}.

    Parameters
    ----------
    hip_joints, foot_joints
        As in :func:`leg_lengths`.
    pose
        Foot frame in {H}, (4, 4).

    Returns
    -------
    lengths : numpy.ndarray
        (6,) [m].
    jacobian : numpy.ndarray
        (6, 6): columns ``[dp (m), omega (rad)]``.
    """
    rf = (pose[:3, :3] @ foot_joints.T).T[_LIMB_DCJ]  # R f_k per limb, (6, 3)
    limb = pose[:3, 3] + rf - hip_joints
    length = np.sqrt(np.einsum("ij,ij->i", limb, limb))
    e = limb / length[:, None]
    return length, np.hstack([e, _cross(rf, e)])


def _polish(
    rot: np.ndarray,
    pos: np.ndarray,
    hip: np.ndarray,
    foot: np.ndarray,
    lengths: np.ndarray,
    tol: float,
    max_iter: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton on the six lengths for a batch of poses rot (n, 3, 3), pos (n, 3).

    Returns the poses and the largest length error of each [same unit as the lengths].
    """
    err = np.full(len(pos), np.inf)
    for it in range(max_iter + 1):
        rf = np.einsum("nij,kj->nki", rot, foot)[:, _LIMB_DCJ]  # (n, 6, 3)
        limb = pos[:, None, :] + rf - hip
        length = np.linalg.norm(limb, axis=2)
        res = lengths - length
        err = np.abs(res).max(axis=1)
        if it == max_iter or np.all(err <= tol):
            break
        e = limb / length[..., None]
        jac = np.concatenate([e, _cross(rf, e)], axis=2)
        ok = np.abs(np.linalg.det(jac)) > 1e-14
        step = np.zeros_like(pos, shape=(len(pos), 6))
        if np.any(ok):
            step[ok] = np.linalg.solve(jac[ok], res[ok][..., None])[..., 0]
        pos = pos + step[:, :3]
        rot = _rotation_vectors(step[:, 3:]) @ rot
    return rot, pos, err


# --------------------------------------------------------------------------------------
# circles and the univariate polynomial


def _circles(
    hip: np.ndarray, lengths: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The circle of each foot joint BC, DE, FA (step 1 of the module docstring).

    Returns
    -------
    (centre, radius, basis) or None
        Centres (3, 3), radii (3,), in-plane orthonormal bases (3, 2, 3) (rows ``v_k``,
        ``w_k``); None when a pair violates the triangle inequality.
    """
    ha, hb = hip[_PAIRS[:, 0]], hip[_PAIRS[:, 1]]
    la, lb = lengths[_PAIRS[:, 0]], lengths[_PAIRS[:, 1]]
    axis = hb - ha
    dist = np.linalg.norm(axis, axis=1)
    u = axis / dist[:, None]
    x = (la * la - lb * lb + dist * dist) / (2.0 * dist)
    r2 = la * la - x * x
    if np.any(r2 < -1e-12 * la * la):
        return None
    radius = np.sqrt(np.maximum(r2, 0.0))
    centre = ha + x[:, None] * u
    # any in-plane unit vector: cross with the coordinate axis least aligned with u
    ref = np.eye(3)[np.argmin(np.abs(u), axis=1)]
    v = _unit_rows(_cross(u, ref))
    w = _cross(u, v)
    return centre, radius, np.stack([v, w], axis=1)


def _edge_matrix(
    ci: np.ndarray, qi: np.ndarray, ri: float, cj: np.ndarray, qj: np.ndarray, rj: float, d: float
) -> np.ndarray:
    """``M`` with ``|P_i - P_j|^2 - d^2 = a_i^T M a_j``, ``a = [cos psi, sin psi, 1]``.

    ``qi``, ``qj`` are the scaled bases ``r_k [v_k; w_k]`` (2, 3), ``ri``, ``rj`` the radii.
    This is (4.88) written for general circle axes.
    """
    g = ci - cj
    m = np.empty((3, 3))
    m[:2, :2] = -2.0 * qi @ qj.T
    m[:2, 2] = 2.0 * qi @ g
    m[2, :2] = -2.0 * qj @ g
    m[2, 2] = g @ g + ri * ri + rj * rj - d * d
    return m


def _resultant_samples(b12: np.ndarray, b23: np.ndarray, b13: np.ndarray) -> tuple[np.ndarray, float]:
    """``R(t1)`` at the FFT points and the largest Hadamard bound of its Sylvester matrices.

    ``b_ij`` are the biquadratic coefficient matrices, ``E_ij = q(t_i)^T b_ij q(t_j)``.
    """
    p = _Q1 @ b12  # E12 as a quadratic in t2, coefficients ascending, (N, 3)
    beta = _Q1 @ b13  # E13 as a quadratic in t3, (N, 3)
    alpha = b23  # column k: coefficient of t3^k in E23 as a quadratic in t2
    # resultant in t3 of two quadratics: (a2 b0 - a0 b2)^2 - (a2 b1 - a1 b2)(a1 b0 - a0 b1)
    qa = alpha[:, 2] * beta[:, 0:1] - alpha[:, 0] * beta[:, 2:3]
    qb = alpha[:, 2] * beta[:, 1:2] - alpha[:, 1] * beta[:, 2:3]
    qc = alpha[:, 1] * beta[:, 0:1] - alpha[:, 0] * beta[:, 1:2]
    r = _poly_mul2(qa, qa) - _poly_mul2(qb, qc)  # quartic in t2, (N, 5)
    s = np.zeros((_N_FFT, 6, 6), dtype=complex)
    pd, rd = p[:, ::-1], r[:, ::-1]
    for i in range(4):
        s[:, i, i : i + 3] = pd
    for i in range(2):
        s[:, 4 + i, i : i + 5] = rd
    bound = np.prod(np.linalg.norm(s, axis=2), axis=1)
    return np.linalg.det(s), float(bound.max())


def _poly_mul2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Products of quadratics, coefficients ascending, (N, 3) x (N, 3) -> (N, 5)."""
    out = np.empty((a.shape[0], 5), dtype=np.result_type(a, b))
    out[:, 0] = a[:, 0] * b[:, 0]
    out[:, 1] = a[:, 0] * b[:, 1] + a[:, 1] * b[:, 0]
    out[:, 2] = a[:, 0] * b[:, 2] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 0]
    out[:, 3] = a[:, 1] * b[:, 2] + a[:, 2] * b[:, 1]
    out[:, 4] = a[:, 2] * b[:, 2]
    return out


def _two_angles(k: np.ndarray) -> np.ndarray:
    """Both solutions of ``k0 cos psi + k1 sin psi + k2 = 0`` ((4.90), (4.95)), k (n, 3) ->
    (n, 2) [rad]. Where there is no real solution the nearest angle (tangency) is returned
    twice, as a starting point for Newton."""
    rho = np.hypot(k[:, 0], k[:, 1])
    centre = np.arctan2(k[:, 1], k[:, 0])
    ratio = np.divide(-k[:, 2], rho, out=np.zeros_like(rho), where=rho > 0.0)
    half = np.arccos(np.clip(ratio, -1.0, 1.0))
    return np.stack([centre + half, centre - half], axis=1)


def _rotated_circles(
    circles: tuple[np.ndarray, np.ndarray, np.ndarray],
    order: tuple[int, int, int],
    offsets: tuple[float, float, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Circles in elimination order with their angle origins turned by ``offsets``.

    Returns centres (3, 3), radii (3,) and scaled bases ``r_k [v_k; w_k]`` (3, 2, 3).
    """
    centre, radius, basis = circles
    idx = list(order)
    off = np.asarray(offsets)
    co, so = np.cos(off)[:, None], np.sin(off)[:, None]
    v, w = basis[idx, 0], basis[idx, 1]
    turned = np.stack([co * v + so * w, co * w - so * v], axis=1)
    return centre[idx], radius[idx], radius[idx][:, None, None] * turned


def _polynomial(
    centre: np.ndarray, radius: np.ndarray, q: np.ndarray, d: np.ndarray
) -> tuple[np.ndarray, list[np.ndarray]] | None:
    """Coefficients of ``R(t1)`` (steps 2-3 of the module docstring).

    Parameters
    ----------
    centre, radius, q
        Circles in elimination order (see :func:`_rotated_circles`).
    d
        Foot-joint distances of the edges (1,2), (2,3), (1,3).

    Returns
    -------
    (coefficients, edge matrices) or None
        Coefficients (17,) in ascending powers of ``t1`` and the three ``M`` of
        :func:`_edge_matrix`; None when ``R`` vanishes identically (degenerate elimination).
    """
    mats = [
        _edge_matrix(centre[i], q[i], radius[i], centre[j], q[j], radius[j], d[e])
        for e, (i, j) in enumerate(_EDGES)
    ]
    bq = [_T.T @ m @ _T for m in mats]
    samples, bound = _resultant_samples(bq[0], bq[1], bq[2])
    if not np.max(np.abs(samples)) > _DEGENERATE * bound:
        return None
    spectrum = np.fft.fft(samples) / _N_FFT
    # terms 17..31 vanish and the coefficients are real: what is there is rounding noise
    noise = max(float(np.abs(spectrum[17:]).max()), float(np.abs(spectrum[:17].imag).max()))
    return spectrum.real[:17], noise, mats


def _candidates(coeffs: np.ndarray, noise: float, mats: list[np.ndarray]) -> np.ndarray:
    """Starting angles (n, 3) from the roots of ``R(t1)`` (step 4 of the module docstring).

    Kept are the real roots and the complex ones (one of each conjugate pair) that rounding
    may have pushed off the real axis: ``|Im t| <= _NEAR_REAL * dt`` with ``dt`` the
    first-order root error caused by a coefficient error ``noise``, and ``|Im psi1| <=
    _IMAG_MAX``. A kept complex root ``a + ib`` starts from ``a`` and ``a +- b`` (it may
    stand for two close real roots), and ``psi1 = pi`` (``t1 = inf``) is added when the
    leading coefficient is within the noise. Each ``psi1`` gives four candidates: the two
    solutions for ``psi2`` of the (1, 2) equation times the two for ``psi3`` of the (1, 3)
    equation.
    """
    nz = np.flatnonzero(coeffs)
    desc = coeffs[: nz[-1] + 1][::-1] if len(nz) else np.zeros(1)
    roots = np.roots(desc) if len(desc) > 1 else np.empty(0, complex)
    roots = roots[roots.imag >= 0.0]
    size = np.abs(roots)
    eta = noise * np.polyval(np.ones(17), size)  # bound on the value error of R at |t|
    slope = np.abs(np.polyval(np.polyder(desc), roots)) if len(desc) > 1 else size
    near = roots.imag <= _NEAR_REAL * eta / np.maximum(slope, 1e-300)
    angle = 2.0 * np.arctan(roots[near])
    angle = angle[np.abs(angle.imag) <= _IMAG_MAX]
    split = angle[angle.imag > 0.0]
    extra = [np.pi] if abs(coeffs[16]) <= _NEAR_REAL * noise else []
    psi1 = np.concatenate([angle.real, split.real - split.imag, split.real + split.imag, extra])
    a1 = np.stack([np.cos(psi1), np.sin(psi1), np.ones_like(psi1)], axis=1)
    psi2 = _two_angles(a1 @ mats[0])
    psi3 = _two_angles(a1 @ mats[2])
    out = np.empty((len(psi1), 2, 2, 3))
    out[..., 0] = psi1[:, None, None]
    out[..., 1] = psi2[:, :, None]
    out[..., 2] = psi3[:, None, :]
    return out.reshape(-1, 3)


def _circle_points(
    psi: np.ndarray, centre: np.ndarray, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Points (4.87) on the three circles and their angle derivatives, psi (n, 3) ->
    (n, 3, 3) each."""
    cs, sn = np.cos(psi)[..., None], np.sin(psi)[..., None]
    return centre + cs * q[:, 0] + sn * q[:, 1], cs * q[:, 1] - sn * q[:, 0]


def _refine_angles(
    psi: np.ndarray, centre: np.ndarray, q: np.ndarray, d: np.ndarray
) -> np.ndarray:
    """Newton on the three distance equations, vectorised over candidates (step 5).

    A candidate is dropped when its starting residual exceeds ``_START_MAX`` or when, after
    four iterations, an iteration fails to shrink its residual by ``_PROGRESS``; it is
    accepted when its residual ends below ``_ANGLE_ACCEPT``.

    Returns
    -------
    numpy.ndarray
        Foot-joint points (m, 3, 3) of the accepted candidates, in elimination order.
    """
    d2 = d * d
    psi = psi.copy()
    active = np.ones(len(psi), dtype=bool)
    res = np.full(len(psi), np.inf)
    for it in range(_ANGLE_MAX_ITER + 1):
        p, dp = _circle_points(psi, centre, q)
        diff = p[:, _EI] - p[:, _EJ]  # edges (1,2), (2,3), (1,3): (n, 3, 3)
        f = np.einsum("nek,nek->ne", diff, diff) - d2
        prev, res = res, np.abs(f).max(axis=1)
        active &= res > _ANGLE_DONE
        if it == 0:
            active &= res <= _START_MAX
        elif it >= 3:
            active &= res < _PROGRESS * prev
        if it == _ANGLE_MAX_ITER or not active.any():
            break
        # Jacobian [[a, b, 0], [0, c, g], [e, 0, h]] of f w.r.t. (psi1, psi2, psi3)
        gi = 2.0 * np.einsum("nek,nek->ne", diff, dp[:, _EI])
        gj = -2.0 * np.einsum("nek,nek->ne", diff, dp[:, _EJ])
        a, c, e = gi.T
        b, g, h = gj.T
        det = a * c * h + b * g * e
        ok = active & (np.abs(det) > 1e-300)
        inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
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
        step *= np.minimum(1.0, _ANGLE_STEP_MAX / np.maximum(big, 1e-300))[:, None]
        psi += step
    return _circle_points(psi[res <= _ANGLE_ACCEPT], centre, q)[0]


def _mirror(hip: np.ndarray):
    """Reflection through the plane of the hip joints, or None when they are not coplanar.

    Returns a function mapping points (..., 3) to their mirror images.
    """
    centre = hip.mean(axis=0)
    _, sv, vt = np.linalg.svd(hip - centre)
    if sv[2] > 1e-12 * max(sv[0], 1e-300):
        return None
    normal = vt[2]
    return lambda p: p - 2.0 * ((p - centre) @ normal)[..., None] * normal


def _dedupe(points: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the first of each group of equal foot-joint triples, points (n, 3, 3)."""
    flat = points.reshape(len(points), 9)
    gap = np.abs(flat[:, None, :] - flat[None, :, :]).max(axis=2)
    earlier = np.tril(gap <= tol, k=-1)
    return np.flatnonzero(~earlier.any(axis=1))


def _poses_from_points(points: np.ndarray, foot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid motions taking the foot joints to ``points`` (n, 3, 3): rot (n, 3, 3), pos (n, 3)."""
    rot = _triangle_frames(points) @ _triangle_frames(foot[None])[0].T
    pos = points.mean(axis=1) - rot @ foot.mean(axis=0)
    return rot, pos


def _edge_index(i: int, j: int) -> int:
    """Position of the foot-joint pair {i, j} in ``_EDGES``."""
    return _EDGES.index((min(i, j), max(i, j)))


def forward_all(
    hip_joints: np.ndarray, foot_joints: np.ndarray, lengths: np.ndarray
) -> list[np.ndarray]:
    """Every real assembly mode of a 6-3 leg for six limb lengths.

    Parameters
    ----------
    hip_joints
        Cardan centres of limbs A..F in the hip frame [m], (6, 3). They need not be coplanar;
        hip joints of different pairs may coincide (octahedral 3-3 legs), the two of one pair
        (A-F, B-C, D-E) may not.
    foot_joints
        Joints BC, DE, FA in the foot frame [m], (3, 3), not collinear. Limbs A and F end at
        FA, B and C at BC, D and E at DE.
    lengths
        Limb lengths A..F [m], (6,), positive.

    Returns
    -------
    list of numpy.ndarray
        Homogeneous transforms (4, 4) of the foot frame in the hip frame, one per real
        assembly mode (at most 16), each reproducing the six lengths to :data:`LENGTH_TOL`,
        without duplicates, sorted by the height of the foot origin (lowest first). Empty
        when the lengths admit no assembly (e.g. a pair violating the triangle inequality,
        or three circles that cannot hold the foot triangle).

    Raises
    ------
    ValueError
        Bad shapes, non-finite or non-positive values, coinciding hip joints of one pair,
        collinear foot joints.
    planner.errors.SingularConfigurationError
        When the elimination degenerates in every variable order (a leg with a continuum of
        assembly modes, i.e. an architecture singularity).

    Notes
    -----
    Method and completeness argument: module docstring and ``docs/forward_kinematics.md``.
    """
    hip, foot, lengths = _check_geometry(hip_joints, foot_joints, lengths)
    scale = float(lengths.max())
    circles = _circles(hip / scale, lengths / scale)
    if circles is None:
        return []
    edge = np.array([np.linalg.norm(foot[i] - foot[j]) for i, j in _EDGES]) / scale
    # the smallest circle is t1: a small radius as t2 or t3 makes the eliminants cancel
    first = np.argsort(circles[1], kind="stable")
    for shift, offsets in enumerate(_OFFSETS):
        order = tuple(int(k) for k in np.roll(first, -shift))
        centre, radius, q = _rotated_circles(circles, order, offsets)
        d = edge[[_edge_index(order[i], order[j]) for i, j in _EDGES]]
        poly = _polynomial(centre, radius, q, d)
        if poly is not None:
            break
    else:
        raise SingularConfigurationError(
            "forward kinematics: the elimination degenerates in every variable order "
            "(a continuum of assembly modes?)"
        )
    points = _refine_angles(_candidates(*poly), centre, q, d)
    if len(points) == 0:
        return []
    points = points[:, np.argsort(order)]  # back to BC, DE, FA
    mirror = _mirror(hip)
    if mirror is not None:  # coplanar hip joints: solutions come in mirror pairs
        points = np.concatenate([points, mirror(points)])
    points = points[_dedupe(points, DEDUPE_TOL)] * scale
    rot, pos = _poses_from_points(points, foot)
    rot, pos, err = _polish(rot, pos, hip, foot, lengths, tol=1e-3 * LENGTH_TOL, max_iter=4)
    good = err <= LENGTH_TOL
    rot, pos = rot[good], pos[good]
    if len(pos) > 1:  # the polish may have merged two near-duplicates
        keep = _dedupe(pos[:, None, :] + np.einsum("nij,kj->nki", rot, foot), DEDUPE_TOL * scale)
        rot, pos = rot[keep], pos[keep]
    order_z = np.lexsort((pos[:, 1], pos[:, 0], pos[:, 2]))
    out = []
    for n in order_z:
        t = np.eye(4)
        t[:3, :3] = rot[n]
        t[:3, 3] = pos[n]
        out.append(t)
    return out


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
        Transforms (4, 4) of the foot frame {Fi} in the hip frame {H}, as
        :func:`forward_all`.
    """
    leg = model.leg(leg_id)
    return forward_all(leg.hip_joints_in_hip, leg.foot_joints_in_foot, lengths)


def _rodrigues(phi: np.ndarray) -> np.ndarray:
    """``exp(skew(phi))`` of one rotation vector (3,) [rad], as a (3, 3) array."""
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


def track(
    hip_joints: np.ndarray,
    foot_joints: np.ndarray,
    lengths: np.ndarray,
    previous_pose: np.ndarray,
    tol: float = 1e-10,
    max_iter: int = 20,
) -> np.ndarray:
    """The assembly mode nearest a previous pose: Newton on the 6-D foot pose.

    Each iteration solves ``J [dp; omega] = l - l(pose)`` with the length Jacobian of
    :func:`length_jacobian` and updates ``p += dp``, ``R = exp(skew(omega)) R``. From the
    pose of the previous control cycle it converges quadratically (two or three
    iterations); it follows the assembly mode of ``previous_pose`` as long as the motion
    between calls is small compared with the distance to a singular configuration.

    Parameters
    ----------
    hip_joints, foot_joints, lengths
        As in :func:`forward_all` [m].
    previous_pose
        Foot frame in {H} at the previous call (4, 4); its rotation must be orthonormal.
    tol
        Largest admissible length error of the result [m].
    max_iter
        Largest number of Newton iterations.

    Returns
    -------
    numpy.ndarray
        Foot frame in {H} (4, 4) reproducing the lengths to ``tol``.

    Raises
    ------
    ValueError
        Bad shapes or non-finite values, or a rotation that is not orthonormal.
    TrackingError
        No convergence within ``max_iter`` iterations or a singular length Jacobian.
    """
    hip = _as_array(hip_joints, (6, 3), "hip_joints")
    foot_t = _as_array(foot_joints, (3, 3), "foot_joints").T
    target = _as_array(lengths, (6,), "lengths")
    pose = _as_array(previous_pose, (4, 4), "previous_pose")
    rot, pos = pose[:3, :3], pose[:3, 3].copy()
    if np.abs(rot.T @ rot - np.eye(3)).max() > 1e-6:
        raise ValueError("previous_pose: rotation is not orthonormal")
    err = math.inf
    for it in range(max_iter + 1):
        rf = (rot @ foot_t).T[_LIMB_DCJ]  # R f_k of each limb (6, 3)
        limb = pos + rf - hip
        length = np.sqrt(np.einsum("ij,ij->i", limb, limb))
        res = target - length
        err = float(np.abs(res).max())
        if err <= tol:
            out = np.eye(4)
            out[:3, :3] = rot
            out[:3, 3] = pos
            return out
        if it == max_iter or not math.isfinite(err):
            break
        e = limb / length[:, None]
        jac = np.empty((6, 6))
        jac[:, :3] = e
        jac[:, 3:] = _cross(rf, e)
        try:
            step = np.linalg.solve(jac, res)
        except np.linalg.LinAlgError:
            raise TrackingError(
                "track: singular length Jacobian", iterations=it, residual=err
            ) from None
        pos += step[:3]
        rot = _rodrigues(step[3:]) @ rot
    raise TrackingError(
        f"track: no convergence in {max_iter} iterations (length error {err:.3g} m)",
        iterations=max_iter,
        residual=err,
    )
