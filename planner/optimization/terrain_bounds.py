"""The terrain in the transcription's bounds: the hip's height target and the swinging sole's
least height, knot by knot.

Both are bounds or parameters of the OCP (:mod:`planner.optimization.transcription`), so a
terrain changes numbers, not the NLP's structure. On flat ground at z = 0 both are zero: the
flat-ground problem exactly.

- The hip's height target is ``hip_height`` above the mean ground height of the two feet's
  footholds; while a foot swings its ground height moves linearly in time from its lift-off
  foothold's to its touch-down foothold's, so that the target is continuous.
- The swinging sole's corners keep above the highest ground under the region the sole may
  occupy at each point of the grid: its footprint at the interpolated pose of the initial
  guess (a smoothstep between lift-off and touch-down), grown by up to :data:`SWING_CORRIDOR`
  in mid swing (less towards its ends, where the swing pyramids hold the foot). The
  dense check judges the actual motion against the terrain on every sample.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from planner.model import RobotModel
from planner.optimization.phases import StepPlan
from planner.optimization.stances import smoothstep, sole_geometry
from planner.trajectory.coordinates import matrix_from_rpy
from planner.terrain import Terrain, sample_points

__all__ = ["ground_under_feet", "swing_ground", "SWING_CORRIDOR"]

#: how far around the guessed footprint of a swinging sole the ground is cleared [m]
SWING_CORRIDOR = 0.06

#: a height over the x-y plane: points (N, 2) -> heights (N,) [m]
Level = Callable[[np.ndarray], np.ndarray]


def _footprint(model: RobotModel, foot: int, xy: np.ndarray, yaw: float, grow: float) -> np.ndarray:
    """(4, 2) world rectangle around a sole at ``xy``, ``yaw``, grown by ``grow`` [m]."""
    sole = model.legs[foot - 1].sole
    lo, hi = sole.min(axis=0) - grow, sole.max(axis=0) + grow
    box = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    return box @ rot.T + xy


def _swings(plan: StepPlan, phase_knots, fh):
    """(phase index, foot, k0, k1, lift-off coords, touch-down coords) of every swing."""
    for p_idx, ph in enumerate(plan.phases):
        f = ph.swing_foot
        if f is not None:
            k0, k1 = phase_knots[p_idx]
            yield p_idx, f, k0, k1, fh[k0][f], fh[k1][f]


def ground_under_feet(model: RobotModel, plan: StepPlan, terrain: Terrain, times: np.ndarray,
                      phase_knots: list[tuple[int, int]], fh: list[dict]) -> np.ndarray:
    """(N+1,) mean ground height under the two feet at each knot [m] (see the module docstring)."""
    n1 = len(times)
    if terrain.is_flat:
        return np.zeros(n1)
    height = np.full((n1, 2), np.nan)
    for k in range(n1):
        for f, c in fh[k].items():
            height[k, f - 1] = terrain.height_at(sole_geometry(model, f, c)[2][None])[0]
    for _, f, k0, k1, _, _ in _swings(plan, phase_knots, fh):
        a, b = height[k0, f - 1], height[k1, f - 1]
        s = (times[k0 : k1 + 1] - times[k0]) / max(times[k1] - times[k0], 1e-12)
        height[k0 : k1 + 1, f - 1] = a + s * (b - a)
    height = np.where(np.isnan(height), 0.0, height)
    return height.mean(axis=1)


def _free_run(model: RobotModel, terrain: Terrain, foot: int, coords: np.ndarray, level: Level,
              direction: np.ndarray, reach: float = 0.8, step: float = 0.01) -> float:
    """How far a foot's sole can move from ``coords`` along ``direction`` (2,) before ground
    more than 1 mm above its foothold's step level ``level`` (:func:`_step_level`) lies under
    it [m] (inf within ``reach``)."""
    ds = np.arange(step, reach + step, step)
    box = _footprint(model, foot, coords[:2], coords[5], 0.0)
    higher = np.flatnonzero(terrain.highest_along(box, ds[:, None] * direction, relative_to=level) > 1e-3)
    return float(ds[higher[0]] - step) if len(higher) else np.inf


def swing_ground(model: RobotModel, plan: StepPlan, terrain: Terrain, times: np.ndarray,
                 phase_knots: list[tuple[int, int]], fh: list[dict], midpoints: bool, margin: float = 0.0,
                 lift_jerk: float = np.inf) -> tuple[np.ndarray, list[tuple[int, int, np.ndarray]], np.ndarray]:
    """Where a swinging sole must be above the ground.

    Returns
    -------
    ground
        (P, k) least height of each of the swinging sole's k corners at each knot (N+1) and,
        with ``midpoints``, each interval midpoint (N) after them [m]: from where the guessed
        footprint first meets ground above the lift-off's step level to where it last meets
        ground above the touch-down's (:func:`_step_level`; on a step up: until it lies wholly
        over the landing's patch; on a step down: from where it last lay wholly over the
        take-off's), the highest ground the guessed footprint passes over; with no step, in the
        middle half of the swing, at least that; elsewhere
        the highest ground around the corner's guessed position, within up to
        :data:`SWING_CORRIDOR` (so that a sole tilted onto an inclined patch may come down
        onto it), but no higher than the lift-off's (before the climb) or the touch-down's
        (after the descent) ground: higher ground there is the ramps' to keep away from.
        0 where no foot swings and on flat ground.
    ramps
        ``(knot, foot, bounds (4,))`` of the swing-pyramid rows ``pz - px, pz + px, pz - py,
        pz + py`` of a swinging foot's origin before it climbs and after it descends: the foot
        reaches the higher ground in a direction only as high as it must be there (the
        ground's height plus ``margin`` above its foothold), rising one metre per metre it
        moves on (the free run to ground above the foothold's step level is allowed on the
        level). Where the free run is shorter than the height needed, the foot must rise first:
        as fast as half the vertical jerk bound ``lift_jerk`` [m/s^3] allows from rest, ``lift_jerk t^3 / 12``.
    near
        (P,) time from each point to the nearer foothold of its swing [s] (inf where no foot
        swings): a foot arrives there at rest, so a margin above the ground must close there.
    """
    n1 = len(times)
    n_corner = max(len(leg.sole) for leg in model.legs)
    out = np.zeros((n1 + (n1 - 1 if midpoints else 0), n_corner))
    ramps: list[tuple[int, int, np.ndarray]] = []
    near = np.full(len(out), np.inf)
    if terrain.is_flat:
        return out, ramps, near
    dirs = (np.array([1.0, 0.0]), np.array([-1.0, 0.0]), np.array([0.0, 1.0]), np.array([0.0, -1.0]))
    for _, f, k0, k1, a, b in _swings(plan, phase_knots, fh):
        span = max(times[k1] - times[k0], 1e-12)
        points = [(k, times[k]) for k in range(k0, k1 + 1)]
        if midpoints:
            points += [(n1 + k, 0.5 * (times[k] + times[k + 1])) for k in range(k0, k1)]
        g_a = terrain.highest_in(_footprint(model, f, a[:2], a[5], 0.0))
        g_b = terrain.highest_in(_footprint(model, f, b[:2], b[5], 0.0))
        on_a = _patches_under(terrain, _footprint(model, f, a[:2], a[5], 0.0))
        on_b = _patches_under(terrain, _footprint(model, f, b[:2], b[5], 0.0))
        s_of, under, on, corner = {}, {}, {}, {}
        sole = model.legs[f - 1].sole
        boxes, squares, square_of, flat_corners = [], [], [], []
        for i, t in points:
            near[i] = min(t - times[k0], times[k1] - t)
            s = smoothstep((t - times[k0]) / span)
            c = a + s * (b - a)
            grow = SWING_CORRIDOR * min(1.0, 4.0 * s * (1.0 - s))
            s_of[i] = s
            # (the climb and the descent are judged on the guessed footprint itself: ground
            # rising on beyond a foothold, as on a slope, is not a step to clear)
            box = _footprint(model, f, c[:2], c[5], 0.0)
            boxes.append(box)
            on[i] = _patches_under(terrain, box)
            rot = matrix_from_rpy(c[3:6])
            at = c[:3] + np.column_stack([sole, np.full(len(sole), -model.legs[f - 1].sole_offset)]) @ rot.T
            # (around the corner by the corridor, which closes at the footholds: there a corner
            # arrives at rest exactly on its ground, and a bound above it would be out of reach)
            if grow > 0.0:
                squares += [_square(q[:2], grow) for q in at]
                square_of.append(i)
            else:
                flat_corners.append((i, at[:, :2]))
        # (every region in one height query) and how far it rises above the lift-off's and the
        # touch-down's levels (:func:`_step_level`): ground above them is a step to climb or
        # to come down from
        # (each foothold's patch: the one under its sole's centre, the centre of its footprint)
        level_a, level_b = (_step_level(terrain.plane_under(_footprint(model, f, c[:2], c[5], 0.0).mean(axis=0)), g)
                            for c, g in ((a, g_a), (b, g_b)))
        above_a = dict(zip((i for i, _ in points), terrain.highest_in_each(boxes, relative_to=level_a)))
        above_b = dict(zip((i for i, _ in points), terrain.highest_in_each(boxes, relative_to=level_b)))
        for (i, _), h in zip(points, terrain.highest_in_each(boxes)):
            under[i] = float(h)
        corner_h = terrain.highest_in_each(squares).reshape(len(square_of), len(sole)) if squares else []
        for i, h in zip(square_of, corner_h):
            corner[i] = list(h)
        for i, xy in flat_corners:
            corner[i] = list(terrain.height_at(xy))
        # the highest ground the guessed footprint passes over
        top = max([g_a, g_b] + list(under.values()))
        climbs = [s_of[i] for i in under if above_a[i] > 1e-3]
        drops = [s_of[i] for i in under if above_b[i] > 1e-3]
        s_rise = min(climbs) if climbs else np.inf
        s_fall = max(drops) if drops else -np.inf
        if climbs and not drops:  # a step up: over the top until the sole is all over its landing
            over = [s_of[i] for i in under if s_of[i] >= s_rise and on[i] <= on_b]
            s_fall = (min(over) if over else 1.0) - 1e-12
        elif drops and not climbs:  # a step down: over the top until the sole is all off its take-off
            off = [s_of[i] for i in under if s_of[i] <= s_fall and on[i] <= on_a]
            s_rise = (max(off) if off else 0.0) + 1e-12
        # the top holds no earlier than the foot can have risen to it (and no later than it
        # can come down from it), as fast as half the vertical jerk bound allows; before, the
        # ramps below keep the sole off the higher ground
        if np.isfinite(lift_jerk):
            t_up = (12.0 * max(top - g_a, 0.0) / lift_jerk) ** (1.0 / 3.0)
            t_down = (12.0 * max(top - g_b, 0.0) / lift_jerk) ** (1.0 / 3.0)
            s_rise = max(s_rise, float(smoothstep(min(1.0, t_up / span))))
            s_fall = min(s_fall, float(smoothstep(max(0.0, 1.0 - t_down / span))))
        for i in under:
            if s_rise <= s_of[i] <= s_fall:
                out[i, : len(sole)] = top
            else:  # (over the lift-off's or the touch-down's level: the ramps guard the edges)
                cap = g_a if s_of[i] < s_rise else g_b
                out[i, : len(sole)] = np.minimum(corner[i], cap)
                if not climbs and not drops and near[i] >= 0.25 * span:
                    # no step, but a bend of the ground under the sole (a slope's start) may
                    # come nearer its middle than its corners: in the middle half of the swing
                    # (where the check asks for the clearance) every corner keeps above the
                    # highest ground under the whole guessed footprint
                    out[i, : len(sole)] = np.maximum(out[i, : len(sole)], min(under[i], cap))
        # the pyramid rows before the climb (from the lift-off foothold) and after the descent
        # (to the touch-down foothold): no edge met lower than the ground beyond it
        for ref, level, before in ((a, g_a, True), (b, g_b, False)):
            need = top - level + margin
            if need <= 1e-3:
                continue
            runs = [_free_run(model, terrain, f, ref, level_a if before else level_b, d) for d in dirs]
            z0 = ref[2]
            for k in range(k0 + 1, k1):
                s = s_of[k]
                if not ((before and s < s_rise) or (not before and s > s_fall)):
                    continue
                dt = times[k] - times[k0] if before else times[k1] - times[k]
                rise = lift_jerk * dt**3 / 12.0 if np.isfinite(lift_jerk) else np.inf
                bounds = np.full(4, -np.inf)
                for j, (run, sign) in enumerate(zip(runs, (1.0, -1.0, 1.0, -1.0))):
                    if np.isfinite(run):
                        x0 = ref[0] if j < 2 else ref[1]
                        # pz -/+ p >= z0 + need - (x0 +/- run): at the edge, need above z0
                        b_ramp = z0 + need - sign * x0 - run
                        bounds[j] = min(b_ramp, z0 - sign * x0 + rise)
                ramps.append((k, f, bounds))
    return out, ramps, near


def _step_level(plane: Level, highest: float) -> Level:
    """The level above which ground is a step for a foothold, at points (N, 2) [m]: above both
    the plane of its patch and the highest ground under its sole. A slope rising or falling
    on from an inclined foothold lies in its plane; flat ground behind a slope that falls from
    it lies below that plane, and flat ground behind a slope rising from it below its sole."""
    return lambda pts: np.maximum(plane(pts), highest)


def _patches_under(terrain: Terrain, polygon: np.ndarray) -> frozenset[int]:
    """Indices of the patches (-1: the default ground) under a region (k, 2)."""
    return frozenset(int(i) for i in np.unique(terrain.patch_index(sample_points(np.asarray(polygon, float),
                                                                                spacing=0.02))))


def _square(xy: np.ndarray, half: float) -> np.ndarray:
    return xy + half * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
