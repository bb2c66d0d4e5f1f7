"""Footholds on a terrain: a step's phases with every foothold on the ground under it.

The step kinds (:mod:`planner.optimization.phases`) place their footholds in the plane of
the start feet. On a terrain (:class:`planner.terrain.Terrain`) each foothold keeps its
x-y and heading and is put on the patch under it, its sole flat on the patch's plane (the
source's terrain adaption of the foot platform, 5.4 case 4). The hip's fixed poses of the
kinds that walk (``straight``, ``side``, ``turn``, ``walk``) keep ``hip_height`` above the
mean ground height under the two feet; ``shift`` and ``stand`` targets are absolute poses and
stay as given.

A ``swing`` target (or a ``custom`` phase's foot pose) is a foothold when its sole is nearer
the ground than ``swing_clearance`` (or below it): then it is put on the ground; higher, it is
a pose in the air and stays as given.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from planner.model import RobotModel
from planner.optimization.phases import InvalidStep, Phase, StepPlan
from planner.optimization.stances import sole_geometry
from planner.trajectory.coordinates import matrix_from_rpy
from planner.terrain import Terrain, TerrainError

__all__ = ["on_terrain", "FOOTHOLD_FIELDS"]

#: the request field a misplaced foothold of each kind is reported under
FOOTHOLD_FIELDS = {"straight": "length", "side": "length", "turn": "angle", "walk": "distance",
                   "swing": "target.pose", "custom": "target.phases"}

_WALKING = ("straight", "side", "turn", "walk")


def _pose(p) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(p[0], float).copy(), np.asarray(p[1], float).copy()


def _sole_gap(model: RobotModel, terrain: Terrain, foot: int, pose) -> float:
    """Height of a foot pose's lowest sole corner above the ground under it [m]."""
    leg = model.legs[foot - 1]
    p, rpy = _pose(pose)
    rot = matrix_from_rpy(rpy)
    corners = p + np.column_stack([leg.sole, np.full(len(leg.sole), -leg.sole_offset)]) @ rot.T
    gap = terrain.clearance(corners)
    return float(np.min(gap))


def on_terrain(model: RobotModel, plan: StepPlan, terrain: Terrain) -> StepPlan:
    """``plan`` with its footholds on ``terrain`` and its hip following the ground (see the
    module docstring); ``plan.terrain`` set.

    Raises
    ------
    InvalidStep
        A foothold off every patch (where there is no default ground) or across a patch's
        edge; ``details['field']`` names the request field that placed it, ``details['foot']``
        the foot.
    """
    field = FOOTHOLD_FIELDS.get(plan.kind, "terrain")
    feet = {1: _pose(plan.start.foot1), 2: _pose(plan.start.foot2)}
    ground = {f: _ground(model, terrain, f, feet[f]) for f in (1, 2)}
    phases: list[Phase] = []
    for ph in plan.phases:
        foot_end, hip_end = ph.foot_end, ph.hip_end
        f = ph.swing_foot
        if f is not None and foot_end is not None:
            target = _pose(foot_end)
            free = plan.kind in ("swing", "custom") and _sole_gap(model, terrain, f, target) >= \
                model.limits.swing_clearance
            if not free:
                leg = model.legs[f - 1]
                try:
                    target = terrain.foothold(target[0][:2], float(target[1][2]), leg.sole, leg.sole_offset,
                                              field=field)
                except TerrainError as exc:
                    problem = exc.message.split("': ", 1)[-1]
                    raise InvalidStep(f"foot {f} ({ph.name}): {problem}", field=field, foot=f,
                                      phase=ph.name) from None
                ground[f] = _ground(model, terrain, f, target)
            foot_end = (target[0].copy(), target[1].copy())
            feet[f] = foot_end
        if hip_end is not None and plan.kind in _WALKING:
            p, rpy = _pose(hip_end)
            p[2] = plan.hip_height + 0.5 * (ground[1] + ground[2])
            hip_end = (p, rpy)
        phases.append(replace(ph, foot_end=foot_end, hip_end=hip_end))
    goal = plan.goal.with_foot(1, feet[1]).with_foot(2, feet[2])
    last_hip = next((ph.hip_end for ph in reversed(phases) if ph.hip_end is not None), None)
    if last_hip is not None:
        goal.hip = _pose(last_hip)
    return replace(plan, phases=phases, goal=goal, terrain=terrain)


def _ground(model: RobotModel, terrain: Terrain, foot: int, pose) -> float:
    """Ground height under a foot's sole centroid [m] (0 where there is no ground)."""
    centre = sole_geometry(model, foot, np.concatenate([np.asarray(pose[0], float), np.asarray(pose[1], float)]))[2]
    h = terrain.height_at(centre[None])[0]
    return 0.0 if np.isnan(h) else float(h)
