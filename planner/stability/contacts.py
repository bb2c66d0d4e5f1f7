"""Foot contact geometry in world coordinates, from the kinematics' body frames."""

from __future__ import annotations

import numpy as np

from planner.model import RobotModel
from planner.stability.fri import sole_polygon_in_world
from planner.stability.load_split import FootContacts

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
    """Contact geometry of both feet for a batch of positions (feet assumed flat).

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
    return FootContacts(
        origin=origin,
        sole_height=sole_h,
        polygon=polys,  # type: ignore[arg-type]
        target=foot_targets(model, positions),
        foot_mass=np.array([leg.foot.mass for leg in model.legs]),
        foot_com=positions["body_com"][:, 1:3],
    )
