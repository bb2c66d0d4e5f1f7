"""Kinematic analysis tools (planner.analysis, issue 7): workspace, ellipsoids, condition
number, singularity maps, design sweep, command line.

Every figure the analysis reports is checked against an independent path: the full-robot
kinematics (:meth:`RobotKinematics.positions`, :func:`limits.check`), inverse Jacobians by
central finite differences of the limb lengths, and numpy's eigen/singular value routines.
The grids are coarse so that the file runs in well under a minute.

The figures these tests state (reaches, the pole of terrain adaption along y, the design
sweep's trends) are those of the 2026 reconstruction, ``models/centaurob_reconstruction_2026.toml``,
on which the file runs: the machinery is the same for any model, and the calibrated default
model's figures are checked in tests/test_calibration.py and measured in docs/benchmarks.md.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from planner.analysis import plots
from planner.analysis.condition import condition_survey, fit_line
from planner.analysis.design import hip_ellipse, sweep_hip_ellipse, with_hip_ellipse
from planner.analysis.ellipsoids import ellipsoid_survey
from planner.analysis.orientations import quat_product, rotvec_quaternions, tilt_set, yaw_quaternions
from planner.analysis.progress import Progress
from planner.analysis.sampling import LegSampler
from planner.analysis.singularity import singularity_map, singularity_scenarios
from planner.analysis.workspace import IDENTITY, SearchRanges, search_workspace
from planner.kinematics import limits
from planner.model import load
from planner.kinematics.measures import leg_geometry

DEG = math.pi / 180.0
#: the source's scenarios that 5.4.2 found free of singularities
SAFE_SCENARIOS = ("spinning", "rising", "swinging", "terrain_x", "terrain_y")


def coarse_ranges(model, **kw) -> SearchRanges:
    values = dict(step=0.04, phi_step=12 * DEG, rim_step=8 * DEG, tilt_step=15 * DEG,
                  yaw_step=10 * DEG, refine_tol=0.001)
    values.update(kw)
    return SearchRanges.table_5_2(model, **values)


RECONSTRUCTION = Path(__file__).resolve().parent.parent / "models" / "centaurob_reconstruction_2026.toml"


@pytest.fixture(scope="module")
def model():
    """The 2026 reconstruction (see the module docstring)."""
    return load(RECONSTRUCTION)


@pytest.fixture(scope="module")
def sampler(model) -> LegSampler:
    return LegSampler(model, 1)


@pytest.fixture(scope="module")
def ws(model, sampler):
    return search_workspace(model, coarse_ranges(model), 1, sampler=sampler, progress=False)


def joint_violations(model, kin, states: np.ndarray) -> set[int]:
    """Samples with a joint-limit violation on the public path (I_s left to the singularity
    study, see planner.analysis.sampling.JOINT_LIMITS)."""
    found = limits.check(model, kin.positions(states), singularity_min=0.0)
    return {v.sample for v in found if v.quantity != "singularity_indicator"}


def grid_neighbours_outside(ws, which: str) -> np.ndarray:
    """Grid nodes next to the set (along z, rho or phi) that are not in it, inside the
    search range."""
    m = ws.mask(which)
    near = np.zeros_like(m)
    for ax in range(3):
        for shift in (1, -1):
            rolled = np.roll(m, shift, axis=ax)
            if ax < 2:  # z and rho do not wrap around
                edge = [slice(None)] * 3
                edge[ax] = 0 if shift == 1 else -1
                rolled[tuple(edge)] = False
            near |= rolled
    out = near & ~m
    out[:, 0, 1:] = False
    return ws.grid.points()[out]


# ----------------------------------------------------------------------------- orientations


def test_tilt_set_covers_the_disc() -> None:
    t = tilt_set(30 * DEG, 10 * DEG, rim_step=2 * DEG)
    assert t.tilt.max() == pytest.approx(30 * DEG) and t.tilt[-1] == 0.0
    rim = t.tilt == t.tilt.max()
    a = np.sort(t.axis_angle[rim])
    gaps = np.diff(np.append(a, a[0] + 2 * math.pi))
    assert np.max(gaps) * 30 * DEG <= 2 * DEG + 1e-12  # arc spacing on the rim
    for axis in (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi):  # pure roll and pitch
        assert np.min(np.abs(a - axis)) < 1e-12
    inner = (t.tilt > 0) & ~rim
    assert set(np.round(np.degrees(t.tilt[inner]), 9)) == {10.0, 20.0}
    # the quaternions are the rotation vectors of (4.7), checked against scipy
    ref = Rotation.from_rotvec(t.rotvec)
    assert np.allclose(np.abs(np.sum(ref.as_quat() * t.quaternions, axis=1)), 1.0, atol=1e-12)
    # spin = yaw after tilt, R = exp(r2) exp(r1)
    q = quat_product(yaw_quaternions([0.3]), rotvec_quaternions([[0.2, -0.1, 0.0]]))
    r = Rotation.from_rotvec([0, 0, 0.3]) * Rotation.from_rotvec([0.2, -0.1, 0.0])
    assert np.allclose(Rotation.from_quat(q).as_matrix(), r.as_matrix(), atol=1e-12)


# ----------------------------------------------------------------------------- sampler


@pytest.mark.parametrize("leg_id", [1, 2])
def test_sampler_margins_equal_the_public_path(model, sampler, leg_id: int) -> None:
    """The one-leg function and the packed margins equal limits.margins on
    RobotKinematics.positions of the full state, for both legs."""
    s = sampler if leg_id == 1 else LegSampler(model, 2)
    assert s.packed
    rng = np.random.default_rng(3)
    n = 301  # odd: the packed layout pads the last row
    d = np.column_stack([rng.uniform(-0.6, 0.6, n), rng.uniform(-0.7, 0.7, n), rng.uniform(-1.25, -0.85, n)])
    q = rotvec_quaternions(rng.normal(0.0, 0.3, (n, 3)))
    got = s.limit_margins(d, q)
    mg = limits.margins(model, s.kin.positions(s.state(d, q)))
    i = leg_id - 1
    cols = {"length_min": 6, "length_max": 6, "cardan_sum": 6, "cardan_af_curve": 2,
            "dcj_section": 6, "flare": 3, "singularity_indicator": 1}
    want = np.column_stack([mg[k][:, w * i : w * i + w].min(axis=1) for k, w in cols.items()])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10)
    feasible = s.feasible(d, q)
    assert 0 < feasible.sum() < n  # both kinds present
    bad = joint_violations(model, s.kin, s.state(d, q))
    assert set(np.nonzero(~feasible)[0]) == bad


# ----------------------------------------------------------------------------- workspace


def test_workspace_points_pass_every_check(model, sampler, ws) -> None:
    const = ws.points("constant")
    agile = ws.points("agile")
    assert len(agile) > 100 and len(const) > 2 * len(agile)
    assert not joint_violations(model, sampler.kin, sampler.state(const, IDENTITY))
    # every agile point with every sampled tilt
    k = len(ws.tilts)
    d = np.repeat(agile, k, axis=0)
    q = np.tile(ws.tilts.quaternions, (len(agile), 1))
    assert not joint_violations(model, sampler.kin, sampler.state(d, q))


def test_points_just_outside_fail(model, sampler, ws) -> None:
    """Grid neighbours outside a set fail a check, and the refined extreme edges straddle the
    boundary within the tolerance."""
    out_const = grid_neighbours_outside(ws, "constant")
    assert len(out_const) > 100
    bad = joint_violations(model, sampler.kin, sampler.state(out_const, IDENTITY))
    assert bad == set(range(len(out_const)))
    out_agile = grid_neighbours_outside(ws, "agile")
    k = len(ws.tilts)
    d = np.repeat(out_agile, k, axis=0)
    q = np.tile(ws.tilts.quaternions, (len(out_agile), 1))
    failing = {s // k for s in joint_violations(model, sampler.kin, sampler.state(d, q))}
    assert failing == set(range(len(out_agile)))
    for which, quats in (("constant", IDENTITY[None]), ("agile", ws.tilts.quaternions)):
        e = ws.edges[which]
        assert len(e.inside) >= 6
        assert np.all(np.linalg.norm(e.outside - e.inside, axis=1) <= ws.ranges.refine_tol + 1e-12)
        for pts, expect_bad in ((e.inside, False), (e.outside, True)):
            d = np.repeat(pts, len(quats), axis=0)
            q = np.tile(quats, (len(pts), 1))
            hit = {s // len(quats) for s in joint_violations(model, sampler.kin, sampler.state(d, q))}
            assert hit == (set(range(len(pts))) if expect_bad else set())


def test_agile_inside_constant_and_prefilter_is_exact(model, sampler, ws) -> None:
    full = search_workspace(model, coarse_ranges(model), 1, sampler=sampler, prefilter=False,
                            refine=False, progress=False)
    np.testing.assert_array_equal(full.agile, ws.agile)
    np.testing.assert_array_equal(full.constant, ws.constant)
    assert np.all(ws.constant[ws.agile])
    assert ws.volume("agile") < 0.6 * ws.volume("constant")


def test_workspace_extremes_and_standing(model, sampler, ws) -> None:
    """Extremes: the reported numbers are the refined edge points; MODEL.md's sanity figures
    for this geometry: constant-orientation reach about +-0.64 m in x, level-foot z range about
    -1.24 .. -0.855 m (the Table 5.2 range stops at -0.86 m)."""
    e = ws.extremes("constant")
    assert e["x"][0] == pytest.approx(-0.64, abs=0.05) and e["x"][1] == pytest.approx(0.64, abs=0.05)
    assert e["z"][0] == pytest.approx(-1.24, abs=0.01)
    assert e["z"][1] == pytest.approx(-0.86, abs=1e-9)
    assert any("z = -0.860" in f for f in ws.clipped("constant"))
    a = ws.extremes("agile")
    assert a["x"][1] < e["x"][1] and a["y"][0] > e["y"][0] and a["z"][0] > e["z"][0]
    # the refined extreme is attained by a refined edge point that passes the checks
    xmax = ws.edges["constant"].inside[:, 0].max()
    assert xmax == pytest.approx(e["x"][1])
    # standing mode: every yaw passes at the heights reported, and one fails elsewhere
    z = ws.grid.z
    yq = yaw_quaternions(ws.yaws)
    d = np.repeat(np.column_stack([0 * z, 0 * z, z]), len(yq), axis=0)
    bad = {s // len(yq) for s in joint_violations(model, sampler.kin, sampler.state(d, np.tile(yq, (len(z), 1))))}
    assert set(np.nonzero(~ws.standing_level)[0]) == bad
    assert ws.standing_level.sum() >= 5
    assert np.all(ws.standing_level[ws.standing_tilted])
    # the largest yaw with every tilt: passes there, the next yaw sample fails somewhere
    iz = int(np.nanargmax(ws.standing_yaw))
    psi = ws.standing_yaw[iz]
    assert 0 < psi < ws.ranges.yaw_max
    nxt = np.min(np.abs(ws.yaws)[np.abs(ws.yaws) > psi + 1e-12])
    for angle, expect_fail in ((psi, False), (nxt, True)):
        q = quat_product(yaw_quaternions([angle, -angle])[:, None, :], ws.tilts.quaternions[None]).reshape(-1, 4)
        d = np.tile([0.0, 0.0, z[iz]], (len(q), 1))
        assert bool(joint_violations(model, sampler.kin, sampler.state(d, q))) == expect_fail


# ----------------------------------------------------------------------------- ellipsoids, condition


def fd_leg_jacobian(kin, state: np.ndarray, leg: int = 1, h: float = 1e-6) -> np.ndarray:
    """(6, 6) d lengths / d [v; omega] of foot ``leg`` by central differences of
    RobotKinematics.basic (position offsets, left rotations in {E} = {H} here)."""
    b = 7 * leg
    cols = []
    for k in range(6):
        xs = []
        for sgn in (1.0, -1.0):
            x = state.copy()
            if k < 3:
                x[b + k] += sgn * h
            else:
                w = np.zeros(3)
                w[k - 3] = sgn * h
                x[b + 3 : b + 7] = (Rotation.from_rotvec(w) * Rotation.from_quat(x[b + 3 : b + 7])).as_quat()
            xs.append(x)
        length = kin.basic(np.array(xs))["length"][:, 6 * (leg - 1) : 6 * leg]
        cols.append((length[0] - length[1]) / (2 * h))
    return np.array(cols).T


@pytest.fixture(scope="module")
def sample_points(ws) -> np.ndarray:
    agile = ws.points("agile")
    rng = np.random.default_rng(11)
    return agile[rng.choice(len(agile), 12, replace=False)]


def test_ellipsoids_equal_eigenvalues_of_the_fd_jacobian(model, sampler, sample_points) -> None:
    trans = ellipsoid_survey(sampler, sample_points, "translational")
    rot = ellipsoid_survey(sampler, sample_points, "rotational")
    bound = math.sqrt(6) * model.actuator.velocity_max
    for i, d in enumerate(sample_points):
        j = fd_leg_jacobian(sampler.kin, sampler.state(d[None], IDENTITY)[0])
        for ell, cols in ((trans, slice(0, 3)), (rot, slice(3, 6))):
            lam, vec = np.linalg.eigh(j[:, cols].T @ j[:, cols])
            np.testing.assert_allclose(ell.axes[i], bound / np.sqrt(lam), rtol=1e-6)  # major first
            # directions up to sign: major axis = smallest eigenvalue's vector
            dots = np.abs(np.sum(ell.directions[i] * vec, axis=0))
            np.testing.assert_allclose(dots, 1.0, atol=1e-5)
        minor = np.linalg.eigh(j[:, :3].T @ j[:, :3])[1][:, 2]  # largest eigenvalue: shortest axis
        angle = math.acos(min(1.0, abs(minor @ d) / np.linalg.norm(d)))
        assert trans.angle[i] == pytest.approx(angle, abs=1e-5)
    s = trans.statistics()
    assert s["major/minor"] > 5 and s["middle/minor"] > 2  # disc-shaped (5.3.1)
    r = rot.statistics()
    assert r["major/middle"] > 2 and r["middle/minor"] < 1.5  # fusiform (5.3.1)


def test_condition_numbers_equal_singular_values(model, sampler, sample_points) -> None:
    cond = condition_survey(sampler, sample_points)
    states = sampler.state(sample_points, IDENTITY)
    _, dist = leg_geometry(sampler.kin.positions(states), model)
    np.testing.assert_allclose(cond.displacement, dist[:, 0], rtol=1e-12)  # L = |{Hi} -> {Fi}|
    for i, d in enumerate(sample_points):
        j = fd_leg_jacobian(sampler.kin, states[i])
        j[:, 3:] /= np.linalg.norm(d)
        s = np.linalg.svd(j, compute_uv=False)
        assert cond.kappa[i] == pytest.approx(s[0] / s[-1], rel=1e-6)
    assert cond.gci == pytest.approx(np.mean(cond.kappa))
    x, y = cond.displacement, cond.kappa
    slope = np.sum((x - x.mean()) * (y - y.mean())) / np.sum((x - x.mean()) ** 2)
    assert cond.slope == pytest.approx(slope, rel=1e-9)
    assert fit_line(x, y)[1] == pytest.approx(y.mean() - slope * x.mean(), rel=1e-9)


def test_condition_grows_with_displacement(model, sampler, ws) -> None:
    """5.3.2: the condition number rises as the foot moves away from the hip."""
    cond = condition_survey(sampler, ws.points("agile"))
    assert cond.slope > 0
    b = cond.binned(0.05)
    assert b["mean"][-1] > b["mean"][0]


# ----------------------------------------------------------------------------- singularity


@pytest.fixture(scope="module")
def singularity_maps(sampler, ws):
    scen = singularity_scenarios(sampler, ws, angle_step=10 * DEG, length_step=0.04,
                                 map_max=90 * DEG)
    return {sc.name: singularity_map(sampler, sc) for sc in scen}


def test_indicator_equals_the_public_path(sampler, singularity_maps) -> None:
    mp = singularity_maps["terrain_x"]
    params = mp.scenario.parameters()[mp.scenario.valid.ravel()][::7]
    d, q = mp.scenario.pose(params)
    ref = sampler.kin.positions(sampler.state(d, q))["singularity_indicator"][:, 0]
    got = mp.indicator[mp.scenario.valid][::7]
    np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_indicator_positive_where_the_source_found_no_singularity(sampler, singularity_maps) -> None:
    """I_s > 0 over the source's four scenarios, or, where not, the sign change is a pole
    (the three BKC planes parallel) and det(J) keeps the nominal sign: no singularity."""
    assert set(SAFE_SCENARIOS) <= set(singularity_maps)
    for name in SAFE_SCENARIOS:
        mp = singularity_maps[name]
        v = mp.scenario.valid
        assert np.all(mp.det[v] > 0), name  # no singularity anywhere in the scenario
        negative = v & (mp.indicator <= 0)
        if negative.any():
            params = mp.scenario.parameters()[negative.ravel()]
            where = [", ".join(f"{a.name}={(math.degrees(p) if a.angle else p):.3f}"
                               for a, p in zip(mp.scenario.axes, row)) for row in params[:5]]
            print(f"\n{name}: I_s <= 0 at {negative.sum()} of {v.sum()} poses, e.g. {where}; "
                  f"all {len(mp.crossings.kind)} sign changes are poles: {sorted(set(mp.crossings.kind.tolist()))}")
            assert len(mp.crossings.indicator_edges) > 0
            assert np.all(mp.crossings.kind == "pole")
            # a pole: |I_s| grows without bound at the crossing
            d, q = mp.scenario.pose(mp.crossings.location)
            assert np.all(np.abs(sampler.singularity_indicator(d, q)) > 1e3)
        else:
            assert len(mp.crossings.indicator_edges) == 0


def sign_edges(values: np.ndarray, valid: np.ndarray) -> set[tuple[int, int]]:
    """Own neighbour scan of a 2-D grid: edges where the sign differs."""
    out = set()
    n0, n1 = values.shape
    for i in range(n0):
        for j in range(n1):
            for di, dj in ((1, 0), (0, 1)):
                a, b = (i, j), (i + di, j + dj)
                if b[0] < n0 and b[1] < n1 and valid[a] and valid[b] and (values[a] > 0) != (values[b] > 0):
                    out.add((a[0] * n1 + a[1], b[0] * n1 + b[1]))
    return out


def test_indicator_sign_changes_coincide_with_det(sampler, singularity_maps) -> None:
    """On the tilt map (fig. 5.30) I_s crosses zero exactly where det(J) changes sign, both
    evaluated on the public path here."""
    mp = singularity_maps["tilt_map"]
    sc = mp.scenario
    params = sc.parameters()
    d, q = sc.pose(params)
    states = sampler.state(d, q)
    ind = sampler.kin.positions(states)["singularity_indicator"][:, 0].reshape(sc.shape)
    det = np.linalg.det(sampler.kin.leg_jacobian_in_hip(states)[:, 0]).reshape(sc.shape)
    e_ind, e_det = sign_edges(ind, sc.valid), sign_edges(det, sc.valid)
    print(f"\ntilt map: I_s changes sign on {len(e_ind)} edges, det(J) on {len(e_det)}")
    assert len(e_det) >= 8
    assert e_ind == e_det
    assert mp.crossings.coincide()
    assert {tuple(e) for e in mp.crossings.zeros.tolist()} == e_det
    z = mp.crossings.location[mp.crossings.kind == "zero"]
    assert np.all(np.abs(sampler.singularity_indicator(*sc.pose(z))) < 1e-6)


# ----------------------------------------------------------------------------- design


def test_hip_ellipse_of_the_model(model) -> None:
    """MODEL.md section 2: b = 0.3152 m along x, a = 0.40516 m along y; leg 1 joints at
    ellipse angles 190, 205, 255, 285, 335, 350 deg."""
    e = hip_ellipse(model)
    assert e.b == pytest.approx(0.3152, abs=1e-5) and e.a == pytest.approx(0.40516, abs=1e-5)
    t = np.degrees(e.angles[0]) % 360
    np.testing.assert_allclose(t, [190, 205, 255, 285, 335, 350], atol=1e-3)
    same = with_hip_ellipse(model, e.a, e.b)
    for leg, new in zip(model.legs, same.legs):
        np.testing.assert_allclose(new.hip_joints_in_hip, leg.hip_joints_in_hip, atol=1e-6)
    wide = with_hip_ellipse(model, 1.5 * e.b, e.b)
    pts = wide.legs[0].hip_joints_in_hip
    np.testing.assert_allclose((pts[:, 0] / e.b) ** 2 + (pts[:, 1] / (1.5 * e.b)) ** 2, 1.0)


def test_design_sweep_gci_falls_as_a_over_b_grows(model) -> None:
    """5.3.2: at fixed b, a larger a/b lowers the GCI (and the slope). The model's ellipse is
    the reference point and gives the model's own figures."""
    ranges = coarse_ranges(model, step=0.05, phi_step=15 * DEG, rim_step=15 * DEG, tilt_step=30 * DEG)
    sweep = sweep_hip_ellipse(model, [1.1, 1.45], [1.0], ranges=ranges, progress=False)
    pts = sweep.at_scale(1.0)
    assert [p.reference for p in pts] == [False, True, False]
    gci = [p.gci for p in pts]
    ok, pair = sweep.ratio_trend(1.0)
    counter = "" if pair is None else (f"counter-example: a/b {pair[0].ratio:.3f} -> {pair[1].ratio:.3f}, "
                                       f"GCI {pair[0].gci:.3f} -> {pair[1].gci:.3f}")
    print(f"\nGCI over a/b {[round(p.ratio, 3) for p in pts]}: {np.round(gci, 3)}; "
          f"slopes {[round(p.slope, 2) for p in pts]} per m {counter}")
    assert ok, counter
    assert all(np.diff(gci) < 0)
    assert all(np.diff([p.slope for p in pts]) < 0)
    # the reference point equals the condition survey of the unmodified model
    s = LegSampler(model, 1, compiled=False)
    ws = search_workspace(model, ranges, 1, sampler=s, refine=False, progress=False)
    assert pts[1].gci == pytest.approx(condition_survey(s, ws.points("agile")).gci, rel=1e-12)


# ----------------------------------------------------------------------------- command line, progress


def test_progress_bar_draws_to_its_stream() -> None:
    buf = io.StringIO()
    with Progress("test", 10, enabled=True, stream=buf) as bar:
        for _ in range(4):
            bar.advance()
    assert "100.0%" in buf.getvalue().splitlines()[-1] and buf.getvalue().endswith("\n")
    quiet = io.StringIO()
    with Progress("test", 10, enabled=False, stream=quiet) as bar:
        bar.advance(10)
    assert quiet.getvalue() == ""


def test_cli_workspace_and_singularity(tmp_path: Path, capsys) -> None:
    from planner.cli import main

    coarse = ["--step-mm", "60", "--angle-step-deg", "20", "--tilt-step-deg", "30", "--no-progress"]
    assert main(["analyze", "workspace", "--out", str(tmp_path), *coarse]) == 0
    text = capsys.readouterr().out
    assert "agile" in text and "constant orientation" in text and "standing spin" in text
    rows = (tmp_path / "workspace_points.csv").read_text().splitlines()
    assert rows[0] == "x_m,y_m,z_m,agile" and len(rows) > 50
    extremes = (tmp_path / "workspace_extremes.csv").read_text().splitlines()
    assert len(extremes) == 7
    if plots.available():
        assert (tmp_path / "workspace_slices.png").stat().st_size > 1000
        assert (tmp_path / "workspace_projections.png").stat().st_size > 1000
    assert main(["analyze", "singularity", "--out", str(tmp_path), "--no-plots", *coarse]) == 0
    text = capsys.readouterr().out
    for name in ("spinning", "rising", "swinging", "terrain_x", "terrain_y", "tilt_map"):
        assert name in text
        assert (tmp_path / f"singularity_{name}.csv").exists()


def test_cli_condition_ellipsoids_design(tmp_path: Path, capsys) -> None:
    from planner.cli import main

    coarse = ["--step-mm", "60", "--angle-step-deg", "20", "--tilt-step-deg", "30", "--no-progress"]
    assert main(["analyze", "condition", "--out", str(tmp_path), *coarse]) == 0
    assert "GCI" in capsys.readouterr().out
    assert main(["analyze", "ellipsoids", "--out", str(tmp_path), "--no-plots", *coarse]) == 0
    assert "translational" in capsys.readouterr().out
    assert main(["analyze", "design", "--out", str(tmp_path), "--no-plots", "--ratios", "1.2",
                 "--scales", "1.0", *coarse]) == 0
    text = capsys.readouterr().out
    assert "<- model" in text
    rows = (tmp_path / "design.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("ratio,scale,a_m,b_m,gci")
    with pytest.raises(SystemExit):
        main(["analyze", "nonsense"])
