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

The leg's geometry and lengths are :mod:`planner.kinematics.forward_geometry`, steps 1-4
(circles, resultant, roots, candidates) :mod:`planner.kinematics.forward_circles`; this module
turns their points into poses and holds the entry points.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from planner.errors import ErrorCode, PlannerError, SingularConfigurationError
from planner.kinematics.forward_circles import (bracket, dedupe, edge_matrices, pair_circles, point_circle, polish_pose,
                                                refine_angles, resultant_polynomial, root_candidates)
from planner.kinematics.forward_geometry import (EDGES, EYE3, LegGeometry, checked_lengths, cross3, leg_geometry,
                                                 leg_lengths, length_jacobian, rodrigues, shaped, triangle_frames)
from planner.model import RobotModel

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

LENGTH_TOL: float = 1e-9
#: Two solutions whose foot joints all agree to this fraction of the largest length are
#: one solution [-].
DEDUPE_TOL: float = 1e-8

#: Generic rotations of the angle origins of the circles taken as t1, t2, t3 [rad]; the
#: next set (with the next variable order) is used only if a polynomial degenerates.
_OFFSETS = ((0.9387, 2.2166, 4.0491), (1.7311, 0.4172, 3.1977), (2.6083, 5.1342, 0.7258))

_POINT_RADIUS = 1e-6  # a circle smaller than this is a point (scaled m)
class TrackingError(PlannerError):
    """:func:`track` did not converge, or met a singular length Jacobian.

    ``details`` holds ``iterations`` and ``residual`` (largest length error [m]).
    """

    code = ErrorCode.INFEASIBLE


def _poses(points: np.ndarray, geo: LegGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Rigid motions taking the foot joints to ``points`` (n, 3, 3): rot (n, 3, 3), pos (n, 3)."""
    rot = triangle_frames(points) @ geo.foot_frame.T
    return rot, points.mean(axis=1) - rot @ geo.foot_centroid


def _solve_points(geo: LegGeometry, lengths: np.ndarray) -> np.ndarray | None:
    """Foot-joint triples (n, 3, 3) [m] of all assembly modes before the polish, or None
    when the lengths admit none."""
    circles = pair_circles(geo, lengths)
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
        mats = edge_matrices(centre, radius, q, d)
        if radius[0] < _POINT_RADIUS:
            points = point_circle(centre, radius, q, d, 0)
            break
        poly = resultant_polynomial(mats)
        if poly is not None:
            starts, intervals = root_candidates(poly[0], poly[1], mats)
            points = refine_angles(starts, centre, q, d)
            if len(intervals):  # ill-conditioned roots: search their neighbourhood too
                extra = refine_angles(bracket(intervals, mats), centre, q, d, grouped=False)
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
    return points[dedupe(points, DEDUPE_TOL * scale)]


@lru_cache(maxsize=8)
def _edge_positions(order: tuple[int, ...]) -> np.ndarray:
    """Positions in ``EDGES`` of the edges between circles ``order[i]``, ``order[j]``."""
    out = np.array([EDGES.index(tuple(sorted((order[i], order[j])))) for i, j in EDGES])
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
    geo = leg_geometry(hip_joints, foot_joints)
    lengths = checked_lengths(lengths)
    points = _solve_points(geo, lengths)
    if points is None:
        return []
    rot, pos = _poses(points, geo)
    rot, pos, err = polish_pose(rot, pos, geo, lengths, tol=1e-3 * LENGTH_TOL, max_iter=30)
    good = np.flatnonzero(err <= LENGTH_TOL)
    rot, pos = rot[good], pos[good]
    if len(pos) > 1:  # the polish may have brought two near-duplicates together
        foot_points = pos[:, None, :] + np.einsum("nij,kj->nki", rot, geo.foot)
        keep = dedupe(foot_points, DEDUPE_TOL * float(lengths.max()))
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
    geo = leg_geometry(hip_joints, foot_joints)
    target = checked_lengths(lengths)
    pose = shaped(previous_pose, (4, 4), "previous_pose")
    rot, pos = pose[:3, :3], pose[:3, 3].copy()
    if not (np.abs(rot.T @ rot - EYE3).max() <= 1e-6 and math.isfinite(pos.sum())):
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
        jac[:, 3:] = cross3(rf, e)
        try:
            step = np.linalg.solve(jac, res)
        except np.linalg.LinAlgError:
            raise TrackingError("track: singular length Jacobian", iterations=it,
                                residual=err) from None
        pos += step[:3]
        rot = rodrigues(step[3:]) @ rot
    raise TrackingError(
        f"track: no convergence in {max_iter} iterations (length error {err:.3g} m)",
        iterations=max_iter, residual=err,
    )
