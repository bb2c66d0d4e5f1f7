"""Screw singularity indicator over the application scenarios of 5.4.2.

``I_s`` (5.4.1) is the signed distance from the common point of the three BKC planes to the
foot-joint plane, positive on the side of the nominal stance; the leg is singular where it is
zero. Each scenario is a structured grid of foot poses relative to the hip:

1. *spinning*: ``d = [0, 0, z0]``, a tilt ``r(1) = [rx, ry, 0]`` then a yaw ``r(2) = [0, 0,
   psi]``, ``R = exp(r(2)) exp(r(1))``;
2. *rising*: ``d = [0, 0, z]`` over the heights where the level foot is inside the joint
   limits on the axis ``rho = 0`` (the source lifts the hip from 0.86 to 1.24 m), tilt
   ``[rx, ry, 0]``;
3. *swinging*: the agile workspace, foot level;
4. *terrain adaption*: ``d = [x, 0, z0]`` and ``d = [0, y, z0]`` over the level-foot reach on
   those lines, tilt ``[rx, ry, 0]``;

with tilts and yaws up to 30 deg and ``z0`` the nominal foot depth. A fifth map, *tilt map*
(fig. 5.30 of 5.4.1), takes the tilt far beyond that (to 90 deg) to show where the singularity
loci are.

Where ``I_s`` changes sign between grid neighbours the edge is bisected: a *zero* crossing is a
singularity and must coincide with a sign change of ``det J`` (5.4.2, "determinant
analysis"); a *pole* crossing (``I_s`` through infinity, the three planes parallel) is not a
singularity and ``det J`` keeps its sign there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planner.analysis.orientations import quat_product, rotvec_quaternions, tilt_grid, yaw_quaternions
from planner.analysis.sampling import JOINT_LIMITS, LegSampler
from planner.analysis.workspace import IDENTITY, Workspace

__all__ = ["GridAxis", "Scenario", "Crossings", "SingularityMap", "singularity_scenarios",
           "singularity_map", "sign_change_edges", "feasible_interval"]


@dataclass(frozen=True)
class GridAxis:
    """One dimension of a scenario grid.

    Attributes
    ----------
    name
        Parameter name (``z``, ``x``, ``y``, ``rx``, ``ry``, ``yaw``, ``rho``, ``phi``).
    values
        Node values [m or rad].
    angle
        True for an angle (shown in degrees).
    periodic
        The last node neighbours the first (``phi``).
    """

    name: str
    values: np.ndarray
    angle: bool = False
    periodic: bool = False


PoseMap = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Scenario:
    """A grid of foot poses.

    Attributes
    ----------
    name, title
        Identifier and description.
    axes
        The grid dimensions.
    pose
        Maps parameters (N, len(axes)) to ``(d (N, 3) [m], q (N, 4))``; linear
        interpolation between nodes stays meaningful (used to bisect edges).
    valid
        Grid-shaped mask of the nodes that belong to the scenario (e.g. tilts inside the
        disc).
    """

    name: str
    title: str
    axes: tuple[GridAxis, ...]
    pose: PoseMap
    valid: np.ndarray

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a.values) for a in self.axes)

    def parameters(self) -> np.ndarray:
        """(prod(shape), len(axes)) parameters of every node, C order."""
        mesh = np.meshgrid(*[a.values for a in self.axes], indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)


def _tilt_pose(rx: np.ndarray, ry: np.ndarray) -> np.ndarray:
    return rotvec_quaternions(np.column_stack([rx, ry, np.zeros_like(rx)]))


def feasible_interval(sampler: LegSampler, direction: np.ndarray, base: np.ndarray,
                      lo: float, hi: float, step: float) -> tuple[float, float]:
    """The interval of ``s`` in ``[lo, hi]`` around 0 (or the longest one) where the level foot
    at ``base + s * direction`` passes every joint limit, at resolution ``step`` [m]."""
    s = np.arange(lo, hi + 0.5 * step, step)
    ok = sampler.feasible(base + s[:, None] * direction, IDENTITY)
    if not ok.any():
        return math.nan, math.nan
    runs, start = [], None
    for i, flag in enumerate(np.append(ok, False)):  # runs over a 1-D scan, not per sample
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            runs.append((start, i - 1))
            start = None
    zero = int(np.argmin(np.abs(s)))
    pick = next(((a, b) for a, b in runs if a <= zero <= b), max(runs, key=lambda r: r[1] - r[0]))
    return float(s[pick[0]]), float(s[pick[1]])


def singularity_scenarios(
    sampler: LegSampler,
    workspace: Workspace | None = None,
    z0: float | None = None,
    angle_max: float = math.radians(30.0),
    angle_step: float = math.radians(2.0),
    length_step: float = 0.01,
    map_max: float = math.radians(90.0),
) -> list[Scenario]:
    """The scenarios of 5.4.2 (and the tilt map of fig. 5.30) for one leg.

    Parameters
    ----------
    sampler
        The leg.
    workspace
        Its agile workspace for the swinging case (left out when None).
    z0
        Foot height ``z`` of ``d_H-Fi`` [m] for spinning and terrain adaption (default: the
        nominal foot depth, ``-(nominal_hip_height - sole_offset)``).
    angle_max
        Largest tilt and yaw [rad] (30 deg).
    angle_step
        Grid spacing of tilts and yaws [rad].
    length_step
        Grid spacing of heights and terrain-line positions [m].
    map_max
        Largest tilt of the tilt map [rad].

    Returns
    -------
    list of Scenario
    """
    model = sampler.model
    if z0 is None:
        z0 = -(model.nominal_hip_height - sampler.leg.sole_offset)
    axis_vals, disc = tilt_grid(angle_max, angle_step)
    n_yaw = math.ceil(angle_max / angle_step - 1e-9)
    yaws = np.linspace(-angle_max, angle_max, 2 * n_yaw + 1)
    rx_axis = GridAxis("rx", axis_vals, angle=True)
    ry_axis = GridAxis("ry", axis_vals, angle=True)
    out: list[Scenario] = []

    def spin_pose(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = quat_product(yaw_quaternions(p[:, 0]), _tilt_pose(p[:, 1], p[:, 2]))
        return np.tile([0.0, 0.0, z0], (len(p), 1)), q

    out.append(Scenario("spinning", f"spinning at z = {z0:.3f} m: tilt [rx, ry, 0], then yaw",
                        (GridAxis("yaw", yaws, angle=True), rx_axis, ry_axis), spin_pose,
                        np.broadcast_to(disc, (len(yaws),) + disc.shape).copy()))

    act = model.actuator
    z_lo, z_hi = feasible_interval(sampler, np.array([0.0, 0.0, 1.0]), np.zeros(3),
                                   -act.length_max, -act.length_min, length_step)
    if math.isfinite(z_lo):
        zs = np.arange(z_lo, z_hi + 0.5 * length_step, length_step)

        def rise_pose(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            d = np.zeros((len(p), 3))
            d[:, 2] = p[:, 0]
            return d, _tilt_pose(p[:, 1], p[:, 2])

        out.append(Scenario("rising", f"rising z = {z_lo:.3f} .. {z_hi:.3f} m, tilt [rx, ry, 0]",
                            (GridAxis("z", zs), rx_axis, ry_axis), rise_pose,
                            np.broadcast_to(disc, (len(zs),) + disc.shape).copy()))

    if workspace is not None:
        g = workspace.grid

        def swing_pose(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            d = np.column_stack([p[:, 1] * np.cos(p[:, 2]), p[:, 1] * np.sin(p[:, 2]), p[:, 0]])
            return d, np.broadcast_to(IDENTITY, (len(p), 4))

        valid = workspace.agile.copy()
        valid[:, 0, 1:] = False  # the axis node once per level
        out.append(Scenario("swinging", "swinging: the agile workspace, foot level",
                            (GridAxis("z", g.z), GridAxis("rho", g.rho),
                             GridAxis("phi", g.phi, angle=True, periodic=True)),
                            swing_pose, valid))

    reach = act.length_max
    for k, name in ((0, "x"), (1, "y")):
        direction = np.zeros(3)
        direction[k] = 1.0
        lo, hi = feasible_interval(sampler, direction, np.array([0.0, 0.0, z0]), -reach, reach,
                                   length_step)
        if not math.isfinite(lo):
            continue
        line = np.arange(lo, hi + 0.5 * length_step, length_step)

        def terrain_pose(p: np.ndarray, k: int = k) -> tuple[np.ndarray, np.ndarray]:
            d = np.zeros((len(p), 3))
            d[:, k] = p[:, 0]
            d[:, 2] = z0
            return d, _tilt_pose(p[:, 1], p[:, 2])

        out.append(Scenario(f"terrain_{name}",
                            f"terrain adaption along {name} = {lo:.3f} .. {hi:.3f} m at z = {z0:.3f} m, "
                            "tilt [rx, ry, 0]",
                            (GridAxis(name, line), rx_axis, ry_axis), terrain_pose,
                            np.broadcast_to(disc, (len(line),) + disc.shape).copy()))

    map_vals, map_disc = tilt_grid(map_max, max(angle_step, map_max / 45.0))

    def map_pose(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.tile([0.0, 0.0, z0], (len(p), 1)), _tilt_pose(p[:, 0], p[:, 1])

    out.append(Scenario("tilt_map", f"tilt map (fig. 5.30): [rx, ry, 0] up to "
                        f"{math.degrees(map_max):.0f} deg at z = {z0:.3f} m",
                        (GridAxis("rx", map_vals, angle=True), GridAxis("ry", map_vals, angle=True)),
                        map_pose, map_disc))
    return out


def sign_change_edges(values: np.ndarray, valid: np.ndarray,
                      periodic: tuple[bool, ...] | None = None) -> np.ndarray:
    """Neighbour pairs on a grid, both valid, where ``values`` changes sign.

    Parameters
    ----------
    values, valid
        Grid-shaped arrays.
    periodic
        Per axis, whether the last node neighbours the first.

    Returns
    -------
    numpy.ndarray
        (E, 2) flat (C-order) node indices of the two ends.
    """
    shape = values.shape
    periodic = periodic or (False,) * len(shape)
    flat = np.arange(values.size).reshape(shape)
    neg = np.signbit(values)
    pairs = []
    for ax in range(len(shape)):
        if shape[ax] < 2:
            continue
        roll = -1
        a = flat
        b = np.roll(flat, roll, axis=ax)
        take = [slice(None)] * len(shape)
        if not periodic[ax]:
            take[ax] = slice(0, shape[ax] - 1)
        a, b = a[tuple(take)].ravel(), b[tuple(take)].ravel()
        va, vb = valid.ravel()[a], valid.ravel()[b]
        flip = va & vb & (neg.ravel()[a] != neg.ravel()[b])
        pairs.append(np.column_stack([a[flip], b[flip]]))
    return np.concatenate(pairs) if pairs else np.zeros((0, 2), dtype=int)


@dataclass(frozen=True)
class Crossings:
    """Sign changes of ``I_s`` and ``det J`` on the grid edges.

    Attributes
    ----------
    indicator_edges
        (E, 2) flat node pairs where ``I_s`` changes sign.
    kind
        (E,) ``"zero"`` (a singularity) or ``"pole"`` (through infinity), from bisection.
    location
        (E, n_axes) parameters of the crossing found by bisection.
    det_edges
        (F, 2) flat node pairs where ``det J`` changes sign.
    """

    indicator_edges: np.ndarray
    kind: np.ndarray
    location: np.ndarray
    det_edges: np.ndarray

    @property
    def zeros(self) -> np.ndarray:
        """(Z, 2) edges where ``I_s`` crosses zero."""
        return self.indicator_edges[self.kind == "zero"]

    def coincide(self) -> bool:
        """True when the zero crossings of ``I_s`` are exactly the sign changes of ``det J``."""
        key = lambda e: {tuple(sorted(p)) for p in e.tolist()}  # noqa: E731
        return key(self.zeros) == key(self.det_edges)


@dataclass(frozen=True)
class SingularityMap:
    """``I_s`` and ``det J`` over a scenario.

    Attributes
    ----------
    scenario
        The grid.
    indicator
        Grid-shaped ``I_s`` [m] (NaN outside ``scenario.valid``).
    det
        Grid-shaped ``det J / det J_nominal`` [-] (positive on the nominal side; NaN outside).
    within_limits
        Grid-shaped: the pose passes every joint limit.
    crossings
        Sign changes.
    """

    scenario: Scenario
    indicator: np.ndarray
    det: np.ndarray
    within_limits: np.ndarray
    crossings: Crossings

    def summary(self) -> dict[str, float]:
        """``samples``, ``is_min``, ``is_max`` [m], ``positive_fraction``, the same over the
        poses inside the joint limits (``limits_*``), and the numbers of ``zero_crossings``,
        ``pole_crossings`` and ``det_sign_changes``."""
        v = self.scenario.valid
        i = self.indicator[v]
        inside = self.indicator[v & self.within_limits]
        c = self.crossings
        return {
            "samples": float(v.sum()),
            "is_min": float(np.min(i)) if len(i) else math.nan,
            "is_max": float(np.max(i)) if len(i) else math.nan,
            "positive_fraction": float(np.mean(i > 0)) if len(i) else math.nan,
            "limits_samples": float(len(inside)),
            "limits_is_min": float(np.min(inside)) if len(inside) else math.nan,
            "limits_is_max": float(np.max(inside)) if len(inside) else math.nan,
            "zero_crossings": float(np.sum(c.kind == "zero")),
            "pole_crossings": float(np.sum(c.kind == "pole")),
            "det_sign_changes": float(len(c.det_edges)),
        }


def _classify(sampler: LegSampler, scenario: Scenario, params: np.ndarray, edges: np.ndarray,
              values: np.ndarray, iterations: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Bisect each sign-changing edge of ``I_s``; zero or pole, and where."""
    if len(edges) == 0:
        return np.zeros(0, dtype="<U4"), np.zeros((0, params.shape[1]))
    pa, pb = params[edges[:, 0]].copy(), params[edges[:, 1]].copy()
    for ax, axis in enumerate(scenario.axes):  # the periodic wrap edge: go the short way
        if axis.periodic:
            jump = pb[:, ax] - pa[:, ax]
            pb[:, ax] -= np.round(jump / (2 * math.pi)) * 2 * math.pi
    va = values[edges[:, 0]]
    lo, hi = pa, pb
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        vm = sampler.singularity_indicator(*scenario.pose(mid))
        same = np.signbit(vm) == np.signbit(va)
        lo = np.where(same[:, None], mid, lo)
        hi = np.where(same[:, None], hi, mid)
    end = np.maximum(np.abs(sampler.singularity_indicator(*scenario.pose(lo))),
                     np.abs(sampler.singularity_indicator(*scenario.pose(hi))))
    ends = np.minimum(np.abs(va), np.abs(values[edges[:, 1]]))
    kind = np.where(end < ends, "zero", "pole")
    return kind, 0.5 * (lo + hi)


def singularity_map(sampler: LegSampler, scenario: Scenario) -> SingularityMap:
    """Evaluate ``I_s``, ``det J`` and the joint limits over a scenario and locate the sign
    changes (see the module docstring).

    Parameters
    ----------
    sampler
        The leg.
    scenario
        The grid (:func:`singularity_scenarios`).

    Returns
    -------
    SingularityMap
    """
    params = scenario.parameters()
    valid = scenario.valid.ravel()
    idx = np.nonzero(valid)[0]
    d, q = scenario.pose(params[idx])
    ind = np.full(len(params), np.nan)
    det = np.full(len(params), np.nan)
    within = np.zeros(len(params), bool)
    margins = sampler.limit_margins(d, q)
    ind[idx] = margins[:, -1]
    within[idx] = margins[:, : len(JOINT_LIMITS)].min(axis=1) > 0.0
    nominal = np.array([[0.0, 0.0, -(sampler.model.nominal_hip_height - sampler.leg.sole_offset)]])
    det0 = float(np.linalg.det(sampler.leg_jacobian(nominal, IDENTITY))[0])
    det[idx] = np.linalg.det(sampler.leg_jacobian(d, q)) / det0
    shape = scenario.shape
    periodic = tuple(a.periodic for a in scenario.axes)
    edges = sign_change_edges(ind.reshape(shape), scenario.valid, periodic)
    kind, location = _classify(sampler, scenario, params, edges, ind)
    det_edges = sign_change_edges(det.reshape(shape), scenario.valid, periodic)
    return SingularityMap(scenario=scenario, indicator=ind.reshape(shape), det=det.reshape(shape),
                          within_limits=within.reshape(shape),
                          crossings=Crossings(edges, kind, location, det_edges))
