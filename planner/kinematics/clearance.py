"""Collision geometry of the robot: limbs, feet and the ground.

A limb is the segment from its hip Cardan centre (the sleeve origin) to its foot DCJ centre
(the shaft origin), with a housing of radius :data:`LIMB_RADIUS` around it; a foot is the box
:func:`foot_box` (its sole and platform); the ground is the plane z = 0 (MODEL.md). Measured:

- the two legs apart: the smallest distance between a limb of leg 1 and a limb of leg 2
  (:func:`leg_distance`), against :data:`LIMB_CLEARANCE`;
- the limbs of one leg that share no joint (:func:`within_leg_distance`), against the same
  clearance (the pairs that meet at a double-Cardan joint are kept apart by its flare angle,
  5.2.3);
- the two feet apart (:func:`foot_distance`, separating axes of their boxes);
- each limb off the other leg's foot (:func:`limb_foot_hits`) and above the ground
  (:func:`limb_heights`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["LIMB_CLEARANCE", "LIMB_RADIUS", "WITHIN_LEG_PAIRS", "segment_distances", "leg_distance",
           "leg_pair_distance", "within_leg_distance", "foot_box", "box_separation", "foot_distance",
           "segment_hits_box", "limb_foot_hits", "limb_heights"]

#: smallest allowed distance between a limb axis of leg 1 and one of leg 2 [m]: two actuator
#: housings of up to 25 mm radius (the model file gives no housing size)
LIMB_CLEARANCE = 0.05


def segment_distances(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Smallest distances between segments ``[p0, p1]`` and ``[q0, q1]`` (broadcast, (..., 3)) [m].

    The closest points minimise ``|p0 + s u - q0 - t v|`` over ``s, t`` in ``[0, 1]``: the
    unconstrained minimiser clamped to the square, then each parameter re-optimised with the
    other one fixed and clamped again (exact for the convex quadratic).
    """
    u, v, w0 = p1 - p0, q1 - q0, p0 - q0
    a, b, c = np.sum(u * u, -1), np.sum(u * v, -1), np.sum(v * v, -1)
    d, e = np.sum(u * w0, -1), np.sum(v * w0, -1)
    den = a * c - b * b
    tiny = 1e-12
    s = np.where(den > tiny, (b * e - c * d) / np.maximum(den, tiny), 0.0)
    s = np.clip(s, 0.0, 1.0)
    t = np.clip((b * s + e) / np.maximum(c, tiny), 0.0, 1.0)
    s = np.clip((b * t - d) / np.maximum(a, tiny), 0.0, 1.0)
    t = np.clip((b * s + e) / np.maximum(c, tiny), 0.0, 1.0)
    diff = w0 + s[..., None] * u - t[..., None] * v
    return np.linalg.norm(diff, axis=-1)


def leg_distance(positions: dict[str, np.ndarray]) -> np.ndarray:
    """(N,) smallest distance between a limb of leg 1 and a limb of leg 2 [m].

    Parameters
    ----------
    positions
        Output of :meth:`planner.kinematics.robot.RobotKinematics.positions` (``body_origin``:
        sleeves 1A..2F at 3..14, shafts at 15..26).
    """
    origin = positions["body_origin"]
    hip, foot = origin[:, 3:15], origin[:, 15:27]
    p0, p1 = hip[:, :6, None, :], foot[:, :6, None, :]
    q0, q1 = hip[:, None, 6:, :], foot[:, None, 6:, :]
    return segment_distances(p0, p1, q0, q1).reshape(len(origin), -1).min(axis=1)


# ---------------------------------------------------------------- the robot's other contacts

#: radius of a limb around its axis [m]: half of :data:`LIMB_CLEARANCE` (the housing assumed
#: above); a limb nearer than this to the ground or to a foot touches it
LIMB_RADIUS = 0.5 * LIMB_CLEARANCE

#: pairs of limbs of one leg that share no joint (index into the leg's six limbs A..F). The
#: pairs AF, BC and DE meet at their double-Cardan joint by design; their flare angle keeps
#: them apart (5.2.3), not a distance
WITHIN_LEG_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (a, b) for a in range(6) for b in range(a + 1, 6) if {a, b} not in ({0, 5}, {1, 2}, {3, 4}))


def foot_box(leg) -> tuple[np.ndarray, np.ndarray]:
    """The box that holds a foot in its frame {Fi}: centre (3,) and half extents (3,) [m].

    x-y: the bounding box of the sole polygon and of the three DCJ centres; z: from the sole
    plane (``-sole_offset``) up to the plane of the DCJ centres (z = 0 of {Fi}, MODEL.md). The
    foot platform and the sole are inside it.

    Parameters
    ----------
    leg
        :class:`planner.model.Leg`.
    """
    xy = np.vstack([np.asarray(leg.sole, float), np.asarray(leg.foot_joints_in_foot, float)[:, :2]])
    lo = np.append(xy.min(axis=0), -leg.sole_offset)
    hi = np.append(xy.max(axis=0), 0.0)
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def _boxes(model, positions: dict[str, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per foot: world centre (N, 3), rotation (N, 3, 3) (columns: the box axes) and half
    extents (3,) of :func:`foot_box`."""
    out = []
    for i, leg in enumerate(model.legs):
        c, h = foot_box(leg)
        rot = positions["body_rotation"][:, 1 + i]
        out.append((positions["body_origin"][:, 1 + i] + np.einsum("nij,j->ni", rot, c), rot, h))
    return out


def box_separation(c1: np.ndarray, r1: np.ndarray, h1: np.ndarray, c2: np.ndarray, r2: np.ndarray,
                   h2: np.ndarray) -> np.ndarray:
    """Separation of two batches of oriented boxes by the separating-axis theorem [m].

    The largest gap between the boxes' projections on the 15 candidate axes (the 3 + 3 face
    normals and their 9 cross products): positive iff the boxes are disjoint, and then a lower
    bound of their distance (equal to it when a face normal separates them); negative or zero
    when they overlap.

    Parameters
    ----------
    c1, c2
        (N, 3) centres [m].
    r1, r2
        (N, 3, 3) rotations whose columns are the box axes.
    h1, h2
        (3,) half extents [m].
    """
    a, b = np.swapaxes(r1, 1, 2), np.swapaxes(r2, 1, 2)  # (N, 3 axes, 3)
    cross = np.cross(a[:, :, None, :], b[:, None, :, :]).reshape(len(c1), 9, 3)
    axes = np.concatenate([a, b, cross], axis=1)  # (N, 15, 3)
    norm = np.linalg.norm(axes, axis=-1)
    usable = norm > 1e-9  # (parallel edges give no axis of their own)
    axes = axes / np.where(usable, norm, 1.0)[..., None]
    reach1 = np.abs(np.einsum("nkj,nij->nki", axes, a)) @ h1
    reach2 = np.abs(np.einsum("nkj,nij->nki", axes, b)) @ h2
    gap = np.abs(np.einsum("nkj,nj->nk", axes, c2 - c1)) - reach1 - reach2
    return np.where(usable, gap, -np.inf).max(axis=1)


def foot_distance(model, positions: dict[str, np.ndarray]) -> np.ndarray:
    """(N,) separation of the two feet's boxes (:func:`foot_box`, :func:`box_separation`) [m]."""
    (c1, r1, h1), (c2, r2, h2) = _boxes(model, positions)
    return box_separation(c1, r1, h1, c2, r2, h2)


def segment_hits_box(p0: np.ndarray, p1: np.ndarray, centre: np.ndarray, rot: np.ndarray,
                     half: np.ndarray) -> np.ndarray:
    """Whether segments ``[p0, p1]`` (N, k, 3) meet boxes (N, 3), (N, 3, 3), half extents (3,):
    the slab test in the box frame (exact)."""
    q0 = np.einsum("nji,nkj->nki", rot, p0 - centre[:, None, :])
    d = np.einsum("nji,nkj->nki", rot, p1 - p0)
    flat = np.abs(d) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = np.where(flat, -np.inf, (-half - q0) / d)
        t2 = np.where(flat, np.inf, (half - q0) / d)
    enter = np.max(np.minimum(t1, t2), axis=-1)
    leave = np.min(np.maximum(t1, t2), axis=-1)
    inside_flat = np.all(~flat | (np.abs(q0) <= half), axis=-1)
    return inside_flat & (enter <= leave) & (leave >= 0.0) & (enter <= 1.0)


def limb_foot_hits(model, positions: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 12) whether a limb meets the other leg's foot: its axis within :data:`LIMB_RADIUS`
    of that foot's box (the box grown by the radius on every side, which holds the rounded
    shape and a little more: conservative)."""
    origin = positions["body_origin"]
    hip, foot = origin[:, 3:15], origin[:, 15:27]
    out = np.zeros((len(origin), 12), bool)
    for i, (c, r, h) in enumerate(_boxes(model, positions)):
        other = slice(6, 12) if i == 0 else slice(0, 6)  # the limbs of the other leg
        out[:, other] = segment_hits_box(hip[:, other], foot[:, other], c, r, h + LIMB_RADIUS)
    return out


def within_leg_distance(positions: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 2, len(WITHIN_LEG_PAIRS)) distances between the axes of the limb pairs of each leg
    that share no joint [m] (:data:`WITHIN_LEG_PAIRS`)."""
    origin = positions["body_origin"]
    hip, foot = origin[:, 3:15], origin[:, 15:27]
    a = np.array([p[0] for p in WITHIN_LEG_PAIRS])
    b = np.array([p[1] for p in WITHIN_LEG_PAIRS])
    out = [segment_distances(hip[:, 6 * g + a], foot[:, 6 * g + a], hip[:, 6 * g + b], foot[:, 6 * g + b])
           for g in (0, 1)]
    return np.stack(out, axis=1)


def limb_heights(positions: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 12) height of the lowest point of each limb axis above the ground z = 0 [m] (an end
    point: the axis is straight)."""
    origin = positions["body_origin"]
    return np.minimum(origin[:, 3:15, 2], origin[:, 15:27, 2])


def leg_pair_distance(positions: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`leg_distance` with the pair: (N,) distance [m] and (N,) index ``6 a + b`` of the
    nearest limbs (``a`` of leg 1, ``b`` of leg 2)."""
    origin = positions["body_origin"]
    hip, foot = origin[:, 3:15], origin[:, 15:27]
    d = segment_distances(hip[:, :6, None, :], foot[:, :6, None, :], hip[:, None, 6:, :],
                          foot[:, None, 6:, :]).reshape(len(origin), -1)
    k = d.argmin(axis=1)
    return d[np.arange(len(d)), k], k
