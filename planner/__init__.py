"""CENTAUROB motion planner: model, kinematics, dynamics, stability, optimization, timing.

Subpackages and modules, one job each:

- :mod:`planner.model`: the robot description file and its validation;
- :mod:`planner.kinematics`: the symbolic kinematics of the whole robot (CasADi), its
  batched numeric evaluation, joint limits, kinematic measures and forward kinematics.
"""

__version__ = "0.1.0"
