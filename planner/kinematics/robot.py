"""Numeric kinematics of the whole robot, generated from the one symbolic model.

:class:`RobotKinematics` builds :func:`planner.kinematics.symbolic.robot_expressions` once
for a model and derives from it CasADi functions of one state, evaluated on batches of
states by :class:`planner.casadi_tools.BatchFunction`.

State layout (one row per sample)
---------------------------------
- ``pose`` (21,): ``[hip_p(3), hip_q(4), foot1_p(3), foot1_q(4), foot2_p(3), foot2_q(4)]``,
  positions of the frame origins in {E} [m], quaternions scalar last.
- ``twist`` (18,): per platform ``[v(3), omega(3)]``: velocity of the frame origin and angular
  velocity, both in {E} [m/s, rad/s].
- ``accel`` (18,): per platform ``[a(3), omega_dot(3)]`` [m/s^2, rad/s^2].

Derivatives are exact: every platform rotation is written as ``exp(skew(phi)) R`` and the
expressions are differentiated with respect to the perturbation (position offsets and phi) at
zero, where ``d phi/dt = omega`` and ``d^2 phi/dt^2 = omega_dot`` (see
:func:`planner.kinematics.symbolic.perturbed_rotation`).

Bodies (27, in this order): hip, foot 1, foot 2, sleeves 1A..1F, 2A..2F, shafts 1A..1F,
2A..2F. A body's frame: {H}, {Fi}, sleeve frame at its Cardan centre (z = -e), shaft frame at
its DCJ centre (z = -e, x = common axis).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from planner.casadi_tools import BatchFunction, compile_function
from planner.kinematics.symbolic import (
    RobotExpressions,
    perturbed_rotation,
    quat_to_rotation,
    robot_expressions,
    skew,
)
from planner.model import LIMB_NAMES, RobotModel

__all__ = ["RobotKinematics", "BODY_NAMES", "ACTUATOR_NAMES", "nominal_pose", "pose_vector"]

#: Actuator names in the order of every 12-vector.
ACTUATOR_NAMES: tuple[str, ...] = tuple(f"{i}{j}" for i in (1, 2) for j in LIMB_NAMES)
#: Body names in the order of every 27-row array.
BODY_NAMES: tuple[str, ...] = (
    ("hip", "foot1", "foot2")
    + tuple(f"sleeve{a}" for a in ACTUATOR_NAMES)
    + tuple(f"shaft{a}" for a in ACTUATOR_NAMES)
)


def _rowmajor(m: ca.SX) -> ca.SX:
    return ca.reshape(m.T, m.numel(), 1)


def _vcat(items: list[ca.SX]) -> ca.SX:
    return ca.vertcat(*items)


def pose_vector(hip: dict, foot1: dict, foot2: dict) -> np.ndarray:
    """The 21-vector of a state from three ``{"p": [3], "q": [4]}`` poses."""
    return np.concatenate(
        [np.asarray(hip["p"], float), np.asarray(hip["q"], float),
         np.asarray(foot1["p"], float), np.asarray(foot1["q"], float),
         np.asarray(foot2["p"], float), np.asarray(foot2["q"], float)]
    )


def nominal_pose(model: RobotModel, hip_height: float | None = None) -> np.ndarray:
    """The nominal stance (21,): hip level at ``hip_height`` above the origin, each foot flat
    on the ground, straight below its leg frame {Hi}.

    Parameters
    ----------
    model
        Robot description.
    hip_height
        Height of the {H} origin [m]; the model's ``nominal_hip_height`` when None.
    """
    h = model.nominal_hip_height if hip_height is None else hip_height
    ident = [0.0, 0.0, 0.0, 1.0]
    feet = []
    for leg in model.legs:
        o = leg.origin_in_hip
        feet.append({"p": [o[0], o[1], leg.sole_offset], "q": ident})
    return pose_vector({"p": [0.0, 0.0, h], "q": ident}, feet[0], feet[1])


@dataclass
class _Symbols:
    pose: ca.SX
    twist: ca.SX
    accel: ca.SX
    delta: ca.SX


class RobotKinematics:
    """Kinematics of one robot model as batched numeric functions.

    Parameters
    ----------
    model
        Robot description.
    compiled
        Compile the functions to C (cached on disk, see
        :func:`planner.casadi_tools.compile_function`) instead of CasADi's virtual machine.

    Notes
    -----
    The methods take arrays with one state per row (see the module docstring) and return
    dicts of arrays with one row per state. Angles are in rad, lengths in m.
    """

    def __init__(self, model: RobotModel, compiled: bool = False) -> None:
        self.model = model
        self.compiled = compiled
        self._sym = _Symbols(
            pose=ca.SX.sym("pose", 21),
            twist=ca.SX.sym("twist", 18),
            accel=ca.SX.sym("accel", 18),
            delta=ca.SX.sym("delta", 18),
        )
        self.nominal = nominal_pose(model)
        (self.dcj_frames_in_foot, self.passive_nominal, self.singularity_sign,
         self.singularity_scale) = self._nominal_constants()
        self.expr = self._expressions(perturbed=True)

    # ------------------------------------------------------------------ construction

    def platforms(self, perturbed: bool) -> tuple[tuple[ca.SX, ca.SX], ...]:
        """``(p, R)`` of hip, foot 1, foot 2 as expressions of the pose (and the perturbation)."""
        s = self._sym
        out = []
        for b in range(3):
            p = s.pose[7 * b : 7 * b + 3]
            r = quat_to_rotation(s.pose[7 * b + 3 : 7 * b + 7])
            if perturbed:
                p = p + s.delta[6 * b : 6 * b + 3]
                r = perturbed_rotation(r, s.delta[6 * b + 3 : 6 * b + 6])
            out.append((p, r))
        return tuple(out)

    def _expressions(self, perturbed: bool, frames: bool = True) -> RobotExpressions:
        hip, f1, f2 = self.platforms(perturbed)
        return robot_expressions(
            self.model, hip, (f1, f2), self.dcj_frames_in_foot if frames else None
        )

    def _nominal_constants(self) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
        """At the nominal stance: the DCJ base frames D_k in each foot, the passive-rotation
        angles, and the sign making the singularity indicator positive there (the safe side)."""
        ex = self._expressions(perturbed=False, frames=False)
        axes = _vcat([_rowmajor(ca.horzcat(*leg.common_axes)) for leg in ex.legs])
        raw = _vcat([_vcat(leg.passive_raw) for leg in ex.legs])
        ind = _vcat([leg.singularity_indicator for leg in ex.legs])
        num = _vcat([leg.singularity_numerator for leg in ex.legs])
        det = _vcat([leg.singularity_denominator for leg in ex.legs])
        f = ca.Function("nominal", [self._sym.pose], [axes, raw, ind, num, det])
        axes_v, raw_v, ind_v, num_v, det_v = (np.asarray(v).ravel() for v in f(self.nominal))
        frames = []
        for i, leg in enumerate(self.model.legs):
            cols = axes_v[9 * i : 9 * i + 9].reshape(3, 3)  # rows: x,y,z ; columns: DCJ k
            # feet are flat at the nominal stance, so world axes are foot axes
            rot_foot = np.eye(3)
            per = []
            for k in range(3):
                x = rot_foot.T @ cols[:, k]
                x[2] = 0.0
                x /= np.linalg.norm(x)
                z = np.array([0.0, 0.0, 1.0])
                per.append(np.column_stack([x, np.cross(z, x), z]))
            frames.append(np.array(per))
        # numerator and denominator of I_s, each positive at the nominal stance, the
        # denominator 1 there: (sign(num)/|det|, sign(det)/|det|) per leg
        scale = np.column_stack([np.sign(num_v), np.sign(det_v)]) / np.abs(det_v)[:, None]
        return (frames[0], frames[1]), raw_v, np.where(ind_v >= 0, 1.0, -1.0), scale

    # ------------------------------------------------------------------ expressions

    def _passive(self, ex: RobotExpressions) -> ca.SX:
        raw = _vcat([_vcat(leg.passive_raw) for leg in ex.legs])
        c0 = ca.DM(np.cos(self.passive_nominal))
        s0 = ca.DM(np.sin(self.passive_nominal))
        # wrap(raw - nominal) without a branch
        return ca.atan2(ca.sin(raw) * c0 - ca.cos(raw) * s0, ca.cos(raw) * c0 + ca.sin(raw) * s0)

    def position_outputs(self, ex: RobotExpressions) -> dict[str, ca.SX]:
        """All position-level quantities as flat expressions (row-major)."""
        legs = ex.legs
        lengths = _vcat([_vcat(leg.lengths) for leg in legs])
        passive = self._passive(ex)
        shift = passive * (self.model.actuator.lead / (2 * np.pi))
        return {
            "length": lengths,
            "unit": _vcat([_vcat(leg.units) for leg in legs]),
            "cardan_alpha": _vcat([_vcat(leg.cardan_alpha) for leg in legs]),
            "cardan_beta": _vcat([_vcat(leg.cardan_beta) for leg in legs]),
            "dcj_gamma_y": _vcat([_vcat(leg.dcj_gamma_y) for leg in legs]),
            "dcj_gamma_z": _vcat([_vcat(leg.dcj_gamma_z) for leg in legs]),
            "shaft_gamma_x": _vcat([_vcat(leg.shaft_gamma_x) for leg in legs]),
            "flare": _vcat([_vcat(leg.flare) for leg in legs]),
            "passive_rotation": passive,
            "passive_shift": shift,
            "length_cmd": lengths - shift,
            "singularity_indicator": ca.DM(self.singularity_sign)
            * _vcat([leg.singularity_indicator for leg in legs]),
            "singularity_numerator": ca.DM(self.singularity_scale[:, 0])
            * _vcat([leg.singularity_numerator for leg in legs]),
            "singularity_denominator": ca.DM(self.singularity_scale[:, 1])
            * _vcat([leg.singularity_denominator for leg in legs]),
            "common_axis": _vcat([_vcat(leg.common_axes) for leg in legs]),
        }

    def body_frames(self, ex: RobotExpressions) -> tuple[list[ca.SX], list[ca.SX]]:
        """Origins and rotations of the 27 bodies (see the module docstring for the order)."""
        origins = [ex.hip[0], ex.feet[0][0], ex.feet[1][0]]
        rots = [ex.hip[1], ex.feet[0][1], ex.feet[1][1]]
        for leg in ex.legs:
            origins += leg.hip_points
            rots += leg.sleeve_rotation
        for leg in ex.legs:
            origins += [leg.foot_points[k] for k in (2, 0, 0, 1, 1, 2)]
            rots += leg.shaft_rotation
        return origins, rots

    def body_mass_data(self) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """(mass [kg], com in body frame [m], inertia about com in body axes [kg m^2]) of the 27 bodies."""
        m = self.model
        data = [(m.hip.mass, m.hip.com, m.hip.inertia)]
        data += [(leg.foot.mass, leg.foot.com, leg.foot.inertia) for leg in m.legs]
        data += [(m.sleeve.mass, m.sleeve.com, m.sleeve.inertia)] * 12
        data += [(m.shaft.mass, m.shaft.com, m.shaft.inertia)] * 12
        return data

    def com_expressions(self, ex: RobotExpressions) -> list[ca.SX]:
        """Centres of mass of the 27 bodies in {E}."""
        origins, rots = self.body_frames(ex)
        return [o + r @ ca.DM(c) for o, r, (_, c, _) in zip(origins, rots, self.body_mass_data())]

    def derivatives(self, expr: ca.SX) -> tuple[ca.SX, ca.SX]:
        """First and second time derivatives of an expression of the perturbed pose, at zero
        perturbation, as expressions of (pose, twist, accel)."""
        s = self._sym
        d1 = ca.jtimes(expr, s.delta, s.twist)
        d2 = ca.jtimes(d1, s.delta, s.twist) + ca.jtimes(expr, s.delta, s.accel)
        return d1, d2

    def at_rest_point(self, expr: ca.SX) -> ca.SX:
        """Substitute zero perturbation."""
        return ca.substitute(expr, self._sym.delta, ca.DM.zeros(18))

    def angular_velocity(self, rot: ca.SX) -> tuple[ca.SX, ca.SX]:
        """World angular velocity and acceleration of a body with rotation ``rot``:
        ``skew(omega) = R' R^T`` and ``skew(omega_dot) = R'' R^T + R' R'^T``."""
        r1, r2 = self.derivatives(rot)
        w = r1 @ rot.T
        wd = r2 @ rot.T + r1 @ r1.T
        vee = lambda m: 0.5 * ca.vertcat(m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1])
        return vee(w), vee(wd)

    # ------------------------------------------------------------------ functions

    def _finish(self, name: str, inputs: list[str], outputs: dict[str, ca.SX], shapes) -> BatchFunction:
        s = self._sym
        sym_in = {"pose": s.pose, "twist": s.twist, "accel": s.accel}
        # dense outputs: BatchFunction binds numpy memory, which must hold every entry
        outs = {k: ca.densify(self.at_rest_point(v)) for k, v in outputs.items()}
        f = ca.Function(name, [sym_in[i] for i in inputs], list(outs.values()), inputs, list(outs),
                        {"cse": True})
        if self.compiled:
            f = compile_function(f)
        return BatchFunction(f, shapes)

    @cached_property
    def _basic(self) -> BatchFunction:
        out = self.position_outputs(self.expr)
        keep = {k: out[k] for k in ("length", "unit", "cardan_alpha", "cardan_beta")}
        return self._finish("centaurob_kin_basic", ["pose"], keep, {"unit": (12, 3)})

    @cached_property
    def _positions(self) -> BatchFunction:
        out = self.position_outputs(self.expr)
        origins, rots = self.body_frames(self.expr)
        out["body_origin"] = _vcat(origins)
        out["body_rotation"] = _vcat([_rowmajor(r) for r in rots])
        out["body_com"] = _vcat(self.com_expressions(self.expr))
        shapes = {"unit": (12, 3), "common_axis": (6, 3), "body_origin": (27, 3),
                  "body_rotation": (27, 3, 3), "body_com": (27, 3)}
        return self._finish("centaurob_kin_positions", ["pose"], out, shapes)

    @cached_property
    def _jacobian(self) -> BatchFunction:
        lengths = self.position_outputs(self.expr)["length"]
        jac = ca.jacobian(lengths, self._sym.delta)
        rot_h = self.expr.hip[1]
        legs = []
        for i in range(2):
            block = jac[6 * i : 6 * i + 6, 6 + 6 * i : 12 + 6 * i]
            legs.append(_rowmajor(ca.horzcat(block[:, :3] @ rot_h, block[:, 3:] @ rot_h)))
        return self._finish(
            "centaurob_kin_jacobian", ["pose"],
            {"jacobian": _rowmajor(jac), "leg_jacobian": _vcat(legs)},
            {"jacobian": (12, 18), "leg_jacobian": (2, 6, 6)},
        )

    @cached_property
    def _motion(self) -> BatchFunction:
        ex = self.expr
        pos = self.position_outputs(ex)
        out: dict[str, ca.SX] = {}
        out["length_rate"], out["length_accel"] = self.derivatives(pos["length"])
        out["passive_rate"], _ = self.derivatives(pos["passive_rotation"])
        out["length_cmd_rate"], out["length_cmd_accel"] = self.derivatives(pos["length_cmd"])
        coms = _vcat(self.com_expressions(ex))
        out["com_velocity"], out["com_accel"] = self.derivatives(coms)
        _, rots = self.body_frames(ex)
        ws, wds = zip(*(self.angular_velocity(r) for r in rots))
        out["omega"], out["omega_dot"] = _vcat(list(ws)), _vcat(list(wds))
        shapes = {k: (27, 3) for k in ("com_velocity", "com_accel", "omega", "omega_dot")}
        return self._finish("centaurob_kin_motion", ["pose", "twist", "accel"], out, shapes)

    # ------------------------------------------------------------------ public API

    def prepare(self) -> None:
        """Build every batch function now (each is otherwise built, and compiled when asked,
        at its first use)."""
        for name in ("_basic", "_positions", "_jacobian", "_motion"):
            getattr(self, name)

    def basic(self, pose: np.ndarray) -> dict[str, np.ndarray]:
        """Lengths (N, 12) [m], unit vectors (N, 12, 3) and Cardan angles alpha, beta (N, 12) [rad].

        This is the hot path of workspace scans and the dense checks.
        """
        return self._basic(pose)

    def positions(self, pose: np.ndarray) -> dict[str, np.ndarray]:
        """Every position-level quantity for a batch of states.

        Returns
        -------
        dict
            ``length`` (N, 12) [m]; ``unit`` (N, 12, 3); ``cardan_alpha``, ``cardan_beta``
            (N, 12) [rad] (4.35); ``dcj_gamma_y``, ``dcj_gamma_z`` (N, 6) per DCJ (1BC, 1DE,
            1FA, 2BC, 2DE, 2FA) and ``shaft_gamma_x`` (N, 12) per limb [rad] (4.20);
            ``flare`` (N, 6) [rad]; ``passive_rotation`` (N, 12) [rad] (4.84, wrapped to
            (-pi, pi], zero at the nominal stance; unwrap over time with
            :func:`numpy.unwrap`); ``passive_shift`` and ``length_cmd`` (N, 12) [m];
            ``singularity_indicator`` (N, 2) [m] (5.4.1, signed positive at the nominal
            stance); ``singularity_numerator`` (N, 2) [m] and ``singularity_denominator``
            (N, 2) [-], its numerator and denominator scaled by the nominal denominator (both
            positive at the nominal stance; the indicator is their ratio); ``common_axis`` (N, 6, 3);
            ``body_origin``, ``body_com`` (N, 27, 3) [m]; ``body_rotation`` (N, 27, 3, 3).
        """
        return self._positions(pose)

    def jacobian(self, pose: np.ndarray) -> np.ndarray:
        """Inverse Jacobian of the 12 lengths w.r.t. the three platform twists (5.4, 6.41).

        Returns
        -------
        numpy.ndarray
            (N, 12, 18): ``l_dot = J @ twist`` with the twist layout of the module docstring.
        """
        return self._jacobian(pose)["jacobian"]

    def motion(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray) -> dict[str, np.ndarray]:
        """Rates and accelerations for a batch of states.

        Returns
        -------
        dict
            ``length_rate``, ``length_accel`` (N, 12) [m/s, m/s^2]; ``passive_rate`` (N, 12)
            [rad/s]; ``length_cmd_rate``, ``length_cmd_accel`` (N, 12); ``com_velocity``,
            ``com_accel`` (N, 27, 3) of each body's centre of mass; ``omega``,
            ``omega_dot`` (N, 27, 3) each body's angular velocity and acceleration, all in {E}.
        """
        return self._motion(pose, twist, accel)

    def leg_jacobian_in_hip(self, pose: np.ndarray) -> np.ndarray:
        """Per-leg inverse Jacobian (5.5) in the hip frame, hip held still.

        Returns
        -------
        numpy.ndarray
            (N, 2, 6, 6): rows limbs A..F of leg i, columns ``[v; omega]`` of foot i relative
            to the hip, expressed in {H} (v of the {Fi} origin).
        """
        return self._jacobian(pose)["leg_jacobian"]
