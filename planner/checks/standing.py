"""Standing feet: which feet stand, from the motion alone, and that the labelled ones do.

A foot stands when its sole plane lies on the ground under it, flat on it, and the foot does
not move (:func:`standing_feet`). A foot the support labels of a motion name standing must be
so on every sample, and must not slip from where its stance began
(:func:`standing_violations`): the forces of the check hold those feet at rest (:func:`held`),
so what a file or an optimizer says about its supports is verified, never assumed.
"""

from __future__ import annotations

import numpy as np

from planner.checks.findings import Report
from planner.model import RobotModel
from planner.terrain import Terrain
from planner.trajectory.dense import DenseTrajectory

__all__ = ["STANDING_TOL", "standing_feet", "sole_plane", "standing_violations", "held", "runs"]

#: how far a standing foot may be from standing exactly: ``height`` of its sole plane above
#: the ground [m], ``tilt`` (sine of the angle of its z axis from the vertical), ``velocity``
#: (largest twist component, m/s or rad/s), ``acceleration`` (m/s^2 or rad/s^2) and ``slip``
#: from the pose of its stance's first sample [m, rad]. A plan file rounds to 1e-9.
STANDING_TOL = {"height": 1e-6, "tilt": 1e-6, "velocity": 1e-6, "acceleration": 1e-5, "slip": 1e-6}


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index ranges where ``mask`` is true.

    >>> runs(np.array([0, 1, 1, 0, 1], bool))
    [(1, 3), (4, 5)]
    """
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return [(int(a), int(b)) for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))]


def sole_plane(model: RobotModel, positions: dict[str, np.ndarray], foot: int,
               terrain: Terrain | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(M,) height of the sole plane above the ground, at the sole point under the foot origin
    (along the foot's z axis) [m], and (M,) sine of the angle between the foot's z axis and
    the ground's normal there."""
    rot = positions["body_rotation"][:, foot]
    z_axis = rot[:, :, 2]
    point = positions["body_origin"][:, foot] - model.legs[foot - 1].sole_offset * z_axis
    if terrain is None or terrain.is_flat:
        return point[:, 2], np.hypot(rot[:, 2, 0], rot[:, 2, 1])
    ground = terrain.height_at(point[:, :2])
    normal = terrain.normal_at(point[:, :2])
    height = np.where(np.isnan(ground), np.inf, point[:, 2] - ground)
    return height, np.linalg.norm(np.cross(z_axis, normal), axis=1)


def standing_feet(model: RobotModel, traj: DenseTrajectory, positions: dict[str, np.ndarray],
                  terrain: Terrain | None = None) -> np.ndarray:
    """(M, 2) whether each foot stands at each sample, from the motion alone: its sole plane
    on the ground and flat, its twist and acceleration zero (:data:`STANDING_TOL`).

    Parameters
    ----------
    model
        Robot description (the sole offsets).
    traj
        The sampled motion (its ``support`` labels are not read).
    positions
        :meth:`planner.kinematics.robot.RobotKinematics.positions` of ``traj.pose``.
    terrain
        The ground (flat at z = 0 when None).
    """
    out = np.zeros((len(traj.t), 2), bool)
    for f in (1, 2):
        height, tilt = sole_plane(model, positions, f, terrain)
        still = (np.abs(traj.twist[:, 6 * f : 6 * f + 6]).max(axis=1) <= STANDING_TOL["velocity"]) & (
            np.abs(traj.accel[:, 6 * f : 6 * f + 6]).max(axis=1) <= STANDING_TOL["acceleration"])
        out[:, f - 1] = still & (np.abs(height) <= STANDING_TOL["height"]) & (tilt <= STANDING_TOL["tilt"])
    return out


def held(traj: DenseTrajectory) -> tuple[np.ndarray, np.ndarray]:
    """Twists and accelerations with the feet each sample's support names standing held at
    rest exactly (:func:`standing_violations` checks that they are, to :data:`STANDING_TOL`)."""
    twist, accel = traj.twist.copy(), traj.accel.copy()
    for f in (1, 2):
        on = (traj.support == "both") | (traj.support == f"foot{f}")
        twist[on, 6 * f : 6 * f + 6] = 0.0
        accel[on, 6 * f : 6 * f + 6] = 0.0
    return twist, accel


def standing_violations(model: RobotModel, traj: DenseTrajectory, pos: dict[str, np.ndarray], report: Report,
                        terrain: Terrain | None = None) -> None:
    """Report every foot the support names standing that is not: off the ground
    (``foot_height``), not flat on it (``foot_tilt``), moving (``foot_velocity``) or slipping
    from the pose of its stance's first sample (``foot_slip``)."""
    for f in (1, 2):
        name = f"foot{f}"
        on = (traj.support == "both") | (traj.support == name)
        if not on.any():
            continue
        height, tilt = sole_plane(model, pos, f, terrain)
        speed = np.abs(traj.twist[:, 6 * f : 6 * f + 6]).max(axis=1)
        accel = np.abs(traj.accel[:, 6 * f : 6 * f + 6]).max(axis=1)
        tests = (("foot_height", height, STANDING_TOL["height"], True),
                 ("foot_tilt", tilt, STANDING_TOL["tilt"], False),
                 ("foot_velocity", speed, STANDING_TOL["velocity"], False),
                 ("foot_velocity", accel, STANDING_TOL["acceleration"], False))
        for limit, value, bound, signed in tests:
            for s_ in np.flatnonzero(on & ~(np.abs(value) <= bound))[:20]:
                report(limit, name, s_, value[s_], bound if not signed or value[s_] > 0 else -bound)
        # no slip: the pose of the stance's first sample kept (horizontal position and yaw)
        origin = pos["body_origin"][:, f, :2]
        heading = pos["body_rotation"][:, f, :2, 0]
        for a, b in runs(on):
            shift = np.linalg.norm(origin[a:b] - origin[a], axis=1)
            turn = np.abs(np.arctan2(heading[a:b, 1], heading[a:b, 0]) - np.arctan2(heading[a, 1], heading[a, 0]))
            turn = np.minimum(turn, 2 * np.pi - turn)
            drift = np.maximum(shift, turn)
            for k in np.flatnonzero(~(drift <= STANDING_TOL["slip"]))[:20]:
                report("foot_slip", name, a + k, drift[k], STANDING_TOL["slip"])
