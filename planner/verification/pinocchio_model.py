"""An independent multibody model of CENTAUROB in Pinocchio, for checking the inverse dynamics.

This module shares no code with :mod:`planner.kinematics` or :mod:`planner.dynamics`: it reads
only the :class:`planner.model.RobotModel` and builds its own kinematic tree
(:mod:`planner.verification.loop_tree`), its own inverse kinematics of that tree and its own
constrained inverse dynamics; its rotations are its own too
(:mod:`planner.verification.pinocchio_geometry`).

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

from typing import Sequence

import numpy as np
import pinocchio as pin

from planner.errors import SingularConfigurationError
from planner.model import RobotModel
# the platform order of the pose / twist / accel blocks (names only: no planner code shared)
from planner.trajectory.platforms import PLATFORMS
from planner.verification.loop_tree import LoopTree, SupportSolution, TreeState, VerificationError, dcj_base_frames
from planner.verification.pinocchio_geometry import matrix_to_quat, nominal_pose, quat_to_matrix

__all__ = [
    "PinocchioRobot",
    "TreeState",
    "SupportSolution",
    "VerificationError",
    "nominal_pose",
    "quat_to_matrix",
    "matrix_to_quat",
]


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
        self.dcj_frames = dcj_base_frames(model)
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
