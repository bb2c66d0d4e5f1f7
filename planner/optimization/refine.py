"""The step planner's re-solve rule: what a failed dense check tightens in the OCP.

The optimizer imposes its limits at the knots (and, by option, at the interval midpoints); the
dense check (:mod:`planner.checks`) finds what the cubics between them break. :func:`tighten`
answers a failed check by imposing every kinematic row at the midpoints first, then by each
constraint family's own rule for its own limits
(:meth:`planner.optimization.families.Family.tighten`).
"""

from __future__ import annotations

from planner.model import RobotModel
from planner.optimization.families import families
from planner.optimization.families.jerk import JERK_LIMITS
from planner.optimization.families.kinematics import JOINT_ANGLE_LIMITS, RATE_LIMITS
from planner.optimization.transcription import KINEMATIC_GROUPS, OcpOptions, midpoint_imposes
from planner.trajectory.verification import Verification

__all__ = ["tighten", "SLOWER_LIMITS"]

#: limits a motion whose timing is the planner's to choose answers by slowing down as well
#: (less of the rates and the jerk; on the stance sole, less of the inertial yaw moment, which
#: the OCP bounds at its knots only)
SLOWER_LIMITS = RATE_LIMITS | JERK_LIMITS | {"yaw_torque"}


def tighten(opt: OcpOptions, ver: Verification, model: RobotModel) -> bool:
    """Tighten, in place, the OCP margins of the limits the dense check ``ver`` found violated
    (its typed records' :attr:`~planner.trajectory.verification.Verification.limits`), each
    constraint family its own; False if none of them has a margin to tighten."""
    limits = ver.limits
    groups = {"joint_limits" if lim in JOINT_ANGLE_LIMITS else lim for lim in limits} & set(KINEMATIC_GROUPS)
    if any(not midpoint_imposes(opt.midpoints, g) for g in groups):
        # a limit the OCP imposed at the knots only failed between them: impose every
        # kinematic limit at the midpoints too before tightening any margin
        opt.midpoints = "all"
        return True
    return any([family.tighten(opt, model, limits) for family in families()])  # (every family's, no short cut)
