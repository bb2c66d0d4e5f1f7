"""The step OCP's options: weights, grid, margins and what the re-solves tighten."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["OcpOptions"]


@dataclass
class OcpOptions:
    """Weights and discretisation of the step OCP.

    Attributes
    ----------
    knots_per_second
        Grid density (at least 3 intervals per phase).
    w_fri, w_height, w_attitude, w_jerk, w_effort, w_yaw_rate
        Cost weights (dimensionless after scaling by the robot's weight, metres, radians,
        radians per second for the hip's yaw rate).
    fz_min
        Smallest vertical load of a standing foot [N].
    foot_clearance_radius
        Bound on the distance between the two foot origins [m] (soles as discs).
    midpoints
        Kinematic limits imposed at the interval midpoints as well (:func:`midpoint_rows`):
        ``rates`` (default: the actuator velocities and accelerations, which peak between
        the knots), ``velocity``, ``motion`` (all but the joint-angle limits), ``all`` or
        ``none``. Every midpoint row costs: with ``all`` a straight step's NLP has 10.9k rows
        and an Ipopt iteration takes about 1.7 times as long as with ``rates`` (8.2k rows). The
        dense check guards the rest; when it finds a limit violated that only the knots
        imposed, the planner re-solves with ``all``.
    rate_safety
        Fraction of the actuator velocity and acceleration limits imposed at knots and
        midpoints, so that the dense check between them passes.
    angle_margin
        Margin kept on the smooth joint-angle limits at knots and midpoints [rad].
    objective
        ``track`` (FRI towards its targets) or ``fri_range``: minimise the largest distance of
        the global FRI from the centre of the two feet's targets in double support (the
        source's "FRI range" of 7.4.5), as a min-max with one slack variable.
    w_range
        Weight of the FRI range [1/m^2].
    turn_limits
        Which smooth DCJ box turns use: ``limits`` (Section 1) or ``limits_turn`` (the box
        reaching furthest on axis 1); :class:`StepPlanner` picks the one that admits the
        larger hip yaw.
    fri_margin, force_max
        Override the model's values (None: the model's).
    leg_separation
        Distance of every joint centre from the plane separating the legs [m]; the limb axes
        of the two legs then stay ``2 leg_separation`` apart. None (default): no plane (it is
        conservative: a hip standing over one foot leaves little room for one); the dense
        check measures the limbs' true distance, and the planner turns the plane on when that
        check finds the legs too close.
    length_margin_extra
        Kept inside the model's ``length_margin`` as well [m].
    sole_margin
        Height the swinging sole's corners keep above the ground at knots and midpoints [m]
        (raised when the dense check finds a corner below the ground between them).
    initial_guess
        ``ruckig`` (default): jerk-limited Ruckig motions between the phase keyframes
        (:mod:`planner.optimization.ruckig_guess`), used when its poses keep every leg limit,
        else the default; ``default``: quintic smoothsteps between the same keyframes
        (:func:`initial_guess`). A changed step of a known size starts from the previous
        solution instead.
    screen_slack
        Rows of the joint-angle limits (rad) and of the actuator forces (fraction of
        ``force_max``) that are further than this from their bounds at the solver's start
        are left out of the solve; at its solution every row is evaluated, and if a left-out
        one is crossed the solve goes on from there with the crossed rows and those near
        their bounds (every row in the third round; :func:`planner.optimization.solve.
        screened_rows`). None: every row always. A straight step keeps about 4.2k of its 6.3k
        bounded rows.
    jerk_limits
        Whether the jerk controls are bounded by the model's jerk bounds (False for a path
        that a time law retimes: its timing is not the one delivered).
    jerk_safety
        Fraction of the model's jerk bounds imposed on the platforms' jerk controls (lowered
        when the dense check finds a jerk bound crossed).
    jerk_share
        Share of the actuators' ``jerk_max`` given to each platform coordinate's jerk (None:
        none): an actuator's length jerk is, to first order, its unit vector dotted with the
        jerk of its two joints; the terms of the velocities and accelerations come on top and
        are left to the dense check, which lowers ``jerk_safety`` when they matter.
    hip_jerk_split
        Relative shares of the hip's ``hip_jerk_max`` for each horizontal axis and for the
        vertical (the hip moves mostly in the horizontal plane).
    lever_arm
        Distance of the joints from a platform's origin used to turn the actuators' jerk share
        into a bound on the platform's angular jerk [m].
    """

    knots_per_second: float = 8.0
    w_fri: float = 10.0
    w_height: float = 30.0
    w_attitude: float = 30.0
    w_jerk: float = 1e-4
    w_effort: float = 1e-3
    w_yaw_rate: float = 3.0
    fz_min: float = 20.0
    foot_clearance_radius: float | None = None
    midpoints: str = "rates"
    rate_safety: float = 0.95
    objective: str = "track"
    turn_limits: str = "limits_turn"
    w_range: float = 100.0
    angle_margin: float = 0.01
    fri_margin: float | None = None
    force_max: float | None = None
    leg_separation: float | None = None
    length_margin_extra: float = 0.0
    sole_margin: float = 0.0
    initial_guess: str = "ruckig"
    screen_slack: float | None = 0.3
    jerk_limits: bool = True
    jerk_safety: float = 0.9
    jerk_share: float | None = 0.8
    hip_jerk_split: tuple[float, float] = (1.0, 0.25)
    lever_arm: float = 0.4
