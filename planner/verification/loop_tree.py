"""The kinematic tree of the independent Pinocchio model, closed by its loop welds.

:class:`LoopTree` builds one Pinocchio model of the hip, the feet and the chosen legs
(Cardan joints, sleeves, shafts in two welded halves, double-Cardan crosses; the layout is
in :mod:`planner.verification.pinocchio_model`), solves its loop closures for a configuration,
and gives the constrained inverse and forward dynamics of a state. It shares no code with
:mod:`planner.kinematics` or :mod:`planner.dynamics`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
import pinocchio as pin

from planner.errors import ErrorCode, PlannerError, SingularConfigurationError
from planner.model import DCJ_LIMBS, DCJ_NAMES, LIMB_DCJ, LIMB_NAMES, RobotModel
from planner.verification.pinocchio_geometry import (EZ, matrix_to_quat, nominal_pose, quat_to_matrix, rot_x, rot_y,
                                                     rot_z, unit)

__all__ = ["LimbIndex", "TreeState", "SupportSolution", "VerificationError", "LoopTree", "check_depth_first",
           "ancestors", "dcj_base_frames"]


@dataclass(frozen=True)
class LimbIndex:
    """Where one limb lives in the Pinocchio model.

    Attributes
    ----------
    leg, limb
        Leg id (1, 2) and limb index (0..5 for A..F).
    name
        ``"1A"`` etc.
    dcj
        Index of the limb's DCJ (0 BC, 1 DE, 2 FA).
    cardan, slide, dcj_x
        Pinocchio joint ids of the Cardan joint, the sleeve-shaft (prismatic + roll) joint and
        the shaft's revolute on the DCJ cross.
    v_slide
        Index in v of the prismatic coordinate (the actuated one).
    """

    leg: int
    limb: int
    name: str
    dcj: int
    cardan: int
    slide: int
    dcj_x: int
    v_slide: int


@dataclass
class TreeState:
    """A configuration, velocity and acceleration of the tree consistent with the loops.

    Attributes
    ----------
    q, v, a
        Pinocchio configuration (nq,), velocity (nv,), acceleration (nv,) (spatial, joint
        space; free-flyer blocks in the platform's LOCAL frame).
    lengths
        Limb lengths [m], (n_limbs,), in the tree's limb order.
    units
        Limb unit vectors e (hip to foot) in the world, (n_limbs, 3).
    length_rates
        dL/dt [m/s] (n_limbs,), read from v (the prismatic coordinates).
    loop_error
        Largest weld error after the inverse kinematics [m or rad].
    """

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    lengths: np.ndarray
    units: np.ndarray
    length_rates: np.ndarray
    loop_error: float


@dataclass
class SupportSolution:
    """Closed-loop inverse dynamics result.

    Attributes
    ----------
    forces
        Actuator forces [N] of the actuated limbs (12,) or (6,).
    wrenches
        For each supported (externally held) platform name, the wrench the support applies to
        it: [force (3) N, moment about the platform origin (3) N m], world axes.
    constraint_forces
        Loop-closure multipliers (Pinocchio joint-space convention), (72,) or (36,).
    residual
        ``|A x - rnea| / (1 + |rnea|)`` of the least-squares solve [-].
    state
        The consistent tree state used.
    """

    forces: np.ndarray
    wrenches: dict[str, np.ndarray]
    constraint_forces: np.ndarray
    residual: float
    state: TreeState


class VerificationError(PlannerError, ValueError):
    """Bad input to the verification model (shape, non-rest support, inconsistency)."""

    code = ErrorCode.INVALID_REQUEST


# --------------------------------------------------------------------------------------
# the tree


class LoopTree:
    """One Pinocchio model: the hip, the chosen legs and their loop closures."""

    def __init__(self, robot: RobotModel, legs: Sequence[int], dcj_frames: dict[int, list[np.ndarray]],
                 shaft_split: float = 0.5) -> None:
        self.robot = robot
        self.legs = tuple(legs)
        m = pin.Model()
        m.name = robot.name + ("" if len(self.legs) == 2 else f"_leg{self.legs[0]}")
        m.gravity = pin.Motion(np.array([0.0, 0.0, -robot.gravity, 0.0, 0.0, 0.0]))
        self.platform_joint: dict[str, int] = {}
        self.urdf: list[dict] = []  # joint records for the URDF exporter

        def body_inertia(body, scale: float = 1.0) -> pin.Inertia:
            return pin.Inertia(body.mass * scale, np.asarray(body.com, float), np.asarray(body.inertia) * scale)

        def add(parent: int, joint: pin.JointModel, placement: pin.SE3, name: str,
                inertia: pin.Inertia, subjoints: list[tuple[str, str, np.ndarray]], parent_link: str,
                link: str) -> int:
            jid = m.addJoint(parent, joint, placement, name)
            m.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
            fj = m.addJointFrame(jid)
            m.addBodyFrame(link, jid, pin.SE3.Identity(), fj)
            self.urdf.append(dict(name=name, parent=parent_link, child=link, placement=placement,
                                  inertia=inertia, subjoints=subjoints))
            return jid

        jh = add(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "hip", body_inertia(robot.hip),
                 [("hip", "floating", np.zeros(3))], "world", "hip")
        self.platform_joint["hip"] = jh
        self.dcj_frames = dcj_frames
        # Joints are added depth first (every subtree contiguous in q and v), which several
        # Pinocchio algorithms (crba, the constraint Cholesky) assume: the hip, then all limb
        # chains hanging from it, then each foot with its DCJs.
        cardan: dict[tuple[int, int], int] = {}
        slide: dict[tuple[int, int], int] = {}
        for leg_id in self.legs:
            leg = robot.leg(leg_id)
            for j in range(6):
                lname = f"{leg_id}{LIMB_NAMES[j]}"
                comp = pin.JointModelComposite(pin.JointModelRX())
                comp.addJoint(pin.JointModelRY())
                placement = pin.SE3(rot_z(leg.cardan_yaw[j]), leg.hip_joints_in_hip[j].astype(float))
                cardan[leg_id, j] = add(
                    jh, comp, placement, f"{lname}_cardan", body_inertia(robot.sleeve),
                    [(f"{lname}_cardan_x", "revolute", np.array([1.0, 0, 0])),
                     (f"{lname}_cardan_y", "revolute", np.array([0.0, 1, 0]))], "hip", f"{lname}_sleeve")
                comp = pin.JointModelComposite(pin.JointModelPrismaticUnaligned(np.array([0.0, 0.0, -1.0])))
                comp.addJoint(pin.JointModelRZ())
                slide[leg_id, j] = add(
                    cardan[leg_id, j], comp, pin.SE3.Identity(), f"{lname}_slide",
                    body_inertia(robot.shaft, shaft_split),
                    [(f"{lname}_slide", "prismatic", np.array([0.0, 0, -1])),
                     (f"{lname}_roll", "revolute", np.array([0.0, 0, 1]))], f"{lname}_sleeve", f"{lname}_shaft_a")
        dcj_x: dict[tuple[int, int], int] = {}
        for leg_id in self.legs:
            leg = robot.leg(leg_id)
            foot_name = f"foot{leg_id}"
            jf = add(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), foot_name, body_inertia(leg.foot),
                     [(foot_name, "floating", np.zeros(3))], "world", foot_name)
            self.platform_joint[foot_name] = jf
            for k, kname in enumerate(DCJ_NAMES):
                jname = f"{leg_id}{kname}_dcj"
                comp = pin.JointModelComposite(pin.JointModelRY())
                comp.addJoint(pin.JointModelRZ())
                placement = pin.SE3(dcj_frames[leg_id][k], leg.foot_joints_in_foot[k].astype(float))
                jc = add(jf, comp, placement, jname, pin.Inertia.Zero(),
                         [(jname + "_y", "revolute", np.array([0.0, 1, 0])),
                          (jname + "_z", "revolute", np.array([0.0, 0, 1]))], foot_name, f"{leg_id}{kname}_cross")
                for j in DCJ_LIMBS[k]:
                    lname = f"{leg_id}{LIMB_NAMES[j]}"
                    dcj_x[leg_id, j] = add(
                        jc, pin.JointModelRX(), pin.SE3.Identity(), f"{lname}_dcj_x",
                        body_inertia(robot.shaft, 1.0 - shaft_split),
                        [(f"{lname}_dcj_x", "revolute", np.array([1.0, 0, 0]))],
                        f"{leg_id}{kname}_cross", f"{lname}_shaft_b")
        limbs = [LimbIndex(leg_id, j, f"{leg_id}{LIMB_NAMES[j]}", LIMB_DCJ[j], cardan[leg_id, j],
                           slide[leg_id, j], dcj_x[leg_id, j], 0)
                 for leg_id in self.legs for j in range(6)]
        loops = [(li.slide, li.dcj_x) for li in limbs]
        check_depth_first(m)
        self.model = m
        self.data = m.createData()
        self.limbs = [
            LimbIndex(li.leg, li.limb, li.name, li.dcj, li.cardan, li.slide, li.dcj_x, m.idx_vs[li.slide])
            for li in limbs
        ]
        self.loops = loops
        self.n_loop_rows = 6 * len(loops)
        # v indices of the platforms (prescribed) and of the internal coordinates
        self.v_platform = {n: np.arange(m.idx_vs[j], m.idx_vs[j] + 6) for n, j in self.platform_joint.items()}
        plat = np.concatenate(list(self.v_platform.values()))
        self.v_plat_all = np.sort(plat)
        self.v_internal = np.setdiff1d(np.arange(m.nv), self.v_plat_all)
        self.v_act = np.array([li.v_slide for li in self.limbs])
        self.constraint_models = pin.StdVec_RigidConstraintModel()
        for j1, j2 in loops:
            self.constraint_models.append(
                pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, m, j1, pin.SE3.Identity(), j2,
                                         pin.SE3.Identity(), pin.ReferenceFrame.LOCAL))

    # ---------------------------------------------------------------- configuration
    def configuration(self, poses: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tree configuration from platform poses by the tree's own inverse kinematics.

        Parameters
        ----------
        poses
            Platform name -> (position (3,), rotation (3, 3)) in the world.

        Returns
        -------
        q : np.ndarray (nq,)
        lengths : np.ndarray (n_limbs,) [m]
        units : np.ndarray (n_limbs, 3) unit vectors hip -> foot, world
        """
        m = self.model
        q = pin.neutral(m)
        for name, jid in self.platform_joint.items():
            p, r = poses[name]
            iq = m.idx_qs[jid]
            q[iq:iq + 3] = p
            q[iq + 3:iq + 7] = matrix_to_quat(r)
        p_h, r_h = poses["hip"]
        lengths = np.zeros(len(self.limbs))
        units = np.zeros((len(self.limbs), 3))
        for leg_id in self.legs:
            leg = self.robot.leg(leg_id)
            p_f, r_f = poses[f"foot{leg_id}"]
            rows = [i for i, li in enumerate(self.limbs) if li.leg == leg_id]
            e = {}
            for i in rows:
                li = self.limbs[i]
                h = p_h + r_h @ leg.hip_joints_in_hip[li.limb]
                f = p_f + r_f @ leg.foot_joints_in_foot[li.dcj]
                d = f - h
                lengths[i] = np.linalg.norm(d)
                units[i] = e[li.limb] = unit(d)
            axes = [unit(np.cross(e[s], e[p])) for p, s in DCJ_LIMBS]
            for k in range(3):
                # DCJ cross: R_F D_k Ry(gy) Rz(gz) has x = common axis
                x_d = (r_f @ self.dcj_frames[leg_id][k]).T @ axes[k]
                gz = np.arcsin(np.clip(x_d[1], -1.0, 1.0))
                gy = np.arctan2(-x_d[2], x_d[0])
                jc = m.getJointId(f"{leg_id}{DCJ_NAMES[k]}_dcj")
                q[m.idx_qs[jc]:m.idx_qs[jc] + 2] = (gy, gz)
                r_cross = r_f @ self.dcj_frames[leg_id][k] @ rot_y(gy) @ rot_z(gz)
                for j in DCJ_LIMBS[k]:
                    li = self.limbs[rows[0] + j]
                    assert li.limb == j
                    r_sh = np.column_stack([axes[k], np.cross(axes[k], e[j]), -e[j]])
                    mm = r_cross.T @ r_sh
                    q[m.idx_qs[li.dcj_x]] = np.arctan2(mm[2, 1], mm[1, 1])
                    # Cardan and sleeve-shaft joint
                    ec = (r_h @ rot_z(leg.cardan_yaw[j])).T @ e[j]  # = (-sin b, sin a cos b, -cos a cos b)
                    beta = np.arctan2(-ec[0], np.hypot(ec[1], ec[2]))
                    alpha = np.arctan2(ec[1], -ec[2])
                    iq = m.idx_qs[li.cardan]
                    q[iq:iq + 2] = (alpha, beta)
                    r_sl = r_h @ rot_z(leg.cardan_yaw[j]) @ rot_x(alpha) @ rot_y(beta)
                    rr = r_sl.T @ r_sh
                    iq = m.idx_qs[li.slide]
                    q[iq:iq + 2] = (lengths[rows[0] + j], np.arctan2(rr[1, 0], rr[0, 0]))
        return q, lengths, units

    # ---------------------------------------------------------------- loop closures
    def loop_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Weld Jacobian (6 n_loops, nv): relative twist of the two shaft halves, LOCAL frame."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        rows = [pin.getJointJacobian(m, d, j1, pin.ReferenceFrame.LOCAL)
                - pin.getJointJacobian(m, d, j2, pin.ReferenceFrame.LOCAL) for j1, j2 in self.loops]
        return np.vstack(rows)

    def loop_error(self, q: np.ndarray) -> float:
        """Largest weld error |log6(oM1^-1 oM2)| over the loops [m / rad]."""
        pin.forwardKinematics(self.model, self.data, q)
        return max(
            float(np.abs(pin.log6(self.data.oMi[j1].actInv(self.data.oMi[j2])).vector).max())
            for j1, j2 in self.loops
        )

    def loop_drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Relative spatial acceleration of the welds with zero joint acceleration (6 n_loops,).

        With the loops closed and v consistent (zero relative twist) the two weld frames
        coincide and the derivative of the adjoint vanishes, so the relative acceleration is
        ``a1 - a2`` in the common LOCAL frame.
        """
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q, v, np.zeros(m.nv))
        return np.concatenate([(d.a[j1] - d.a[j2]).vector for j1, j2 in self.loops])

    def state(self, poses: dict, twists: dict[str, np.ndarray], accels: dict[str, np.ndarray],
              cond_max: float = 1e10) -> TreeState:
        """Consistent (q, v, a) from the platform motion (world twists, classical accels)."""
        m = self.model
        q, lengths, units = self.configuration(poses)
        err = self.loop_error(q)
        if err > 1e-9:
            raise SingularConfigurationError(f"tree inverse kinematics left a weld error of {err:.2e}")
        jc = self.loop_jacobian(q)
        j_int = jc[:, self.v_internal]
        if np.linalg.cond(j_int) > cond_max:
            raise SingularConfigurationError("the internal loop-closure Jacobian is singular here")
        v = np.zeros(m.nv)
        a = np.zeros(m.nv)
        for name, idx in self.v_platform.items():
            r = poses[name][1]
            tw = np.asarray(twists[name], float)
            acc = np.asarray(accels[name], float)
            v_b, w_b = r.T @ tw[:3], r.T @ tw[3:]
            v[idx] = np.concatenate([v_b, w_b])
            # spatial (body) acceleration = d/dt of the body twist
            a[idx] = np.concatenate([r.T @ acc[:3] - np.cross(w_b, v_b), r.T @ acc[3:]])
        v[self.v_internal] = np.linalg.solve(j_int, -jc[:, self.v_plat_all] @ v[self.v_plat_all])
        gamma = self.loop_drift(q, v)
        a[self.v_internal] = np.linalg.solve(j_int, -jc[:, self.v_plat_all] @ a[self.v_plat_all] - gamma)
        return TreeState(q=q, v=v, a=a, lengths=lengths, units=units,
                         length_rates=v[self.v_act].copy(), loop_error=err)

    # ---------------------------------------------------------------- inverse dynamics
    def support_matrix(self, state: TreeState, supported: Iterable[str], actuated: bool = True) -> np.ndarray:
        """Columns [S_act^T | S_sup^T | J_c^T] of the closed-loop inverse dynamics, (nv, n)."""
        nv = self.model.nv
        cols = []
        if actuated:
            s = np.zeros((nv, len(self.v_act)))
            s[self.v_act, np.arange(len(self.v_act))] = 1.0
            cols.append(s)
        for name in supported:
            s = np.zeros((nv, 6))
            s[self.v_platform[name], np.arange(6)] = 1.0
            cols.append(s)
        cols.append(self.loop_jacobian(state.q).T)
        return np.hstack(cols)

    def rnea(self, state: TreeState) -> np.ndarray:
        """Open-tree joint forces rnea(q, v, a) (nv,) with gravity."""
        return pin.rnea(self.model, self.data, state.q, state.v, state.a).copy()

    def local_wrench_to_world(self, state: TreeState, name: str, w: np.ndarray) -> np.ndarray:
        """Free-flyer generalized force (LOCAL wrench at origin) -> [f, n] world axes."""
        iq = self.model.idx_qs[self.platform_joint[name]]
        r = quat_to_matrix(state.q[iq + 3:iq + 7])
        return np.concatenate([r @ w[:3], r @ w[3:]])

    def solve(self, state: TreeState, supported: Sequence[str]) -> SupportSolution:
        """Solve ``[S_act^T S_sup^T J_c^T] x = rnea`` (unique) and check the residual."""
        a_mat = self.support_matrix(state, supported)
        b = self.rnea(state)
        if np.linalg.matrix_rank(a_mat) < a_mat.shape[1]:
            raise SingularConfigurationError("closed-loop inverse dynamics is not unique here")
        x, *_ = np.linalg.lstsq(a_mat, b, rcond=None)
        res = float(np.linalg.norm(a_mat @ x - b) / (1.0 + np.linalg.norm(b)))
        if res > 1e-8:
            raise SingularConfigurationError(f"closed-loop inverse dynamics residual {res:.1e}")
        n_act = len(self.v_act)
        wrenches = {}
        for i, name in enumerate(supported):
            wrenches[name] = self.local_wrench_to_world(state, name, x[n_act + 6 * i:n_act + 6 * i + 6])
        return SupportSolution(forces=x[:n_act].copy(), wrenches=wrenches,
                               constraint_forces=x[n_act + 6 * len(supported):].copy(), residual=res, state=state)

    # ---------------------------------------------------------------- forward dynamics
    def forward(self, state: TreeState, forces: np.ndarray, grounded: Sequence[str],
                accuracy: float = 1e-12, mu: float = 1e-9, max_iter: int = 200) -> np.ndarray:
        """``pin.constraintDynamics`` with Pinocchio's own CONTACT_6D welds plus a CONTACT_6D
        between the world and each grounded platform; returns ddq (nv,)."""
        m = self.model
        cms = pin.StdVec_RigidConstraintModel()
        for cm in self.constraint_models:
            cms.append(cm)
        pin.forwardKinematics(m, self.data, state.q)
        for name in grounded:
            jid = self.platform_joint[name]
            cms.append(pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, m, 0, self.data.oMi[jid].copy(), jid,
                                                pin.SE3.Identity(), pin.ReferenceFrame.LOCAL))
        cds = pin.StdVec_RigidConstraintData()
        for cm in cms:
            cds.append(cm.createData())
        data = m.createData()
        pin.initConstraintDynamics(m, data, cms, cds)
        tau = np.zeros(m.nv)
        tau[self.v_act] = forces
        prox = pin.ProximalSettings(accuracy, mu, max_iter)
        return pin.constraintDynamics(m, data, state.q, state.v, tau, cms, cds, prox).copy()


def check_depth_first(m: pin.Model) -> None:
    """Assert that every joint's subtree occupies one contiguous block of v."""
    for i in range(1, m.njoints):
        sub = [j for j in range(1, m.njoints) if i in ancestors(m, j)]
        idx = sorted(v for j in sub for v in range(m.idx_vs[j], m.idx_vs[j] + m.nvs[j]))
        assert idx == list(range(m.idx_vs[i], m.idx_vs[i] + len(idx))), "joints not depth first"


def ancestors(m: pin.Model, j: int) -> set[int]:
    out = {j}
    while j > 0:
        j = m.parents[j]
        out.add(j)
    return out


def dcj_base_frames(robot: RobotModel) -> dict[int, list[np.ndarray]]:
    """DCJ base frames D_k in each foot (z = foot z, x = horizontal projection of the common
    axis at the nominal stance), computed from the model data."""
    pose = nominal_pose(robot)
    p_h = pose[:3]
    out: dict[int, list[np.ndarray]] = {}
    for i, leg in enumerate(robot.legs):
        p_f = pose[7 + 7 * i:10 + 7 * i]
        e = [unit(p_f + leg.foot_joints_in_foot[LIMB_DCJ[j]] - p_h - leg.hip_joints_in_hip[j]) for j in range(6)]
        frames = []
        for p, s in DCJ_LIMBS:
            x = np.cross(e[s], e[p])
            x = unit(np.array([x[0], x[1], 0.0]))
            frames.append(np.column_stack([x, np.cross(EZ, x), EZ]))
        out[leg.id] = frames
    return out
