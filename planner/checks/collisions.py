"""Collisions and ground clearance (:mod:`planner.kinematics.clearance` gives the distances).

Limbs of the two legs apart (``leg_collision``), limbs of one leg that share no joint apart
(``limb_collision``), the feet's boxes apart (``foot_collision``), no limb through the other
leg's foot (``limb_foot_collision``), limbs above the ground (``limb_ground``), the swinging
sole above it (``sole_above_ground``) and high enough in mid swing (``swing_clearance``).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from planner.checks.findings import Report
from planner.checks.standing import runs
from planner.kinematics import clearance
from planner.kinematics.clearance import LIMB_CLEARANCE
from planner.kinematics.robot import ACTUATOR_NAMES
from planner.model import RobotModel
from planner.terrain import Terrain, sample_points
from planner.trajectory.dense import DenseTrajectory

__all__ = ["collision_violations", "sole_lowest", "SWING_CLEARANCE_TOL", "WITHIN_LEG_CLEARANCE", "FOOT_CLEARANCE",
           "LIMB_GROUND_CLEARANCE", "LIMB_CLEARANCE", "SOLE_SPACING", "LIMB_SAMPLES", "PART_SAMPLES", "in_parts"]

#: how far below the model's ``swing_clearance`` the swinging sole's highest point in the
#: middle half of its swing may stay [m]: the optimizer imposes the clearance at the mid-swing
#: knot only, and a grid of samples may miss the apex by a little
SWING_CLEARANCE_TOL = 1e-3

#: least distance between limbs of one leg that share no joint [m] (as between the legs)
WITHIN_LEG_CLEARANCE = LIMB_CLEARANCE
#: least separation of the two feet's boxes [m] (:func:`planner.kinematics.clearance.foot_box`
#: holds each foot with its sole and platform; they must not touch)
FOOT_CLEARANCE = 0.0
#: least height of a limb's axis above the ground [m]: its housing's radius
LIMB_GROUND_CLEARANCE = clearance.LIMB_RADIUS
#: spacing of the points of a sole checked against a terrain [m]
SOLE_SPACING = 0.02
#: points along each limb axis checked against a terrain
LIMB_SAMPLES = 6
#: samples whose distances are computed at once: the pairwise distances of a long motion's
#: 1 kHz grid would otherwise take hundreds of MB at a time (a worker's memory budget)
PART_SAMPLES = 2048


def in_parts(distances: Callable[[dict], Any], pos: dict[str, np.ndarray], part: int = PART_SAMPLES) -> Any:
    """``distances(pos)`` of a per-sample function, computed :data:`PART_SAMPLES` samples at a
    time and joined along the samples (an array, or a tuple of arrays, as ``distances``
    returns); the same numbers as one call, in bounded memory."""
    m = len(pos["body_origin"])
    if m <= part:
        return distances(pos)
    out = [distances({k: v[a : a + part] if isinstance(v, np.ndarray) and len(v) == m else v for k, v in pos.items()})
           for a in range(0, m, part)]
    if isinstance(out[0], tuple):
        return tuple(np.concatenate(x, axis=0) for x in zip(*out))
    return np.concatenate(out, axis=0)


def collision_violations(model: RobotModel, traj: DenseTrajectory, pos: dict[str, np.ndarray], report: Report,
                         terrain: Terrain | None = None) -> dict[str, np.ndarray]:
    """Report limbs, feet and the ground too close, and a swinging sole below the ground or
    short of the clearance in mid swing. Returns the per-sample distances ``leg`` and
    ``foot`` [m]."""
    leg_gap, pair = in_parts(clearance.leg_pair_distance, pos)
    for s_ in np.flatnonzero(leg_gap < LIMB_CLEARANCE)[:20]:
        a, b = divmod(int(pair[s_]), 6)
        report("leg_collision", f"{ACTUATOR_NAMES[a]}-{ACTUATOR_NAMES[6 + b]}", s_, leg_gap[s_], LIMB_CLEARANCE)
    within = in_parts(clearance.within_leg_distance, pos)
    for s_, g, k in np.argwhere(within < WITHIN_LEG_CLEARANCE)[:20]:
        a, b = clearance.WITHIN_LEG_PAIRS[k]
        report("limb_collision", f"{ACTUATOR_NAMES[6 * g + a]}-{ACTUATOR_NAMES[6 * g + b]}", s_, within[s_, g, k],
               WITHIN_LEG_CLEARANCE)
    foot_gap = in_parts(lambda p: clearance.foot_distance(model, p), pos)
    for s_ in np.flatnonzero(~(foot_gap > FOOT_CLEARANCE))[:20]:
        report("foot_collision", "feet", s_, foot_gap[s_], FOOT_CLEARANCE)
    for s_, c_ in np.argwhere(in_parts(lambda p: clearance.limb_foot_hits(model, p), pos))[:20]:
        report("limb_foot_collision", ACTUATOR_NAMES[c_], s_, 0.0, clearance.LIMB_RADIUS)
    flat = terrain is None or terrain.is_flat
    height = in_parts(clearance.limb_heights if flat else (lambda p: _limb_clearance(p, terrain)), pos)
    for s_, c_ in np.argwhere(height < LIMB_GROUND_CLEARANCE)[:20]:
        report("limb_ground", ACTUATOR_NAMES[c_], s_, height[s_, c_], LIMB_GROUND_CLEARANCE)
    for f in (1, 2):
        swinging = traj.support == f"foot{3 - f}"
        if swinging.any():
            _swing_violations(model, traj, pos, f, swinging, report, terrain)
    return {"leg": leg_gap, "foot": foot_gap}


def _swing_violations(model: RobotModel, traj: DenseTrajectory, pos: dict[str, np.ndarray], foot: int,
                      swinging: np.ndarray, report: Report, terrain: Terrain | None) -> None:
    """The swinging sole of ``foot`` above the ground, and at the model's clearance in the
    middle half of each swing from the ground to the ground."""
    clearance_z = model.limits.swing_clearance
    sole_z = sole_lowest(model, pos, np.arange(len(traj.t)), foot, terrain)
    for s_ in np.flatnonzero(swinging & (sole_z < -1e-6))[:20]:
        report("sole_above_ground", f"foot{foot}", s_, sole_z[s_], 0.0)
    # a whole swing: the samples before and after it belong to other phases, the foot leaves
    # the ground at its start and is on it again at the next phase's first sample (a plan cut
    # inside a swing, or a swing that ends in the air, is not judged here)
    m_ = len(traj.t)
    for a, b in runs(swinging):
        for lo_, hi_ in _phase_runs(traj.phase, a, b):
            if (lo_ == 0 or hi_ >= m_ or hi_ - lo_ < 3 or sole_z[lo_] > SWING_CLEARANCE_TOL
                    or sole_z[hi_] > SWING_CLEARANCE_TOL):
                continue
            t0, t1 = traj.t[lo_], traj.t[hi_ - 1]
            mid = np.flatnonzero((traj.t >= t0 + 0.25 * (t1 - t0)) & (traj.t <= t1 - 0.25 * (t1 - t0)))
            mid = mid[(mid >= lo_) & (mid < hi_)]
            if mid.size == 0:
                continue
            top = mid[np.argmax(sole_z[mid])]
            if sole_z[top] < clearance_z - SWING_CLEARANCE_TOL:
                centre = mid[np.argmin(np.abs(traj.t[mid] - 0.5 * (t0 + t1)))]
                report("swing_clearance", f"foot{foot}", centre, sole_z[top], clearance_z)


def _phase_runs(phase: np.ndarray, a: int, b: int) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges of one phase index each inside ``[a, b)``."""
    cut = a + 1 + np.flatnonzero(phase[a + 1 : b] != phase[a : b - 1])
    bounds = np.concatenate([[a], cut, [b]])
    return list(zip(bounds[:-1], bounds[1:]))


def sole_lowest(model: RobotModel, pos: dict, rows: np.ndarray, foot: int, terrain: Terrain | None = None) -> np.ndarray:
    """Height of the lowest point of a foot's sole above the ground under it [m], from the
    kinematics' body frames: on flat ground its lowest corner; on a terrain the points of the
    sole (corners, edges and inside, every :data:`SOLE_SPACING`) against the ground under each,
    so that a sole over a step's edge is judged where the edge is."""
    leg = model.legs[foot - 1]
    origin = pos["body_origin"][rows, foot]
    rot = pos["body_rotation"][rows, foot]
    if terrain is None or terrain.is_flat:
        local = np.column_stack([leg.sole, np.full(len(leg.sole), -leg.sole_offset)])
        return (origin[:, 2][:, None] + np.einsum("nj,kj->nk", rot[:, 2, :], local)).min(axis=1)
    xy = sample_points(np.asarray(leg.sole, float), spacing=SOLE_SPACING)
    pts = np.column_stack([xy, np.full(len(xy), -leg.sole_offset)])
    world = origin[:, None, :] + np.einsum("nij,kj->nki", rot, pts)
    return terrain.clearance(world.reshape(-1, 3)).reshape(len(rows), -1).min(axis=1)


def _limb_clearance(pos: dict, terrain: Terrain) -> np.ndarray:
    """(N, 12) height of each limb axis above the ground under it, the least of
    :data:`LIMB_SAMPLES` points along it [m]."""
    origin = pos["body_origin"]
    hip, foot = origin[:, 3:15], origin[:, 15:27]
    s = np.linspace(0.0, 1.0, LIMB_SAMPLES)
    pts = hip[:, :, None, :] + s[None, None, :, None] * (foot - hip)[:, :, None, :]
    return terrain.clearance(pts.reshape(-1, 3)).reshape(len(origin), 12, LIMB_SAMPLES).min(axis=2)
