"""Stability quantities (Ch. 7): GCoM, foot rotation indicator, support polygons, margins.

- GCoM (7.1): ground projection of the whole robot's centre of mass.
- FRI of a standing foot (7.3)-(7.9): the point of the sole plane about which the wrench that
  the ground must apply to keep the foot still has no horizontal moment. We compute it from
  that exact ground wrench (the leg's load through its three DCJs plus the foot's own weight
  and inertia, from the virtual-work equations), not from the source's approximation (7.4)
  that the load acts along the limb axes only; with this the stance-foot FRI equals the whole
  robot's ZMP in single support.
- In double support the global FRI (7.20) is that of the sum of both ground wrenches (it does
  not depend on how the load is split), and the local FRIs (7.19) are those of each foot's own
  wrench.
- Margins: signed distance of a point to a convex polygon, positive inside.

Standing feet are assumed flat on level ground (sole plane horizontal), as in the model
specification; points are world x-y [m].
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "fri_from_wrench",
    "cop_in_contact_frame",
    "transport_wrench",
    "gcom",
    "sole_polygon_in_world",
    "convex_hull",
    "support_hulls",
    "polygon_margin",
]


def transport_wrench(wrench: np.ndarray, origin: np.ndarray, new_origin: np.ndarray) -> np.ndarray:
    """Re-express wrenches ``[f, n_origin]`` about another point.

    Parameters
    ----------
    wrench
        (..., 6) force [N] and moment about ``origin`` [N m].
    origin, new_origin
        (..., 3) points [m].

    Returns
    -------
    numpy.ndarray
        (..., 6) ``[f, n + (origin - new_origin) x f]``.
    """
    f = wrench[..., :3]
    n = wrench[..., 3:] + np.cross(origin - new_origin, f)
    return np.concatenate([f, n], axis=-1)


def fri_from_wrench(wrench: np.ndarray, origin: np.ndarray, sole_height: np.ndarray) -> np.ndarray:
    """Point of the horizontal plane ``z = sole_height`` where a ground wrench has no
    horizontal moment (FRI / CoP / ZMP, (7.8)-(7.9)).

    Parameters
    ----------
    wrench
        (N, 6) wrench the ground applies: force [N] and moment about ``origin`` [N m], world.
    origin
        (N, 3) reference point of the moment [m].
    sole_height
        (N,) height of the sole plane [m].

    Returns
    -------
    numpy.ndarray
        (N, 2) world x-y [m]; NaN where the vertical force is not positive (no contact).
    """
    f, n = wrench[..., :3], wrench[..., 3:]
    rz = origin[..., 2] - sole_height
    with np.errstate(divide="ignore", invalid="ignore"):
        fz = np.where(f[..., 2] > 0.0, f[..., 2], np.nan)
        px = origin[..., 0] - (n[..., 1] + rz * f[..., 0]) / fz
        py = origin[..., 1] + (n[..., 0] - rz * f[..., 1]) / fz
    return np.stack([px, py], axis=-1)


def cop_in_contact_frame(wrench: np.ndarray, origin: np.ndarray, sole_point: np.ndarray,
                         frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre of pressure of a ground wrench on an inclined sole, in its contact frame.

    The FRI of (7.8)-(7.9) on the sole's own plane: the wrench is moved to the sole point
    ``s`` and expressed in the contact frame ``R`` (its z axis the sole normal); the CoP is
    where its moment has no component along the plane, ``s_xy + (-n_y, n_x) / f_z`` in the
    frame's coordinates. With ``R = I`` and ``s`` under the origin this is
    :func:`fri_from_wrench`.

    Parameters
    ----------
    wrench
        (N, 6) force [N] and moment about ``origin`` [N m], world.
    origin, sole_point
        (N, 3) [m].
    frame
        (N, 3, 3) contact frames.

    Returns
    -------
    cop, local
        (N, 2) CoP in the frame's x-y coordinates [m] (NaN without a positive normal load);
        (N, 6) the wrench about ``sole_point`` in the frame's axes [N, N m].
    """
    about = transport_wrench(wrench, origin, sole_point)
    local = np.concatenate([np.einsum("nji,nj->ni", frame, about[:, :3]),
                            np.einsum("nji,nj->ni", frame, about[:, 3:])], 1)
    s_t = np.einsum("nji,nj->ni", frame, sole_point)[:, :2]
    with np.errstate(divide="ignore", invalid="ignore"):
        fz = np.where(local[:, 2] > 0.0, local[:, 2], np.nan)
        cop = s_t + np.stack([-local[:, 4], local[:, 3]], 1) / fz[:, None]
    return cop, local


def gcom(body_com: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """Ground projection of the centre of mass (7.1).

    Parameters
    ----------
    body_com
        (N, 27, 3) body centres of mass [m].
    masses
        (27,) body masses [kg].

    Returns
    -------
    numpy.ndarray
        (N, 2) [m].
    """
    c = np.einsum("nbk,b->nk", body_com, masses) / masses.sum()
    return c[:, :2]


def sole_polygon_in_world(sole: np.ndarray, sole_offset: float, foot_origin: np.ndarray,
                          foot_rotation: np.ndarray) -> np.ndarray:
    """Sole polygon vertices in world x-y.

    Parameters
    ----------
    sole
        (k, 2) vertices in the foot frame [m] (at the sole plane).
    sole_offset
        Depth of the sole plane below the foot origin [m].
    foot_origin, foot_rotation
        (N, 3), (N, 3, 3) foot pose.

    Returns
    -------
    numpy.ndarray
        (N, k, 2) [m].
    """
    local = np.column_stack([sole, np.full(len(sole), -sole_offset)])
    pts = np.einsum("nij,kj->nki", foot_rotation, local) + foot_origin[:, None, :]
    return pts[..., :2]


def support_hulls(corners: np.ndarray, resolution: float = 1e-9) -> tuple[list[np.ndarray], np.ndarray]:
    """The convex hulls of the corner sets of N samples, each computed once per distinct set.

    Parameters
    ----------
    corners
        (N, k, 2) sole corners [m] of both standing feet at each sample.
    resolution
        Corner sets equal after rounding to this [m] share one hull (standing feet do not
        move, but their corners come out of the kinematics with round-off).

    Returns
    -------
    hulls, which
        The distinct hulls (counter-clockwise, see :func:`convex_hull`) and the index (N,)
        of each sample's hull.
    """
    corners = np.asarray(corners, float)
    keys = np.round(corners / resolution).astype(np.int64).reshape(len(corners), -1)
    _, first, which = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return [convex_hull(corners[i]) for i in first], which.ravel()


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain) of (k, 2) points."""
    pts = np.unique(np.round(np.asarray(points, float), 12), axis=0)
    if len(pts) < 3:
        return pts

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        out: list[np.ndarray] = []
        for p in seq:
            while len(out) >= 2 and cross(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def polygon_margin(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Signed distance of points to a convex counter-clockwise polygon, positive inside.

    Parameters
    ----------
    points
        (N, 2) [m] (NaN rows give NaN).
    polygon
        (k, 2) or (N, k, 2) vertices [m].

    Returns
    -------
    numpy.ndarray
        (N,) [m].
    """
    pts = np.asarray(points, float)
    poly = np.broadcast_to(polygon, (len(pts),) + np.shape(polygon)[-2:])
    a = poly
    b = np.roll(poly, -1, axis=1)
    edge = b - a
    length = np.linalg.norm(edge, axis=-1)
    inward = np.stack([-edge[..., 1], edge[..., 0]], -1) / length[..., None]
    rel = pts[:, None, :] - a
    signed = np.einsum("nkd,nkd->nk", rel, inward)
    inside = signed.min(axis=1)
    # outside: Euclidean distance to the nearest edge segment
    t = np.clip(np.einsum("nkd,nkd->nk", rel, edge) / length**2, 0.0, 1.0)
    nearest = a + t[..., None] * edge
    dist = np.linalg.norm(pts[:, None, :] - nearest, axis=-1).min(axis=1)
    return np.where(inside >= 0.0, inside, -dist)
