"""The circles of a 6-3 leg and the roots of their resultant: steps 1-4 of
:mod:`planner.kinematics.forward`.

Each pair of limbs puts its foot joint on a circle (4.87); the three distance equations
between the foot joints ((4.88)-(4.89), (4.97)) are eliminated to one polynomial in the first
circle's half-angle tangent, sampled on the unit circle and recovered by one FFT; its roots,
and the neighbourhoods of clustered ones, give the candidate assemblies that
:func:`refine_angles` polishes by Newton on the angles.
"""

from __future__ import annotations

import numpy as np

from planner.kinematics.forward_geometry import EI, EJ, LIMB_DCJ_INDEX, PAIRS, LegGeometry, cross3, rotation_vectors

__all__ = ['bracket', 'dedupe', 'edge_matrices', 'pair_circles', 'point_circle', 'polish_pose', 'refine_angles', 'resultant_polynomial', 'root_candidates']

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
def polish_pose(
    rot: np.ndarray, pos: np.ndarray, geo: LegGeometry, lengths: np.ndarray, tol: float,
    max_iter: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton on the six lengths for poses rot (n, 3, 3), pos (n, 3), until every length
    error is at most ``tol`` [m]. Returns the poses and their largest length errors."""
    err = np.full(len(pos), np.inf)
    for it in range(max_iter + 1):
        rf = np.einsum("nij,kj->nki", rot, geo.foot)[:, LIMB_DCJ_INDEX]  # (n, 6, 3)
        limb = pos[:, None, :] + rf - geo.hip
        length = np.sqrt(np.einsum("nij,nij->ni", limb, limb))
        res = lengths - length
        err = np.abs(res).max(axis=1)
        todo = np.flatnonzero(err > tol)
        if it == max_iter or len(todo) == 0:
            break
        e = limb[todo] / length[todo, :, None]
        jac = np.concatenate([e, cross3(rf[todo], e)], axis=2)
        ok = np.abs(np.linalg.det(jac)) > 1e-14
        todo, jac = todo[ok], jac[ok]
        if len(todo) == 0:
            break
        step = np.linalg.solve(jac, res[todo][..., None])[..., 0]
        pos = pos.copy()
        pos[todo] += step[:, :3]
        rot = rot.copy()
        rot[todo] = rotation_vectors(step[:, 3:]) @ rot[todo]
    return rot, pos, err


# --------------------------------------------------------------------------------------
# circles and the univariate polynomial


def pair_circles(
    geo: LegGeometry, lengths: np.ndarray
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
    la, lb = lengths[PAIRS[:, 0]] / scale, lengths[PAIRS[:, 1]] / scale
    span = geo.span / scale
    x = (la * la - lb * lb + span * span) / (2.0 * span)
    r2 = la * la - x * x
    if np.any(r2 < -1e-12 * la * la):
        return None
    return geo.base / scale + x[:, None] * geo.axis, np.sqrt(np.maximum(r2, 0.0)), scale


def edge_matrices(
    centre: np.ndarray, radius: np.ndarray, q: np.ndarray, d: np.ndarray
) -> np.ndarray:
    """``M_e`` (3, 3, 3) with ``|P_i - P_j|^2 - d_e^2 = a_i^T M_e a_j`` for the edges (i, j)
    of ``EDGES``, ``a = [cos psi, sin psi, 1]``: (4.88) for general circle axes.

    ``q`` are the scaled bases ``r_k [v_k; w_k]`` (3, 2, 3) of the circles.
    """
    g = centre[EI] - centre[EJ]
    qi, qj = q[EI], q[EJ]
    m = np.empty((3, 3, 3))
    m[:, :2, :2] = -2.0 * np.einsum("eak,ebk->eab", qi, qj)
    m[:, :2, 2] = 2.0 * np.einsum("eak,ek->ea", qi, g)
    m[:, 2, :2] = -2.0 * np.einsum("eak,ek->ea", qj, g)
    m[:, 2, 2] = np.einsum("ek,ek->e", g, g) + radius[EI] ** 2 + radius[EJ] ** 2 - d * d
    return m


def resultant_polynomial(mats: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Coefficients of ``R(t1)`` (steps 2-3) from the edge matrices of :func:`edge_matrices`.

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


def root_candidates(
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
        ``_CLUSTER`` (clusters of close roots); :func:`bracket` searches them.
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


def bracket(intervals: np.ndarray, mats: np.ndarray) -> np.ndarray:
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


def refine_angles(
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
            diff = p[:, EI] - p[:, EJ]  # edges (1,2), (2,3), (1,3): (n, 3, 3)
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
            a, c, e = np.einsum("nek,nek->en", diff, dp[:, EI])
            b, g, h = -np.einsum("nek,nek->en", diff, dp[:, EJ])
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


def point_circle(
    centre: np.ndarray, radius: np.ndarray, q: np.ndarray, d: np.ndarray, k: int
) -> np.ndarray:
    """Foot-joint candidates (m, 3, 3) when circle ``k`` is a point: each other joint is
    where its circle meets the sphere of the right radius about that point (the closed
    form (4.89)-(4.90)); the four combinations are checked by the polish."""
    others = [i for i in range(3) if i != k]
    dmat = np.zeros((3, 3))
    dmat[EI, EJ] = dmat[EJ, EI] = d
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


def dedupe(points: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the first of each group of equal foot-joint triples, points (n, 3, 3)."""
    flat = points.reshape(len(points), 9)
    gap = np.abs(flat[:, None, :] - flat[None, :, :]).max(axis=2)
    return np.flatnonzero(~np.tril(gap <= tol, k=-1).any(axis=1))


