"""Time parametrization: the (s'', s'^2) rows, TOPP-RA retiming, time laws, Ruckig transitions.

One straight 0.5 m step is optimized once (module fixture, shared planner: a warm start when
the profile tests ran before) and retimed once; the other tests are cheap.
"""

from __future__ import annotations

import numpy as np
import pytest

from planner import stability as st
from planner.api import Planner
from planner.kinematics import limits
from planner.optimization.segment import OptimizedSegment
from planner.checks import DenseChecker, verify
from planner.timing import ruckig
from planner.timing.constraints import _cop_matrix, path_rows
from planner.timing.timelaw import from_grid, smooth_profile
from planner.timing.toppra import path_grid, retime
from planner.trajectory.dense import to_dense
from planner.trajectory.poses import State
from planner.trajectory.segments import Timeline

RATE = 200.0


@pytest.fixture(scope="module")
def planner(retiming_model):
    # TOPP-RA's laws are tested on the model without jerk bounds: with them the planner
    # delivers the optimizer's own timing (tests/test_jerk_bounded_ocp.py)
    return Planner(retiming_model)


@pytest.fixture(scope="module")
def step(planner):
    """A straight 0.5 m step as the optimizer timed it (default durations)."""
    result = planner.steps.plan("straight", length=0.5)
    return OptimizedSegment.from_result(result)


@pytest.fixture(scope="module")
def retimed(planner, step):
    return retime(planner.kin, planner.idm, step, check=planner.check, rate_hz=RATE)


def _dense(segment, rate=RATE):
    return Timeline([segment], [""]).sample(rate)


def test_rows_are_the_model_at_any_timing(planner, step):
    """At path points and arbitrary (s'', s'^2) the rows' affine forms equal the model: length
    rates and accelerations of the retimed state, and the inverse dynamics (linear in s'' and
    s'^2 along a path); the force rows bound the forces with friction from above."""
    kin, idm = planner.kin, planner.idm
    s, support = path_grid(step, 0.05)
    rows = path_rows(kin, idm, step, s, support, safety=1.0)
    rng = np.random.default_rng(0)
    u, x = rng.uniform(-2.0, 2.0, len(s)), rng.uniform(0.2, 3.0, len(s))
    row = step.coords(s)
    c, c1, c2 = row[:, :18], row[:, 18:36], row[:, 36:54]
    state = np.concatenate([c, c1 * np.sqrt(x)[:, None], c1 * u[:, None] + c2 * x[:, None]], axis=1)
    dense = to_dense(s, state, support, np.zeros(len(s), int))
    mot = kin.motion(dense.pose, dense.twist, dense.accel)
    vals = rows.values(u, x)
    act = kin.model.actuator
    vel = vals[:, rows.labels == "velocity"]
    assert np.allclose((vel + 1.0) * act.velocity_max**2, mot["length_rate"] ** 2, rtol=1e-9, atol=1e-12)
    acc = vals[:, rows.labels == "acceleration"][:, :12]
    assert np.allclose((acc + 1.0) * act.acceleration_max, mot["length_accel"], rtol=1e-8, atol=1e-9)
    tau = rows.force[0] * u[:, None] + rows.force[1] * x[:, None] + rows.force[2]
    for foot in (1, 2):
        pts = np.flatnonzero(support == f"foot{foot}")
        assert pts.size > 5
        ss = idm.single_support(dense.pose[pts], *_zero_foot(dense, pts, foot), stance=foot)
        assert np.allclose(tau[pts], ss.force, atol=1e-6 * act.force_max)
        upper = (vals[pts][:, rows.labels == "force"][:, :12] + 1.0) * act.force_max
        lower = -(vals[pts][:, rows.labels == "force"][:, 12:] + 1.0) * act.force_max
        assert np.all(upper >= ss.force_friction - 1e-6) and np.all(lower <= ss.force_friction + 1e-6)
    both = np.flatnonzero(support == "both")
    tw, ac = dense.twist[both].copy(), dense.accel[both].copy()
    tw[:, 6:], ac[:, 6:] = 0.0, 0.0
    ds = idm.double_support(dense.pose[both], tw, ac)
    assert np.abs(ds.residual(tau[both])).max() < 1e-6 * act.force_max  # a consistent split
    print(f"{len(s)} path points, {rows.a.shape[1]} rows each")


def _zero_foot(dense, rows, foot):
    tw, ac = dense.twist[rows].copy(), dense.accel[rows].copy()
    tw[:, 6 * foot : 6 * foot + 6] = 0.0
    ac[:, 6 * foot : 6 * foot + 6] = 0.0
    return tw, ac


def test_cop_rows_match_the_fri():
    """f_z * FRI = P @ W (the FRI rows' numerators) agrees with fri_from_wrench."""
    rng = np.random.default_rng(1)
    n = 50
    w = rng.normal(0, 50, (n, 6))
    w[:, 2] = rng.uniform(100, 800, n)
    origin = rng.normal(0, 0.3, (n, 3))
    h = origin[:, 2] - rng.uniform(0.05, 0.1, n)
    fri = st.fri_from_wrench(w, origin, h)
    lin = np.einsum("nij,nj->ni", _cop_matrix(origin, h), w)
    assert np.allclose(lin, fri * w[:, 2:3], atol=1e-9)


def test_toppra_is_no_slower_and_keeps_every_limit_densely(planner, step, retimed):
    kin, idm = planner.kin, planner.idm
    print(f"straight 0.5 m: optimizer {step.duration:.3f} s, TOPP-RA {retimed.raw.duration:.3f} s, "
          f"delivered {retimed.duration:.3f} s ({'smoothed' if retimed.smoothed else 'TOPP-RA law'}, "
          f"safety {retimed.safety:.3f}, {retimed.compute_time_s:.1f} s)")
    assert retimed.duration <= step.duration
    assert retimed.raw.duration <= retimed.duration + 1e-9
    # the delivered timing, checked five times denser than the plan's rate
    ver = verify(kin, idm, _dense(retimed.segment, 5 * RATE))
    assert ver.ok, ver.violations[:3]
    # TOPP-RA's own law (not delivered) keeps its rate limits at its grid points; between
    # them, five times denser than the plan's rate, it may exceed them by a fraction of a
    # percent, which the delivered law's safety factor absorbs
    raw = verify(kin, idm, _dense(retimed.raw, 5 * RATE))
    assert all(v.split(" (")[0] in ("velocity", "acceleration") for v in raw.violations), raw.violations[:3]
    act = kin.model.actuator
    assert np.abs(raw.length_rate).max() <= 1.005 * act.velocity_max
    assert np.abs(raw.length_accel).max() <= 1.005 * act.acceleration_max


def _stage_use(rows, u, x):
    """Largest row value per TOPP-RA stage i (0 = at the imposed bound): rows at s_i with
    (u_i, x_i) and, as the interpolation scheme imposes them, at s_i+1 with (u_i, x_i+1)."""
    here = rows.values(np.r_[u, 0.0], x)[:-1]
    nxt = rows.values(np.r_[0.0, u], x)[1:]
    return np.maximum(here.max(1), nxt.max(1))


def test_toppra_has_a_limit_active_at_every_sample(planner, step, retimed):
    """Time optimality: on TOPP-RA's grid some limit is at its bound (within 2 %) at every
    stage, or the stage sits on the bound of what stays controllable (the braking curve
    towards a later active limit). The rows are the model's limits (see the first test),
    ``path_speed`` included (s' <= 4: at most four times the optimizer's pace anywhere). Along
    the optimizer's own timing (s' = 1, s'' = 0) most stages have slack."""
    rows, law = retimed.toppra.rows, retimed.raw.law
    use = _stage_use(rows, law.sdd, law.sd**2)
    # a stage at the upper bound of the next controllable set is on a braking curve towards a
    # later bound (where the forward pass joins it)
    at_reach = law.sd[1:] ** 2 >= retimed.toppra.controllable[1:, 1] * (1 - 1e-6)
    binding = rows.labels[np.argmax(np.maximum(rows.values(np.r_[law.sdd, 0.0], law.sd**2)[:-1],
                                               rows.values(np.r_[0.0, law.sdd], law.sd**2)[1:]), axis=1)]
    names, counts = np.unique(binding, return_counts=True)
    print(f"TOPP-RA stages: {len(use)}, binding limits " + ", ".join(f"{n} {c}" for n, c in zip(names, counts)))
    assert use.max() <= 1e-6  # no row violated
    active = (use >= -0.02) | at_reach
    print(f"{np.sum(use < -0.02)} stages with slack at their own rows, all on the reach bound: {active.all()}")
    assert active.all()
    ones = np.ones(len(rows.s))
    use_opt = _stage_use(rows, np.zeros(len(rows.s) - 1), ones)
    print(f"optimizer timing: {np.mean(use_opt < -0.02):.0%} of the stages have slack")
    assert np.mean(use_opt < -0.02) > 0.2


def test_smoothed_law_never_outruns_toppra():
    s = np.linspace(0.0, 2.0, 41)
    sd = np.sqrt(np.minimum(4.0 * s, 4.0 * (2.0 - s)) * (1 + 0.3 * np.sin(9 * s)) + 0.0)
    sd[0] = sd[-1] = 0.0
    raw = from_grid(s, sd)
    sm = smooth_profile(s, sd, 0.3)
    x_sm = np.interp(s, sm.s, sm.sd**2)
    assert np.all(x_sm <= sd**2 + 1e-12)
    assert sm.sd[0] == 0.0 and sm.sd[-1] == 0.0
    assert sm.duration >= raw.duration
    assert np.abs(np.diff(sm.sdd)).max() < 0.5 * np.abs(np.diff(raw.sdd)).max()
    # the law's own consistency: time_of inverts s(t), antiderivative integrates s
    t = np.linspace(0.0, raw.duration, 200)
    sv, sdv, _ = raw(t)
    assert np.allclose(raw.time_of(sv), t, atol=1e-9)
    f = raw.antiderivative(t)
    assert np.allclose(np.gradient(f, t), sv, atol=2e-3)


def test_end_ramps_leave_and_reach_rest_without_an_acceleration_step():
    """TOPP-RA's profile leaves rest within its first grid interval; the ramped law's speed and
    acceleration start and end at zero and are continuous, it traverses the same path, and
    time_of inverts it."""
    from planner.timing.timelaw import END_RAMP_S, EndRampedLaw

    s = np.linspace(0.0, 1.0, 51)
    sd = np.sqrt(np.minimum(6.0 * s, 6.0 * (1.0 - s)))  # 3 /s^2 up, then down
    sm = smooth_profile(s, sd, 0.1)
    law = EndRampedLaw(sm)
    assert law.duration == pytest.approx(sm.duration + END_RAMP_S)
    t = np.linspace(0.0, law.duration, 20001)
    p, v, a = law(t)
    assert p[0] == pytest.approx(0.0) and p[-1] == pytest.approx(1.0)
    assert v[0] == 0.0 and a[0] == 0.0 and abs(v[-1]) < 1e-12 and abs(a[-1]) < 1e-9
    assert np.all(np.diff(p) >= -1e-12)
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.diff(p) / dt, (v[1:] + v[:-1]) / 2, atol=1e-3)
    np.testing.assert_allclose(np.diff(v) / dt, (a[1:] + a[:-1]) / 2, atol=0.05)
    assert np.abs(np.diff(a)).max() < 0.05  # no step anywhere (TOPP-RA's own law steps by 3)
    _, _, a_sm = sm(np.array([1e-6]))
    assert abs(a_sm[0]) > 1.0  # without the ramps: the acceleration is there at once
    q = np.linspace(0.0, 1.0, 37)
    np.testing.assert_allclose(law(law.time_of(q))[0], q, atol=1e-9)


def test_ruckig_stop_from_a_moving_state(planner):
    """The hip moving at 0.15 m/s forward, 0.05 m/s sideways and turning at 0.1 rad/s in
    double support: the stop reaches rest within Ruckig's jerk, acceleration and velocity
    limits, inside the leg workspace and every robot limit; a faster stop breaks a limit."""
    kin, idm, model = planner.kin, planner.idm, planner.model
    x = kin.nominal
    c = np.concatenate([x[0:3], np.zeros(3), x[7:10], np.zeros(3), x[14:17], np.zeros(3)])
    cd = np.zeros(18)
    cd[0:3], cd[5] = [0.15, 0.05, 0.0], 0.1
    state = State(c, cd, np.zeros(18))
    tr = ruckig.stop(kin, idm, state, check=DenseChecker(kin, idm), rate_hz=RATE)
    seg = tr.segment
    print(f"stop from 0.16 m/s: {seg.duration:.3f} s (scale {tr.scale:.3f}, {tr.tries} tries, "
          f"{tr.compute_time_s * 1e3:.0f} ms)")
    end = seg.end_row()
    assert np.abs(end[18:]).max() < 1e-9  # at rest, no acceleration
    t = np.linspace(0.0, seg.duration, 2001)
    rows = seg.coords(t)
    k = tr.scale
    base = {n: np.tile(v, 3)[:6] for n, v in ruckig.BASE_LIMITS.items()}
    assert np.all(np.abs(rows[:, 18:24]) <= np.maximum(k * base["velocity"], 1.01 * np.abs(cd[:6]) + 1e-6) + 1e-9)
    assert np.all(np.abs(rows[:, 36:42]) <= k * base["acceleration"] + 1e-9)
    jerk = np.diff(rows[:, 36:42], axis=0) / np.diff(t)[:, None]
    assert np.all(np.abs(jerk) <= k * base["jerk"] * (1 + 1e-6) + 1e-6)
    dense = _dense(seg, 1000.0)
    assert not limits.check(model, kin.positions(dense.pose))  # inside the workspace
    assert verify(kin, idm, dense).ok
    assert np.all(dense.coords[:, 6:18] == dense.coords[0, 6:18])  # the feet stand
    faster = ruckig._segment(ruckig._calculate(np.arange(6), state, 1.5 * k, target=None, duration=None),
                             np.arange(6), state, "stop", "both")
    assert faster.duration < seg.duration
    assert not verify(kin, idm, _dense(faster), fri_margin=model.limits.fri_margin).ok


def test_ruckig_jog_lowers_the_hip(planner):
    kin, idm = planner.kin, planner.idm
    x = kin.nominal
    c = np.concatenate([x[0:3], np.zeros(3), x[7:10], np.zeros(3), x[14:17], np.zeros(3)])
    state = State(c, np.zeros(18), np.zeros(18))
    target = np.array([0.02, 0.0, 1.02, 0.0, 0.0, 0.05])
    tr = ruckig.jog(kin, idm, state, target, check=DenseChecker(kin, idm), rate_hz=RATE)
    end = tr.segment.end_row()
    assert np.allclose(end[:6], target, atol=1e-9)
    assert np.abs(end[18:]).max() < 1e-9
    assert tr.verification.ok
    print(f"jog 5 cm down, 2 cm forward, 0.05 rad yaw: {tr.segment.duration:.3f} s")
    # a join needs the same feet
    moved = State(c.copy(), np.zeros(18), np.zeros(18))
    moved.c[6] += 0.1
    with pytest.raises(ruckig.TransitionFailed) as err:
        ruckig.join(kin, idm, state, moved, check=DenseChecker(kin, idm))
    assert err.value.details["limit"] == "support"


def test_retiming_stops_repeating_a_failure_only_when_it_stays_put():
    """Two smoothed laws that failed on the same limit and place within one grid step of
    path: no third attempt; another limit, place or a path position further away: go on."""
    from planner.timing.toppra import _same_failure

    assert not _same_failure([("fri_margin", "support polygon", 0.40)], 0.02)
    assert _same_failure([("fri_margin", "support polygon", 0.40), ("fri_margin", "support polygon", 0.415)], 0.02)
    assert not _same_failure([("fri_margin", "support polygon", 0.40), ("fri_margin", "support polygon", 0.45)], 0.02)
    assert not _same_failure([("fri_margin", "support polygon", 0.40), ("acceleration", "1B", 0.40)], 0.02)
    assert not _same_failure([("acceleration", "1A", 0.40), ("acceleration", "1B", 0.40)], 0.02)


def test_a_smoothed_law_that_broke_the_fri_is_retried_with_a_larger_fri_margin(planner, monkeypatch):
    """Straight 0.3 m at its default duration: the smoothed law breaks the FRI at the first
    lift-off with the model's margin in the rows; the retry with a larger FRI margin delivers
    a smoothed law that passes. Without that retry, TOPP-RA's own law is delivered."""
    from planner.timing import toppra

    path = OptimizedSegment.from_result(planner.steps.plan("straight", length=0.3))
    margin = planner.model.limits.fri_margin
    rt = retime(planner.kin, planner.idm, path, check=planner.check, rate_hz=RATE)
    assert rt.smoothed and rt.verification.ok and rt.fri_margin > margin and rt.safety == pytest.approx(0.97)
    assert rt.duration < path.duration
    monkeypatch.setattr(toppra, "FRI_MARGIN_STEP", 0.0)
    plain = retime(planner.kin, planner.idm, path, check=planner.check, rate_hz=RATE)
    assert not plain.smoothed and plain.verification.ok and plain.fri_margin == pytest.approx(margin)
    print(f"straight 0.3 m: optimizer {path.duration:.2f} s, smoothed {rt.duration:.2f} s at an FRI margin of "
          f"{1e3 * rt.fri_margin:.0f} mm, TOPP-RA's own law {plain.duration:.2f} s")


def test_a_path_without_a_law_on_the_coarse_grid_is_retimed_on_the_finer_one(planner):
    """Side 0.5 m at its default duration needs its speed to keep the FRI in, and between the
    0.02 s grid points TOPP-RA's laws overshoot an actuator acceleration: no law passes there.
    On the 0.01 s grid TOPP-RA's own law passes the dense check and is shorter than the
    optimizer's timing."""
    from planner.timing.toppra import RetimeFailed

    path = OptimizedSegment.from_result(planner.steps.plan("side", length=0.5))
    rt = retime(planner.kin, planner.idm, path, check=planner.check, rate_hz=RATE)
    assert rt.verification.ok and rt.grid_step == pytest.approx(0.01)
    assert rt.duration < 0.9 * path.duration
    with pytest.raises(RetimeFailed):
        retime(planner.kin, planner.idm, path, check=planner.check, rate_hz=RATE, finer_grid_step=None)
    print(f"side 0.5 m: optimizer {path.duration:.2f} s, retimed {rt.duration:.2f} s on the "
          f"{rt.grid_step:.2f} s grid ({rt.compute_time_s:.1f} s)")


def test_toppra_rows_keep_the_squared_speed_non_negative():
    """The LP rows handed to TOPP-RA carry x >= 0 (the seidel solver otherwise wandered to
    negative squared speeds and returned NaN controllable sets on a turn)."""
    from planner.timing.constraints import PathRows
    from planner.timing.parametrize import conditioned as _conditioned

    n = 3
    rows = PathRows(s=np.arange(n, dtype=float), a=np.ones((n, 2)), b=np.ones((n, 2)), c=-np.ones((n, 2)),
                    labels=np.array(["velocity", "force"]), support=np.array(["both"] * n), force=np.zeros((3, n, 12)))
    a, b, c = _conditioned(rows)
    u, x = 0.0, -0.1  # a negative squared speed breaks a row
    assert np.any(a * u + b * x + c > 0, axis=1).all()
    assert np.all(a * u + b * 0.2 + c <= 0)  # a small positive one does not


def test_rows_from_shared_terms_are_the_rows_computed_afresh(planner, step):
    """The model's evaluations along a path are computed once per grid and shared by the
    attempts: the rows built from them at another margin and safety factors are the rows
    computed from scratch."""
    from planner.timing.constraints import path_rows, path_terms

    s, support = path_grid(step, 0.05)
    terms = path_terms(planner.kin, planner.idm, step, s, support)
    for opts in (dict(), dict(safety=0.9, acceleration_safety=0.85, fri_margin=0.04, max_path_speed=4.0)):
        fresh = path_rows(planner.kin, planner.idm, step, s, support, **opts)
        shared = path_rows(planner.kin, planner.idm, step, s, support, terms=terms, **opts)
        for f in ("a", "b", "c"):
            np.testing.assert_allclose(getattr(shared, f), getattr(fresh, f), rtol=0, atol=1e-12)
        assert list(shared.labels) == list(fresh.labels)
    # the acceleration rows alone tightened: larger coefficients there, the velocity rows as they were
    acc_only = path_rows(planner.kin, planner.idm, step, s, support, terms=terms, acceleration_safety=0.8)
    default = path_rows(planner.kin, planner.idm, step, s, support, terms=terms)
    acc, vel = default.labels == "acceleration", default.labels == "velocity"
    assert np.all(np.abs(acc_only.a[:, acc]) >= np.abs(default.a[:, acc]) - 1e-15)
    assert np.abs(acc_only.a[:, acc]).max() > np.abs(default.a[:, acc]).max()
    np.testing.assert_array_equal(acc_only.b[:, vel], default.b[:, vel])
    with pytest.raises(ValueError):
        path_rows(planner.kin, planner.idm, step, s[:-1], support[:-1], terms=terms)


def test_wrench_rows_are_the_per_edge_rows_with_the_margin():
    """The FRI, vertical-load and friction rows built from the margin-free polygon rows are
    the rows written edge by edge (inside by ``margin``: ``m . (f_z FRI) >= (m . v + margin)
    f_z``), for polygons of different edge counts (unused slots always hold)."""
    from planner.timing.constraints import _cop_matrix, _polygon_rows, _wrench_rows

    rng = np.random.default_rng(3)
    n, weight, margin, fz_min, mu = 3, 900.0, 0.025, 10.0, 0.6
    square = np.array([[0.1, 0.05], [-0.1, 0.05], [-0.1, -0.05], [0.1, -0.05]])[::-1]
    hexagon = 0.1 * np.column_stack([np.cos(np.arange(6) * np.pi / 3), np.sin(np.arange(6) * np.pi / 3)])
    polygons = [square, hexagon, square + [0.02, 0.0]]
    cop = _cop_matrix(rng.normal(size=(n, 3)) * 0.1, np.full(n, -0.05))
    wrenches = tuple(rng.normal(size=(n, 6)) * 50.0 for _ in range(3))
    a, b, c, labels = _wrench_rows(wrenches, _polygon_rows(cop, polygons, weight), margin, fz_min, mu)
    k_poly = 6
    assert labels == ["fri_margin"] * k_poly + ["vertical_load"] + ["friction"] * 4
    ez = np.array([0, 0, 1.0, 0, 0, 0])
    for i, poly in enumerate(polygons):
        edges = np.roll(poly, -1, axis=0) - poly
        inward = np.stack([-edges[:, 1], edges[:, 0]], 1) / np.linalg.norm(edges, axis=1)[:, None]
        for k, (m, v) in enumerate(zip(inward, poly)):
            row = -(m @ cop[i] - (m @ v + margin) * ez) / (0.1 * weight)
            np.testing.assert_allclose([a[i, k], b[i, k], c[i, k]], [row @ w[i] for w in wrenches], atol=1e-12)
        for k in range(len(poly), k_poly):  # unused slots
            assert a[i, k] == 0.0 and b[i, k] == 0.0 and c[i, k] == -1.0
        np.testing.assert_allclose(c[i, k_poly], (-wrenches[2][i, 2] + fz_min) / weight, atol=1e-12)
