"""Foot contact geometry in world coordinates, from the kinematics' body frames."""

from __future__ import annotations

import numpy as np

from planner.model import RobotModel
from planner.stability.fri import sole_polygon_in_world
from planner.stability.load_split import FootContacts
from planner.stability.wrench_cone import sole_rectangle
from planner.terrain import contact_frame

__all__ = ["foot_contacts", "foot_targets"]


def foot_targets(model: RobotModel, positions: dict[str, np.ndarray]) -> np.ndarray:
    """Optimal FRI of each foot: its sole polygon's centroid, world x-y, (N, 2, 2) [m]."""
    out = []
    for i, leg in enumerate(model.legs):
        c = np.append(leg.sole_centroid, -leg.sole_offset)
        out.append(np.einsum("nij,j->ni", positions["body_rotation"][:, 1 + i], c)
                   + positions["body_origin"][:, 1 + i])
    return np.stack(out, 1)[..., :2]


def foot_contacts(model: RobotModel, positions: dict[str, np.ndarray]) -> FootContacts:
    """Contact geometry of both feet for a batch of positions, each sole in contact with the
    plane it lies in.

    On level soles (every foot's z axis vertical) the polygons and targets are world x-y and
    ``frame`` is None, as the flat ground has always been handled. Otherwise each foot's
    contact frame is the least rotation from the vertical to its sole normal
    (:func:`planner.terrain.contact_frame`) and the polygons and targets are coordinates in
    its x-y axes: the contact rows there are those of the flat ground. The soles' axes and
    rectangles give the load split its yaw-moment rows.

    Parameters
    ----------
    model
        Robot description.
    positions
        Output of :meth:`RobotKinematics.positions`.
    """
    origin = positions["body_origin"][:, 1:3]
    rot = positions["body_rotation"][:, 1:3]
    polys = tuple(
        sole_polygon_in_world(leg.sole, leg.sole_offset, origin[:, i], rot[:, i])
        for i, leg in enumerate(model.legs)
    )
    sole_h = np.stack([origin[:, i, 2] - leg.sole_offset for i, leg in enumerate(model.legs)], 1)
    normal = rot[..., :, 2]
    level = bool(np.all(np.abs(normal[..., :2]) <= 1e-12))
    targets = foot_targets(model, positions)
    frame = sole_point = None
    if not level:
        frame = contact_frame(normal)
        offsets = np.array([leg.sole_offset for leg in model.legs])
        sole_point = origin - offsets[None, :, None] * normal
        polys = tuple(_in_frame(frame[:, i], _sole_points(leg, origin[:, i], rot[:, i]))
                      for i, leg in enumerate(model.legs))
        centre = np.stack([np.einsum("nij,j->ni", rot[:, i], np.append(leg.sole_centroid, -leg.sole_offset))
                           + origin[:, i] for i, leg in enumerate(model.legs)], 1)
        targets = np.einsum("nfji,nfj->nfi", frame, centre)[..., :2]
        sole_h = sole_point[..., 2]
    rectangles = [sole_rectangle(leg.sole) for leg in model.legs]
    rect_centre = np.stack([np.einsum("nij,j->ni", rot[:, i], np.append(centre_xy, -leg.sole_offset)) + origin[:, i]
                            for i, (leg, (centre_xy, _, _)) in enumerate(zip(model.legs, rectangles))], 1)
    return FootContacts(
        origin=origin,
        sole_height=sole_h,
        polygon=polys,  # type: ignore[arg-type]
        target=targets,
        foot_mass=np.array([leg.foot.mass for leg in model.legs]),
        foot_com=positions["body_com"][:, 1:3],
        frame=frame,
        sole_point=sole_point,
        sole_axes=rot,
        rectangle_centre=rect_centre,
        rectangle_half=np.array([[x, y] for _, x, y in rectangles]),
    )


def _sole_points(leg, origin: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(N, k, 3) world sole vertices of a foot [m]."""
    local = np.column_stack([leg.sole, np.full(len(leg.sole), -leg.sole_offset)])
    return np.einsum("nij,kj->nki", rot, local) + origin[:, None, :]


def _in_frame(frame: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, k, 2) x-y coordinates of world points (N, k, 3) in frames (N, 3, 3)."""
    return np.einsum("nji,nkj->nki", frame, points)[..., :2]
