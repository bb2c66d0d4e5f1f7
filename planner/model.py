"""The robot description: loading and validating ``models/*.toml``.

The file format is the public one of the model specification (sections ``robot``, ``hip``,
``legs``, ``actuator``, ``sleeve``, ``shaft``, ``limits``). Everything is SI: metres,
kilograms, seconds, newtons; angles in the file carry a ``_deg`` suffix and are converted to
radians here. :func:`load` checks types, shapes, ranges and physical consistency and raises
:class:`planner.errors.ModelError` (a ``ValueError``) naming the offending key.

The types it fills (:class:`RobotModel` and its parts) are in :mod:`planner.model_types` and
importable from here; nothing else in the package hard-codes the geometry.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import ModelError
from planner.model_types import (DCJ_LIMBS, DCJ_NAMES, LIMB_DCJ, LIMB_NAMES, Actuator, Friction, Leg, Limits, RigidBody,
                                 RobotModel, default_model_path, is_strictly_convex, polygon_signed_area)

__all__ = [
    "RigidBody",
    "Friction",
    "Actuator",
    "Leg",
    "Limits",
    "RobotModel",
    "load",
    "loads",
    "default_model_path",
    "LIMB_NAMES",
    "DCJ_NAMES",
    "DCJ_LIMBS",
    "LIMB_DCJ",
]


# --------------------------------------------------------------------------------------
# validation helpers


class _Reader:
    """Reads typed values out of a TOML table and names the key in every error."""

    def __init__(self, table: dict[str, Any], path: str) -> None:
        if not isinstance(table, dict):
            raise ModelError(path, f"must be a table, got {type(table).__name__}")
        self.table = table
        self.path = path
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def has(self, name: str) -> bool:
        return name in self.table

    def raw(self, name: str) -> Any:
        if name not in self.table:
            raise ModelError(self.key(name), "missing key")
        self.used.add(name)
        return self.table[name]

    def number(
        self,
        name: str,
        lo: float | None = None,
        hi: float | None = None,
        *,
        lo_open: bool = False,
        default: float | None = None,
        unit: str = "",
    ) -> float:
        if default is not None and name not in self.table:
            return float(default)
        value = self.raw(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ModelError(self.key(name), f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ModelError(self.key(name), f"must be finite, got {value!r}")
        u = f" {unit}" if unit else ""
        if lo is not None and (value < lo or (lo_open and value <= lo)):
            rel = ">" if lo_open else ">="
            raise ModelError(self.key(name), f"must be {rel} {lo}{u}, got {value}")
        if hi is not None and value > hi:
            raise ModelError(self.key(name), f"must be <= {hi}{u}, got {value}")
        return value

    def optional_number(self, name: str, lo: float | None = None, hi: float | None = None, *,
                        lo_open: bool = False, unit: str = "") -> float | None:
        """:meth:`number` of an optional key without a default: None when the key is absent."""
        if name not in self.table:
            return None
        return self.number(name, lo, hi, lo_open=lo_open, unit=unit)

    def boolean(self, name: str, default: bool | None = None) -> bool:
        if default is not None and name not in self.table:
            return default
        value = self.raw(name)
        if not isinstance(value, bool):
            raise ModelError(self.key(name), f"must be true or false, got {value!r}")
        return value

    def string(self, name: str) -> str:
        value = self.raw(name)
        if not isinstance(value, str) or not value:
            raise ModelError(self.key(name), f"must be a non-empty string, got {value!r}")
        return value

    def array(self, name: str, shape: tuple[int | None, ...], value: Any = None) -> np.ndarray:
        if value is None:
            value = self.raw(name)

        def numeric(v: Any) -> bool:
            if isinstance(v, list):
                return all(numeric(x) for x in v)
            return isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool)

        if not numeric(value):
            raise ModelError(self.key(name), f"must be an array of numbers, got {value!r}")
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise ModelError(self.key(name), f"must be an array of numbers, got {value!r}") from None
        if arr.dtype == object or arr.ndim != len(shape) or any(
            s is not None and s != n for s, n in zip(shape, arr.shape)
        ):
            want = "x".join("n" if s is None else str(s) for s in shape)
            got = "x".join(str(n) for n in arr.shape)
            raise ModelError(self.key(name), f"must have shape {want}, got {got}")
        if not np.all(np.isfinite(arr)):
            raise ModelError(self.key(name), "must contain only finite numbers")
        return arr

    def sub(self, name: str) -> _Reader:
        return _Reader(self.raw(name), self.key(name))

    def finish(self, allowed_extra: tuple[str, ...] = ()) -> None:
        unknown = set(self.table) - self.used - set(allowed_extra)
        if unknown:
            name = sorted(unknown)[0]
            raise ModelError(self.key(name), "unknown key (misspelt?)")


def _inertia_matrix(values: np.ndarray, key: str) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = values
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    principal = np.linalg.eigvalsh(inertia)
    if principal[0] <= 0.0:
        raise ModelError(key, f"inertia tensor is not positive definite (eigenvalues {principal})")
    tol = 1e-9 * principal.sum()
    a, b, c = principal
    if a + b < c - tol:
        raise ModelError(
            key, f"principal moments {principal} violate the triangle inequality (no real body)"
        )
    return inertia


def _body(reader: _Reader) -> RigidBody:
    mass = reader.number("mass", 0.0, 1e4, lo_open=True, unit="kg")
    com = reader.array("com", (3,))
    if np.any(np.abs(com) > 10.0):
        raise ModelError(reader.key("com"), f"{com} is more than 10 m from the body frame (units?)")
    inertia = _inertia_matrix(reader.array("inertia", (6,)), reader.key("inertia"))
    reader.finish()
    return RigidBody(mass=mass, com=com, inertia=inertia)


_LEG_KEYS = ("id", "hip_joints", "cardan_yaw_deg", "foot_joints", "sole_offset", "sole", "foot",
             "mirror_of", "cardan_af_alpha_sign")


def _read_legs(root: _Reader) -> tuple[Leg, Leg]:
    tables = root.raw("legs")
    if not isinstance(tables, list) or len(tables) != 2:
        raise ModelError("legs", "must be an array of exactly two [[legs]] tables")
    readers: dict[int, _Reader] = {}
    for i, table in enumerate(tables):
        r = _Reader(table, f"legs[{i}]")
        leg_id = r.number("id")
        if leg_id not in (1.0, 2.0):
            raise ModelError(r.key("id"), f"must be 1 or 2, got {leg_id}")
        if int(leg_id) in readers:
            raise ModelError(r.key("id"), f"leg id {int(leg_id)} given twice")
        r.path = f"legs[id={int(leg_id)}]"
        readers[int(leg_id)] = r

    legs: dict[int, Leg] = {}

    def build(leg_id: int, chain: tuple[int, ...] = ()) -> Leg:
        if leg_id in legs:
            return legs[leg_id]
        r = readers[leg_id]
        base: Leg | None = None
        if r.has("mirror_of"):
            src = r.number("mirror_of")
            if src not in (1.0, 2.0) or int(src) == leg_id or int(src) in chain:
                raise ModelError(r.key("mirror_of"), f"must name the other leg's id, got {src}")
            base = build(int(src), chain + (leg_id,))
        flip = np.array([1.0, -1.0, 1.0])

        def pick(name: str, shape: tuple[int | None, ...], mirrored: Any) -> np.ndarray:
            if r.has(name):
                return r.array(name, shape)
            if base is None:
                r.raw(name)  # raises "missing key"
            return np.array(mirrored, dtype=float)

        hip_joints = pick("hip_joints", (6, 3), None if base is None else base.hip_joints_in_hip * flip)
        if np.any(np.abs(hip_joints) > 5.0):
            raise ModelError(r.key("hip_joints"), "joint more than 5 m from the hip origin (units?)")
        if np.any(np.abs(hip_joints[:, 2]) > 1e-9):
            # the 6-3 formulas (hip plane, I_s, forward kinematics) assume coplanar hip joints
            raise ModelError(r.key("hip_joints"), "hip joints must lie in the {H} plane (z = 0)")
        yaw_deg = pick("cardan_yaw_deg", (6,), None if base is None else np.degrees(base.cardan_yaw))
        foot_joints = pick(
            "foot_joints", (3, 3), None if base is None else base.foot_joints_in_foot * flip
        )
        if np.any(np.abs(foot_joints) > 5.0):
            raise ModelError(r.key("foot_joints"), "joint more than 5 m from the foot origin (units?)")
        tri = np.cross(foot_joints[1] - foot_joints[0], foot_joints[2] - foot_joints[0])
        if np.linalg.norm(tri) < 1e-6:
            raise ModelError(r.key("foot_joints"), "the three foot joints are collinear")
        for a in range(6):
            for b in range(a + 1, 6):
                pair = {a, b}
                if any(pair == {p, s} for p, s in DCJ_LIMBS) and np.linalg.norm(
                    hip_joints[a] - hip_joints[b]
                ) < 1e-6:
                    raise ModelError(
                        r.key("hip_joints"),
                        f"limbs {LIMB_NAMES[a]} and {LIMB_NAMES[b]} share a foot joint and "
                        "must not share a hip joint",
                    )
        if r.has("sole_offset"):
            sole_offset = r.number("sole_offset", 0.0, 1.0, unit="m")
        elif base is not None:
            sole_offset = base.sole_offset
        else:
            sole_offset = r.number("sole_offset")
        if r.has("sole"):
            sole = r.array("sole", (None, 2))
        elif base is not None:
            sole = base.sole * np.array([1.0, -1.0])
        else:
            sole = r.array("sole", (None, 2))
        if len(sole) < 3:
            raise ModelError(r.key("sole"), "needs at least 3 vertices")
        if np.any(np.abs(sole) > 2.0):
            raise ModelError(r.key("sole"), "vertex more than 2 m from the foot origin (units?)")
        if polygon_signed_area(sole) < 0:
            sole = sole[::-1].copy()
        if not is_strictly_convex(sole):
            raise ModelError(r.key("sole"), "polygon is not strictly convex (or not simple)")
        foot = _body(r.sub("foot"))
        if r.has("cardan_af_alpha_sign"):
            sign = r.array("cardan_af_alpha_sign", (2,))
            if not np.all(np.isin(sign, (-1.0, 1.0))):
                raise ModelError(r.key("cardan_af_alpha_sign"), "entries must be +1 or -1")
        elif base is not None:
            sign = -base.cardan_af_alpha_sign
        else:
            sign = np.array([1.0, -1.0])
        r.finish()
        leg = Leg(
            id=leg_id,
            hip_joints_in_hip=hip_joints,
            cardan_yaw=np.radians(yaw_deg),
            foot_joints_in_foot=foot_joints,
            sole_offset=sole_offset,
            sole=sole,
            foot=foot,
            cardan_af_alpha_sign=sign,
            mirrored_from=None if base is None else base.id,
        )
        legs[leg_id] = leg
        return leg

    return build(1), build(2)


def _read_limits(r: _Reader) -> Limits:
    sections = r.array("dcj_sections_deg", (None, 6))
    if len(sections) == 0:
        raise ModelError(r.key("dcj_sections_deg"), "needs at least one section")
    for k, row in enumerate(sections):
        if np.any(row < 0) or np.any(row > 180) or np.any(row[0::2] > row[1::2]):
            raise ModelError(
                f"{r.key('dcj_sections_deg')}[{k}]",
                f"must hold 0 <= lo <= hi <= 180 deg pairs, got {row.tolist()}",
            )
    limits = Limits(
        cardan_sum_max=math.radians(r.number("cardan_sum_max_deg", 0.0, 180.0, lo_open=True, unit="deg")),
        cardan_af_curve=r.boolean("cardan_af_curve"),
        dcj_sections=np.radians(sections),
        flare_min=math.radians(r.number("flare_min_deg", 0.0, 90.0, unit="deg")),
        length_margin=r.number("length_margin", 0.0, 0.5, unit="m"),
        singularity_min=r.number("singularity_min", 0.0, 10.0, unit="m"),
        fri_margin=r.number("fri_margin", 0.0, 0.5, unit="m"),
        friction_mu=r.number("friction_mu", 0.0, 5.0, lo_open=True),
        hip_acceleration_max=r.number("hip_acceleration_max", 0.0, 100.0, lo_open=True, unit="m/s^2"),
        turn_segment_max=math.radians(r.number("turn_segment_max_deg", 0.0, 180.0, lo_open=True, unit="deg")),
        swing_clearance=r.number("swing_clearance", 0.0, 1.0, unit="m"),
        hip_tilt_max=math.radians(r.number("hip_tilt_max_deg", 0.0, 90.0, unit="deg")),
        hip_yaw_rate_max=r.number("hip_yaw_rate_max", 0.0, 100.0, lo_open=True, unit="rad/s"),
        hip_jerk_max=r.optional_number("hip_jerk_max", 0.0, 1e4, lo_open=True, unit="m/s^3"),
    )
    r.finish()
    return limits


def _read_actuator(r: _Reader) -> Actuator:
    length_min = r.number("length_min", 0.0, 10.0, lo_open=True, unit="m")
    length_max = r.number("length_max", 0.0, 10.0, lo_open=True, unit="m")
    if length_min >= length_max:
        raise ModelError(
            r.key("length_min"), f"must be < length_max ({length_min} >= {length_max})"
        )
    f = r.sub("friction")
    friction = Friction(
        coulomb=f.number("coulomb", 0.0, 1e5, unit="N"),
        viscous=f.number("viscous", 0.0, 1e7, unit="N s/m"),
        static_factor=f.number("static_factor", 1.0, 10.0),
        smooth_velocity=f.number("smooth_velocity", 0.0, 1.0, lo_open=True, unit="m/s"),
    )
    f.finish()
    act = Actuator(
        length_min=length_min,
        length_max=length_max,
        lead=r.number("lead", 0.0, 1.0, lo_open=True, unit="m/rev"),
        velocity_max=r.number("velocity_max", 0.0, 100.0, lo_open=True, unit="m/s"),
        acceleration_max=r.number("acceleration_max", 0.0, 1e4, lo_open=True, unit="m/s^2"),
        force_max=r.number("force_max", 0.0, 1e7, lo_open=True, unit="N"),
        friction=friction,
        jerk_max=r.optional_number("jerk_max", 0.0, 1e6, lo_open=True, unit="m/s^3"),
    )
    r.finish()
    return act


def loads(text: str, source: Path | None = None) -> RobotModel:
    """Parse and validate a model from TOML text.

    Parameters
    ----------
    text
        Contents of a model file.
    source
        Where it came from (for messages and relative paths), optional.

    Returns
    -------
    RobotModel

    Raises
    ------
    planner.errors.ModelError
        (a ``ValueError``) naming the offending key.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError("<file>", f"not valid TOML: {exc}") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ModelError("<file>", f"not accepted as TOML: {str(exc).split(':')[0]}") from None
    root = _Reader(data, "")
    robot = root.sub("robot")
    name = robot.string("name")
    gravity = robot.number("gravity", 0.0, 100.0, lo_open=True, unit="m/s^2")
    nominal_hip_height = robot.number("nominal_hip_height", 0.0, 10.0, lo_open=True, unit="m")
    robot.finish()
    hip = _body(root.sub("hip"))
    legs = _read_legs(root)
    actuator = _read_actuator(root.sub("actuator"))
    sleeve = _body(root.sub("sleeve"))
    shaft = _body(root.sub("shaft"))
    limits = _read_limits(root.sub("limits"))
    root.finish()
    for leg in legs:
        depth = nominal_hip_height - leg.sole_offset
        if not actuator.length_min * 0.5 < depth < actuator.length_max * 1.5:
            raise ModelError(
                "robot.nominal_hip_height",
                f"nominal foot depth {depth:.3f} m below the hip is far outside the actuator range",
            )
    return RobotModel(
        name=name,
        gravity=gravity,
        nominal_hip_height=nominal_hip_height,
        hip=hip,
        legs=legs,
        actuator=actuator,
        sleeve=sleeve,
        shaft=shaft,
        limits=limits,
        source=source,
        sha256=hashlib.sha256(text.encode()).hexdigest(),
        raw=data,
    )


def load(path: str | Path | None = None) -> RobotModel:
    """Load and validate a model file.

    Parameters
    ----------
    path
        Path of a ``.toml`` robot description; the shipped default model when None.

    Returns
    -------
    RobotModel

    Raises
    ------
    planner.errors.ModelError
        (a ``ValueError``) naming the offending key, or ``<file>`` when the file cannot be
        read or parsed.
    """
    path = Path(path) if path is not None else default_model_path()
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ModelError("<file>", f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ModelError("<file>", f"{path} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return loads(text, source=path.resolve())
