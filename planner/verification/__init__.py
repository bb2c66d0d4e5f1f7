"""Independent verification models (no code shared with :mod:`planner.kinematics` or
:mod:`planner.dynamics`).

- :mod:`planner.verification.pinocchio_model`: CENTAUROB as a Pinocchio tree with loop
  closures; closed-loop inverse dynamics, forward dynamics and ZMP.
- :mod:`planner.verification.urdf_export`: the tree as URDF plus a JSON list of the loops.
"""

from planner.verification.pinocchio_model import (
    PinocchioRobot,
    SupportSolution,
    TreeState,
    VerificationError,
    matrix_to_quat,
    nominal_pose,
    quat_to_matrix,
)

__all__ = [
    "PinocchioRobot",
    "SupportSolution",
    "TreeState",
    "VerificationError",
    "matrix_to_quat",
    "nominal_pose",
    "quat_to_matrix",
]
