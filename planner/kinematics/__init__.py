"""Kinematics of CENTAUROB (Ch. 4-5 of the source).

- :mod:`~planner.kinematics.symbolic`: the one symbolic model (CasADi) of every body;
- :mod:`~planner.kinematics.robot`: batched numeric functions generated from it
  (:class:`RobotKinematics`);
- :mod:`~planner.kinematics.limits`: joint-range checks, margins and smooth constraints;
- :mod:`~planner.kinematics.measures`: condition number, velocity ellipsoids, GCI;
- :mod:`~planner.kinematics.forward`: forward kinematics of a 6-3 leg (:func:`forward_all`).
"""

from planner.kinematics.robot import ACTUATOR_NAMES, BODY_NAMES, RobotKinematics, nominal_pose

__all__ = ["RobotKinematics", "nominal_pose", "ACTUATOR_NAMES", "BODY_NAMES", "forward_all", "track"]


def __getattr__(name: str):
    if name in ("forward_all", "track"):
        from planner.kinematics import forward

        return getattr(forward, name)
    raise AttributeError(name)
