"""three.js scene objects as the JSON that three.js's ``ObjectLoader`` reads (format 4.5).

This is only a description of shapes (vertices, faces, colours, local transforms); drawing
them is three.js's, inside meshcat's viewer. Lengths in metres; colours as ``(r, g, b)`` in
0..1; a ``matrix`` is a 4x4 homogeneous transform from the object's frame to its parent's.
Every uuid is derived from the object's name, so the same plan gives the same file.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["Color", "mesh_object", "line_object", "cylinder_geometry", "sphere_geometry", "prism_geometry",
           "surface_geometry", "triangulate", "hex_color", "translation", "IDENTITY"]

Color = tuple[float, float, float]
IDENTITY = np.eye(4)


def hex_color(color: Color) -> int:
    """``(r, g, b)`` in 0..1 as the integer three.js stores (0xRRGGBB)."""
    r, g, b = (int(round(255 * min(1.0, max(0.0, c)))) for c in color)
    return (r << 16) | (g << 8) | b


def translation(x: float, y: float, z: float) -> np.ndarray:
    """The 4x4 transform of a translation [m]."""
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def _matrix(m: np.ndarray) -> list[float]:
    """Column-major, as three.js's ``Matrix4.fromArray``."""
    return [round(float(v), 6) for v in np.asarray(m, float).T.ravel()]


def _floats(a: np.ndarray) -> list[float]:
    return [round(float(v), 5) for v in np.asarray(a, float).ravel()]


def cylinder_geometry(radius: float, z0: float, z1: float, segments: int = 20) -> tuple[dict, np.ndarray]:
    """A solid cylinder along z from ``z0`` to ``z1`` [m]: the geometry (three.js's
    ``CylinderGeometry`` lies along y) and the local transform that stands it on z."""
    geometry = {"type": "CylinderGeometry", "radiusTop": radius, "radiusBottom": radius,
                "height": abs(z1 - z0), "radialSegments": segments, "heightSegments": 1, "openEnded": False}
    local = translation(0.0, 0.0, 0.5 * (z0 + z1))
    local[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]  # y -> z
    return geometry, local


def sphere_geometry(radius: float, segments: int = 12) -> dict:
    """A sphere of ``radius`` [m] about the local origin."""
    return {"type": "SphereGeometry", "radius": radius, "widthSegments": segments, "heightSegments": segments // 2}


def _buffer_geometry(vertices: np.ndarray, faces: np.ndarray) -> dict:
    return {"type": "BufferGeometry",
            "data": {"attributes": {"position": {"itemSize": 3, "type": "Float32Array",
                                                 "array": _floats(vertices), "normalized": False}},
                     "index": {"type": "Uint32Array", "array": [int(i) for i in np.asarray(faces).ravel()]}}}


def _is_ear(poly: np.ndarray, ring: list[int], k: int) -> bool:
    a, b, c = poly[ring[k - 1]], poly[ring[k]], poly[ring[(k + 1) % len(ring)]]
    if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) <= 0.0:
        return False  # a reflex (or flat) corner
    for j in ring:
        p = poly[j]
        if j in (ring[k - 1], ring[k], ring[(k + 1) % len(ring)]):
            continue
        d1 = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        d2 = (c[0] - b[0]) * (p[1] - b[1]) - (c[1] - b[1]) * (p[0] - b[0])
        d3 = (a[0] - c[0]) * (p[1] - c[1]) - (a[1] - c[1]) * (p[0] - c[0])
        if d1 >= 0.0 and d2 >= 0.0 and d3 >= 0.0:
            return False  # another vertex inside the triangle
    return True


def triangulate(polygon: np.ndarray) -> np.ndarray:
    """Triangles (k, 3) of vertex indices covering a simple polygon, convex or not (ear
    clipping); the triangles are counter-clockwise whatever the polygon's orientation."""
    poly = np.asarray(polygon, float)[:, :2]
    area = 0.5 * float(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1]))
    ring = list(range(len(poly))) if area >= 0.0 else list(range(len(poly)))[::-1]
    tris = []
    while len(ring) > 3:
        for k in range(len(ring)):
            if _is_ear(poly, ring, k):
                tris.append((ring[k - 1], ring[k], ring[(k + 1) % len(ring)]))
                del ring[k]
                break
        else:  # degenerate (self-touching) outline: fan out what is left
            tris += [(ring[0], ring[i], ring[i + 1]) for i in range(1, len(ring) - 1)]
            ring = []
    if len(ring) == 3:
        tris.append(tuple(ring))
    return np.array(tris, dtype=int).reshape(-1, 3)


def prism_geometry(polygon: np.ndarray, z0: float, z1: float) -> dict:
    """A slab: a simple polygon (n, 2) in the x-y plane [m] extruded from ``z0`` to ``z1``."""
    poly = np.asarray(polygon, float)[:, :2]
    n = len(poly)
    vertices = np.vstack([np.column_stack([poly, np.full(n, z0)]), np.column_stack([poly, np.full(n, z1)])])
    cap = triangulate(poly)
    faces = [cap[:, ::-1], cap + n]  # bottom facing down, top facing up
    ccw = 0.5 * float(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])) >= 0.0
    for i in range(n):
        j = (i + 1) % n
        quad = [(i, j, j + n), (i, j + n, i + n)] if ccw else [(j, i, i + n), (j, i + n, j + n)]
        faces.append(np.array(quad))
    return _buffer_geometry(vertices, np.vstack(faces))


def surface_geometry(vertices: np.ndarray, outline: np.ndarray) -> dict:
    """A flat surface through 3-D ``vertices`` (n, 3) [m] whose x-y projection is the simple
    polygon ``outline`` (n, 2) (a terrain patch); faces up."""
    return _buffer_geometry(np.asarray(vertices, float), triangulate(outline))


def _material(name: str, kind: str, color: Color, opacity: float, **extra: Any) -> dict:
    mat = {"uuid": f"mat-{name}", "type": kind, "color": hex_color(color), "opacity": opacity,
           "transparent": opacity < 1.0, **extra}
    return mat


def _object(name: str, kind: str, geometry: dict, material: dict, matrix: np.ndarray) -> dict:
    geometry = {"uuid": f"geo-{name}", **geometry}
    return {"metadata": {"version": 4.5, "type": "Object", "generator": "centaurob"},
            "geometries": [geometry], "materials": [material],
            "object": {"uuid": f"obj-{name}", "type": kind, "name": name, "geometry": geometry["uuid"],
                       "material": material["uuid"], "matrix": _matrix(matrix)}}


def mesh_object(name: str, geometry: dict, color: Color, *, opacity: float = 1.0,
                matrix: np.ndarray = IDENTITY, flat: bool = False) -> dict:
    """A shaded solid (Phong material, its own, so that its colour can be animated alone)."""
    extra = {"flatShading": True} if flat else {}
    return _object(name, "Mesh", geometry, _material(name, "MeshPhongMaterial", color, opacity, **extra), matrix)


def line_object(name: str, points: Sequence[Sequence[float]] | np.ndarray, color: Color, *,
                closed: bool = False, segments: bool = False, opacity: float = 1.0) -> dict:
    """A polyline through 3-D ``points`` [m] (a loop when ``closed``; separate segments, point
    pairs, when ``segments``)."""
    pts = np.asarray(points, float).reshape(-1, 3)
    geometry = {"type": "BufferGeometry",
                "data": {"attributes": {"position": {"itemSize": 3, "type": "Float32Array",
                                                     "array": _floats(pts), "normalized": False}}}}
    kind = "LineSegments" if segments else "LineLoop" if closed else "Line"
    return _object(name, kind, geometry, _material(name, "LineBasicMaterial", color, opacity), IDENTITY)
