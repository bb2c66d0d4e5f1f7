"""The geometry of one 6-3 leg for its forward kinematics: joints, limb lengths, frames.

The leg's joint layout as arrays (:class:`LegGeometry`, cached per layout), the six limb
lengths of a foot pose (:func:`leg_lengths`, (4.84)'s constraint) and their Jacobian
(:func:`length_jacobian`), and the small vector helpers the solver of
:mod:`planner.kinematics.forward` and :mod:`planner.kinematics.forward_circles` share.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from planner.model import DCJ_LIMBS, LIMB_DCJ, LIMB_NAMES

__all__ = ['EDGES', 'EI', 'EJ', 'EYE3', 'LIMB_DCJ_INDEX', 'LegGeometry', 'PAIRS', 'checked_lengths', 'cross3', 'leg_geometry', 'leg_lengths', 'length_jacobian', 'rodrigues', 'rotation_vectors', 'shaped', 'triangle_frames']

LIMB_DCJ_INDEX = np.array(LIMB_DCJ)
PAIRS = np.array(DCJ_LIMBS)  # hip limbs (p, s) of the circles BC, DE, FA
#: The foot-joint pairs of the distance equations, in the order (1,2), (2,3), (1,3).
EDGES = ((0, 1), (1, 2), (0, 2))
EI, EJ = np.array(EDGES).T
# --------------------------------------------------------------------------------------
# small numeric helpers

_NEXT, _PREV = np.array([1, 2, 0]), np.array([2, 0, 1])
EYE3 = np.eye(3)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (``numpy.cross`` is slow on small arrays)."""
    return a.take(_NEXT, -1) * b.take(_PREV, -1) - a.take(_PREV, -1) * b.take(_NEXT, -1)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    """Vectors along the last axis scaled to unit length."""
    return v / np.sqrt(np.einsum("...i,...i->...", v, v))[..., None]


def triangle_frames(points: np.ndarray) -> np.ndarray:
    """Orthonormal frames of triangles (..., 3, 3) (rows: vertices) -> (..., 3, 3) with
    columns ``[edge 0-1, in-plane normal of it, triangle normal]``."""
    e1 = points[..., 1, :] - points[..., 0, :]
    n = _unit_rows(cross3(e1, points[..., 2, :] - points[..., 0, :]))
    e1 = _unit_rows(e1)
    return np.stack([e1, cross3(n, e1), n], axis=-1)


def rotation_vectors(phi: np.ndarray) -> np.ndarray:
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


def rodrigues(phi: np.ndarray) -> np.ndarray:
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
class LegGeometry:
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
        Triangle frame (:func:`triangle_frames`) and centroid of the foot joints.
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


def shaped(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``value`` as a float array of the given shape (finiteness is checked by the caller)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array of shape {shape}") from None
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def leg_geometry(hip_joints: object, foot_joints: object) -> LegGeometry:
    """Validated layout constants (cached on the bytes of the two arrays)."""
    hip = shaped(hip_joints, (6, 3), "hip_joints")
    foot = shaped(foot_joints, (3, 3), "foot_joints")
    return _geometry_from_bytes(hip.tobytes() + foot.tobytes())


@lru_cache(maxsize=64)
def _geometry_from_bytes(key: bytes) -> LegGeometry:
    flat = np.frombuffer(key, dtype=float)
    hip, foot = flat[:18].reshape(6, 3).copy(), flat[18:].reshape(3, 3).copy()
    if not np.all(np.isfinite(hip)):
        raise ValueError("hip_joints must contain only finite numbers")
    if not np.all(np.isfinite(foot)):
        raise ValueError("foot_joints must contain only finite numbers")
    size = max(float(np.abs(hip).max()), float(np.abs(foot).max()), 1e-300)
    base, other = hip[PAIRS[:, 0]], hip[PAIRS[:, 1]]
    span = np.linalg.norm(other - base, axis=1)
    for k, (p, s) in enumerate(DCJ_LIMBS):
        if span[k] <= 1e-9 * size:
            raise ValueError(
                f"hip joints {LIMB_NAMES[p]} and {LIMB_NAMES[s]} share a foot joint and must "
                "not coincide"
            )
    if np.linalg.norm(cross3(foot[1] - foot[0], foot[2] - foot[0])) <= 1e-12 * size**2:
        raise ValueError("the three foot joints are collinear (the foot pose is not defined)")
    axis = (other - base) / span[:, None]
    ref = np.eye(3)[np.argmin(np.abs(axis), axis=1)]  # coordinate axis least aligned
    v = _unit_rows(cross3(axis, ref))
    basis = np.stack([v, cross3(axis, v)], axis=1)
    edge = np.linalg.norm(foot[EI] - foot[EJ], axis=1)
    centre = hip.mean(axis=0)
    _, sv, vt = np.linalg.svd(hip - centre)
    mirror = None
    if sv[2] <= 1e-12 * sv[0]:
        normal = vt[2]

        def mirror(points: np.ndarray) -> np.ndarray:
            return points - 2.0 * ((points - centre) @ normal)[..., None] * normal

    geo = LegGeometry(hip, foot, base, axis, span, basis, edge, triangle_frames(foot),
                    foot.mean(axis=0), foot[LIMB_DCJ_INDEX], mirror)
    for arr in (hip, foot, base, axis, span, basis, edge, geo.foot_frame, geo.foot_centroid,
                geo.foot_by_limb):
        arr.setflags(write=False)
    return geo


def checked_lengths(value: object) -> np.ndarray:
    lengths = shaped(value, (6,), "lengths")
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
    return np.linalg.norm(points[..., LIMB_DCJ_INDEX, :] - np.asarray(hip_joints, float), axis=-1)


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
    rf = (pose[:3, :3] @ np.asarray(foot_joints, float).T).T[LIMB_DCJ_INDEX]  # R f_k per limb
    limb = pose[:3, 3] + rf - np.asarray(hip_joints, float)
    length = np.sqrt(np.einsum("ij,ij->i", limb, limb))
    e = limb / length[:, None]
    return length, np.hstack([e, cross3(rf, e)])


