"""One leg evaluated at many foot poses relative to the hip: limits, I_s, Jacobians.

The Ch. 5 studies move one foot relative to the hip and nothing else. :class:`LegSampler`
fixes the hip at the world origin with identity rotation (so {H} = {E}), keeps the other foot
at its nominal place below its leg frame, and takes the foot pose of the studied leg as

- ``d`` (N, 3): the translational displacement ``d_H-Fi`` [m] from the leg frame {Hi} origin
  (centroid of the six hip joints) to the foot frame {Fi} origin, in {H} (5.2.4, fig. 5.16);
- ``q`` (N, 4) or (4,): the foot rotation relative to {H} as a quaternion (xyzw).

The position quantities come from the one symbolic model
(:func:`planner.kinematics.symbolic.robot_expressions` and
:meth:`planner.kinematics.robot.RobotKinematics.position_outputs`), built once more with the
hip and the other foot as constants, so the compiled function only computes this leg; the
limits are the exact ones of :func:`planner.kinematics.limits.margins`. Jacobians come from
:meth:`RobotKinematics.leg_jacobian_in_hip` on the full state :meth:`LegSampler.state`.

``limits.margins`` takes both legs' columns. Rather than filling the other leg's columns with
a constant pose, two samples of the studied leg share a row: the second one sits in the other
leg's columns, with the Cardan alpha of limbs A and F multiplied by the ratio of the two legs'
``cardan_af_alpha_sign`` (the only leg-specific datum the margins read). That halves the cost
of the margins; the constructor checks it against the plain public path
(:meth:`RobotKinematics.positions` of the full state, then ``limits.margins``) on sample poses
and falls back to the plain layout if they ever differ.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from planner.analysis.orientations import rotvec_quaternions
from planner.casadi_tools import BatchFunction, compile_function
from planner.kinematics import limits
from planner.kinematics.robot import RobotKinematics
from planner.kinematics.symbolic import quat_to_rotation, robot_expressions
from planner.model import RobotModel

__all__ = ["LegSampler", "LIMIT_QUANTITIES", "JOINT_LIMITS"]

#: Limit groups of :func:`planner.kinematics.limits.margins`, in the column order of
#: :meth:`LegSampler.limit_margins`.
LIMIT_QUANTITIES: tuple[str, ...] = (
    "length_min", "length_max", "cardan_sum", "cardan_af_curve", "dcj_section", "flare",
    "singularity_indicator",
)

#: The groups that bound the workspace: the joint ranges of 5.2.4 3) (lengths, Cardan ranges
#: with (5.1), Table 5.1 sections, flare angle). ``I_s`` is left to the singularity study: it
#: changes sign through zero at a singularity but also through infinity where the three BKC
#: planes become parallel, which is no singularity (det J keeps its sign there).
JOINT_LIMITS: tuple[str, ...] = LIMIT_QUANTITIES[:-1]

_KEYS = ("length", "cardan_alpha", "cardan_beta", "dcj_gamma_y", "dcj_gamma_z", "shaft_gamma_x",
         "flare", "singularity_indicator", "singularity_numerator", "singularity_denominator")

#: per-leg width of each position output
_WIDTH = {"length": 6, "cardan_alpha": 6, "cardan_beta": 6, "dcj_gamma_y": 3, "dcj_gamma_z": 3,
          "shaft_gamma_x": 6, "flare": 3, "singularity_indicator": 1, "singularity_numerator": 1,
          "singularity_denominator": 1}

#: per-leg width of each margin array
_COLUMNS = {"length_min": 6, "length_max": 6, "cardan_sum": 6, "cardan_af_curve": 2,
            "dcj_section": 6, "flare": 3, "singularity_indicator": 1}


def _columns(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """``hstack([left, right])`` in Fortran order: the margins computed from it keep that
    layout, and their per-sample minima (reductions along a row) then run over contiguous
    memory, about 20 times faster than over short C-order rows."""
    out = np.empty((len(left), left.shape[1] + right.shape[1]), order="F")
    out[:, : left.shape[1]] = left
    out[:, left.shape[1] :] = right
    return out


class LegSampler:
    """Limits, singularity indicator and inverse Jacobian of one leg over foot poses.

    Parameters
    ----------
    model
        Robot description.
    leg_id
        1 or 2.
    compiled
        Compile the CasADi functions to C (cached on disk).
    chunk
        Samples per evaluation block (bounds the memory of a large batch).

    Attributes
    ----------
    kin
        The :class:`RobotKinematics` of the model.
    index
        0 or 1, the leg's position in ``model.legs``.
    """

    def __init__(self, model: RobotModel, leg_id: int = 1, compiled: bool = True,
                 chunk: int = 65536) -> None:
        if leg_id not in (1, 2):
            raise ValueError(f"leg_id must be 1 or 2, got {leg_id}")
        self.model = model
        self.leg_id = leg_id
        self.index = leg_id - 1
        self.chunk = chunk
        self.kin = RobotKinematics(model, compiled=compiled)
        self.leg = model.legs[self.index]
        other = model.legs[1 - self.index]
        depth = model.nominal_hip_height - other.sole_offset
        self.other_foot = other.origin_in_hip + np.array([0.0, 0.0, -depth])
        self._function = self._build(compiled, _KEYS)
        # the joint limits need everything but I_s, about a sixth of the instructions
        self._joint_function = self._build(compiled, _KEYS[:-3])
        signs = [leg.cardan_af_alpha_sign for leg in model.legs]
        self._af_flip = signs[self.index] * signs[1 - self.index]
        self._other_columns: dict[str, np.ndarray] | None = None
        self._packed = True
        self.evaluations = 0
        #: whether two samples share a margins row (see the module docstring)
        self.packed = self._self_check()

    def _build(self, compiled: bool, keys: tuple[str, ...]) -> BatchFunction:
        d = ca.SX.sym("d", 3)
        q = ca.SX.sym("q", 4)
        hip = (ca.DM.zeros(3), ca.DM.eye(3))
        foot = (ca.DM(self.leg.origin_in_hip) + d, quat_to_rotation(q))
        fixed = (ca.DM(self.other_foot), ca.DM.eye(3))
        feet = (foot, fixed) if self.index == 0 else (fixed, foot)
        ex = robot_expressions(self.model, hip, feet, self.kin.dcj_frames_in_foot)
        out = self.kin.position_outputs(ex)
        outs = []
        for k in keys:
            w = _WIDTH[k]
            outs.append(ca.densify(out[k][w * self.index : w * self.index + w]))
        name = "limits" if "singularity_indicator" in keys else "joint_limits"
        fn = ca.Function(f"centaurob_leg{self.leg_id}_{name}", [d, q], outs, ["d", "q"],
                         list(keys), {"cse": True})
        if compiled:
            fn = compile_function(fn)
        return BatchFunction(fn)

    def _self_check(self) -> bool:
        """Whether the packed margins equal the public path's on sample poses (else the plain
        layout is used, which must agree)."""
        rng = np.random.default_rng(7)
        n = 64
        d = np.column_stack([rng.uniform(-0.7, 0.7, n), rng.uniform(-0.7, 0.7, n),
                             rng.uniform(-1.3, -0.8, n)])
        q = rotvec_quaternions(rng.normal(0.0, 0.4, (n, 3)))
        pos = self.kin.positions(self.state(d, q))
        mg = limits.margins(self.model, pos)
        want = self._select(mg, self.index, n)
        pos_leg = self._function(d, q)
        joint = self._joint_function(d, q)
        k = len(JOINT_LIMITS)
        for packed in (True, False):
            self._packed = packed
            got = self._leg_margins(pos_leg)
            got_joint = self._leg_margins(joint)[:, :k]
            if (np.allclose(got, want, rtol=1e-9, atol=1e-9)
                    and np.allclose(got_joint, want[:, :k], rtol=1e-9, atol=1e-9)):
                return packed
        raise RuntimeError("the leg's position function disagrees with RobotKinematics.positions")

    def _inside(self, mg: dict[str, np.ndarray], slot: int) -> np.ndarray:
        """(rows,) every joint limit of the leg in ``slot`` holds (margins > 0)."""
        ok = None
        for name in JOINT_LIMITS:
            if name not in mg:
                continue
            w = _COLUMNS[name]
            part = mg[name][:, w * slot : w * slot + w].min(axis=1) > 0.0
            ok = part if ok is None else ok & part
        return ok

    def _select(self, mg: dict[str, np.ndarray], slot: int, n: int) -> np.ndarray:
        """(n, 7) smallest margin per group in the columns of leg ``slot``."""
        cols = []
        for name in LIMIT_QUANTITIES:
            w = _COLUMNS[name]
            if name not in mg:  # the (5.1) curve is optional
                cols.append(np.full(n, np.inf))
            else:
                cols.append(mg[name][:, w * slot : w * slot + w].min(axis=1))
        return np.column_stack(cols)

    # ------------------------------------------------------------------ states

    def state(self, d: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Full robot states (N, 21) of the foot poses (hip at the origin, level).

        This is the layout of :mod:`planner.kinematics.robot`, for the public kinematics path
        (:meth:`RobotKinematics.positions`, :func:`planner.kinematics.limits.check`).
        """
        d = np.atleast_2d(np.asarray(d, float))
        q = np.broadcast_to(np.asarray(q, float), (len(d), 4))
        x = np.zeros((len(d), 21))
        x[:, 6] = 1.0
        b = 1 + self.index
        o = 1 + (1 - self.index)
        x[:, 7 * b : 7 * b + 3] = self.leg.origin_in_hip + d
        x[:, 7 * b + 3 : 7 * b + 7] = q
        x[:, 7 * o : 7 * o + 3] = self.other_foot
        x[:, 7 * o + 6] = 1.0
        return x

    # ------------------------------------------------------------------ evaluation

    def _blocks(self, d: np.ndarray, q: np.ndarray, fn: Callable[[dict], np.ndarray],
                width: int, progress=None, function: BatchFunction | None = None) -> np.ndarray:
        function = function or self._function
        d = np.atleast_2d(np.asarray(d, float))
        q = np.asarray(q, float)
        n = len(d)
        out = np.empty((n, width)) if width > 1 else np.empty(n)
        for s in range(0, n, self.chunk):
            e = min(s + self.chunk, n)
            qs = q if q.ndim == 1 else q[s:e]
            out[s:e] = fn(function(np.ascontiguousarray(d[s:e]), qs))
            self.evaluations += e - s
            if progress is not None:
                progress.advance(e - s)
        return out

    def positions(self, d: np.ndarray, q: np.ndarray) -> dict[str, np.ndarray]:
        """Position quantities of this leg (the keys that
        :func:`planner.kinematics.limits.margins` reads, only this leg's columns); one block."""
        d = np.atleast_2d(np.asarray(d, float))
        self.evaluations += len(d)
        return self._function(np.ascontiguousarray(d), np.asarray(q, float))

    def _margins_rows(self, pos: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], int, int]:
        """``limits.margins`` of this leg's samples and the row split: samples ``[:h]`` are
        in this leg's columns, samples ``[h:]`` (if packed) in the other leg's."""
        n = len(pos["length"])
        if "singularity_indicator" not in pos:  # from the joint-limit function: not needed
            pos = dict(pos, singularity_indicator=np.zeros((n, 1)))
        if self._packed and n > 1:
            h = (n + 1) // 2
            first, second = {}, {}
            for k, v in pos.items():
                first[k] = v[:h]
                b = v[h:]
                if len(b) < h:
                    b = np.concatenate([b, v[-1:]])
                if k == "cardan_alpha":
                    b = b.copy()
                    b[:, [0, 5]] *= self._af_flip
                second[k] = b
            pair = (first, second) if self.index == 0 else (second, first)
            mg = limits.margins(self.model, {k: _columns(pair[0][k], pair[1][k]) for k in pos})
            return mg, h, n
        if self._other_columns is None:
            ref = self.kin.positions(self.state(np.array([[0.0, 0.0, -1.0]]), [0, 0, 0, 1.0]))
            o = 1 - self.index
            self._other_columns = {k: ref[k][:, _WIDTH[k] * o : _WIDTH[k] * (o + 1)] for k in _KEYS}
        other = {k: np.broadcast_to(v, (n, v.shape[1])) for k, v in self._other_columns.items()}
        pair = (pos, other) if self.index == 0 else (other, pos)
        return limits.margins(self.model, {k: _columns(pair[0][k], pair[1][k]) for k in pos}), n, n

    def _leg_margins(self, pos: dict[str, np.ndarray]) -> np.ndarray:
        mg, h, n = self._margins_rows(pos)
        rows = self._select(mg, self.index, h)
        if h == n:
            return rows
        return np.concatenate([rows, self._select(mg, 1 - self.index, h)[: n - h]])

    def _leg_inside(self, pos: dict[str, np.ndarray]) -> np.ndarray:
        mg, h, n = self._margins_rows(pos)
        ok = self._inside(mg, self.index)
        if h == n:
            return ok
        return np.concatenate([ok, self._inside(mg, 1 - self.index)[: n - h]])

    def limit_margins(self, d: np.ndarray, q: np.ndarray, progress=None) -> np.ndarray:
        """Smallest signed margin of each limit group of this leg, (N, 7) [m or rad].

        Columns follow :data:`LIMIT_QUANTITIES`; positive inside. The singularity column is
        ``I_s`` itself (bound 0, the physical singularity).
        """
        return self._blocks(d, q, self._leg_margins, len(LIMIT_QUANTITIES), progress)

    def feasible(self, d: np.ndarray, q: np.ndarray, progress=None) -> np.ndarray:
        """(N,) True where every joint limit of this leg holds (:data:`JOINT_LIMITS`:
        lengths, Cardan ranges and (5.1), Table 5.1 sections, flare angle)."""
        return self._blocks(d, q, self._leg_inside, 1, progress, self._joint_function).astype(bool)

    def feasible_for_all(self, d: np.ndarray, quaternions: np.ndarray, progress=None) -> np.ndarray:
        """(N,) True where the position ``d`` passes every joint limit at *every* orientation.

        Orientations are tried one after the other on the positions still standing, so a
        position that fails is not evaluated again (the loop is over orientations, each step
        vectorised over positions).
        """
        d = np.atleast_2d(np.asarray(d, float))
        alive = np.arange(len(d))
        for q in np.atleast_2d(quaternions):
            if len(alive) == 0:
                break
            ok = self.feasible(d[alive], q)
            if progress is not None:
                progress.advance(len(alive))
            alive = alive[ok]
        mask = np.zeros(len(d), bool)
        mask[alive] = True
        return mask

    def singularity_indicator(self, d: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(N,) screw singularity indicator ``I_s`` of this leg [m] (5.4.1), positive on the
        side of the nominal stance."""
        return self._blocks(d, q, lambda p: p["singularity_indicator"][:, 0], 1)

    def leg_jacobian(self, d: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(N, 6, 6) inverse Jacobian (5.5) of this leg: rows limbs A..F, columns ``[v;
        omega]`` of {Fi} relative to {H}, in {H}."""
        d = np.atleast_2d(np.asarray(d, float))
        out = np.empty((len(d), 6, 6))
        for s in range(0, len(d), self.chunk):
            e = min(s + self.chunk, len(d))
            qs = q if np.ndim(q) == 1 else q[s:e]
            out[s:e] = self.kin.leg_jacobian_in_hip(self.state(d[s:e], qs))[:, self.index]
        return out
