"""The ground the feet stand on: planar patches, flat ground elsewhere.

A :class:`Terrain` is a list of :class:`Patch` es, each a plane over an outline given in the
world x-y plane (convex or not), and a default ground (flat at ``z = 0``, or none). It answers
the questions the planner and the check ask of the ground:

- the height and the upward normal of the ground under points (:meth:`Terrain.height_at`,
  :meth:`Terrain.normal_at`);
- the highest ground over a region (:meth:`Terrain.highest_in`): what a swinging sole must
  clear;
- a foothold: the pose of a foot whose sole lies flat on the patch under it, keeping the
  foot's heading (:meth:`Terrain.foothold`), the source's terrain adaption of the foot
  platform (5.4, case 4); a sole across a patch's edge is refused.

Conventions: world frame, z up [m]; a patch's ``z`` is the height of its plane at the first
vertex of its outline; its ``normal`` the plane's upward unit normal. Orientations are
``rpy`` = roll, pitch, yaw [rad] of ``Rz(yaw) Ry(pitch) Rx(roll)``, as everywhere in the planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from planner.errors import ErrorCode, PlannerError
from planner.model_types import polygon_signed_area
from planner.polygons import SAMPLE_SPACING, inside, overlap_points, sample_points, self_intersection

__all__ = ["Patch", "Terrain", "TerrainError", "FLAT", "contact_frame", "rpy_of_frame", "sample_points"]

#: a patch normal must be a unit vector to this tolerance
NORMAL_TOLERANCE = 1e-6
#: steepest patch accepted [rad]: far beyond any slope the legs reach, below walls
MAX_TILT = math.radians(60.0)
#: two planes are the same over an overlap when they differ by less than this there [m]
SAME_PLANE_TOLERANCE = 1e-6
MAX_PATCHES = 200
MAX_VERTICES = 200


class TerrainError(PlannerError, ValueError):
    """Bad terrain input; ``details['field']`` names the field (a dotted path)."""

    code = ErrorCode.INVALID_REQUEST

    def __init__(self, field: str, problem: str, **details: Any) -> None:
        super().__init__(f"field '{field}': {problem}", field=field, **details)
        self.field = field


@dataclass(frozen=True)
class Patch:
    """A planar patch of ground.

    Attributes
    ----------
    polygon
        (k, 2) outline projected on the world x-y plane [m], simple (convex or not).
    z
        Height of the patch plane at ``polygon[0]`` [m].
    normal
        (3,) upward unit normal of the plane.
    """

    polygon: np.ndarray
    z: float
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def plane_height(self, xy: np.ndarray) -> np.ndarray:
        """(N,) height of the patch's plane above points (N, 2) [m] (inside the outline or not)."""
        n = self.normal
        d = np.asarray(xy, float) - self.polygon[0]
        return self.z - (n[0] * d[..., 0] + n[1] * d[..., 1]) / n[2]

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """(N,) whether points (N, 2) lie over the patch."""
        pts = np.atleast_2d(np.asarray(xy, float))
        lo, hi = self.polygon.min(axis=0) - 1e-9, self.polygon.max(axis=0) + 1e-9
        near = np.all((pts >= lo) & (pts <= hi), axis=1)  # (only those in its bounding box)
        out = np.zeros(len(pts), bool)
        if near.any():
            out[near] = inside(pts[near], self.polygon)
        return out

    @property
    def level(self) -> bool:
        return bool(abs(self.normal[0]) < 1e-12 and abs(self.normal[1]) < 1e-12)

    def to_dict(self) -> dict[str, Any]:
        return {"polygon": self.polygon.tolist(), "z": float(self.z), "normal": self.normal.tolist()}


@dataclass(frozen=True)
class Terrain:
    """Planar patches over a default ground (see the module docstring).

    Attributes
    ----------
    patches
        The patches; they may touch and may overlap only where they are the same plane.
    default
        Height of the flat ground where no patch lies [m], or None: no ground there.
    """

    patches: tuple[Patch, ...] = ()
    default: float | None = 0.0

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, obj: Any, field: str = "terrain") -> Terrain:
        """Read and validate a terrain (the request's and problem files' ``terrain``).

        Raises
        ------
        TerrainError
            Naming the bad field: a missing or malformed outline, a self-intersecting one, a
            zero-area one, a non-unit or downward normal, overlapping patches at different
            heights.
        """
        if obj is None:
            return FLAT
        if not isinstance(obj, Mapping):
            raise TerrainError(field, "must be an object {patches: [...], default: height or null}")
        unknown = set(obj) - {"patches", "default"}
        if unknown:
            raise TerrainError(f"{field}.{sorted(unknown)[0]}", "unknown field (terrain fields: patches, default)")
        default: float | None = 0.0
        if "default" in obj:
            default = None if obj["default"] is None else _finite(obj["default"], f"{field}.default", 100.0)
        raw = obj.get("patches", [])
        if not isinstance(raw, Sequence) or isinstance(raw, (str, bytes)):
            raise TerrainError(f"{field}.patches", "must be a list of patches")
        if len(raw) > MAX_PATCHES:
            raise TerrainError(f"{field}.patches", f"{len(raw)} patches, at most {MAX_PATCHES}")
        patches = tuple(_patch(p, f"{field}.patches[{i}]") for i, p in enumerate(raw))
        terrain = cls(patches, default)
        terrain._check_overlaps(f"{field}.patches")
        return terrain

    def _check_overlaps(self, field: str) -> None:
        for i, a in enumerate(self.patches):
            for j in range(i + 1, len(self.patches)):
                b = self.patches[j]
                shared = overlap_points(a.polygon, b.polygon)
                if shared.size == 0:
                    continue
                gap = np.abs(a.plane_height(shared) - b.plane_height(shared)).max()
                if gap > SAME_PLANE_TOLERANCE:
                    raise TerrainError(f"{field}[{j}]", f"overlaps patch {i} at a different height "
                                                        f"({gap:.3g} m apart there); patches may touch, not overlap",
                                       other=i)

    def to_dict(self) -> dict[str, Any]:
        """The terrain as the contract writes it (what a plan echoes)."""
        return {"patches": [p.to_dict() for p in self.patches], "default": self.default}

    @property
    def is_flat(self) -> bool:
        """Flat ground at z = 0 everywhere (no patch differs from it)."""
        return self.default == 0.0 and all(p.level and abs(p.z) < 1e-12 for p in self.patches)

    # ------------------------------------------------------------------ queries
    def patch_index(self, xy: np.ndarray) -> np.ndarray:
        """(N,) index of the patch over each point (N, 2), -1 for the default ground (the
        highest patch where several of the same plane overlap: any of them)."""
        pts = np.atleast_2d(np.asarray(xy, float))
        out = np.full(len(pts), -1)
        for i, patch in enumerate(self.patches):
            free = out < 0
            if free.any():
                hit = np.zeros(len(pts), bool)
                hit[free] = patch.contains(pts[free])
                out[hit] = i
        return out

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """(N,) ground height under points (N, 2) [m]; NaN where there is no ground."""
        pts = np.atleast_2d(np.asarray(xy, float))
        idx = self.patch_index(pts)
        out = np.full(len(pts), np.nan if self.default is None else float(self.default))
        for i in np.unique(idx[idx >= 0]):
            on = idx == i
            out[on] = self.patches[i].plane_height(pts[on])
        return out

    def plane_under(self, xy: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """The plane of the ground under the point ``xy`` (2,) (its patch's, or the default
        ground's), as its height at points (N, 2) [m] (NaN: no ground under ``xy``)."""
        i = int(self.patch_index(np.asarray(xy, float)[None])[0])
        if i >= 0:
            return self.patches[i].plane_height
        height = np.nan if self.default is None else float(self.default)
        return lambda pts: np.full(len(np.atleast_2d(pts)), height)

    def normal_at(self, xy: np.ndarray) -> np.ndarray:
        """(N, 3) upward unit normal of the ground under points (N, 2)."""
        idx = self.patch_index(xy)
        out = np.tile([0.0, 0.0, 1.0], (len(idx), 1))
        for i in np.unique(idx[idx >= 0]):
            out[idx == i] = self.patches[i].normal
        return out

    def highest_in(self, polygon: np.ndarray) -> float:
        """Highest ground over a region (k, 2) of the x-y plane [m] (its outline and a grid
        inside, every :data:`SAMPLE_SPACING`, plus the patches' vertices inside it)."""
        return float(self.highest_in_each([polygon])[0])

    def highest_along(self, polygon: np.ndarray, shifts: np.ndarray,
                      relative_to: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """(M,) :meth:`highest_in` of the region (k, 2) moved by each of M shifts (M, 2), in
        one height query [m] (-inf where a moved region has no ground under it); with
        ``relative_to`` (a plane's height at points (N, 2)), the highest height above it."""
        poly, shifts = np.asarray(polygon, float), np.atleast_2d(np.asarray(shifts, float))
        base = sample_points(poly)
        pts = (base[None] + shifts[:, None]).reshape(-1, 2)
        owner = np.repeat(np.arange(len(shifts)), len(base))
        for p in self.patches:  # the patch's vertices inside each moved region
            for v in p.polygon:
                hit = np.flatnonzero(inside(v[None] - shifts, poly))
                if len(hit):
                    pts, owner = np.concatenate([pts, np.tile(v, (len(hit), 1))]), np.concatenate([owner, hit])
        return self._highest_of(pts, owner, len(shifts), relative_to)

    def highest_in_each(self, polygons: Sequence[np.ndarray],
                        relative_to: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """(M,) :meth:`highest_in` of each of M regions (k, 2), in one height query [m]
        (-inf where a region has no ground under it); with ``relative_to`` (a plane's height
        at points (N, 2)), the highest height above it."""
        pts, owner = [], []
        for j, polygon in enumerate(polygons):
            poly = np.asarray(polygon, float)
            region = [sample_points(poly)]
            for p in self.patches:
                inner = p.polygon[inside(p.polygon, poly)]
                if len(inner):
                    region.append(inner)
            region_pts = np.concatenate(region)
            pts.append(region_pts)
            owner.append(np.full(len(region_pts), j))
        if not pts:
            return np.zeros(0)
        return self._highest_of(np.concatenate(pts), np.concatenate(owner), len(polygons), relative_to)

    def _highest_of(self, points: np.ndarray, owner: np.ndarray, m: int,
                    relative_to: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
        """(m,) highest ground under the points (N, 2) of each region ``owner`` (N,) [m]
        (above the plane ``relative_to`` when given), -inf for a region with no ground under
        any of its points."""
        out = np.full(m, -math.inf)
        h = self.height_at(points)
        if relative_to is not None:
            h = h - relative_to(points)
        ok = np.isfinite(h)
        np.maximum.at(out, owner[ok], h[ok])
        return out

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """(N,) height of 3-D points (N, 3) above the ground under them [m] (inf where there
        is no ground)."""
        pts = np.asarray(points, float)
        h = self.height_at(pts[:, :2])
        return np.where(np.isnan(h), np.inf, pts[:, 2] - h)

    def foothold(self, xy: np.ndarray, yaw: float, sole: np.ndarray, sole_offset: float,
                 field: str = "foothold") -> tuple[np.ndarray, np.ndarray]:
        """The pose of a foot whose sole lies flat on the ground under ``xy``.

        Parameters
        ----------
        xy
            (2,) foot origin, world x-y [m].
        yaw
            Heading of the foot [rad]: its x axis projects onto ``(cos yaw, sin yaw)``.
        sole
            (k, 2) sole outline in the foot frame [m], at ``z = -sole_offset``.
        sole_offset
            Height of the foot origin above its sole plane [m].
        field
            What to name in an error.

        Returns
        -------
        p, rpy
            (3,) foot origin [m] and (3,) orientation [rad]: the foot's z axis along the
            patch normal, the sole plane on the patch plane.

        Raises
        ------
        TerrainError
            No ground under the sole, or the sole across an edge (its points on more than one
            patch, or partly off every patch).
        """
        xy = np.asarray(xy, float)
        below = self.patch_index(xy[None])[0]
        normal = self.patches[below].normal if below >= 0 else np.array([0.0, 0.0, 1.0])
        frame = _heading_frame(normal, yaw)
        plane_z = (self.patches[below].plane_height(xy[None])[0] if below >= 0
                   else (np.nan if self.default is None else float(self.default)))
        if not np.isfinite(plane_z):
            raise TerrainError(field, f"no ground under the foot at ({xy[0]:.3f}, {xy[1]:.3f}) m",
                               x=float(xy[0]), y=float(xy[1]))
        # the origin sits sole_offset above the plane along the normal: on an inclined
        # plane the sole point under it is off xy horizontally
        shift = sole_offset * normal
        base_xy = xy - shift[:2]
        base_z = self.patches[below].plane_height(base_xy[None])[0] if below >= 0 else plane_z
        origin = np.array([xy[0], xy[1], base_z + shift[2]])
        pts = sample_points(np.asarray(sole, float), spacing=2 * SAMPLE_SPACING)
        world = origin + np.column_stack([pts, np.full(len(pts), -sole_offset)]) @ frame.T
        # every point of the sole on the ground (patches of one plane may meet under it)
        gap = np.abs(self.height_at(world[:, :2]) - world[:, 2])
        bad = ~(gap <= 1e-6)
        if bad.any():
            k = int(np.argmax(bad))
            other = int(self.patch_index(world[k : k + 1, :2])[0])
            here = f"patch {below}" if below >= 0 else "the default ground"
            there = f"patch {other}" if other >= 0 else ("no ground" if self.default is None else "the default ground")
            raise TerrainError(field, f"the sole at ({xy[0]:.3f}, {xy[1]:.3f}) m lies across an edge: part of it "
                                      f"on {here}, part over {there}", x=float(xy[0]), y=float(xy[1]))
        return origin, rpy_of_frame(frame)


def _finite(value: Any, field: str, bound: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TerrainError(field, f"must be a number, not {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v) or abs(v) > bound:
        raise TerrainError(field, f"must be finite and within +-{bound:g} m", value=v)
    return v


def _patch(obj: Any, field: str) -> Patch:
    if not isinstance(obj, Mapping):
        raise TerrainError(field, "must be an object {polygon, z, normal}")
    unknown = set(obj) - {"polygon", "z", "normal"}
    if unknown:
        raise TerrainError(f"{field}.{sorted(unknown)[0]}", "unknown field (patch fields: polygon, z, normal)")
    for key in ("polygon", "z"):
        if key not in obj:
            raise TerrainError(f"{field}.{key}", "missing")
    raw = obj["polygon"]
    if (not isinstance(raw, Sequence) or isinstance(raw, (str, bytes)) or not 3 <= len(raw) <= MAX_VERTICES):
        raise TerrainError(f"{field}.polygon", f"must list 3 to {MAX_VERTICES} vertices [x, y]")
    verts = []
    for k, v in enumerate(raw):
        if not isinstance(v, Sequence) or isinstance(v, (str, bytes)) or len(v) != 2:
            raise TerrainError(f"{field}.polygon[{k}]", "must be a vertex [x, y]")
        verts.append([_finite(c, f"{field}.polygon[{k}]", 1000.0) for c in v])
    poly = np.array(verts, float)
    if np.any(np.linalg.norm(np.roll(poly, -1, 0) - poly, axis=1) < 1e-9):
        raise TerrainError(f"{field}.polygon", "repeats a vertex")
    crossing = self_intersection(poly)
    if crossing is not None:
        i, j = crossing
        raise TerrainError(f"{field}.polygon", f"intersects itself (edges {i} and {j} meet)", edges=[i, j])
    if abs(polygon_signed_area(poly)) < 1e-8:
        raise TerrainError(f"{field}.polygon", "has no area")
    z = _finite(obj["z"], f"{field}.z", 100.0)
    normal = np.array([0.0, 0.0, 1.0])
    if obj.get("normal") is not None:
        raw_n = obj["normal"]
        if not isinstance(raw_n, Sequence) or isinstance(raw_n, (str, bytes)) or len(raw_n) != 3:
            raise TerrainError(f"{field}.normal", "must be [nx, ny, nz]")
        normal = np.array([_finite(c, f"{field}.normal[{k}]", 10.0) for k, c in enumerate(raw_n)])
        norm = float(np.linalg.norm(normal))
        if abs(norm - 1.0) > NORMAL_TOLERANCE:
            raise TerrainError(f"{field}.normal", f"must be a unit vector (its norm is {norm:.9g})", value=norm)
        if normal[2] <= 0.0:
            raise TerrainError(f"{field}.normal", "must point upwards (nz > 0)", value=float(normal[2]))
        tilt = math.acos(min(1.0, normal[2]))
        if tilt > MAX_TILT:
            raise TerrainError(f"{field}.normal", f"tilts {math.degrees(tilt):.1f} deg, at most "
                                                  f"{math.degrees(MAX_TILT):.0f} deg", value=tilt,
                               bound=MAX_TILT)
        normal = normal / norm
    # (outlines kept counter-clockwise: the sampling and the plots do not care, the docs do)
    if polygon_signed_area(poly) < 0:
        # reversing keeps vertex 0 first, so z stays the height at polygon[0]
        poly = np.concatenate([poly[:1], poly[:0:-1]])
    return Patch(poly, z, normal)


def _heading_frame(normal: np.ndarray, yaw: float) -> np.ndarray:
    """Rotation (3, 3) whose z axis is ``normal`` and whose x axis lies in the vertical plane
    of heading ``yaw``."""
    n = np.asarray(normal, float)
    heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    # the heading tilted in its vertical plane until it lies in the sole plane: the foot's
    # yaw (rpy) is then the heading exactly
    x = heading - (np.dot(heading, n) / n[2]) * np.array([0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(n, x)
    return np.column_stack([x, y, n])


def rpy_of_frame(rot: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw [rad] of a rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` (3, 3)."""
    pitch = math.asin(-max(-1.0, min(1.0, rot[2, 0])))
    roll = math.atan2(rot[2, 1], rot[2, 2])
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    return np.array([roll, pitch, yaw])


def contact_frame(z_axis: np.ndarray) -> np.ndarray:
    """(..., 3, 3) contact frames: the least rotation that takes the world z axis onto each
    unit ``z_axis`` (..., 3), a sole's normal. On level ground it is the identity, so that a
    wrench's components in it are its world components: the contact rows on a patch reduce to
    the flat ground's exactly.
    """
    n = np.asarray(z_axis, float)
    k = np.cross([0.0, 0.0, 1.0], n)  # axis * sin(angle)
    c = n[..., 2]
    kx = np.zeros(n.shape[:-1] + (3, 3))
    kx[..., 0, 1], kx[..., 0, 2], kx[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    kx[..., 1, 0], kx[..., 2, 0], kx[..., 2, 1] = k[..., 2], -k[..., 1], k[..., 0]
    # Rodrigues: R = I + [k]x + [k]x^2 / (1 + c)
    eye = np.broadcast_to(np.eye(3), kx.shape)
    return eye + kx + (kx @ kx) / (1.0 + c)[..., None, None]


#: flat ground at z = 0, no patches: the planner's ground when a request gives none
FLAT = Terrain()
