"""The calibration tool (planner.analysis.calibration): layout parameters, targets, figures,
the fit and its files.

The central property: a synthetic robot with a known layout, perturbed, is recovered from its
own figures (lengths, Cardan angles and 4.6.1 rates, as a lab would measure them) to within
1 mm and 0.5 deg.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from planner.analysis import SearchRanges, search_workspace
from planner.analysis.calibration import (COARSE, FigureEvaluator, GeometryParameters, Target,
                                          TargetError, apply, distinct_best, extract,
                                          load_targets, loads_targets, measure, polish, search)
from planner.analysis.calibration.fit import INVALID_COST, Candidate, evaluate, parameter_distance
from planner.analysis.calibration.report import model_toml
from planner.analysis.calibration.targets import MISSING_RESIDUAL, residual
from planner.kinematics.robot import RobotKinematics
from planner.model import load, loads

ROOT = Path(__file__).resolve().parent.parent
TARGETS = ROOT / "models" / "source_targets.toml"

#: a layout unlike any shipped model, for the recovery test
SYNTHETIC = GeometryParameters(t_a=195.0, t_b=215.0, t_c=250.0, foot_radius=0.17, foot_angle=215.0,
                               foot_depth=1.02)


# ----------------------------------------------------------------------------- layout


@pytest.mark.parametrize("params", [SYNTHETIC, dataclasses.replace(SYNTHETIC, long_axis="x")])
def test_layout_round_trip_and_symmetry(model, params: GeometryParameters) -> None:
    m = apply(model, params)
    back = extract(m)
    length, angle = parameter_distance(back, params)
    assert back.long_axis == params.long_axis and length < 1e-9 and angle < 1e-7
    hj1, hj2 = m.legs[0].hip_joints_in_hip, m.legs[1].hip_joints_in_hip
    # x-mirror within leg 1 (A<->F, B<->E, C<->D) and the y-mirror leg 2
    np.testing.assert_allclose(hj1[::-1] * [-1, 1, 1], hj1, atol=1e-12)
    np.testing.assert_allclose(hj2, hj1 * [1, -1, 1], atol=1e-12)
    sx, sy = params.semi_axes()
    np.testing.assert_allclose((hj1[:, 0] / sx) ** 2 + (hj1[:, 1] / sy) ** 2, 1.0, atol=1e-12)
    assert np.all(hj1[:, 1] < 0)  # leg 1 is the right leg
    np.testing.assert_allclose(np.hypot(*m.legs[0].foot_joints_in_foot[:, :2].T), params.foot_radius)
    assert m.nominal_hip_height == pytest.approx(params.foot_depth + model.legs[0].sole_offset)


def test_the_shipped_model_is_a_layout(model) -> None:
    p = extract(model)
    m = apply(model, p)
    np.testing.assert_allclose(m.legs[0].hip_joints_in_hip, model.legs[0].hip_joints_in_hip, atol=1e-6)
    np.testing.assert_allclose(m.legs[1].foot_joints_in_foot, model.legs[1].foot_joints_in_foot, atol=1e-6)
    assert m.nominal_hip_height == pytest.approx(model.nominal_hip_height)


def test_layout_rules() -> None:
    assert SYNTHETIC.violations() == []
    assert dataclasses.replace(SYNTHETIC, t_b=196.0).violations()  # A and B 1 deg apart
    assert dataclasses.replace(SYNTHETIC, t_c=269.5).violations()  # C and D 1 deg apart
    close = dataclasses.replace(SYNTHETIC, foot_radius=0.09, foot_angle=260.0)  # BC, DE 31 mm apart
    assert any("foot joints BC and DE" in v for v in close.violations())
    tight = dataclasses.replace(SYNTHETIC, t_a=188.0, t_b=192.0)  # A and B 22 mm apart
    assert any(("1A and 1B" in v or "1E and 1F" in v) and "0.028 m" in v for v in tight.violations())
    inner = dataclasses.replace(SYNTHETIC, t_a=183.0)  # 1A and 2A 33 mm apart
    assert any("1A and 2A" in v or "1F and 2F" in v for v in inner.violations())
    assert evaluate(load(), dataclasses.replace(SYNTHETIC, t_b=190.0), []).cost == INVALID_COST
    with pytest.raises(ValueError, match="long_axis"):
        dataclasses.replace(SYNTHETIC, long_axis="z")


def test_written_model_file_loads_back_to_the_layout(model, tmp_path: Path) -> None:
    text = model_toml(model, SYNTHETIC, header="test")
    assert text.startswith("# test\n")
    m = loads(text)
    length, angle = parameter_distance(extract(m), SYNTHETIC)
    assert length < 1e-4 and angle < 1e-3  # the file's 6 decimals
    # everything but the layout is the input file's
    assert m.actuator == model.actuator and m.limits.cardan_sum_max == model.limits.cardan_sum_max
    assert np.array_equal(m.legs[1].sole, model.legs[1].sole)
    assert "mirror_of = 1" in text and "# A..F in {H}" in text  # comments and mirroring kept


# ----------------------------------------------------------------------------- targets


def test_shipped_targets_load() -> None:
    targets = load_targets(TARGETS)
    names = [t.name for t in targets]
    assert len(names) == len(set(names)) == 18
    by = {t.name: t for t in targets}
    assert by["reach_x_constant"].value == (-0.852, 0.852)
    assert by["reach_x_constant"].fields == {"set": "constant", "axis": "x", "frame": "hip"}
    assert by["gci"].value == (155.18,)
    assert all(t.definition and t.section for t in targets)


_GOOD = """
[[target]]
name = "r"
figure = "reach"
set = "constant"
axis = "x"
frame = "hip"
value = [-0.8, 0.8]
"""


@pytest.mark.parametrize("change, message", [
    (("figure = \"reach\"", "figure = \"reech\""), "target 'r'.figure: unknown figure"),
    (("set = \"constant\"\n", ""), "target 'r'.set: missing"),
    (("axis = \"x\"", "axis = \"z\""), "target 'r'.axis: axis must be one of"),
    (("[-0.8, 0.8]", "[0.8, -0.8]"), "target 'r'.value: lo 0.8 above hi -0.8"),
    (("[-0.8, 0.8]", "0.8"), "target 'r'.value: figure 'reach' needs"),
    (("value", "weight = -1\nvalue"), "target 'r'.weight: must be > 0"),
    (("value", "colour = 1\nvalue"), "target 'r'.colour: unknown key"),
    (("[-0.8, 0.8]", "[-0.8, nan]"), "target 'r'.value: expected a finite number"),
])
def test_bad_targets_name_the_target_and_key(change: tuple[str, str], message: str) -> None:
    loads_targets(_GOOD)
    with pytest.raises(TargetError) as err:
        loads_targets(_GOOD.replace(*change, 1))
    assert message in str(err.value)
    with pytest.raises(TargetError, match="name given twice"):
        loads_targets(_GOOD + _GOOD)


def test_residuals_are_log_ratios() -> None:
    assert residual(1.2, 1.0) == pytest.approx(math.log(1.2))
    assert residual(-0.5, -1.0) == pytest.approx(-residual(2.0, 1.0))  # symmetric in the ratio
    assert residual(-0.1, 0.2) == pytest.approx(-1.5)  # opposite signs: relative difference
    assert residual(math.nan, 1.0) == MISSING_RESIDUAL


# ----------------------------------------------------------------------------- figures


def test_figures_are_the_analyses_figures(model) -> None:
    ev = FigureEvaluator(model, COARSE)
    ws = search_workspace(model, COARSE.ranges(model), 1, refine=True, progress=False)
    off = model.legs[0].origin_in_hip
    for s in ("constant", "agile"):
        ext = ws.extremes(s)
        for k, axis in enumerate("xy"):
            leg = ev.value("reach", {"set": s, "axis": axis, "frame": "leg"})
            hip = ev.value("reach", {"set": s, "axis": axis, "frame": "hip"})
            assert leg == pytest.approx(ext[axis])
            assert hip == pytest.approx((ext[axis][0] + off[k], ext[axis][1] + off[k]))
    lo, hi = ev.value("singularity", {"scenario": "spinning"})
    assert 0 < lo < hi


@pytest.mark.parametrize("motion", ["yaw", "x"])
def test_hip_motion_rates_equal_the_motion_function(model, motion: str) -> None:
    """The 4.6.1 rates (inverse Jacobian times the twist) against RobotKinematics.motion."""
    amp, period = (0.1 * math.pi, 2.0) if motion == "yaw" else (0.2, 2.0)
    ev = FigureEvaluator(model, COARSE)
    rate = ev.value("length_rate", {"motion": motion, "amplitude": amp, "period": period})
    kin = RobotKinematics(model)
    t = np.linspace(0.0, period, 201)
    w = 2 * math.pi / period
    pose = np.repeat(kin.nominal[None], len(t), axis=0)
    tw, ac = np.zeros((len(t), 18)), np.zeros((len(t), 18))
    k = 5 if motion == "yaw" else 0
    if motion == "yaw":
        a = amp * np.sin(w * t)
        pose[:, 5], pose[:, 6] = np.sin(a / 2), np.cos(a / 2)
    else:
        pose[:, 0] = amp * np.sin(w * t)
    tw[:, k], ac[:, k] = amp * w * np.cos(w * t), -amp * w**2 * np.sin(w * t)
    expected = np.max(np.abs(kin.motion(pose, tw, ac)["length_rate"][:, :6]))
    assert rate == pytest.approx(expected, rel=1e-9)


# ----------------------------------------------------------------------------- the fit


def _lab_targets(model) -> list[Target]:
    """What a lab measures on its robot: the six lengths at four foot poses, the Cardan angles
    at two, and the 4.6.1 rates (the nominal stance)."""
    ev = FigureEvaluator(model, COARSE)
    poses = [((0.0, 0.0, -1.0), (0.0, 0.0, 0.0)), ((0.25, -0.1, -1.05), (0.1, 0.0, 0.05)),
             ((-0.2, 0.15, -0.95), (0.0, -0.15, 0.1)), ((0.1, 0.2, -1.1), (0.05, 0.1, -0.2))]
    out = []
    for i, (d, r) in enumerate(poses):
        for limb in "ABCDEF":
            f = {"leg": 1, "limb": limb, "d": d, "r": r}
            out.append(Target(f"length_{i}{limb}", "length", f, (ev.value("length", f),)))
            for angle in ("cardan_alpha", "cardan_beta")[: 2 if i < 2 else 0]:
                g = dict(f, angle=angle)
                out.append(Target(f"{angle}_{i}{limb}", "joint_angle", g, (ev.value("joint_angle", g),)))
    for motion, amp in (("yaw", 0.3), ("x", 0.2)):
        f = {"motion": motion, "amplitude": amp, "period": 2.0}
        out.append(Target(f"rate_{motion}", "length_rate", f, (ev.value("length_rate", f),)))
    return out


def test_a_perturbed_synthetic_layout_is_recovered_from_its_own_figures(model) -> None:
    truth = apply(model, SYNTHETIC)
    targets = _lab_targets(truth)
    start = dataclasses.replace(SYNTHETIC, t_a=198.0, t_b=212.0, t_c=253.0, foot_radius=0.18,
                                foot_angle=212.0, foot_depth=1.0)
    before = evaluate(model, start, targets)
    found = polish(model, targets, start)
    length, angle = parameter_distance(found.params, SYNTHETIC)
    print(f"\nrecovery: cost {before.cost:.3g} -> {found.cost:.3g}, error {length * 1e3:.2e} mm, {angle:.2e} deg")
    assert before.cost > 1e-3
    assert length < 1e-3 and angle < 0.5


def test_search_improves_and_distinct_best_differ(model) -> None:
    """Two generations of the global search on the source's targets beat the start, and the
    reported layouts differ from each other."""
    targets = load_targets(TARGETS)
    start = extract(model)
    res = search(model, targets, long_axes=("y",), budget_s=1.0, popsize=2, seed=3, start=start)
    first = res.candidates[0]
    assert first.params == start or parameter_distance(first.params, start)[1] < 1e-9
    best = distinct_best(res.candidates, 3)
    assert best[0].cost <= first.cost and best[0].cost == min(c.cost for c in res.candidates)
    for a in range(len(best)):
        for b in range(a + 1, len(best)):
            length, angle = parameter_distance(best[a].params, best[b].params)
            assert length >= 0.03 or angle >= 8.0
    assert all(isinstance(c, Candidate) for c in res.candidates)


def test_measurement_matches_the_model_it_was_made_from(model) -> None:
    targets = _lab_targets(apply(model, SYNTHETIC))
    m = measure(FigureEvaluator(apply(model, SYNTHETIC), COARSE), targets)
    assert m.cost == pytest.approx(0.0, abs=1e-20)
    assert measure(FigureEvaluator(model, COARSE), targets).cost > 1e-3


@pytest.mark.parametrize("long_axis", ["y", "x"])
def test_an_800_mm_reach_leaves_the_bc_pair_too_close_for_its_flare(model, long_axis: str) -> None:
    """Why this family of layouts cannot reach the source's +-852 mm (docs/model.md): limb A
    runs to the DCJ FA at the foot's x = 0, so a foot 0.80 m ahead at the top of Table 5.2
    (0.86 m below the hip) needs A's hip joint at x >= 0.80 - sqrt(1.28^2 - 0.86^2) = -0.148 m;
    A is the inner joint of its cluster, so B and C sit between it and the lateral end, too
    close together for the 9.85 deg flare of their DCJ at any leg length >= 0.86 m: the
    workspace is empty."""
    sx, sy = dataclasses.replace(SYNTHETIC, long_axis=long_axis).semi_axes()
    act = model.actuator
    x_a = 0.80 - math.sqrt(act.length_max**2 - act.length_min**2)
    t_a = 360.0 - math.degrees(math.acos(x_a / sx))  # on the y < 0 half, behind the hip centre
    # B and C as far apart as the rules allow: B just 0.06 m past A, C just 0.06 m from D
    t_b = t_a + math.degrees(0.0625 / math.hypot(sx * math.sin(math.radians(t_a)), sy * math.cos(math.radians(t_a))))
    t_c = 360.0 - math.degrees(math.acos(-0.0305 / sx))
    params = dataclasses.replace(SYNTHETIC, long_axis=long_axis, t_a=t_a, t_b=t_b, t_c=t_c)
    if params.violations():  # B and C do not even fit between A and the lateral end
        assert any("1B and 1C" in v or "1D and 1E" in v for v in params.violations())
        return
    hj = params.hip_joints()
    bound = 2.0 * math.asin(np.linalg.norm(hj[1] - hj[2]) / (2.0 * act.length_min))
    assert bound < model.limits.flare_min
    ev = FigureEvaluator(apply(model, params), COARSE)
    lo, hi = ev.value("reach", {"set": "constant", "axis": "x", "frame": "hip"})
    assert math.isnan(lo) and math.isnan(hi)  # not one level foot position inside the limits


def test_the_shipped_calibrated_model_meets_the_source_far_better(model) -> None:
    """models/centaurob_calibrated.toml is a valid layout of the calibration (every rule held),
    and against the source's figures it costs a small fraction of the reconstruction's, its
    I_s in particular within a factor 1.6 where the reconstruction's is 2.3 or more times off
    (coarse grid; the fine-grid figures are in docs/model.md)."""
    calibrated = load(ROOT / "models" / "centaurob_calibrated.toml")
    params = extract(calibrated)
    assert params.violations() == []
    targets = load_targets(TARGETS)
    new = measure(FigureEvaluator(calibrated, COARSE), targets)
    old = measure(FigureEvaluator(load(ROOT / "models" / "centaurob_reconstruction_2026.toml"), COARSE),
                  targets)
    print(f"\ncost against the source's figures: reconstruction {old.cost:.1f}, calibrated {new.cost:.2f}")
    assert new.cost < 0.1 * old.cost
    for i, lab in enumerate(new.labels):
        if lab.startswith("is_") and not lab.startswith("is_tilt_map.lo"):
            ratio = new.computed[i] / new.wanted[i]
            assert 1 / 1.6 < ratio < 1.6, lab
            assert abs(math.log(old.computed[i] / old.wanted[i])) > math.log(2.3), lab
