"""Joint-range limits (planner.kinematics.limits): exact check, margins, smooth forms.

The limits are re-implemented here from the source (numbers copied from MODEL.md sections 3
and 7 and the source's (5.1) / Table 5.1, which MODEL.md section 7 lists); no test reads
MODEL.md.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import perturbed_states
from planner.kinematics import limits

DEG = np.pi / 180.0
LENGTH_MIN, LENGTH_MAX = 0.860, 1.280  # m, MODEL.md section 3
CARDAN_SUM_MAX = 85.0  # deg, MODEL.md section 3 (5.5)
FLARE_MIN = 9.85  # deg, MODEL.md section 3 (5.2.3)
# Table 5.1 (MODEL.md section 7): |gamma_x| (axis 3), |gamma_z| (axis 2), |gamma_y| (axis 1) ranges, deg
SECTIONS = np.array([
    [0.0, 54.33, 0.0, 30.04, 0.0, 59.83],
    [54.33, 88.40, 0.0, 7.99, 0.0, 37.19],
    [0.0, 40.79, 0.0, 26.08, 59.83, 70.13],
])
# (5.1): sign applied to alpha for the A/F curve; leg 1 A +1, F -1 (mounted oppositely),
# leg 2 mirrored (a mirror in y flips alpha)
AF = {"1A": (0, +1.0), "1F": (5, -1.0), "2A": (6, -1.0), "2F": (11, +1.0)}
LIMBS = [f"{i}{j}" for i in (1, 2) for j in "ABCDEF"]
DCJS = [f"{i}{k}" for i in (1, 2) for k in ("BC", "DE", "FA")]
DCJ_OF_LIMB = [2, 0, 0, 1, 1, 2]
PAIRS = [(1, 2), (3, 4), (5, 0)]


def upper_51(alpha_deg: np.ndarray) -> np.ndarray:
    """Upper branch of (5.1), deg: beta <= alpha + 85 on [-85, -30.96], 40 - 0.45 alpha on
    (-30.96, 35], -alpha^2/19 + 3.516 alpha - 36.23 on (35, 61.32]; nothing beyond 61.32."""
    a = np.asarray(alpha_deg, float)
    return np.select(
        [a < -85.0, a <= -30.96, a <= 35.0, a <= 61.32],
        [-np.inf, a + 85.0, 40.0 - 0.45 * a, -(a**2) / 19.0 + 3.516 * a - 36.23],
        -np.inf,
    )


def section_distance(gx: np.ndarray, gz: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """Largest per-axis excess (L-infinity, in |angle| space, rad) to the nearest Table 5.1
    section; 0 inside the union."""
    ang = np.stack([np.abs(gx), np.abs(gz), np.abs(gy)], -1)
    best = np.full(np.shape(gx), np.inf)
    for row in SECTIONS * DEG:
        lo, hi = row[0::2], row[1::2]
        excess = np.maximum(np.maximum(lo - ang, ang - hi), 0.0).max(-1)
        best = np.minimum(best, excess)
    return best


def expected_violations(p: dict, singularity_min: float = 0.0) -> dict:
    """(sample, limb, quantity) -> (value, bound), from the limits above."""
    out = {}
    length = p["length"]
    for s, c in zip(*np.nonzero(length > LENGTH_MAX)):
        out[(s, LIMBS[c], "length")] = (length[s, c], LENGTH_MAX)
    for s, c in zip(*np.nonzero(length < LENGTH_MIN)):
        out[(s, LIMBS[c], "length")] = (length[s, c], LENGTH_MIN)
    a, b = p["cardan_alpha"], p["cardan_beta"]
    total = np.abs(a) + np.abs(b)
    for s, c in zip(*np.nonzero(total > CARDAN_SUM_MAX * DEG)):
        out[(s, LIMBS[c], "cardan_sum")] = (total[s, c], CARDAN_SUM_MAX * DEG)
    for name, (j, sign) in AF.items():
        sa = sign * a[:, j] / DEG
        up = upper_51(sa) * DEG
        # below -30.96 deg the (5.1) bound is the sum bound, reported as cardan_sum
        for s in np.nonzero((b[:, j] > up) & (sa > -30.96))[0]:
            out[(s, name, "cardan_af_curve")] = (b[s, j], up[s])
    dcj = [2, 0, 0, 1, 1, 2, 5, 3, 3, 4, 4, 5]
    dist = section_distance(p["shaft_gamma_x"], p["dcj_gamma_z"][:, dcj], p["dcj_gamma_y"][:, dcj])
    for s, c in zip(*np.nonzero(dist > 0)):
        out[(s, LIMBS[c], "dcj_section")] = (dist[s, c], 0.0)
    # flare from the unit vectors: angle between the two limbs of a DCJ
    e = p["unit"]
    for i in range(2):
        for k, (pp, ss) in enumerate(PAIRS):
            flare = np.arccos(np.clip(np.sum(e[:, 6 * i + pp] * e[:, 6 * i + ss], -1), -1, 1))
            for s in np.nonzero(flare < FLARE_MIN * DEG)[0]:
                out[(s, DCJS[3 * i + k], "flare")] = (flare[s], FLARE_MIN * DEG)
    # I_s = num / den, measured on the nominal side of its zero: through its pole (den = 0,
    # the three planes parallel) the distance from the singularity stays large
    ind = p["singularity_numerator"] / np.abs(p["singularity_denominator"])
    for s, c in zip(*np.nonzero(ind < singularity_min)):
        out[(s, f"leg{c + 1}", "singularity_indicator")] = (ind[s, c], singularity_min)
    return out


def as_dict(violations) -> dict:
    d = {(v.sample, v.limb, v.quantity): (v.value, v.bound) for v in violations}
    assert len(d) == len(violations), "a violation is reported twice"
    return d


def assert_same(got: dict, want: dict) -> None:
    assert set(got) == set(want), (
        f"missing {sorted(set(want) - set(got))[:5]}, unexpected {sorted(set(got) - set(want))[:5]}"
    )
    for key, (value, bound) in want.items():
        gv, gb = got[key]
        assert gv == pytest.approx(value, abs=1e-9), key
        assert gb == pytest.approx(bound, abs=1e-12), key


def rz(a: float) -> np.ndarray:
    return Rotation.from_euler("z", a).as_matrix()


def aim_limb(model, kin, limb: str, alpha_deg: float, beta_deg: float, length: float = 1.0,
             foot_rotvec=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A state (level hip at the nominal height) whose limb ``limb`` points along
    e = Rz(psi) Rx(alpha) Ry(beta) [0, 0, -1] (4.32)-(4.35) with the given length: the foot is
    placed so that the limb's foot joint lies at hip joint + length e."""
    i, j = int(limb[0]) - 1, "ABCDEF".index(limb[1])
    leg = model.legs[i]
    x = kin.nominal.copy()
    r_sleeve = (rz(leg.cardan_yaw[j]) @ Rotation.from_euler("x", alpha_deg * DEG).as_matrix()
                @ Rotation.from_euler("y", beta_deg * DEG).as_matrix())
    e = -r_sleeve[:, 2]
    hip_joint = x[0:3] + leg.hip_joints_in_hip[j]
    r_foot = Rotation.from_rotvec(foot_rotvec)
    x[7 + 7 * i : 10 + 7 * i] = hip_joint + length * e - r_foot.apply(leg.foot_joints_in_foot[DCJ_OF_LIMB[j]])
    x[10 + 7 * i : 14 + 7 * i] = r_foot.as_quat()
    return x


@pytest.fixture(scope="module")
def broad(kin):
    """Random states at three spreads (many violate some limit)."""
    rng = np.random.default_rng(21)
    return np.vstack([perturbed_states(kin.nominal, rng, 800, s) for s in (1.0, 1.6, 2.4)])


# ----------------------------------------------------------------------------- exact check


def test_nominal_state_has_no_violation(model, kin) -> None:
    p = kin.positions(kin.nominal)
    assert limits.check(model, p, singularity_min=0.0) == []
    assert limits.check(model, p, singularity_min=model.limits.singularity_min,
                        length_margin=model.limits.length_margin) == []
    mg = limits.margins(model, p)
    assert all(np.all(v > 0) for v in mg.values())


def test_check_reports_every_violation(model, kin, broad) -> None:
    """On thousands of random states, check() reports exactly the violations computed here,
    with their values and bounds."""
    p = kin.positions(broad)
    got = as_dict(limits.check(model, p, singularity_min=0.0))
    want = expected_violations(p)
    assert_same(got, want)
    kinds = {k[2] for k in want}
    assert kinds == {"length", "cardan_sum", "cardan_af_curve", "dcj_section", "flare", "singularity_indicator"}
    for v in limits.check(model, p, singularity_min=0.0):
        assert str(v).startswith(f"sample {v.sample}: {v.limb} {v.quantity}")
    # with a singularity bound
    got = as_dict(limits.check(model, p, singularity_min=0.25))
    assert_same(got, expected_violations(p, singularity_min=0.25))


def test_length_out_of_range(model, kin) -> None:
    """Moving foot 1 along limb 1F's own direction lengthens 1F by exactly that distance."""
    p0 = kin.positions(kin.nominal)
    e_f = p0["unit"][0, 5]
    x = kin.nominal.copy()
    x[7:10] += (LENGTH_MAX + 0.005 - p0["length"][0, 5]) * e_f
    p = kin.positions(x)
    got = as_dict(limits.check(model, p))
    assert got == {(0, "1F", "length"): pytest.approx((LENGTH_MAX + 0.005, LENGTH_MAX), abs=1e-12)}
    # a length margin moves the bound inside
    x[7:10] -= 0.01 * e_f  # length 1.275
    got = as_dict(limits.check(model, kin.positions(x), length_margin=0.01))
    assert got == {(0, "1F", "length"): pytest.approx((LENGTH_MAX - 0.005, LENGTH_MAX - 0.01), abs=1e-12)}
    assert limits.check(model, kin.positions(x)) == []
    # too short: move foot 1 up along -e_C; every limb below the minimum is reported
    x = kin.nominal.copy()
    x[7:10] -= (p0["length"][0, 2] - LENGTH_MIN + 0.003) * p0["unit"][0, 2]
    p = kin.positions(x)
    got = as_dict(limits.check(model, p))
    want = expected_violations(p)
    assert (0, "1C", "length") in want and want[(0, "1C", "length")][0] == pytest.approx(LENGTH_MIN - 0.003)
    assert_same(got, want)


def test_limb_aiming_gives_the_requested_cardan_angles(model, kin) -> None:
    for limb, a, b in [("1A", 30, 30), ("1C", -20, 40), ("2D", 50, -10), ("2F", -15, 5)]:
        p = kin.positions(aim_limb(model, kin, limb, a, b, 1.1, (0.1, -0.2, 0.3)))
        c = LIMBS.index(limb)
        assert p["cardan_alpha"][0, c] == pytest.approx(a * DEG, abs=1e-12)
        assert p["cardan_beta"][0, c] == pytest.approx(b * DEG, abs=1e-12)
        assert p["length"][0, c] == pytest.approx(1.1, abs=1e-12)


@pytest.mark.parametrize("limb, alpha, beta", [("1B", 50, 40), ("1C", -45, -42), ("2E", 20, -70), ("1A", -50, 40)])
def test_cardan_sum(model, kin, limb: str, alpha: float, beta: float) -> None:
    p = kin.positions(aim_limb(model, kin, limb, alpha, beta))
    got = as_dict(limits.check(model, p))
    total = (abs(alpha) + abs(beta)) * DEG
    assert got[(0, limb, "cardan_sum")] == pytest.approx((total, CARDAN_SUM_MAX * DEG), abs=1e-12)
    assert (0, limb, "cardan_af_curve") not in got  # B, C, E: no curve; 1A at alpha < -30.96: sum only
    assert_same(got, expected_violations(p))
    # |alpha| + |beta| = 84 deg: no Cardan violation on that limb
    p = kin.positions(aim_limb(model, kin, limb, alpha, np.sign(beta) * (84.0 - abs(alpha))))
    got = as_dict(limits.check(model, p))
    assert not any(k[1] == limb and k[2].startswith("cardan") for k in got)


@pytest.mark.parametrize("limb", ["1A", "1F", "2A", "2F"])
@pytest.mark.parametrize("alpha, beta", [(30, 30), (0, 42), (-25, 52), (45, 17), (55, 5), (65, 0)])
def test_af_curve_violation(model, kin, limb: str, alpha: float, beta: float) -> None:
    """A pose where limb A or F is outside (5.1) but inside the sum bound |alpha| + |beta| <= 85."""
    sign = AF[limb][1]
    a = sign * alpha  # the limb's own alpha; (5.1) is evaluated at sign * a = alpha
    assert abs(alpha) + abs(beta) < CARDAN_SUM_MAX and beta > upper_51(alpha)
    p = kin.positions(aim_limb(model, kin, limb, a, beta))
    got = as_dict(limits.check(model, p))
    assert (0, limb, "cardan_sum") not in got
    value, bound = got[(0, limb, "cardan_af_curve")]
    assert value == pytest.approx(beta * DEG, abs=1e-12)
    assert value > bound
    if alpha <= 61.32:
        assert bound == pytest.approx(upper_51(alpha) * DEG, abs=1e-12)
    assert_same(got, expected_violations(p))
    # the mounting sign matters: the same beta at the limb's alpha of opposite sign is judged
    # at -alpha on the curve
    p = kin.positions(aim_limb(model, kin, limb, -a, beta))
    outside = bool(beta > upper_51(-alpha)) and -alpha > -30.96
    assert ((0, limb, "cardan_af_curve") in as_dict(limits.check(model, p))) == outside


@pytest.mark.parametrize("limb", ["1A", "1F", "2A", "2F"])
def test_af_margins_equal_the_51_bound(model, kin, limb: str) -> None:
    """margins()['cardan_af_curve'] = (5.1) bound - beta at alphas in each branch."""
    col = list(AF).index(limb)
    sign = AF[limb][1]
    alphas = np.array([-25.0, 0.0, 20.0, 34.9, 35.1, 45.0, 55.0, 61.2])
    for beta in (-10.0, 5.0, 20.0):
        x = np.array([aim_limb(model, kin, limb, sign * a, beta) for a in alphas])
        mg = limits.margins(model, kin.positions(x))["cardan_af_curve"][:, col]
        np.testing.assert_allclose(mg, (upper_51(alphas) - beta) * DEG, rtol=0, atol=1e-12)
    # below -30.96 deg (5.1) repeats the sum bound: the combined margin is the sum margin
    x = np.array([aim_limb(model, kin, limb, sign * a, 20.0) for a in (-60.0, -40.0)])
    mg = limits.margins(model, kin.positions(x))
    j = AF[limb][0]
    combined = np.minimum(mg["cardan_af_curve"][:, col], mg["cardan_sum"][:, j])
    np.testing.assert_allclose(combined, (upper_51(np.array([-60.0, -40.0])) - 20.0) * DEG, atol=1e-12)
    # beyond 61.32 deg nothing is reachable
    x = np.array([aim_limb(model, kin, limb, sign * a, b) for a, b in ((62.0, -22.0), (70.0, -10.0))])
    assert np.all(limits.margins(model, kin.positions(x))["cardan_af_curve"][:, col] < 0)


@pytest.mark.parametrize(
    "gx, gz, gy, dist",
    [
        (60.0, None, None, 0.0),  # outside Section 1 but inside Section 2 (|gz| 0, |gy| 2 deg)
        (89.0, None, None, 0.6),  # beyond Section 2: 89 - 88.40
        (60.0, 10.0, None, 2.01),  # Section 2 needs |gz| <= 7.99
        (30.0, 20.0, 65.0, 0.0),  # inside Section 3
        (30.0, 28.0, 65.0, 1.92),  # Section 3 needs |gz| <= 26.08; Section 1 |gy| <= 59.83
        (-45.0, -25.0, -59.0, 0.0),  # signs do not matter
    ],
)
def test_dcj_section(model, kin, gx, gz, gy, dist) -> None:
    """Shaft 1B (DCJ 1BC) moved around Table 5.1: a violation iff outside every section, its
    value the distance to the nearest one."""
    ch = {("shaft_gamma_x", 1): gx * DEG}
    if gz is not None:
        ch[("dcj_gamma_z", 0)] = gz * DEG
    if gy is not None:
        ch[("dcj_gamma_y", 0)] = gy * DEG
    p = {k: v.copy() for k, v in kin.positions(kin.nominal).items()}
    for (key, idx), value in ch.items():
        p[key][0, idx] = value
    got = as_dict(limits.check(model, p))
    if dist == 0.0:
        assert got == {}
        assert limits.margins(model, p)["dcj_section"][0, 1] >= 0
    else:
        # gamma_z, gamma_y belong to DCJ 1BC, so shaft 1C may be outside too
        assert {k for k in got if k[1] != "1C"} == {(0, "1B", "dcj_section")}
        value, bound = got[(0, "1B", "dcj_section")]
        assert value == pytest.approx(dist * DEG, abs=1e-9) and bound == 0.0
    assert_same(got, expected_violations(p))


def test_dcj_section_on_real_poses(model, kin, broad) -> None:
    p = kin.positions(broad)
    want = {k: v for k, v in expected_violations(p).items() if k[2] == "dcj_section"}
    got = {k: v for k, v in as_dict(limits.check(model, p)).items() if k[2] == "dcj_section"}
    assert len(want) > 50
    assert_same(got, want)


def test_flare(model, kin) -> None:
    p = {k: v.copy() for k, v in kin.positions(kin.nominal).items()}
    p["flare"][0, 5] = 9.0 * DEG
    got = as_dict(limits.check(model, p))
    assert got == {(0, "2FA", "flare"): pytest.approx((9.0 * DEG, FLARE_MIN * DEG), abs=1e-12)}
    p["flare"][0, 5] = 9.9 * DEG
    assert limits.check(model, p) == []


def test_flare_on_real_poses(model, kin, broad) -> None:
    p = kin.positions(broad)
    want = {k: v for k, v in expected_violations(p).items() if k[2] == "flare"}
    got = {k: v for k, v in as_dict(limits.check(model, p)).items() if k[2] == "flare"}
    assert len(want) > 5
    assert_same(got, want)


def test_singularity_indicator(model, kin) -> None:
    """Foot 1 yawed past the singular yaw (about 90 deg here): I_s < 0 is reported."""
    x = kin.nominal.copy()
    x[10:14] = Rotation.from_euler("z", 100.0 * DEG).as_quat()
    p = kin.positions(x)
    got = as_dict(limits.check(model, p))
    assert (0, "leg1", "singularity_indicator") in got
    assert got[(0, "leg1", "singularity_indicator")][0] < 0
    assert not any(k[1] == "leg2" for k in got)
    assert_same(got, expected_violations(p))


# ----------------------------------------------------------------------------- smooth limits


@pytest.fixture(scope="module")
def smooth_eval(model, kin, broad):
    """Smooth residuals g (must be <= 0, zero margins) and exact positions on many states:
    the broad random set plus states aiming limbs A and F across the (alpha, beta) square."""
    aimed = []
    rng = np.random.default_rng(22)
    for limb in AF:
        for a in np.arange(-45.0, 75.0, 6.0):
            for b in np.arange(-40.0, 65.0, 7.5):
                aimed.append(aim_limb(model, kin, limb, a, b, rng.uniform(0.95, 1.15), rng.normal(0, 0.05, 3)))
    x = np.vstack([broad, np.array(aimed)])
    expr = kin.position_outputs(kin.expr)
    g = limits.smooth_limits(model, expr, length_margin=0.0, singularity_min=0.0)
    names = list(g)
    f = ca.Function("smooth", [kin._sym.pose], [kin.at_rest_point(g[k]) for k in names])
    vals = f.map(len(x))(x.T)
    vals = vals if isinstance(vals, (list, tuple)) else [vals]
    res = {k: np.asarray(v).T for k, v in zip(names, vals)}
    return x, res, kin.positions(x)


def test_smooth_limits_are_conservative(model, smooth_eval) -> None:
    """Every state satisfying all smooth limits passes the exact check."""
    x, res, p = smooth_eval
    assert len(x) >= 2000
    smooth_ok = np.all(np.hstack(list(res.values())) <= 0.0, axis=1)
    bad = np.zeros(len(x), bool)
    bad[[v.sample for v in limits.check(model, p, singularity_min=0.0)]] = True
    print(f"\n{len(x)} states: {smooth_ok.sum()} satisfy the smooth limits, {(~bad).sum()} the exact ones")
    assert smooth_ok.sum() > 300 and bad.sum() > 300
    assert not np.any(smooth_ok & bad), np.nonzero(smooth_ok & bad)[0][:10]


FAMILIES = {
    "length": ("length_min", "length_max"),
    "cardan_sum": ("cardan_sum",),
    "cardan_af_curve": ("cardan_af_curve",),
    "dcj_section": ("dcj_section",),
    "flare": ("flare",),
}


@pytest.mark.parametrize("family", list(FAMILIES))
def test_smooth_limits_are_conservative_per_family(model, smooth_eval, family: str) -> None:
    """For each family of limits separately: smooth satisfied => exact margins >= 0."""
    x, res, p = smooth_eval
    mg = limits.margins(model, p)
    smooth_ok = np.all(res[family] <= 0.0, axis=1)
    exact_ok = np.all(np.hstack([mg[k] for k in FAMILIES[family]]) >= 0.0, axis=1)
    assert (~exact_ok).sum() >= 10 and smooth_ok.sum() >= 10
    assert not np.any(smooth_ok & ~exact_ok), np.nonzero(smooth_ok & ~exact_ok)[0][:10]
    # where the smooth form is exact (not a conservative approximation), it agrees both ways
    if family in ("length", "cardan_sum", "flare"):
        np.testing.assert_array_equal(smooth_ok, exact_ok)


def test_smooth_singularity_row_is_conservative_through_the_pole(model, kin, smooth_eval) -> None:
    """The smooth I_s row on its numerator and denominator: satisfied => the exact distance
    from the singularity is >= the bound, equal to it but where the denominator is near its
    pole, and continuous where I_s itself jumps through infinity."""
    x, _, p = smooth_eval
    dist = limits.singularity_distance(p)
    raw = p["singularity_indicator"]
    # the states where I_s flipped sign through its pole: far from any singularity
    pole = (raw < 0) & (dist > 0)
    assert pole.sum() >= 10 and np.all(np.sign(p["singularity_denominator"][pole]) < 0)
    np.testing.assert_allclose(np.abs(raw), np.abs(dist), rtol=1e-9)
    expr = kin.position_outputs(kin.expr)
    s_min = float(np.quantile(dist, 0.3))  # a bound that a third of the states break
    row = limits.smooth_limits(model, expr, singularity_min=s_min)["singularity_indicator"]
    f = ca.Function("row", [kin._sym.pose], [kin.at_rest_point(row)])
    g = np.asarray(f.map(len(x))(x.T)).T
    smooth_ok, exact_ok = np.all(g <= 0.0, axis=1), np.all(dist >= s_min, axis=1)
    assert (~exact_ok).sum() > 100 and smooth_ok.sum() > 100
    assert not np.any(smooth_ok & ~exact_ok)
    # they differ only within the smoothing: s_min (sqrt(den^2 + eps^2) - |den|) of num
    den = np.abs(p["singularity_denominator"])
    slack = s_min * (np.sqrt(den**2 + limits.SINGULARITY_POLE_EPS**2) - den)
    close = np.any(np.abs(p["singularity_numerator"] - s_min * den) <= slack, axis=1)
    assert close.sum() < 0.01 * len(x)
    np.testing.assert_array_equal(smooth_ok[~close], exact_ok[~close])


def test_paired_smooth_limits_are_the_same_set(model, kin, smooth_eval) -> None:
    """The paired rows (one ``(u^2 - c^2) / 2c`` per two-sided bound, the optimizer's form)
    admit exactly the states the two linear rows admit, family by family, and read in the
    bound's units near the bound."""
    x, res, _ = smooth_eval
    expr = kin.position_outputs(kin.expr)
    g = limits.smooth_limits(model, expr, length_margin=0.0, singularity_min=0.0, paired=True)
    names = list(g)
    f = ca.Function("paired", [kin._sym.pose], [kin.at_rest_point(g[k]) for k in names])
    vals = f.map(len(x))(x.T)
    paired = {k: np.asarray(v).T for k, v in zip(names, vals)}
    for family in ("length", "cardan_sum", "dcj_section"):
        assert paired[family].shape[1] * 2 == res[family].shape[1]
        same = np.all(paired[family] <= 0.0, axis=1) == np.all(res[family] <= 0.0, axis=1)
        assert same.all(), (family, np.flatnonzero(~same)[:5])
        # near the bound the paired row equals the linear row that is binding, to first order
        sizes = {"length": [12] * 2, "cardan_sum": [12] * 4,
                 "dcj_section": [expr[k].numel() for k in ("shaft_gamma_x", "dcj_gamma_z", "dcj_gamma_y") for _ in "+-"]}
        blocks = np.split(res[family], np.cumsum(sizes[family])[:-1], axis=1)
        pairs = {"length": [(0, 1)], "cardan_sum": [(0, 3), (1, 2)], "dcj_section": [(0, 1), (2, 3), (4, 5)]}
        lin = np.hstack([np.maximum(blocks[i], blocks[j]) for i, j in pairs[family]])
        near = np.abs(lin) < 1e-3
        assert near.sum() > 0
        np.testing.assert_allclose(paired[family][near], lin[near], atol=1e-5)  # (second order: lin^2 / 2c)
    for family in ("cardan_af_curve", "flare", "singularity_indicator"):
        np.testing.assert_array_equal(paired[family], res[family])
