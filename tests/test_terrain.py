"""Terrain (issue 21): patches, validation, footholds, contact frames, contact rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.dynamics.inverse import DoubleSupportSystem
from planner.model import load
from planner.trajectory.coordinates import matrix_from_rpy
from planner.stability import cop_in_contact_frame, fri_from_wrench
from planner.stability.load_split import FootContacts, _contact_rows
from planner.terrain import Terrain, TerrainError, contact_frame, rpy_of_frame

SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]


def _terrain(*patches, **kw):
    return Terrain.from_dict({"patches": list(patches), **kw})


def _tilted(angle_deg: float, about: str = "x") -> list[float]:
    a = math.radians(angle_deg)
    return [0.0, -math.sin(a), math.cos(a)] if about == "x" else [math.sin(a), 0.0, math.cos(a)]


@pytest.mark.parametrize("bad, field, words", [
    ({"patches": [{"polygon": [[0, 0], [1, 1], [1, 0], [0, 1]], "z": 0}]}, "terrain.patches[0].polygon",
     "intersects itself"),
    ({"patches": [{"polygon": SQUARE, "z": 0, "normal": [0, 0, 2]}]}, "terrain.patches[0].normal", "unit"),
    ({"patches": [{"polygon": SQUARE, "z": 0, "normal": [0, 0, -1]}]}, "terrain.patches[0].normal", "upwards"),
    ({"patches": [{"polygon": SQUARE, "z": 0}, {"polygon": [[0.5, 0.2], [2, 0.2], [2, 0.8]], "z": 0.1}]},
     "terrain.patches[1]", "overlaps patch 0"),
    ({"patches": [{"polygon": [[0, 0], [1, 0]], "z": 0}]}, "terrain.patches[0].polygon", "3 to"),
    ({"patches": [{"polygon": SQUARE}]}, "terrain.patches[0].z", "missing"),
    ({"patches": [{"polygon": SQUARE, "z": float("nan")}]}, "terrain.patches[0].z", "finite"),
    ({"patches": [{"polygon": SQUARE, "z": 0, "colour": 1}]}, "terrain.patches[0].colour", "unknown"),
    ({"patches": [{"polygon": [[0, 0], [1, 0], [2, 0]], "z": 0}]}, "terrain.patches[0].polygon", "no area"),
    ({"patches": [{"polygon": SQUARE, "z": 0, "normal": _tilted(70)}]}, "terrain.patches[0].normal", "tilts"),
    ([1, 2], "terrain", "object"),
])
def test_bad_terrain_names_the_field(bad, field, words):
    with pytest.raises(TerrainError) as err:
        Terrain.from_dict(bad)
    assert err.value.field == field and err.value.code == "invalid_request"
    assert words in str(err.value)


def test_patches_may_touch_and_overlap_on_one_plane():
    t = _terrain({"polygon": SQUARE, "z": 0.1}, {"polygon": [[1, 0], [2, 0], [2, 1], [1, 1]], "z": 0.2},
                 {"polygon": [[0.5, 0.5], [0.9, 0.5], [0.9, 0.9]], "z": 0.1})
    h = t.height_at(np.array([[0.5, 0.5], [1.5, 0.5], [3.0, 3.0]]))
    assert h == pytest.approx([0.1, 0.2, 0.0])
    assert _terrain(default=None).height_at(np.zeros((1, 2)))[0] != _terrain(default=None).height_at(np.zeros((1, 2)))[0]


def test_non_convex_outline_and_inclined_plane_heights():
    ell = [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]  # an L
    t = _terrain({"polygon": ell, "z": 0.05, "normal": _tilted(10)})
    # inside the L's arms, not in its notch
    idx = t.patch_index(np.array([[0.5, 1.5], [1.5, 0.5], [1.5, 1.5]]))
    assert list(idx) == [0, 0, -1]
    # the plane rises along +y by tan(10 deg) from the first vertex
    assert t.height_at(np.array([[0.5, 1.5]]))[0] == pytest.approx(0.05 + 1.5 * math.tan(math.radians(10)))


@pytest.mark.parametrize("angle, about, yaw", [(0.0, "x", 0.3), (10.0, "x", 0.0), (8.0, "y", -0.4), (12.0, "x", 1.2)])
def test_foothold_lies_flat_on_its_patch_with_its_heading(angle, about, yaw):
    model = load()
    leg = model.legs[0]
    t = _terrain({"polygon": [[-1, -1], [1, -1], [1, 1], [-1, 1]], "z": 0.02, "normal": _tilted(angle, about)})
    p, rpy = t.foothold(np.array([0.1, -0.2]), yaw, leg.sole, leg.sole_offset)
    assert p[:2] == pytest.approx([0.1, -0.2], abs=1e-12)
    assert rpy[2] == pytest.approx(yaw, abs=1e-12)
    rot = matrix_from_rpy(rpy)
    assert rot[:, 2] == pytest.approx(t.patches[0].normal, abs=1e-12)
    corners = p + np.column_stack([leg.sole, np.full(4, -leg.sole_offset)]) @ rot.T
    assert t.clearance(corners) == pytest.approx(np.zeros(4), abs=1e-12)
    assert rpy_of_frame(rot) == pytest.approx(rpy, abs=1e-12)


def test_foothold_across_an_edge_or_off_the_ground_is_refused():
    model = load()
    leg = model.legs[0]
    curb = _terrain({"polygon": [[0.2, -2], [3, -2], [3, 2], [0.2, 2]], "z": 0.1})
    with pytest.raises(TerrainError, match="across an edge"):
        curb.foothold(np.array([0.25, 0.0]), 0.0, leg.sole, leg.sole_offset)
    assert curb.foothold(np.array([0.5, 0.0]), 0.0, leg.sole, leg.sole_offset)[0][2] == pytest.approx(0.1 + leg.sole_offset)
    stones = _terrain({"polygon": [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]], "z": 0.05}, default=None)
    with pytest.raises(TerrainError, match="no ground"):
        stones.foothold(np.array([1.0, 0.0]), 0.0, leg.sole, leg.sole_offset)


def test_contact_frame_is_the_least_rotation_to_the_normal():
    normals = np.array([[0, 0, 1.0], _tilted(10), _tilted(25, "y"), [0.3, 0.4, math.sqrt(0.75)]])
    frames = contact_frame(normals)
    assert np.array_equal(frames[0], np.eye(3))
    for n, r in zip(normals, frames):
        assert r @ r.T == pytest.approx(np.eye(3), abs=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        assert r[:, 2] == pytest.approx(n, abs=1e-12)
        # the least rotation: its axis is horizontal (no turn about the vertical)
        axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
        assert abs(axis[2]) < 1e-12


def test_cop_in_contact_frame_is_the_fri_on_level_ground_and_balances_the_wrench():
    rng = np.random.default_rng(3)
    w = rng.normal(size=(20, 6))
    w[:, 2] = np.abs(w[:, 2]) + 20.0
    origin = rng.normal(size=(20, 3))
    sole = origin.copy()
    sole[:, 2] -= 0.07
    level = np.tile(np.eye(3), (20, 1, 1))
    cop, _ = cop_in_contact_frame(w, origin, sole, level)
    assert cop == pytest.approx(fri_from_wrench(w, origin, origin[:, 2] - 0.07), abs=1e-12)
    # on an inclined sole the wrench about the CoP has no moment along the plane
    n = np.array(_tilted(15))
    frames = np.tile(contact_frame(n[None])[0], (20, 1, 1))
    sole = origin - 0.07 * n
    cop, local = cop_in_contact_frame(w, origin, sole, frames)
    depth = np.einsum("nji,nj->ni", frames, sole)[:, 2]
    point = np.einsum("nij,nj->ni", frames, np.column_stack([cop, depth]))
    moment = w[:, 3:] + np.cross(origin - point, w[:, :3])
    assert np.einsum("nj,j->n", moment, frames[0][:, 0]) == pytest.approx(np.zeros(20), abs=1e-9)
    assert np.einsum("nj,j->n", moment, frames[0][:, 1]) == pytest.approx(np.zeros(20), abs=1e-9)


def test_load_split_rows_in_the_identity_frame_are_the_level_rows():
    rng = np.random.default_rng(5)
    n = 7
    system = DoubleSupportSystem(A=rng.normal(size=(n, 6, 12)), b=rng.normal(size=(n, 6)),
                                 B=rng.normal(size=(n, 2, 6, 12)), c=rng.normal(size=(n, 2, 6)),
                                 length_rate=np.zeros((n, 12)))
    origin = rng.normal(size=(n, 2, 3))
    sole_h = origin[..., 2] - 0.07
    sole = np.array([[-0.1, -0.05], [0.1, -0.05], [0.1, 0.06], [-0.1, 0.06]])
    polys = tuple(sole[None] + origin[:, i, None, :2] for i in range(2))
    base = dict(origin=origin, sole_height=sole_h, polygon=polys, target=origin[..., :2], foot_mass=np.ones(2),
                foot_com=origin)
    level = FootContacts(**base)
    point = origin.copy()
    point[..., 2] = sole_h
    general = FootContacts(**base, frame=np.tile(np.eye(3), (n, 2, 1, 1)) + 1e-11, sole_point=point)
    assert not general.level
    c1, l1, _ = _contact_rows(system, level, 0.6, 0.01, 10.0)
    c2, l2, _ = _contact_rows(system, general, 0.6, 0.01, 10.0)
    assert c2 == pytest.approx(c1, rel=1e-9, abs=1e-9)
    assert l2 == pytest.approx(l1, rel=1e-9, abs=1e-9)
