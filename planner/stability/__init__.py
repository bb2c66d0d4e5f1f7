"""Walking stability (Ch. 7): GCoM, FRI, support polygons, margins and the load split."""

from planner.stability.contacts import foot_contacts, foot_targets
from planner.stability.fri import (
    convex_hull,
    cop_in_contact_frame,
    fri_from_wrench,
    gcom,
    polygon_margin,
    sole_polygon_in_world,
    support_hulls,
    transport_wrench,
)
from planner.stability.load_split import FootContacts, LoadSplitInfeasible, split, split_qp, split_source

__all__ = [
    "FootContacts", "LoadSplitInfeasible", "split", "split_qp", "split_source", "foot_contacts",
    "foot_targets", "convex_hull", "cop_in_contact_frame", "support_hulls", "fri_from_wrench", "gcom", "polygon_margin",
    "sole_polygon_in_world", "transport_wrench",
]
