"""An independent multibody model of CENTAUROB in Pinocchio, for checking the inverse dynamics.

This module shares no code with :mod:`planner.kinematics` or :mod:`planner.dynamics`: it reads
only the :class:`planner.model.RobotModel` and builds its own kinematic tree, its own inverse
kinematics of that tree and its own constrained inverse dynamics.

Model layout (see ``docs/verification.md``)
-------------------------------------------
- ``hip``, ``foot1``, ``foot2``: free-flyer joints from the world, bodies with the platform
  mass data. The joint frame is the platform frame ({H}, {F1}, {F2}).
- per limb ``<leg><limb>`` (e.g. ``1A``):

  - ``<name>_cardan``: composite joint RX(alpha) RY(beta) on the hip, placed at the Cardan
    centre with base rotation Rz(psi_j); the sleeve body hangs on it (sleeve frame, z = -e).
  - ``<name>_slide``: composite joint (prismatic along -z_sleeve, q = limb length L; then RZ,
    q = passive roll) on the sleeve; its child frame is the shaft frame (origin at the DCJ
    centre, axes [x_k, x_k x e, -e]) and carries *half* of the shaft's mass data.
- per double-Cardan joint ``<leg><BC|DE|FA>``:

  - ``<name>_dcj``: composite joint RY(gamma_y) RZ(gamma_z) on the foot at the DCJ centre with
    base frame D_k; its child is the massless DCJ cross, whose x axis is the common axis.
  - per shaft of the pair ``<limb>_dcj_x``: revolute RX(gamma_x) on the cross; its child frame
    is again the shaft frame and carries the *other half* of the shaft's mass data.
- loop closures: one CONTACT_6D (weld) per limb between the two shaft halves (72 rows).

Splitting each shaft into two welded halves keeps every leaf body massive, so the joint-space
inertia matrix is positive definite and ``pin.constraintDynamics`` (used for verification) can
factorise it; the dynamics are identical to one rigid shaft. The DCJ cross is massless (the
model file gives it no mass) but is never a leaf.

Mobility: per leg the tree has 6 x (2 + 2 + 1) + 3 x 2 = 36 internal coordinates and the welds
remove 6 x 6 = 36, so with the hip and foot poses given the leg is rigid (the 36 x 36 internal
constraint Jacobian is checked to be non-singular); the six limb lengths are the leg's six
degrees of freedom.

Motion convention (same as the main model)
------------------------------------------
``pose`` (21,) = hip p (3), q (4, [qx, qy, qz, qw]), foot 1 p, q, foot 2 p, q in the world.
``twist`` (18,) and ``accel`` (18,): per platform [v (3) velocity of the frame origin,
omega (3)] and [a (3) second derivative of the origin position, omega_dot (3)], world axes
(classical accelerations). Actuator force ``tau_j`` [N] is positive when it pushes the shaft
along +e (away from the hip), i.e. when it pushes the limb's two ends apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
import pinocchio as pin

from planner.errors import ErrorCode, PlannerError, SingularConfigurationError
from planner.model import DCJ_LIMBS, DCJ_NAMES, LIMB_DCJ, LIMB_NAMES, RobotModel
# the platform order of the pose / twist / accel blocks (names only: no planner code shared)
from planner.trajectory.platforms import PLATFORMS

__all__ = [
    "PinocchioRobot",
    "TreeState",
    "SupportSolution",
    "VerificationError",
    "nominal_pose",
    "quat_to_matrix",
    "matrix_to_quat",
]

_EZ = np.array([0.0, 0.0, 1.0])


# --------------------------------------------------------------------------------------
# small rotation helpers (own implementation, no shared code)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion ``[qx, qy, qz, qw]`` (scalar last)."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[qx, qy, qz, qw]`` (qw >= 0) of a rotation matrix (3, 3)."""
    quat = pin.Quaternion(np.asarray(r, dtype=float))
    out = np.array([quat.x, quat.y, quat.z, quat.w])
    return out if out[3] >= 0 else -out


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise SingularConfigurationError("zero-length vector in the tree inverse kinematics")
    return v / n


def nominal_pose(model: RobotModel, hip_height: float | None = None) -> np.ndarray:
    """The nominal stance (21,) computed from the model data alone.

    Hip level with its origin at (0, 0, ``hip_height``); each foot flat with its origin at
    height ``leg.sole_offset`` (sole on the ground) straight below the centroid of its six hip
    joints.

    Parameters
    ----------
    model
        Robot description.
    hip_height
        Height of the {H} origin [m]; ``model.nominal_hip_height`` when None.

    Returns
    -------
    np.ndarray
        Pose vector (21,) [m, unit quaternions].
    """
    h = model.nominal_hip_height if hip_height is None else float(hip_height)
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    parts = [np.array([0.0, 0.0, h]), ident]
    for leg in model.legs:
        c = leg.origin_in_hip
        parts += [np.array([c[0], c[1], leg.sole_offset]), ident]
    return np.concatenate(parts)


# --------------------------------------------------------------------------------------
# data classes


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
                placement = pin.SE3(_rz(leg.cardan_yaw[j]), leg.hip_joints_in_hip[j].astype(float))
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
        _check_depth_first(m)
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
                units[i] = e[li.limb] = _unit(d)
            axes = [_unit(np.cross(e[s], e[p])) for p, s in DCJ_LIMBS]
            for k in range(3):
                # DCJ cross: R_F D_k Ry(gy) Rz(gz) has x = common axis
                x_d = (r_f @ self.dcj_frames[leg_id][k]).T @ axes[k]
                gz = np.arcsin(np.clip(x_d[1], -1.0, 1.0))
                gy = np.arctan2(-x_d[2], x_d[0])
                jc = m.getJointId(f"{leg_id}{DCJ_NAMES[k]}_dcj")
                q[m.idx_qs[jc]:m.idx_qs[jc] + 2] = (gy, gz)
                r_cross = r_f @ self.dcj_frames[leg_id][k] @ _ry(gy) @ _rz(gz)
                for j in DCJ_LIMBS[k]:
                    li = self.limbs[rows[0] + j]
                    assert li.limb == j
                    r_sh = np.column_stack([axes[k], np.cross(axes[k], e[j]), -e[j]])
                    mm = r_cross.T @ r_sh
                    q[m.idx_qs[li.dcj_x]] = np.arctan2(mm[2, 1], mm[1, 1])
                    # Cardan and sleeve-shaft joint
                    ec = (r_h @ _rz(leg.cardan_yaw[j])).T @ e[j]  # = (-sin b, sin a cos b, -cos a cos b)
                    beta = np.arctan2(-ec[0], np.hypot(ec[1], ec[2]))
                    alpha = np.arctan2(ec[1], -ec[2])
                    iq = m.idx_qs[li.cardan]
                    q[iq:iq + 2] = (alpha, beta)
                    r_sl = r_h @ _rz(leg.cardan_yaw[j]) @ _rx(alpha) @ _ry(beta)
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


def _check_depth_first(m: pin.Model) -> None:
    """Assert that every joint's subtree occupies one contiguous block of v."""
    for i in range(1, m.njoints):
        sub = [j for j in range(1, m.njoints) if i in _ancestors(m, j)]
        idx = sorted(v for j in sub for v in range(m.idx_vs[j], m.idx_vs[j] + m.nvs[j]))
        assert idx == list(range(m.idx_vs[i], m.idx_vs[i] + len(idx))), "joints not depth first"


def _ancestors(m: pin.Model, j: int) -> set[int]:
    out = {j}
    while j > 0:
        j = m.parents[j]
        out.add(j)
    return out


def _dcj_base_frames(robot: RobotModel) -> dict[int, list[np.ndarray]]:
    """DCJ base frames D_k in each foot (z = foot z, x = horizontal projection of the common
    axis at the nominal stance), computed from the model data."""
    pose = nominal_pose(robot)
    p_h = pose[:3]
    out: dict[int, list[np.ndarray]] = {}
    for i, leg in enumerate(robot.legs):
        p_f = pose[7 + 7 * i:10 + 7 * i]
        e = [_unit(p_f + leg.foot_joints_in_foot[LIMB_DCJ[j]] - p_h - leg.hip_joints_in_hip[j]) for j in range(6)]
        frames = []
        for p, s in DCJ_LIMBS:
            x = np.cross(e[s], e[p])
            x = _unit(np.array([x[0], x[1], 0.0]))
            frames.append(np.column_stack([x, np.cross(_EZ, x), _EZ]))
        out[leg.id] = frames
    return out


# --------------------------------------------------------------------------------------
# public API


class PinocchioRobot:
    """Independent Pinocchio model of CENTAUROB for checking inverse dynamics and the ZMP.

    Parameters
    ----------
    model
        Validated robot description (:func:`planner.model.load`).
    rest_tol
        Largest |twist| / |accel| entry accepted for a platform that must be at rest
        [m/s, rad/s, m/s^2, rad/s^2].

    Attributes
    ----------
    model
        The robot description.
    pin_model
        The two-leg Pinocchio model (tree; the loop closures are in ``constraint_models``).
    constraint_models
        The 12 CONTACT_6D weld closures (``pin.StdVec_RigidConstraintModel``).
    limb_names
        ``["1A", ..., "1F", "2A", ..., "2F"]``, the order of the force vectors.
    """

    def __init__(self, model: RobotModel, rest_tol: float = 1e-9) -> None:
        self.model = model
        self.rest_tol = float(rest_tol)
        self.dcj_frames = _dcj_base_frames(model)
        self._full = LoopTree(model, (1, 2), self.dcj_frames)
        self._single: dict[int, LoopTree] = {}
        self.pin_model = self._full.model
        self.constraint_models = self._full.constraint_models
        self.limb_names = [li.name for li in self._full.limbs]

    # ---------------------------------------------------------------- inputs
    def _split(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray):
        pose = np.asarray(pose, dtype=float).reshape(-1)
        twist = np.asarray(twist, dtype=float).reshape(-1)
        accel = np.asarray(accel, dtype=float).reshape(-1)
        for arr, n, what in ((pose, 21, "pose"), (twist, 18, "twist"), (accel, 18, "accel")):
            if arr.shape != (n,):
                raise VerificationError(f"{what} must have shape ({n},), got {arr.shape}", field=what)
            if not np.all(np.isfinite(arr)):
                raise VerificationError(f"{what} must be finite", field=what)
        poses, twists, accels = {}, {}, {}
        for i, name in enumerate(PLATFORMS):
            quat = pose[7 * i + 3:7 * i + 7]
            if abs(np.linalg.norm(quat) - 1.0) > 1e-6:
                raise VerificationError(f"{name} quaternion is not a unit quaternion", field="pose")
            poses[name] = (pose[7 * i:7 * i + 3].copy(), quat_to_matrix(quat))
            twists[name] = twist[6 * i:6 * i + 6]
            accels[name] = accel[6 * i:6 * i + 6]
        return poses, twists, accels

    def _require_rest(self, name: str, twists: dict, accels: dict) -> None:
        worst = max(np.abs(twists[name]).max(), np.abs(accels[name]).max())
        if worst > self.rest_tol:
            raise VerificationError(
                f"{name} must be at rest (fixed), but |twist|, |accel| reach {worst:.3g}", field=name)

    def _tree(self, legs: tuple[int, ...]) -> LoopTree:
        if legs == (1, 2):
            return self._full
        if legs[0] not in self._single:
            self._single[legs[0]] = LoopTree(self.model, legs, self.dcj_frames)
        return self._single[legs[0]]

    def state(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray) -> TreeState:
        """Consistent tree state (q, v, a) of the two-leg model for a platform motion.

        Parameters
        ----------
        pose : (21,), twist : (18,), accel : (18,)
            Platform motion (module docstring convention).

        Returns
        -------
        TreeState
        """
        return self._full.state(*self._split(pose, twist, accel))

    # ---------------------------------------------------------------- single support
    def single_support(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray, stance: int) -> SupportSolution:
        """Full closed-loop inverse dynamics in single support on foot ``stance``.

        The stance foot is held by the ground (unknown wrench, must be at rest); hip and swing
        foot are free bodies moving as prescribed, driven only by the 12 actuators.

        Returns
        -------
        SupportSolution
            ``forces`` (12,) [N] in the order 1A..1F, 2A..2F; ``wrenches[f"foot{stance}"]``
            the ground wrench on the stance foot (world axes, moment about the foot origin).
        """
        if stance not in (1, 2):
            raise VerificationError(f"stance must be 1 or 2, got {stance!r}", field="stance")
        poses, twists, accels = self._split(pose, twist, accel)
        self._require_rest(f"foot{stance}", twists, accels)
        st = self._full.state(poses, twists, accels)
        return self._full.solve(st, [f"foot{stance}"])

    def actuator_forces(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray, stance: int) -> np.ndarray:
        """The 12 actuator forces [N] (1A..1F, 2A..2F) in single support on foot ``stance``.

        Parameters
        ----------
        pose : (21,), twist : (18,), accel : (18,)
            Platform motion; the stance foot's twist and accel must be zero.
        stance
            1 or 2.

        Returns
        -------
        np.ndarray (12,)
            Rigid-body actuator forces (no friction), positive pushing the limb ends apart.
        """
        return self.single_support(pose, twist, accel, stance).forces

    def swing_leg_forces_hip_fixed(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray,
                                   swing: int) -> np.ndarray:
        """Forces [N] (6,) of leg ``swing`` (A..F) with the hip as the fixed base.

        Uses a one-leg model (hip, the swing leg's 12 limb bodies, its foot); the hip must be
        at rest, the other foot's data are ignored. Equals the swing-leg part of
        :meth:`actuator_forces` whenever the hip is at rest.
        """
        if swing not in (1, 2):
            raise VerificationError(f"swing must be 1 or 2, got {swing!r}", field="swing")
        poses, twists, accels = self._split(pose, twist, accel)
        self._require_rest("hip", twists, accels)
        tree = self._tree((swing,))
        st = tree.state(poses, twists, accels)
        return tree.solve(st, ["hip"]).forces

    # ---------------------------------------------------------------- double support
    def _double_support_linear(self, pose, twist, accel):
        poses, twists, accels = self._split(pose, twist, accel)
        self._require_rest("foot1", twists, accels)
        self._require_rest("foot2", twists, accels)
        tree = self._full
        st = tree.state(poses, twists, accels)
        k = tree.support_matrix(st, ["hip", "foot1", "foot2"], actuated=False)  # square (nv, nv)
        s_act = np.zeros((tree.model.nv, 12))
        s_act[tree.v_act, np.arange(12)] = 1.0
        y = np.linalg.solve(k, np.column_stack([tree.rnea(st), s_act]))
        # hip wrench needed = E_h K^-1 (rnea - S^T tau) = w0 + G tau  (LOCAL), then world
        iq = tree.model.idx_qs[tree.platform_joint["hip"]]
        r = quat_to_matrix(st.q[iq + 3:iq + 7])
        rot = np.kron(np.eye(2), r)
        w0 = rot @ y[:6, 0]
        g = -rot @ y[:6, 1:]
        return w0, g, st

    def double_support_residual(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray,
                                forces: np.ndarray) -> np.ndarray:
        """Residual of the hip's dynamics for given actuator forces in double support.

        Both feet are held by the ground (at rest), the hip moves as prescribed.

        Parameters
        ----------
        forces
            The 12 actuator forces [N] (1A..1F, 2A..2F).

        Returns
        -------
        np.ndarray (6,)
            The extra external wrench [force N (3), moment about the hip origin N m (3)],
            world axes, that the hip would need for the prescribed motion: zero iff the forces
            are dynamically consistent.
        """
        forces = np.asarray(forces, dtype=float).reshape(-1)
        if forces.shape != (12,):
            raise VerificationError(f"forces must have shape (12,), got {forces.shape}", field="forces")
        w0, g, _ = self._double_support_linear(pose, twist, accel)
        return w0 + g @ forces

    def double_support_basis(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All consistent actuator forces in double support: ``tau = tau_p + N z``.

        Returns
        -------
        tau_p : np.ndarray (12,)
            The least-norm consistent forces [N].
        basis : np.ndarray (12, 6)
            Orthonormal basis of the forces that leave the hip's dynamics unchanged (internal
            forces between the two legs through the ground) [-].
        """
        w0, g, _ = self._double_support_linear(pose, twist, accel)
        u, s, vt = np.linalg.svd(g)
        if s[-1] < 1e-9 * s[0]:
            raise SingularConfigurationError("double-support force map is rank deficient here")
        tau_p = -np.linalg.pinv(g) @ w0
        return tau_p, vt[6:].T.copy()

    # ---------------------------------------------------------------- ZMP
    def zmp(self, pose: np.ndarray, twist: np.ndarray, accel: np.ndarray, stance: int) -> np.ndarray:
        """The whole robot's ZMP [m] (2,) on the stance foot's sole plane, world x-y.

        From the total momentum rate of all 27 bodies (``computeCentroidalMomentumTimeVariation``
        with the consistent (q, v, a)): the point of the stance sole's plane (through the point
        ``sole_offset`` below the foot origin along the foot's z axis, normal to that axis)
        about which the gravity-plus-inertia wrench has no moment along the plane; on a level
        foot the plane z = foot z - sole_offset and no horizontal moment.
        """
        if stance not in (1, 2):
            raise VerificationError(f"stance must be 1 or 2, got {stance!r}", field="stance")
        poses, twists, accels = self._split(pose, twist, accel)
        self._require_rest(f"foot{stance}", twists, accels)
        st = self._full.state(poses, twists, accels)
        p_f, r_f = poses[f"foot{stance}"]
        normal = r_f[:, 2]
        if abs(normal[0]) <= 1e-12 and abs(normal[1]) <= 1e-12:
            return self.zmp_of_state(st, p_f[2] - self.model.leg(stance).sole_offset)
        return self.zmp_on_plane(st, p_f - self.model.leg(stance).sole_offset * normal, normal)

    def zmp_on_plane(self, state: TreeState, point: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """World x-y (2,) of the point of the plane through ``point`` with unit ``normal``
        about which the ground reaction of a consistent state has no moment along the plane."""
        m, d = self._full.model, self._full.data
        dhg = pin.computeCentroidalMomentumTimeVariation(m, d, state.q, state.v, state.a)
        com = d.com[0].copy()
        f = dhg.linear - pin.computeTotalMass(m) * m.gravity.linear  # total ground reaction
        m0 = dhg.angular + np.cross(com - point, f)  # its moment about ``point``
        fn = float(f @ normal)
        if fn <= 0:
            raise SingularConfigurationError("normal ground reaction is not positive: no ZMP")
        # two axes of the plane (any pair spanning it gives the same point)
        t1 = np.cross([0.0, 1.0, 0.0], normal) if abs(normal[1]) < 0.9 else np.cross(normal, [1.0, 0.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(normal, t1)
        # about point + a t1 + b t2 the moment is m0 - (a t1 + b t2) x f, whose t1 and t2
        # parts are t1 . m0 - b f.n and t2 . m0 + a f.n: both vanish for
        a, b = -(t2 @ m0) / fn, (t1 @ m0) / fn
        return (point + a * t1 + b * t2)[:2]

    def zmp_of_state(self, state: TreeState, z0: float) -> np.ndarray:
        """ZMP (2,) on the plane z = ``z0`` of a consistent state of the two-leg model."""
        m, d = self._full.model, self._full.data
        dhg = pin.computeCentroidalMomentumTimeVariation(m, d, state.q, state.v, state.a)
        com = d.com[0].copy()
        mass = pin.computeTotalMass(m)
        f = dhg.linear - mass * m.gravity.linear  # total ground reaction
        n = dhg.angular  # moment about the CoM
        h = com[2] - z0
        if f[2] <= 0:
            raise SingularConfigurationError("vertical ground reaction is not positive: no ZMP")
        return np.array([com[0] - (h * f[0] + n[1]) / f[2], com[1] - (h * f[1] - n[0]) / f[2]])

    def center_of_mass(self, pose: np.ndarray) -> np.ndarray:
        """Centre of mass [m] (3,) of all 27 bodies at ``pose`` (21,)."""
        st = self.state(pose, np.zeros(18), np.zeros(18))
        return pin.centerOfMass(self._full.model, self._full.data, st.q).copy()

    # ---------------------------------------------------------------- forward dynamics
    def forward_dynamics(self, pose: np.ndarray, twist: np.ndarray, forces: np.ndarray,
                         grounded: Sequence[str]) -> np.ndarray:
        """Platform accelerations (18,) produced by given actuator forces (verification).

        ``pin.constraintDynamics`` on the two-leg model with Pinocchio's own weld constraints,
        the platforms in ``grounded`` welded to the world (at rest), the others free.

        Parameters
        ----------
        pose : (21,), twist : (18,)
            Platform state; grounded platforms must be at rest.
        forces
            12 actuator forces [N].
        grounded
            Subset of ``("hip", "foot1", "foot2")``.

        Returns
        -------
        np.ndarray (18,)
            Classical accelerations [a (3), omega_dot (3)] per platform, world axes.
        """
        poses, twists, _ = self._split(pose, twist, np.zeros(18))
        for name in grounded:
            if name not in PLATFORMS:
                raise VerificationError(f"unknown platform {name!r}", field="grounded")
            self._require_rest(name, twists, {name: np.zeros(6)})
        tree = self._full
        st = tree.state(poses, twists, {n: np.zeros(6) for n in PLATFORMS})
        ddq = tree.forward(st, np.asarray(forces, float), list(grounded))
        out = np.zeros(18)
        for i, name in enumerate(PLATFORMS):
            r = poses[name][1]
            v_b, w_b = st.v[tree.v_platform[name]][:3], st.v[tree.v_platform[name]][3:]
            a_b = ddq[tree.v_platform[name]]
            out[6 * i:6 * i + 3] = r @ (a_b[:3] + np.cross(w_b, v_b))
            out[6 * i + 3:6 * i + 6] = r @ a_b[3:]
        return out

    # ---------------------------------------------------------------- export
    def export_urdf(self, path: str, legs: tuple[int, ...] = (1, 2)) -> tuple[str, str]:
        """Write the tree as URDF plus a JSON sidecar listing the loop closures.

        See :func:`planner.verification.urdf_export.export_urdf`.
        """
        from planner.verification.urdf_export import export_urdf

        return export_urdf(self._tree(tuple(legs)), path)
