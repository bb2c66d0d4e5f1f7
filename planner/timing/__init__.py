"""Time parametrization: TOPP-RA retiming of optimized paths under the robot's rate,
acceleration, force and FRI limits, and jerk-limited Ruckig transitions (stop, jog, join)."""
