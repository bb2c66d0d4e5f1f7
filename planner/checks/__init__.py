"""The dense check of a planned motion: every limit on every sample, trusting nothing.

It sits above the optimizer and the time laws and below the entry points; neither of them
imports it (``tests/test_layers.py``). The planner's final gate and ``centaurob check`` both
call it: the step planner and the retimings are handed a :class:`DenseChecker` by
:class:`planner.api.Planner`. Its answers are the typed records of
:mod:`planner.trajectory.verification`.

Where to look:

- :mod:`planner.checks.dense`: :func:`verify`, one batched pass over the samples;
- :mod:`planner.checks.motion`: actuator rates, accelerations and jerk, the hip's comfort;
- :mod:`planner.checks.standing`: the feet a motion stands on, derived from it, not read;
- :mod:`planner.checks.collisions`: limbs, feet and the ground;
- :mod:`planner.checks.contacts` and :mod:`planner.checks.loads`: forces, contact wrenches, FRI.

Measured on every sample (the limit names of
:class:`planner.trajectory.verification.CheckViolation`):

- the legs' workspace (5.2): ``length``, ``cardan_sum``, ``cardan_af_curve`` (5.1),
  ``dcj_section`` (Table 5.1), ``flare``, and ``singularity_indicator`` against the model's
  ``singularity_min`` (5.4.1);
- actuator ``velocity``, ``acceleration``, ``jerk`` (when the model bounds it) and ``force``
  with friction (6.55); the hip's ``hip_tilt``, ``hip_yaw_rate``, ``hip_acceleration`` and
  ``hip_jerk`` (7.4.5);
- standing feet (a foot of the sample's support): ``foot_height`` (sole plane on the
  ground), ``foot_tilt`` (flat), ``foot_velocity`` (twist and acceleration zero) and
  ``foot_slip`` (the pose of the first sample of its stance kept);
- contacts (7.3)-(7.9), from the ground wrench on each standing foot (single support: the
  whole gravito-inertial wrench; double support: the ``qp`` or ``source`` split):
  ``vertical_load`` (at least :data:`CONTACT_FZ_MIN`), ``friction`` (inside the cone of
  ``friction_mu``), ``fri_margin`` (the FRI in its support polygon, and in double support
  each foot's local FRI in its own sole, named by its foot) and, in single support,
  ``yaw_torque`` (the contact-wrench cone of the rectangular sole, :func:`yaw_torque_bounds`);
- collisions (:mod:`planner.kinematics.clearance`): ``leg_collision`` (limbs of the two
  legs), ``limb_collision`` (limbs of one leg that share no joint), ``foot_collision`` (the
  feet's boxes), ``limb_foot_collision`` (a limb against the other leg's foot),
  ``limb_ground`` (limbs above the ground), ``sole_above_ground`` (the swinging sole's
  corners) and ``swing_clearance`` (the swinging sole reaches the model's ``swing_clearance``
  in the middle half of a swing from ground to ground, within :data:`SWING_CLEARANCE_TOL`).

Jerk is measured from the delivered motion (:func:`sample_jerk`): callers that check a plan
for delivery sample it at :func:`planner.trajectory.verification.check_rate` (a multiple of
the output rate, at least 1 kHz), where every output sample is a check sample.
"""

from planner.checks.collisions import SWING_CLEARANCE_TOL, sole_lowest
from planner.checks.contacts import CONTACT_FZ_MIN, contact_violations, yaw_torque_bounds
from planner.checks.dense import DenseChecker, verify
from planner.checks.motion import sample_jerk
from planner.checks.standing import STANDING_TOL, standing_feet
from planner.trajectory.verification import (JERK_CHECKS, MIN_CHECK_HZ, CheckViolation, Verification, check_rate,
                                             merge_checks)

__all__ = ["verify", "DenseChecker", "Verification", "CheckViolation", "sample_jerk", "check_rate", "merge_checks",
           "standing_feet", "yaw_torque_bounds", "contact_violations", "sole_lowest", "JERK_CHECKS", "MIN_CHECK_HZ",
           "CONTACT_FZ_MIN", "STANDING_TOL", "SWING_CLEARANCE_TOL"]
