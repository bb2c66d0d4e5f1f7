"""The trajectory layer: the types every planning stage hands to the next.

Below the optimizer and the time laws, above the physics (model, kinematics, dynamics,
stability); it imports nothing above itself (``tests/test_layers.py``).

- :mod:`planner.trajectory.platforms`: :data:`PLATFORMS`, the order of every 18- and 21-vector;
- :mod:`planner.trajectory.coordinates`: the optimizer's platform coordinates ``[p, rpy]`` and
  the one map onto poses, twists and accelerations (CasADi);
- :mod:`planner.trajectory.poses`: request poses and twists <-> :class:`State`;
- :mod:`planner.trajectory.segments`: :class:`Segment`, :class:`PhaseSpan`, :class:`Timeline`;
- :mod:`planner.trajectory.dense`: :class:`DenseTrajectory`, a motion sampled on a grid.

This package imports none of its modules on purpose: :mod:`planner.requests` reads
:data:`PLATFORMS` without loading CasADi.
"""
