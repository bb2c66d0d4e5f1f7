"""Workspace of one leg (5.2.4): agile-reachable, constant-orientation and standing modes.

The foot displacement ``d_H-Fi = [rho cos(phi), rho sin(phi), z]`` from the leg frame {Hi} to
the foot frame {Fi} (in {H}) is searched on a cylindrical grid (fig. 5.16) with the ranges of
Table 5.2, which this model expresses through its actuator stroke:

- ``z`` from ``-length_max`` to ``-length_min`` (-1.28 .. -0.86 m), ``rho`` from 0 to
  ``length_max``, ``phi`` over the full turn;
- *constant-orientation* workspace: the foot level, ``r_H-Fi = 0``;
- *agile* workspace: every tilt ``r_H-Fi = gamma [cos a, sin a, 0]`` with ``gamma <= 30 deg``
  and any axis direction ``a`` passes (:func:`planner.analysis.orientations.tilt_set`
  samples that disc);
- *standing* mode, on the column ``rho = 0`` only: yaw ``|psi| <= 30 deg``, alone and combined
  with every tilt of the agile set (``R = Rz(psi) R_tilt``).

A pose belongs to a set when every joint limit of the leg holds, the collision conditions of
5.2.4 3) (:meth:`planner.analysis.sampling.LegSampler.feasible`: actuator lengths, Cardan
ranges with (5.1), Table 5.1 sections and the flare angle). Singularities are the subject of
:mod:`planner.analysis.singularity`: ``I_s`` also changes sign through infinity, where no
singularity is, so ``I_s > 0`` is not used to cut the workspace.
The search is vectorised: every grid point at once for the level foot, then the
tilts one after another on the points still standing (fig. 5.18's loop turned inside out).
The extreme reaches are refined by bisection along the grid edges that leave the set.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from planner.analysis.orientations import TiltSet, quat_product, tilt_set, yaw_quaternions
from planner.analysis.progress import Progress
from planner.analysis.sampling import LegSampler
from planner.model import RobotModel

__all__ = ["SearchRanges", "CylinderGrid", "Workspace", "BoundaryEdges", "search_workspace",
           "IDENTITY"]

#: The level foot (no rotation relative to the hip).
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


@dataclass(frozen=True)
class SearchRanges:
    """Search variables of Table 5.2 and the grid resolution.

    Attributes
    ----------
    z_min, z_max
        Range of the height ``z`` of ``d_H-Fi`` [m] (negative: the foot is below the hip).
    rho_max
        Largest radius [m].
    step
        Grid spacing in ``z`` and ``rho`` [m].
    phi_step
        Grid spacing of ``phi`` [rad].
    tilt_max
        Largest tilt of the agile set [rad] (30 deg).
    tilt_step
        Spacing of the inner tilt rings and of the axis directions on them [rad].
    rim_step
        Arc spacing of the axis directions on the outer (``tilt_max``) ring [rad]; the ring
        where the agile set is decided, so sampled finely.
    yaw_max
        Largest yaw of the standing mode at ``rho = 0`` [rad] (30 deg).
    yaw_step
        Spacing of the yaw samples [rad].
    refine_tol
        Length of the grid edges left after bisecting the extreme reaches [m].
    """

    z_min: float
    z_max: float
    rho_max: float
    step: float = 0.01
    phi_step: float = math.radians(2.0)
    tilt_max: float = math.radians(30.0)
    tilt_step: float = math.radians(10.0)
    rim_step: float = math.radians(2.0)
    yaw_max: float = math.radians(30.0)
    yaw_step: float = math.radians(2.0)
    refine_tol: float = 0.001

    @classmethod
    def table_5_2(cls, model: RobotModel, **overrides: float) -> SearchRanges:
        """Table 5.2 for this model: ``z`` in ``[-length_max, -length_min]``, ``rho`` up to
        ``length_max``; keyword arguments override any field."""
        act = model.actuator
        values = {"z_min": -act.length_max, "z_max": -act.length_min, "rho_max": act.length_max}
        values.update(overrides)
        return cls(**values)

    def grid(self) -> CylinderGrid:
        """The cylindrical grid of these ranges: both ends of every range are nodes, and the
        spacing is ``step`` (``phi_step``) or the next finer one that divides the range."""
        nz = math.ceil((self.z_max - self.z_min) / self.step - 1e-9) + 1
        nr = math.ceil(self.rho_max / self.step - 1e-9) + 1
        nphi = max(math.ceil(2.0 * math.pi / self.phi_step - 1e-9), 1)
        return CylinderGrid(
            z=np.linspace(self.z_min, self.z_max, nz),
            rho=np.linspace(0.0, self.rho_max, nr),
            phi=2.0 * math.pi * np.arange(nphi) / nphi,
        )

    def tilts(self) -> TiltSet:
        """The tilt samples of the agile set."""
        return tilt_set(self.tilt_max, self.tilt_step, self.rim_step)

    def yaws(self) -> np.ndarray:
        """Yaw samples of the standing mode, ``-yaw_max .. yaw_max`` [rad] (includes 0)."""
        n = math.ceil(self.yaw_max / self.yaw_step - 1e-9) if self.yaw_max > 0 else 0
        return np.linspace(-self.yaw_max, self.yaw_max, 2 * n + 1)


@dataclass(frozen=True)
class CylinderGrid:
    """Nodes ``[rho cos(phi), rho sin(phi), z]`` (the ``rho = 0`` nodes of a level coincide).

    Attributes
    ----------
    z, rho, phi
        Node coordinates [m, m, rad]; arrays of the grid are indexed ``[iz, irho, iphi]``.
    """

    z: np.ndarray
    rho: np.ndarray
    phi: np.ndarray

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(self.z), len(self.rho), len(self.phi))

    def points(self) -> np.ndarray:
        """(nz, nrho, nphi, 3) node positions [m]."""
        z, r, p = np.meshgrid(self.z, self.rho, self.phi, indexing="ij")
        return np.stack([r * np.cos(p), r * np.sin(p), z], axis=-1)

    def unique_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Distinct nodes (the axis once per level) and, for every node, the row it maps to.

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            (M, 3) positions [m] and (nz, nrho, nphi) row indices into them.
        """
        nz, nr, nphi = self.shape
        pts = self.points()
        axis = pts[:, 0, 0]  # (nz, 3)
        ring = pts[:, 1:].reshape(-1, 3)
        index = np.empty((nz, nr, nphi), dtype=np.int64)
        index[:, 0, :] = np.arange(nz)[:, None]
        index[:, 1:, :] = nz + np.arange(nz * (nr - 1) * nphi).reshape(nz, nr - 1, nphi)
        return np.concatenate([axis, ring]), index

    def cell_volumes(self) -> np.ndarray:
        """(nz, nrho, nphi) volume each node stands for [m^3] (the axis cell split evenly)."""
        dz = self.z[1] - self.z[0] if len(self.z) > 1 else 1.0
        dr = self.rho[1] - self.rho[0] if len(self.rho) > 1 else 1.0
        dphi = 2.0 * math.pi / len(self.phi)
        vol = np.broadcast_to((self.rho * dr * dphi * dz)[None, :, None], self.shape).copy()
        vol[:, 0, :] = math.pi * (0.5 * dr) ** 2 * dz / len(self.phi)
        return vol


@dataclass(frozen=True)
class BoundaryEdges:
    """Short segments across the boundary of a set, left by bisection.

    Attributes
    ----------
    inside, outside
        (E, 3) end points [m]: ``inside`` passes every check of the set, ``outside`` fails.
    axis
        (E,) which extreme each edge refines: ``"x"``, ``"y"`` (along a ray) or ``"z"``.
    """

    inside: np.ndarray
    outside: np.ndarray
    axis: np.ndarray


@dataclass
class Workspace:
    """Result of :func:`search_workspace`.

    Attributes
    ----------
    ranges, grid
        What was searched.
    leg_id
        The leg.
    constant, agile
        (nz, nrho, nphi) membership of the constant-orientation and agile sets.
    tilts
        The tilt samples of the agile set.
    yaws
        Yaw samples of the standing mode [rad].
    standing_level, standing_tilted
        (nz,) on the ``rho = 0`` column: every yaw passes with the level foot / with every
        tilt of the agile set as well.
    standing_tilt
        (nz,) the largest tilt [rad] up to which every yaw passes with every tilt (0: only
        the level foot; NaN: not even that), on a finer ring spacing (``yaw_step``).
    standing_yaw
        (nz,) the largest ``|yaw|`` [rad] up to which both turning directions pass with every
        tilt of the agile set (NaN: the foot cannot tilt there).
    edges
        Refined boundary edges per set (``"constant"``, ``"agile"``).
    evaluations
        Leg evaluations made.
    seconds
        Wall time of the search [s].
    """

    ranges: SearchRanges
    grid: CylinderGrid
    leg_id: int
    constant: np.ndarray
    agile: np.ndarray
    tilts: TiltSet
    yaws: np.ndarray
    standing_level: np.ndarray
    standing_tilted: np.ndarray
    standing_tilt: np.ndarray
    standing_yaw: np.ndarray
    edges: dict[str, BoundaryEdges] = field(default_factory=dict)
    evaluations: int = 0
    seconds: float = 0.0

    def mask(self, which: str) -> np.ndarray:
        """Membership array of ``"constant"`` or ``"agile"``."""
        if which not in ("constant", "agile"):
            raise ValueError(f"unknown workspace set {which!r}")
        return self.constant if which == "constant" else self.agile

    def points(self, which: str) -> np.ndarray:
        """(M, 3) distinct grid positions ``d_H-Fi`` of a set [m] (the axis once per level)."""
        m = self.mask(which).copy()
        m[:, 0, 1:] = False
        return self.grid.points()[m]

    def volume(self, which: str) -> float:
        """Volume of a set [m^3], the grid cells of its nodes."""
        return float(self.grid.cell_volumes()[self.mask(which)].sum())

    def extremes(self, which: str) -> dict[str, tuple[float, float]]:
        """Extreme reaches ``{"x": (min, max), "y": ..., "z": ...}`` [m] of a set: grid
        nodes and refined boundary points."""
        pts = self.points(which)
        if len(pts) == 0:
            return {a: (math.nan, math.nan) for a in "xyz"}
        edge = self.edges.get(which)
        if edge is not None and len(edge.inside):
            pts = np.concatenate([pts, edge.inside])
        return {a: (float(pts[:, k].min()), float(pts[:, k].max())) for k, a in enumerate("xyz")}

    def clipped(self, which: str) -> list[str]:
        """Faces of the search range the set touches (it may continue beyond them)."""
        m = self.mask(which)
        faces = []
        if m[0].any():
            faces.append(f"z = {self.grid.z[0]:.3f} m")
        if m[-1].any():
            faces.append(f"z = {self.grid.z[-1]:.3f} m")
        if m[:, -1].any():
            faces.append(f"rho = {self.grid.rho[-1]:.3f} m")
        return faces


def _bisect(sampler: LegSampler, inside: np.ndarray, outside: np.ndarray, quats: np.ndarray,
            tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Shrink segments (inside feasible, outside not) to ``tol`` [m], vectorised."""
    lo, hi = inside.copy(), outside.copy()
    if len(lo) == 0:
        return lo, hi
    while np.max(np.linalg.norm(hi - lo, axis=1)) > tol:
        mid = 0.5 * (lo + hi)
        ok = sampler.feasible_for_all(mid, quats)
        lo[ok] = mid[ok]
        hi[~ok] = mid[~ok]
    return lo, hi


def _extreme_edges(grid: CylinderGrid, mask: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid edges leaving ``mask`` near its extreme x, y (outward along a ray) and z."""
    pts = grid.points()
    nz, nr, nphi = grid.shape
    ins, outs, axes = [], [], []
    # outermost node of every ray (z, phi), and the node after it
    has = mask.any(axis=1)
    k = nr - 1 - np.argmax(mask[:, ::-1, :], axis=1)  # (nz, nphi)
    ray = has & (k < nr - 1)
    iz, ip = np.nonzero(ray)
    kk = k[iz, ip]
    p_in, p_out = pts[iz, kk, ip], pts[iz, kk + 1, ip]
    for c, name in ((0, "x"), (1, "y")):
        if len(p_in) == 0:
            break
        v = p_in[:, c]
        near = (v >= v.max() - 1.5 * step) | (v <= v.min() + 1.5 * step)
        ins.append(p_in[near]); outs.append(p_out[near]); axes += [name] * int(near.sum())
    # top and bottom node of every column (rho, phi)
    col = mask.any(axis=0)
    top = nz - 1 - np.argmax(mask[::-1], axis=0)
    bot = np.argmax(mask, axis=0)
    for idx, ok, delta in ((top, col & (top < nz - 1), 1), (bot, col & (bot > 0), -1)):
        ir, ip = np.nonzero(ok)
        if len(ir) == 0:
            continue
        kz = idx[ir, ip]
        z = grid.z[kz]
        near = np.abs(z - (z.max() if delta > 0 else z.min())) <= 1.5 * step
        ins.append(pts[kz[near], ir[near], ip[near]])
        outs.append(pts[kz[near] + delta, ir[near], ip[near]])
        axes += ["z"] * int(near.sum())
    if not ins:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype="<U1")
    p_in, p_out = np.concatenate(ins), np.concatenate(outs)
    # the axis nodes of a level coincide: keep one edge per distinct pair
    _, keep = np.unique(np.round(np.hstack([p_in, p_out]), 9), axis=0, return_index=True)
    keep = np.sort(keep)
    return p_in[keep], p_out[keep], np.array(axes)[keep]


def _standing_tilt(sampler: LegSampler, column: np.ndarray, level: np.ndarray,
                   yaw_q: np.ndarray, ranges: SearchRanges) -> np.ndarray:
    """Per height of the axis column: the largest tilt [rad], in steps of ``yaw_step``, up
    to which every yaw with every tilt (axes every ``tilt_step`` of arc) passes; 0 where
    only the level foot spins, NaN where not even that."""
    out = np.where(level, 0.0, np.nan)
    fine = tilt_set(ranges.tilt_max, ranges.yaw_step, ranges.tilt_step)
    alive = np.nonzero(level)[0]
    for g in np.unique(fine.tilt[fine.tilt > 0]):  # rings from the inside out
        if len(alive) == 0:
            break
        ring = fine.quaternions[np.isclose(fine.tilt, g)]
        spin = quat_product(yaw_q[:, None, :], ring[None, :, :]).reshape(-1, 4)
        ok = sampler.feasible_for_all(column[alive], spin)
        alive = alive[ok]
        out[alive] = g
    return out


def _standing_yaw(sampler: LegSampler, column: np.ndarray, tilts: TiltSet,
                  yaws: np.ndarray) -> np.ndarray:
    """Per height of the axis column: the largest ``|yaw|`` [rad] of the yaw samples up to
    which both turning directions pass with every tilt of the agile set (NaN where the foot
    cannot even tilt there)."""
    out = np.full(len(column), np.nan)
    alive = np.arange(len(column))
    for psi in np.unique(np.abs(yaws)):  # from 0 outwards
        if len(alive) == 0:
            break
        turn = yaw_quaternions(np.array([psi, -psi]) if psi > 0 else np.zeros(1))
        spin = quat_product(turn[:, None, :], tilts.quaternions[None, :, :]).reshape(-1, 4)
        alive = alive[sampler.feasible_for_all(column[alive], spin)]
        out[alive] = psi
    return out


def search_workspace(
    model: RobotModel,
    ranges: SearchRanges | None = None,
    leg_id: int = 1,
    sampler: LegSampler | None = None,
    prefilter: bool = True,
    refine: bool = True,
    progress: bool | None = None,
) -> Workspace:
    """Agile, constant-orientation and standing workspaces of one leg (5.2.4, Table 5.2).

    Parameters
    ----------
    model
        Robot description.
    ranges
        Search ranges and resolution (default :meth:`SearchRanges.table_5_2`).
    leg_id
        Leg to study (the source studies leg 1).
    sampler
        A :class:`LegSampler` of this model and leg to reuse.
    prefilter
        Search the agile set only among constant-orientation points (exact, since the level
        foot is one of the tilts); False evaluates every tilt at every node.
    refine
        Bisect the grid edges at the extreme reaches down to ``ranges.refine_tol``.
    progress
        Draw a progress bar on stderr (default: when stderr is a terminal).

    Returns
    -------
    Workspace
    """
    ranges = ranges or SearchRanges.table_5_2(model)
    sampler = sampler or LegSampler(model, leg_id)
    if sampler.leg_id != leg_id:
        raise ValueError(f"sampler is for leg {sampler.leg_id}, not leg {leg_id}")
    start = time.perf_counter()
    ev0 = sampler.evaluations
    grid = ranges.grid()
    tilts = ranges.tilts()
    yaws = ranges.yaws()
    unique, index = grid.unique_points()
    n = len(unique)
    with Progress("workspace", n * (1 + (0 if prefilter else len(tilts))), progress) as bar:
        level = sampler.feasible(unique, IDENTITY, progress=bar)
        if prefilter:
            cand = np.nonzero(level)[0]
            bar.grow(len(cand) * (len(tilts) - 1))
            agile_u = np.zeros(n, bool)
            agile_u[cand] = sampler.feasible_for_all(unique[cand], tilts.quaternions[:-1], progress=bar)
        else:
            agile_u = sampler.feasible_for_all(unique, tilts.quaternions, progress=bar)
    constant = level[index]
    agile = agile_u[index]
    # standing mode: the rho = 0 column
    column = unique[: len(grid.z)]
    yaw_q = yaw_quaternions(yaws)
    spin = quat_product(yaw_q[:, None, :], tilts.quaternions[None, :, :]).reshape(-1, 4)
    standing_level = sampler.feasible_for_all(column, yaw_q)
    standing_tilted = standing_level.copy()
    standing_tilted[standing_level] = sampler.feasible_for_all(column[standing_level], spin)
    ws = Workspace(ranges=ranges, grid=grid, leg_id=leg_id, constant=constant, agile=agile,
                   tilts=tilts, yaws=yaws, standing_level=standing_level,
                   standing_tilted=standing_tilted,
                   standing_tilt=_standing_tilt(sampler, column, standing_level, yaw_q, ranges),
                   standing_yaw=_standing_yaw(sampler, column, tilts, yaws))
    if refine:
        for which, quats in (("constant", IDENTITY[None]), ("agile", tilts.quaternions)):
            spacing = max(np.diff(grid.z).max(initial=0.0), np.diff(grid.rho).max(initial=0.0))
            p_in, p_out, axes = _extreme_edges(grid, ws.mask(which), spacing)
            lo, hi = _bisect(sampler, p_in, p_out, quats, ranges.refine_tol)
            ws.edges[which] = BoundaryEdges(inside=lo, outside=hi, axis=axes)
    ws.evaluations = sampler.evaluations - ev0
    ws.seconds = time.perf_counter() - start
    return ws
