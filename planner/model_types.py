"""The robot description's types: bodies, actuators, legs, limits and the whole :class:`RobotModel`.

What ``models/*.toml`` describes, as frozen dataclasses in SI units (metres, kilograms,
seconds, newtons, radians); :mod:`planner.model` reads and validates the file into them.
Nothing else in the package hard-codes the geometry: kinematics, dynamics and the planner
read it from a :class:`RobotModel`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RigidBody", "Friction", "Actuator", "Leg", "Limits", "RobotModel", "default_model_path", "LIMB_NAMES",
           "DCJ_NAMES", "DCJ_LIMBS", "LIMB_DCJ", "polygon_signed_area", "polygon_centroid", "is_strictly_convex"]

#: Limb names of one leg, in file order.
LIMB_NAMES: tuple[str, ...] = ("A", "B", "C", "D", "E", "F")
#: Double-Cardan joints of one foot, in file order.
DCJ_NAMES: tuple[str, ...] = ("BC", "DE", "FA")
#: For each DCJ the ordered limb pair (p, s) whose unit vectors define the common axis
#: x = normalize(e_s x e_p) (model spec section 3), as limb indices.
DCJ_LIMBS: tuple[tuple[int, int], ...] = ((1, 2), (3, 4), (5, 0))
#: DCJ index of each limb A..F.
LIMB_DCJ: tuple[int, ...] = (2, 0, 0, 1, 1, 2)


def default_model_path() -> Path:
    """Path of the shipped default model, ``models/centaurob.toml``: in the checkout, or the
    copy an installed wheel carries (:func:`planner._data.data_dir`)."""
    from planner._data import data_dir

    return data_dir("models") / "centaurob.toml"


@dataclass(frozen=True)
class RigidBody:
    """Mass properties of one body in its own frame.

    Attributes
    ----------
    mass
        Mass [kg].
    com
        Centre of mass in the body frame [m], shape (3,).
    inertia
        Inertia tensor about the centre of mass, body axes [kg m^2], shape (3, 3). The file
        gives ``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` as tensor entries.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Friction:
    """Actuator friction (6.55): Coulomb plus viscous, smooth sign for derivatives.

    Attributes
    ----------
    coulomb
        Coulomb force [N].
    viscous
        Viscous coefficient [N s/m].
    static_factor
        Breakaway force at rest as a multiple of ``coulomb`` [-].
    smooth_velocity
        Velocity scale of the smooth sign ``tanh(v / smooth_velocity)`` [m/s].
    """

    coulomb: float
    viscous: float
    static_factor: float
    smooth_velocity: float


@dataclass(frozen=True)
class Actuator:
    """Ball-screw linear actuator (5.2.3, 6.3.6); the same on all 12 limbs.

    Attributes
    ----------
    length_min, length_max
        Range of the length from Cardan centre to DCJ centre [m].
    lead
        Screw lead [m per revolution] (passive rotation, 4.81).
    velocity_max, acceleration_max, force_max
        Limits on |length rate| [m/s], |length acceleration| [m/s^2], |force| [N].
    friction
        Friction model.
    jerk_max
        Limit on |length jerk| [m/s^3] (model specification section 3: the passenger
        excludes drastic changes of acceleration, 7.4.5); None (key absent): no jerk bound.
    """

    length_min: float
    length_max: float
    lead: float
    velocity_max: float
    acceleration_max: float
    force_max: float
    friction: Friction
    jerk_max: float | None = None


@dataclass(frozen=True)
class Leg:
    """One 6-3 leg: six hip Cardan joints, three foot double-Cardan joints, the foot.

    Attributes
    ----------
    id
        1 (right, small foot) or 2 (left, big foot).
    hip_joints_in_hip
        Cardan centres of limbs A..F in {H} [m], shape (6, 3).
    cardan_yaw
        Yaw of each Cardan base frame C_j = Rz(psi_j) in {H} [rad], shape (6,).
    foot_joints_in_foot
        DCJ centres BC, DE, FA in {Fi} [m], shape (3, 3).
    sole_offset
        Depth of the sole plane below the {Fi} origin [m].
    sole
        Sole polygon in {Fi} x-y coordinates at the sole plane, counter-clockwise, convex
        [m], shape (n, 2).
    foot
        Mass properties of the foot platform in {Fi}.
    cardan_af_alpha_sign
        Sign applied to alpha before evaluating the motor-collision curve (5.1) for limbs A
        and F, shape (2,). Leg 1 uses (+1, -1) (A and F are mounted oppositely); a mirrored
        leg flips both, since a mirror in y flips alpha.
    mirrored_from
        Id of the leg this one was mirrored from, or None.
    """

    id: int
    hip_joints_in_hip: np.ndarray
    cardan_yaw: np.ndarray
    foot_joints_in_foot: np.ndarray
    sole_offset: float
    sole: np.ndarray
    foot: RigidBody
    cardan_af_alpha_sign: np.ndarray
    mirrored_from: int | None = None

    @property
    def origin_in_hip(self) -> np.ndarray:
        """Origin of the leg frame {Hi}: centroid of the six hip joints in {H} [m], (3,)."""
        return self.hip_joints_in_hip.mean(axis=0)

    @functools.cached_property
    def sole_centroid(self) -> np.ndarray:
        """Area centroid of the sole polygon in {Fi} x-y [m], shape (2,): the default FRI target
        (computed once; read-only)."""
        c = polygon_centroid(self.sole)
        c.setflags(write=False)
        return c


@dataclass(frozen=True)
class Limits:
    """Joint ranges and the planner's safety margins.

    Angles are in radians here (the file uses degrees, ``*_deg``).

    Attributes
    ----------
    cardan_sum_max
        Bound on |alpha| + |beta| of every Cardan joint [rad] (5.5).
    cardan_af_curve
        Apply the fitted motor-collision boundary (5.1) to limbs A and F.
    dcj_sections
        Table 5.1 sections, rows ``[axis3_lo, axis3_hi, axis2_lo, axis2_hi, axis1_lo,
        axis1_hi]`` of |angle| ranges [rad], shape (k, 6).
    flare_min
        Minimum angle between the two limbs of a DCJ [rad].
    length_margin, singularity_min, fri_margin, swing_clearance
        Planner margins [m].
    friction_mu
        Ground friction coefficient [-].
    hip_acceleration_max
        Hip acceleration bound [m/s^2].
    turn_segment_max
        Largest turn per segment [rad].
    hip_tilt_max
        Hip roll and pitch bound during steps [rad].
    hip_yaw_rate_max
        Hip yaw-rate bound [rad/s].
    hip_jerk_max
        Bound on the norm of the hip's linear jerk [m/s^3] (beside ``hip_acceleration_max``);
        None (key absent): no jerk bound.
    """

    cardan_sum_max: float
    cardan_af_curve: bool
    dcj_sections: np.ndarray
    flare_min: float
    length_margin: float
    singularity_min: float
    fri_margin: float
    friction_mu: float
    hip_acceleration_max: float
    turn_segment_max: float
    swing_clearance: float
    hip_tilt_max: float
    hip_yaw_rate_max: float
    hip_jerk_max: float | None = None


@dataclass(frozen=True)
class RobotModel:
    """A validated robot description.

    Attributes
    ----------
    name
        Robot name.
    gravity
        Gravitational acceleration magnitude [m/s^2], along world -z.
    nominal_hip_height
        Height of the {H} origin above ground in the nominal stance [m].
    hip
        Hip platform mass properties in {H}.
    legs
        Leg 1 and leg 2, in that order.
    actuator
        Actuator data, shared by all limbs.
    sleeve, shaft
        Mass properties of one sleeve (frame at the Cardan centre, z = -e) and one shaft
        (frame at the DCJ centre, z = -e, x = the DCJ common axis).
    limits
        Joint ranges and planner margins.
    source
        Path of the file it was loaded from, if any.
    sha256
        SHA-256 of the file's bytes (hex).
    """

    name: str
    gravity: float
    nominal_hip_height: float
    hip: RigidBody
    legs: tuple[Leg, Leg]
    actuator: Actuator
    sleeve: RigidBody
    shaft: RigidBody
    limits: Limits
    source: Path | None = None
    sha256: str = ""
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def total_mass(self) -> float:
        """Mass of the whole robot [kg]: hip, both feet, 12 sleeves, 12 shafts."""
        return (
            self.hip.mass
            + sum(leg.foot.mass for leg in self.legs)
            + 12 * (self.sleeve.mass + self.shaft.mass)
        )

    def leg(self, leg_id: int) -> Leg:
        """The leg with id 1 or 2."""
        for leg in self.legs:
            if leg.id == leg_id:
                return leg
        raise KeyError(f"no leg with id {leg_id}")


# --------------------------------------------------------------------------------------
# geometry helpers used for validation (plain 2-D polygon facts, no robot physics)


def polygon_signed_area(poly: np.ndarray) -> float:
    """Signed area of a polygon (positive when counter-clockwise) [m^2]."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def polygon_centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon, shape (2,)."""
    x, y = poly[:, 0], poly[:, 1]
    cross = x * np.roll(y, -1) - np.roll(x, -1) * y
    area = 0.5 * cross.sum()
    cx = ((x + np.roll(x, -1)) * cross).sum() / (6 * area)
    cy = ((y + np.roll(y, -1)) * cross).sum() / (6 * area)
    return np.array([cx, cy])


def is_strictly_convex(poly: np.ndarray) -> bool:
    """True when the (counter-clockwise) polygon is strictly convex and simple."""
    n = len(poly)
    d1 = np.roll(poly, -1, axis=0) - poly
    d2 = np.roll(d1, -1, axis=0)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    if np.any(cross <= 1e-12):
        return False
    # a star polygon can turn left everywhere; a simple convex one turns by exactly 2 pi
    ang = np.arctan2(cross, np.sum(d1 * d2, axis=1))
    return bool(abs(ang.sum() - 2 * math.pi) < 1e-6) and n >= 3
