"""The free geometry of a calibration: a few layout parameters that generate a model's joints.

The source fixes the hip ellipse's semi-axes (a = 405.16 mm, b = 315.2 mm, 5.3.2), which limb
clusters sit where (AB rear, CD outer, EF front, A and F the inner ones, 5.2.3), the actuator
lengths, the joint ranges and the masses. What its missing drawings held, and what this module
makes free, is where on that ellipse the joints sit and how the foot joints are laid out:

- ``t_a, t_b, t_c``: ellipse angles of the hip joints of limbs A, B and C of leg 1 [deg]; a
  joint at angle ``t`` sits at ``(s_x cos t, s_y sin t, 0)`` in {H}. Limbs F, E and D are their
  mirror images in the hip's y-z plane (``t -> 180 deg - t``), so a straight step forward and
  one backward are the same problem;
- ``long_axis``: which hip axis the ellipse's long semi-axis ``a`` lies along (``"y"``:
  lateral, ``s_x = b, s_y = a``; ``"x"``: ``s_x = a, s_y = b``). The source gives a and b, not
  their direction, so a calibration tries both;
- ``foot_radius`` [m] and ``foot_angle`` [deg]: the DCJ centres in {F1} sit on a circle of that
  radius, ``BC`` at ``foot_angle``, ``DE`` at its mirror ``180 deg - foot_angle`` and ``FA`` at
  90 deg (the inner side, as the x-mirror symmetry requires);
- not free: the Cardan base yaws. 5.2.3 fixes them (axis 1 along the hip's x axis for A, B,
  E, F, along y for C and D: :data:`CARDAN_YAWS_DEG`), and they are the yaws the model file's
  mirror conventions assume (``mirror_of`` keeps the yaws, ``cardan_af_alpha_sign`` mirrors
  the curve (5.1)); with A and F turned by 90 deg the two legs' (5.1) ranges are no longer
  mirror images;
- ``foot_depth``: depth of {Fi} below {Hi} in the nominal stance [m]; the model's
  ``nominal_hip_height`` is this plus the sole offset.

Leg 2 stays the mirror of leg 1 (y -> -y, model specification section 7), as in the file.
:func:`apply` writes a parameter set into a copy of a model; :func:`extract` reads it back from
a model whose joints have that structure (the round trip the tests check).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from planner.model import RobotModel

__all__ = ["HIP_SEMI_AXES", "CARDAN_YAWS_DEG", "GeometryParameters", "PARAMETER_NAMES", "PARAMETER_BOUNDS", "apply",
           "extract", "mirror_leg"]

#: The source's hip ellipse, (a, b) [m] (5.3.2): a is the long semi-axis.
HIP_SEMI_AXES: tuple[float, float] = (0.40516, 0.3152)

#: Continuous parameters, in vector order.
PARAMETER_NAMES: tuple[str, ...] = ("t_a", "t_b", "t_c", "foot_radius", "foot_angle", "foot_depth")

#: Cardan base yaws of limbs A..F [deg] (5.2.3), kept fixed.
CARDAN_YAWS_DEG: tuple[float, ...] = (0.0, 0.0, 90.0, 90.0, 0.0, 0.0)

#: Search bounds of each parameter (units of :class:`GeometryParameters`). Leg 1's hip joints
#: lie on the y < 0 half of the ellipse, A..C between the rear (180 deg) and the lateral end
#: (270 deg); the foot radius spans small feet to the hip's own size; the depth keeps the
#: nominal lengths inside the actuator range.
PARAMETER_BOUNDS: dict[str, tuple[float, float]] = {
    "t_a": (182.0, 266.0), "t_b": (184.0, 268.0), "t_c": (186.0, 269.5),
    "foot_radius": (0.08, 0.30), "foot_angle": (185.0, 265.0),
    "foot_depth": (0.90, 1.20),
}

#: Smallest spacing of neighbouring hip-joint angles [deg]: two Cardan joints need room.
MIN_SPACING_DEG = 2.0
#: Smallest distance between two hip-joint (Cardan) centres [m], within a leg and between
#: the legs: each carries a sleeve with its parallel motor, at least 42 mm across on its
#: narrowest side (5.2.3), so two need room side by side (an assumption: the source gives no
#: hip drawing). Without it the fit puts A and B 27 mm apart.
MIN_HIP_JOINT_SPACING = 0.06
#: Smallest distance between two foot-joint (DCJ) centres [m]: each double Cardan joint
#: carries two shaft ends, and the foot platform must hold three of them side by side (an
#: assumption: the source gives no foot drawing). Without it the fit closes BC and DE up to
#: a few centimetres, a foot that is nearly a line.
MIN_FOOT_JOINT_SPACING = 0.10


@dataclass(frozen=True)
class GeometryParameters:
    """One leg layout (see the module docstring for each field's meaning).

    Attributes
    ----------
    t_a, t_b, t_c
        Ellipse angles of hip joints A, B, C of leg 1 [deg].
    foot_radius
        Radius of the DCJ circle in {F1} [m].
    foot_angle
        Angle of DCJ BC in {F1} [deg].
    foot_depth
        Depth of {Fi} below {Hi} in the nominal stance [m].
    long_axis
        ``"y"`` or ``"x"``: the hip axis of the ellipse's long semi-axis.
    """

    t_a: float
    t_b: float
    t_c: float
    foot_radius: float
    foot_angle: float
    foot_depth: float
    long_axis: str = "y"

    def __post_init__(self) -> None:
        if self.long_axis not in ("x", "y"):
            raise ValueError(f"long_axis must be 'x' or 'y', got {self.long_axis!r}")


    def vector(self) -> np.ndarray:
        """The continuous parameters in :data:`PARAMETER_NAMES` order."""
        return np.array([getattr(self, n) for n in PARAMETER_NAMES], float)

    @classmethod
    def from_vector(cls, v: np.ndarray, long_axis: str) -> GeometryParameters:
        """Inverse of :meth:`vector`."""
        return cls(**{n: float(x) for n, x in zip(PARAMETER_NAMES, v)}, long_axis=long_axis)

    def violations(self) -> list[str]:
        """Structural rules this layout breaks (empty when valid): the cluster order A < B < C
        towards the lateral end (5.2.3), with room between the hip joints
        (:data:`MIN_HIP_JOINT_SPACING`) and between the foot joints
        (:data:`MIN_FOOT_JOINT_SPACING`)."""
        out = []
        t = (self.t_a, self.t_b, self.t_c, 270.0)
        for name, lo, hi in zip(("A-B", "B-C", "C-D"), t, t[1:]):
            spacing = (hi - lo) if name != "C-D" else 2.0 * (hi - lo)
            if spacing < MIN_SPACING_DEG:
                out.append(f"hip joints {name} {spacing:.2f} deg apart (< {MIN_SPACING_DEG})")
        if not 180.0 < self.t_a:
            out.append("hip joint A must lie behind the lateral end (t_a > 180 deg)")
        hj = self.hip_joints()
        both = np.vstack([hj, hj * [1.0, -1.0, 1.0]])  # leg 2 is the mirror image
        gaps = np.linalg.norm(both[:, None, :] - both[None, :, :], axis=2)
        gaps[np.diag_indices(12)] = np.inf
        i, k = np.unravel_index(np.argmin(gaps), gaps.shape)
        if gaps[i, k] < MIN_HIP_JOINT_SPACING:
            name = lambda n: f"{1 + n // 6}{'ABCDEF'[n % 6]}"  # noqa: E731
            out.append(f"hip joints {name(i)} and {name(k)} {gaps[i, k]:.3f} m apart "
                       f"(< {MIN_HIP_JOINT_SPACING})")
        fj = self.foot_joints()
        names = ("BC", "DE", "FA")
        for i, k in ((0, 1), (1, 2), (2, 0)):
            a, b = names[i], names[k]
            gap = float(np.linalg.norm(fj[i] - fj[k]))
            if gap < MIN_FOOT_JOINT_SPACING:
                out.append(f"foot joints {a} and {b} {gap:.3f} m apart (< {MIN_FOOT_JOINT_SPACING})")
        return out

    def semi_axes(self) -> tuple[float, float]:
        """``(s_x, s_y)`` [m] of the hip ellipse."""
        a, b = HIP_SEMI_AXES
        return (b, a) if self.long_axis == "y" else (a, b)

    def hip_joints(self) -> np.ndarray:
        """(6, 3) hip joints A..F of leg 1 in {H} [m]."""
        sx, sy = self.semi_axes()
        tl = [self.t_a, self.t_b, self.t_c]
        t = np.radians(tl + [180.0 - x for x in reversed(tl)])
        return np.column_stack([sx * np.cos(t), sy * np.sin(t), np.zeros(6)])

    def foot_joints(self) -> np.ndarray:
        """(3, 3) DCJ centres BC, DE, FA of leg 1 in {F1} [m]."""
        ang = np.radians([self.foot_angle, 180.0 - self.foot_angle, 90.0])
        return np.column_stack([self.foot_radius * np.cos(ang), self.foot_radius * np.sin(ang),
                                np.zeros(3)])

    def cardan_yaws_deg(self) -> np.ndarray:
        """(6,) Cardan base yaws of limbs A..F [deg] (fixed, :data:`CARDAN_YAWS_DEG`)."""
        return np.array(CARDAN_YAWS_DEG)


def mirror_leg(leg, joints: np.ndarray, foot: np.ndarray, yaws_deg: np.ndarray):
    """Leg 2 from leg 1's layout: y negated, yaws kept (model specification section 7)."""
    flip = np.array([1.0, -1.0, 1.0])
    return dataclasses.replace(leg, hip_joints_in_hip=joints * flip, foot_joints_in_foot=foot * flip,
                               cardan_yaw=np.radians(yaws_deg))


def apply(model: RobotModel, params: GeometryParameters) -> RobotModel:
    """A copy of ``model`` with leg 1 laid out by ``params`` and leg 2 its mirror.

    Everything else (lengths, ranges, masses, soles, margins) is kept; ``raw`` and ``sha256``
    still describe the original file (:func:`planner.analysis.calibration.report.model_toml`
    writes the new one).
    """
    joints, foot, yaws = params.hip_joints(), params.foot_joints(), params.cardan_yaws_deg()
    leg1 = dataclasses.replace(model.legs[0], hip_joints_in_hip=joints, foot_joints_in_foot=foot,
                               cardan_yaw=np.radians(yaws))
    leg2 = mirror_leg(model.legs[1], joints, foot, yaws)
    height = params.foot_depth + model.legs[0].sole_offset
    return dataclasses.replace(model, legs=(leg1, leg2), nominal_hip_height=height)


def extract(model: RobotModel, long_axis: str | None = None) -> GeometryParameters:
    """The parameters of a model laid out as :func:`apply` does.

    Raises
    ------
    ValueError
        When leg 1's joints are not on the source's ellipse, not x-mirror symmetric, or the
        foot joints not on one circle with FA at 90 deg.
    """
    leg = model.legs[0]
    hj, fj = leg.hip_joints_in_hip, leg.foot_joints_in_foot
    axes = (long_axis,) if long_axis else ("y", "x")
    a, b = HIP_SEMI_AXES
    for ax in axes:
        sx, sy = (b, a) if ax == "y" else (a, b)
        if np.max(np.abs((hj[:, 0] / sx) ** 2 + (hj[:, 1] / sy) ** 2 - 1.0)) < 1e-4:
            break
    else:
        raise ValueError("leg 1's hip joints are not on the source's hip ellipse")
    t = np.degrees(np.arctan2(hj[:, 1] / sy, hj[:, 0] / sx)) % 360.0
    radius = float(np.mean(np.hypot(fj[:, 0], fj[:, 1])))
    angle = float(np.degrees(np.arctan2(fj[0, 1], fj[0, 0])) % 360.0)
    params = GeometryParameters(
        t_a=float(t[0]), t_b=float(t[1]), t_c=float(t[2]), foot_radius=radius, foot_angle=angle,
        foot_depth=float(model.nominal_hip_height - leg.sole_offset), long_axis=ax)
    check = apply(model, params)
    for name, got, want in (("hip_joints", check.legs[0].hip_joints_in_hip, hj),
                            ("foot_joints", check.legs[0].foot_joints_in_foot, fj)):
        if np.max(np.abs(got - want)) > 1e-6:
            raise ValueError(f"leg 1's {name} are not laid out as a calibration parameter set "
                             f"(x-mirror symmetric, FA at 90 deg): off by "
                             f"{np.max(np.abs(got - want)):.2e} m")
    if np.max(np.abs(check.legs[0].cardan_yaw - leg.cardan_yaw)) > 1e-9:
        raise ValueError(f"leg 1's Cardan yaws are not those of 5.2.3, {list(CARDAN_YAWS_DEG)} deg")
    return params
