"""Simple polygons of the world x-y plane: inside tests, self-intersection, sample points and
overlaps (the terrain's outlines and the soles) [m]."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["inside", "on_boundary", "segments_cross", "self_intersection", "sample_points", "overlap_points",
           "SAMPLE_SPACING"]

#: spacing of the points at which a region's or a sole's ground is sampled [m]
SAMPLE_SPACING = 0.01


def inside(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(N,) whether points (N, 2) lie inside a simple polygon (k, 2) (even-odd rule; points
    on an edge count as inside)."""
    x, y = points[:, 0:1], points[:, 1:2]
    a, b = polygon, np.roll(polygon, -1, axis=0)
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    crosses = (ay > y) != (by > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = ax + (y - ay) * (bx - ax) / (by - ay)
    hit = (np.count_nonzero(crosses & (x < x_at), axis=1) % 2) == 1
    out = ~hit
    if out.any():  # (the boundary test only where the even-odd rule says outside)
        hit[out] = on_boundary(points[out], polygon)
    return hit


def on_boundary(points: np.ndarray, polygon: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """(N,) whether points (N, 2) lie within ``tol`` [m] of a polygon's (k, 2) outline."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("nkj,kj->nk", points[:, None, :] - a[None], ab) / np.einsum("kj,kj->k", ab, ab), 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return (np.linalg.norm(points[:, None, :] - closest, axis=2) <= tol).any(axis=1)


def segments_cross(p1, p2, q1, q2) -> bool:
    """Whether two closed segments share a point."""
    def orient(a, b, c) -> float:
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    def on(a, b, c) -> bool:  # c on segment ab, given collinear
        return min(a[0], b[0]) - 1e-12 <= c[0] <= max(a[0], b[0]) + 1e-12 and \
            min(a[1], b[1]) - 1e-12 <= c[1] <= max(a[1], b[1]) + 1e-12

    d1, d2, d3, d4 = orient(q1, q2, p1), orient(q1, q2, p2), orient(p1, p2, q1), orient(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 * d2 < 0 and d3 * d4 < 0:
        return True
    eps = 1e-15
    return ((abs(d1) <= eps and on(q1, q2, p1)) or (abs(d2) <= eps and on(q1, q2, p2))
            or (abs(d3) <= eps and on(p1, p2, q1)) or (abs(d4) <= eps and on(p1, p2, q2)))


def self_intersection(polygon: np.ndarray) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges of a closed outline that meet, or None."""
    k = len(polygon)
    for i in range(k):
        for j in range(i + 2, k):
            if i == 0 and j == k - 1:
                continue  # adjacent through the closing vertex
            if segments_cross(polygon[i], polygon[(i + 1) % k], polygon[j], polygon[(j + 1) % k]):
                return i, j
    return None


def sample_points(polygon: np.ndarray, spacing: float = SAMPLE_SPACING) -> np.ndarray:
    """Points of a polygon (k, 2): its vertices, points along its edges every ``spacing`` and a
    grid inside [m]."""
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)
    nx, ny = (max(2, int(math.ceil((hi[i] - lo[i]) / spacing)) + 1) for i in (0, 1))
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    grid = grid[inside(grid, polygon)]
    edges = [polygon]
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        n = max(2, int(math.ceil(np.linalg.norm(b - a) / spacing)) + 1)
        edges.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    return np.concatenate([grid] + edges)


def overlap_points(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Points where two outlines overlap with positive area (sampled), (M, 2)."""
    lo, hi = np.maximum(a.min(0), b.min(0)), np.minimum(a.max(0), b.max(0))
    if np.any(hi - lo <= 1e-9):
        return np.zeros((0, 2))
    spacing = min(SAMPLE_SPACING, 0.25 * float(np.min(hi - lo)))
    nx, ny = (int(math.ceil((hi[i] - lo[i]) / spacing)) + 1 for i in (0, 1))
    nx, ny = min(nx, 400), min(ny, 400)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    # interior points only: patches that merely touch along an edge do not overlap
    strict = lambda poly: inside(pts, poly) & ~on_boundary(pts, poly, tol=1e-7)
    return pts[strict(a) & strict(b)]
