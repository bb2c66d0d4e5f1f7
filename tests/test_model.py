"""The model file and its loader (planner.model).

Reference numbers are copied from the model specification MODEL.md (sections cited per test);
no test reads that file.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from planner.errors import ModelError
from planner.model import RobotModel, default_model_path, load, loads


#: the 2026 reconstruction: a fixed, known file for the format tests (the default model's
#: layout is the calibration's and may change)
RECONSTRUCTION = Path(__file__).resolve().parent.parent / "models" / "centaurob_reconstruction_2026.toml"


@pytest.fixture(scope="module")
def text() -> str:
    return RECONSTRUCTION.read_text(encoding="utf-8")


def edit(text: str, old: str, new: str, count: int = 1) -> str:
    """Replace ``old`` by ``new`` exactly ``count`` times (fails if the file changed)."""
    assert text.count(old) == count, f"the model file no longer contains {old!r} {count} time(s)"
    return text.replace(old, new)


def section(text: str, header: str) -> tuple[int, int]:
    """Span of a TOML section's body (from its header line to the next header)."""
    start = text.index(header)
    nxt = re.compile(r"^\[", re.M).search(text, start + len(header))
    return start, (nxt.start() if nxt else len(text))


def edit_in(text: str, header: str, old: str, new: str, nth: int = 0) -> str:
    """Replace ``old`` by ``new`` inside the ``nth`` occurrence of section ``header``."""
    pos = -1
    for _ in range(nth + 1):
        pos = text.index(header, pos + 1)
    start, end = section(text[pos:], header)
    start, end = start + pos, end + pos
    body = text[start:end]
    assert body.count(old) == 1, f"{old!r} not found once in {header} #{nth}"
    return text[:start] + body.replace(old, new) + text[end:]


# ----------------------------------------------------------------------------- default model


def test_default_model_loads() -> None:
    m = load()
    assert isinstance(m, RobotModel)
    assert m.name == "centaurob"
    assert m.source == default_model_path().resolve()
    same = loads(default_model_path().read_text(encoding="utf-8"))
    assert same.sha256 == m.sha256 and len(m.sha256) == 64
    assert [leg.id for leg in m.legs] == [1, 2]
    assert m.leg(2) is m.legs[1]


def test_masses_match_spec() -> None:
    # MODEL.md section 4 (Tables 6.2-6.6)
    m = load()
    assert m.hip.mass == pytest.approx(23.586)
    assert m.sleeve.mass == pytest.approx(3.234)
    assert m.shaft.mass == pytest.approx(0.651)
    assert m.legs[0].foot.mass == pytest.approx(2.915)
    assert m.legs[1].foot.mass == pytest.approx(3.476)
    # "Total about 76.6 kg": hip + 2 feet + 12 sleeves + 12 shafts
    assert m.total_mass == pytest.approx(23.586 + 2.915 + 3.476 + 12 * (3.234 + 0.651), abs=1e-9)
    assert m.total_mass == pytest.approx(76.6, abs=0.05)
    np.testing.assert_allclose(m.hip.com, [0.0, 0.0, 0.037937])
    np.testing.assert_allclose(m.sleeve.com, [0.028801, -0.001007, -0.187417])
    np.testing.assert_allclose(m.shaft.com, [-0.000944, 0.0, 0.295826])
    np.testing.assert_allclose(m.legs[0].foot.com, [0.0, 0.035109, -0.034133])
    np.testing.assert_allclose(m.legs[1].foot.com, [0.0, -0.051203, -0.036289])
    # inertia order Ixx Iyy Izz Ixy Ixz Iyz, as a symmetric tensor
    ixx, iyy, izz, ixy, ixz, iyz = 0.074792, 0.077571, 0.004273, -0.000102, 0.003520, 0.000210
    np.testing.assert_allclose(
        m.sleeve.inertia, [[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(np.diag(m.hip.inertia), [0.833326, 0.365688, 1.194102])
    assert m.legs[0].foot.inertia[1, 2] == pytest.approx(-0.001305)
    assert m.legs[1].foot.inertia[2, 1] == pytest.approx(0.001885)
    assert m.shaft.inertia[0, 2] == pytest.approx(0.000132)


def test_geometry_matches_spec() -> None:
    # MODEL.md section 2 (the 2026 reconstruction, kept beside the calibrated default): hip
    # joints on the ellipse (b cos t, a sin t), b = 0.3152, a = 0.40516, t = 190, 205, 255,
    # 285, 335, 350 deg for A..F of leg 1; foot joints radius 0.150 at 210 (BC), 330 (DE),
    # 90 (FA) deg; file values are rounded to 1e-6 m.
    m = load(RECONSTRUCTION)
    leg1 = m.legs[0]
    t = np.radians([190, 205, 255, 285, 335, 350])
    np.testing.assert_allclose(leg1.hip_joints_in_hip[:, 0], 0.3152 * np.cos(t), atol=1e-6)
    np.testing.assert_allclose(leg1.hip_joints_in_hip[:, 1], 0.40516 * np.sin(t), atol=1e-6)
    np.testing.assert_array_equal(leg1.hip_joints_in_hip[:, 2], 0.0)
    t = np.radians([210, 330, 90])
    np.testing.assert_allclose(leg1.foot_joints_in_foot[:, 0], 0.15 * np.cos(t), atol=1e-6)
    np.testing.assert_allclose(leg1.foot_joints_in_foot[:, 1], 0.15 * np.sin(t), atol=1e-6)
    # Cardan base yaw: 90 deg for C, D, 0 otherwise (section 3), in radians
    np.testing.assert_allclose(leg1.cardan_yaw, np.radians([0, 0, 90, 90, 0, 0]))
    # leg frame {H1} about (0, -0.211, 0)
    np.testing.assert_allclose(leg1.origin_in_hip, [0.0, -0.211, 0.0], atol=1e-3)
    assert leg1.sole_offset == pytest.approx(0.070)
    # F1 rectangle x in [-0.130, 0.130], y in [-0.060, 0.090]: centroid (0, 0.015)
    np.testing.assert_allclose(leg1.sole_centroid, [0.0, 0.015], atol=1e-12)
    np.testing.assert_allclose(m.legs[1].sole_centroid, [0.0, -0.018], atol=1e-12)
    # actuator (section 3) and limits (section 7), angles converted to radians
    a = m.actuator
    assert (a.length_min, a.length_max, a.lead) == pytest.approx((0.860, 1.280, 0.010))
    assert (a.velocity_max, a.acceleration_max, a.force_max) == pytest.approx((0.25, 2.0, 1500.0))
    assert (a.friction.coulomb, a.friction.viscous, a.friction.static_factor) == pytest.approx(
        (103.25, 1260.0, 1.2)
    )
    lim = m.limits
    assert lim.cardan_sum_max == pytest.approx(math.radians(85.0))
    assert lim.flare_min == pytest.approx(math.radians(9.85))
    assert lim.cardan_af_curve is True
    np.testing.assert_allclose(lim.dcj_sections[1], np.radians([54.33, 88.40, 0.0, 7.99, 0.0, 37.19]))
    assert m.gravity == pytest.approx(9.81) and m.nominal_hip_height == pytest.approx(1.07)


def test_leg2_is_the_mirror_of_leg1() -> None:
    # MODEL.md section 7: mirror_of copies hip_joints and foot_joints with y negated,
    # cardan_yaw_deg and sole_offset unchanged; leg 2 keeps its own sole and foot.
    m = load()
    l1, l2 = m.legs
    assert l2.mirrored_from == 1 and l1.mirrored_from is None
    np.testing.assert_array_equal(l2.hip_joints_in_hip, l1.hip_joints_in_hip * [1, -1, 1])
    np.testing.assert_array_equal(l2.foot_joints_in_foot, l1.foot_joints_in_foot * [1, -1, 1])
    np.testing.assert_array_equal(l2.cardan_yaw, l1.cardan_yaw)
    assert l2.sole_offset == l1.sole_offset
    # own sole: F2 x in [-0.156, 0.156], y in [-0.108, 0.072] (section 2)
    assert l2.sole[:, 0].min() == pytest.approx(-0.156) and l2.sole[:, 0].max() == pytest.approx(0.156)
    assert l2.sole[:, 1].min() == pytest.approx(-0.108) and l2.sole[:, 1].max() == pytest.approx(0.072)
    # own foot body
    assert l2.foot.mass == pytest.approx(3.476) and l1.foot.mass == pytest.approx(2.915)
    # a mirror in y flips the Cardan alpha, so the A/F curve sign flips too
    np.testing.assert_array_equal(l2.cardan_af_alpha_sign, -l1.cardan_af_alpha_sign)


def test_explicit_leg2_equals_mirrored(text: str) -> None:
    m = load()
    l1 = m.legs[0]
    rows = lambda a: "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in r) + "]" for r in a) + "]"
    explicit = (
        f"hip_joints = {rows(l1.hip_joints_in_hip * [1, -1, 1])}\n"
        f"cardan_yaw_deg = [0.0, 0.0, 90.0, 90.0, 0.0, 0.0]\n"
        f"foot_joints = {rows(l1.foot_joints_in_foot * [1, -1, 1])}\n"
        "sole_offset = 0.070\n"
        "cardan_af_alpha_sign = [-1.0, 1.0]\n"
    )
    m2 = loads(edit(text, "mirror_of = 1\n", explicit))
    a, b = m.legs[1], m2.legs[1]
    assert b.mirrored_from is None
    np.testing.assert_allclose(b.hip_joints_in_hip, a.hip_joints_in_hip, atol=1e-15)
    np.testing.assert_allclose(b.foot_joints_in_foot, a.foot_joints_in_foot, atol=1e-15)
    np.testing.assert_allclose(b.cardan_yaw, a.cardan_yaw, atol=1e-15)
    np.testing.assert_array_equal(b.cardan_af_alpha_sign, a.cardan_af_alpha_sign)


def test_mirror_copy_is_overridden_by_explicit_keys(text: str) -> None:
    m = loads(edit(text, "mirror_of = 1\n", "mirror_of = 1\ncardan_yaw_deg = [0.0, 0.0, 60.0, 120.0, 0.0, 0.0]\n"))
    np.testing.assert_allclose(m.legs[1].cardan_yaw, np.radians([0, 0, 60, 120, 0, 0]))
    np.testing.assert_allclose(m.legs[0].cardan_yaw, np.radians([0, 0, 90, 90, 0, 0]))
    # the joints are still the mirrored copy
    np.testing.assert_array_equal(m.legs[1].hip_joints_in_hip, m.legs[0].hip_joints_in_hip * [1, -1, 1])


def test_load_from_file(tmp_path, text: str) -> None:
    good = tmp_path / "robot.toml"
    good.write_text(text.replace('name = "centaurob"', 'name = "copy"'))
    assert load(good).name == "copy"
    bad = tmp_path / "bad.toml"
    bad.write_text(edit(text, "lead = 0.010", "lead = -0.010"))
    with pytest.raises(ValueError, match=r"actuator\.lead"):
        load(bad)
    with pytest.raises(ModelError) as info:
        load(tmp_path / "missing.toml")
    assert info.value.key == "<file>"


# ----------------------------------------------------------------------------- bad files

_HIP_JOINTS_1 = re.compile(r"hip_joints = \[\[.*?\]\]", re.S)


def _hip_joints_5_rows(t: str) -> str:
    m = _HIP_JOINTS_1.search(t)
    assert m is not None
    rows = re.findall(r"\[[^\[\]]*\]", m.group(0))
    assert len(rows) == 6
    return t[: m.start()] + "hip_joints = [" + ", ".join(rows[:5]) + "]" + t[m.end() :]


def _sole(leg_nth: int, poly: str):
    def f(t: str) -> str:
        heads = [mm.start() for mm in re.finditer(r"^\[\[legs\]\]", t, re.M)]
        start = heads[leg_nth]
        mm = re.compile(r"^sole = \[\[.*?\]\]", re.M | re.S).search(t, start)
        assert mm is not None
        return t[: mm.start()] + f"sole = {poly}" + t[mm.end() :]

    return f


# dart / arrowhead: a concave quadrilateral (tip, left barb, notch, right barb)
DART = "[[0.0, 0.09], [-0.13, -0.06], [0.0, 0.0], [0.13, -0.06]]"
# bow tie: the diagonals of the F1 rectangle as edges (self-intersecting)
BOW_TIE = "[[-0.13, -0.06], [0.13, 0.09], [0.13, -0.06], [-0.13, 0.09]]"
# pentagram: every turn is a left turn, but it winds twice (not simple)
_P = [(0.1 * math.cos(math.radians(90 + 144 * k)), 0.1 * math.sin(math.radians(90 + 144 * k))) for k in range(5)]
PENTAGRAM = "[" + ", ".join(f"[{x:.6f}, {y:.6f}]" for x, y in _P) + "]"

BAD_CASES = {
    "missing actuator.lead": (
        lambda t: edit(t, "lead = 0.010                       # m per screw revolution\n", ""),
        ["actuator.lead"],
    ),
    "missing hip.inertia": (
        lambda t: edit_in(t, "[hip]", "inertia = [0.833326, 0.365688, 1.194102, 0.0, 0.0, 0.0]", ""),
        ["hip.inertia"],
    ),
    "hip_joints with 5 rows": (_hip_joints_5_rows, ["legs[id=1].hip_joints"]),
    "com with 2 entries": (
        lambda t: edit(t, "com = [0.028801, -0.001007, -0.187417]", "com = [0.028801, -0.001007]"),
        ["sleeve.com"],
    ),
    "inertia with 5 entries": (
        lambda t: edit(t, "inertia = [0.014239, 0.014323, 0.000130, 0.0, 0.000132, 0.0]",
                       "inertia = [0.014239, 0.014323, 0.000130, 0.0, 0.000132]"),
        ["shaft.inertia"],
    ),
    "string mass": (lambda t: edit(t, "mass = 23.586", 'mass = "23.586"'), ["hip.mass"]),
    "boolean as integer": (
        lambda t: edit(t, "cardan_af_curve = true", "cardan_af_curve = 1"), ["limits.cardan_af_curve"]
    ),
    "string in an array": (
        lambda t: edit(t, "com = [0.0, 0.0, 0.037937]", 'com = [0.0, "0", 0.037937]'), ["hip.com"]
    ),
    "boolean in an array": (
        lambda t: edit(t, "cardan_yaw_deg = [0.0, 0.0, 90.0, 90.0, 0.0, 0.0]",
                       "cardan_yaw_deg = [0.0, 0.0, 90.0, 90.0, true, 0.0]"),
        ["legs[id=1].cardan_yaw_deg"],
    ),
    "nan mass": (lambda t: edit(t, "mass = 0.651", "mass = nan"), ["shaft.mass"]),
    "negative mass": (lambda t: edit(t, "mass = 3.234", "mass = -3.234"), ["sleeve.mass"]),
    "zero foot mass": (lambda t: edit(t, "mass = 3.476", "mass = 0.0"), ["legs[id=2].foot.mass"]),
    "inertia not positive definite": (
        lambda t: edit(t, "inertia = [0.833326, 0.365688, 1.194102, 0.0, 0.0, 0.0]",
                       "inertia = [0.833326, 0.365688, 1.194102, 1.0, 0.0, 0.0]"),
        ["hip.inertia"],
    ),
    "negative principal moment": (
        lambda t: edit(t, "inertia = [0.014184, 0.010290, 0.021244, 0.0, 0.0, -0.001305]",
                       "inertia = [0.014184, -0.010290, 0.021244, 0.0, 0.0, -0.001305]"),
        ["legs[id=1].foot.inertia"],
    ),
    "inertia violating the triangle inequality": (
        lambda t: edit(t, "inertia = [0.833326, 0.365688, 1.194102, 0.0, 0.0, 0.0]",
                       "inertia = [0.1, 0.1, 1.0, 0.0, 0.0, 0.0]"),
        ["hip.inertia"],
    ),
    "length_min > length_max": (
        lambda t: edit(t, "length_min = 0.860", "length_min = 1.300"),
        ["actuator.length_min", "actuator.length_max"],
    ),
    "length_min == length_max": (
        lambda t: edit(t, "length_min = 0.860", "length_min = 1.280"),
        ["actuator.length_min", "actuator.length_max"],
    ),
    "non-convex (dart) sole, leg 1": (_sole(0, DART), ["legs[id=1].sole"]),
    "bow-tie sole, leg 1": (_sole(0, BOW_TIE), ["legs[id=1].sole"]),
    "bow-tie sole, leg 2": (_sole(1, BOW_TIE), ["legs[id=2].sole"]),
    "pentagram sole, leg 2": (_sole(1, PENTAGRAM), ["legs[id=2].sole"]),
    "unknown key in [hip]": (lambda t: edit(t, "mass = 23.586", "mass = 23.586\nmas = 23.586"), ["hip.mas"]),
    "unknown key in a leg": (
        lambda t: edit(t, "mirror_of = 1\n", "mirror_of = 1\nsole_ofset = 0.07\n"), ["legs[id=2].sole_ofset"]
    ),
    "unknown key in [actuator.friction]": (
        lambda t: edit(t, "static_factor = 1.2", "static_factor = 1.2\nstatic_facter = 1.2"),
        ["actuator.friction.static_facter"],
    ),
    "unknown top-level table": (lambda t: t + "\n[limts]\nfriction_mu = 0.6\n", ["limts"]),
    "misspelt key (renamed)": (
        lambda t: edit(t, "velocity_max = 0.25", "velocty_max = 0.25"),
        ["actuator.velocity_max", "actuator.velocty_max"],
    ),
    "mirror_of pointing at itself": (
        lambda t: edit(t, "mirror_of = 1", "mirror_of = 2"), ["legs[id=2].mirror_of"]
    ),
    "mirror_of pointing at a missing leg": (
        lambda t: edit(t, "mirror_of = 1", "mirror_of = 3"), ["legs[id=2].mirror_of"]
    ),
    "duplicate leg id": (
        lambda t: edit(t, "id = 2                             #", "id = 1                             #"),
        ["legs[1].id", "legs[id=1].id"],  # the second [[legs]] table
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_model_raises_value_error_naming_the_key(case: str, text: str) -> None:
    make, keys = BAD_CASES[case]
    bad = make(text)
    assert bad != text
    with pytest.raises(ValueError) as info:
        loads(bad)
    err = info.value
    assert isinstance(err, ModelError)
    assert err.key in keys, f"{case}: error names {err.key!r}, expected one of {keys}: {err}"
    assert err.key in str(err)


def test_mirror_cycle_is_rejected(text: str) -> None:
    # both legs mirroring each other: neither has its own joints
    bad = edit(text, "id = 1                             # right leg, small foot\nhip_joints",
               "id = 1\nmirror_of = 2\nhip_joints")
    with pytest.raises(ValueError, match="mirror_of"):
        loads(bad)


def test_sole_given_clockwise_is_accepted_and_reoriented(text: str) -> None:
    cw = "[[-0.130, 0.090], [0.130, 0.090], [0.130, -0.060], [-0.130, -0.060]]"
    m = loads(_sole(0, cw)(text))
    poly = m.legs[0].sole
    x, y = poly[:, 0], poly[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) == pytest.approx(0.26 * 0.15)
