"""Planted violations: the dense check (planner.checks.verify) finds each limit it
checks, names it, the limb or platform and the time, on a real planned step.

One straight 0.3 m step is planned once for the module and sampled on the check grid (1 kHz).
Each test plants the smallest violation of one limit just past its bound at one sample --
moving the bound (the model's, or the check's constant) to just inside the plan's extreme, or
editing the motion at one sample -- and asserts that exactly that limit, limb or platform and
time are reported; the same plant just inside the bound passes. To stay cheap, most checks run
on a window of samples around the planted one (the check is sample by sample, but for the
jerk, the slip and the swing, which need their neighbours, and those windows hold them).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from planner.api import shared_planner
from planner.kinematics import clearance, limits
from planner import stability as st
from planner.checks import collisions, contacts as contact_checks, standing_feet, verify
from planner.checks.collisions import SWING_CLEARANCE_TOL, sole_lowest
from planner.checks.contacts import contact_violations, yaw_torque_bounds
from planner.kinematics.robot import ACTUATOR_NAMES
from planner.trajectory.dense import DenseTrajectory

RATE = 1000.0
STEP = {"kind": "straight", "length": 0.3}


@pytest.fixture(scope="module")
def planned():
    planner = shared_planner()
    timeline, _ = planner.gait_timeline({"steps": [STEP]})
    traj = timeline.sample(RATE)
    ver = verify(planner.kin, planner.idm, traj)
    return planner, traj, ver


def _window(traj: DenseTrajectory, centre: int, half: int = 15) -> DenseTrajectory:
    rows = np.arange(max(0, centre - half), min(len(traj.t), centre + half + 1))
    return _rows(traj, rows)


def _rows(traj: DenseTrajectory, rows: np.ndarray) -> DenseTrajectory:
    return DenseTrajectory(t=traj.t[rows].copy(), coords=traj.coords[rows].copy(), pose=traj.pose[rows].copy(),
                           twist=traj.twist[rows].copy(), accel=traj.accel[rows].copy(),
                           support=traj.support[rows].copy(), phase=traj.phase[rows].copy())


class _Kin:
    """The planner's kinematics with another model (the same functions, other limits)."""

    def __init__(self, kin, model):
        self._kin, self.model = kin, model

    def __getattr__(self, name):
        return getattr(self._kin, name)


def _with(planner, actuator=None, limits_=None):
    m = planner.kin.model
    model = dataclasses.replace(m, actuator=dataclasses.replace(m.actuator, **(actuator or {})),
                                limits=dataclasses.replace(m.limits, **(limits_ or {})))
    return _Kin(planner.kin, model), planner.idm


def _only(ver, limit: str, where: str | set, t: float) -> None:
    """The check failed with ``limit`` at ``where`` and time ``t``, and nothing else."""
    assert not ver.ok, "the planted violation was not found"
    wheres = {where} if isinstance(where, str) else where
    got = {(r.limit, r.where, round(r.time, 6)) for r in ver.records}
    assert got == {(limit, w, round(t, 6)) for w in wheres}, ver.violations[:5]


def _just_past(values: np.ndarray, s: int, tol: float = 0.0, half: int = 3) -> tuple[float, float]:
    """Bounds ``(past, inside)`` on ``values`` (M, k), violated when ``value > bound (1 + tol)``:
    ``past`` between the largest value of the window of ``half`` samples about ``s`` and the
    next one (another sample or column), ``inside`` just above the largest."""
    rows = np.arange(max(0, s - half), min(len(values), s + half + 1))
    v = np.sort(values[rows].ravel())
    peak = v[-1]
    nxt = v[v < peak]
    gap = peak - (nxt[-1] if nxt.size else peak - abs(peak) * 1e-6)
    level = peak - min(abs(peak) * 1e-9, 0.5 * gap)
    return level / (1 + tol), peak + abs(peak) * 1e-6


def _interior(rows: np.ndarray, half: int = 3) -> np.ndarray:
    """The rows whose ``half`` neighbours on each side are rows too (same support)."""
    keep = np.zeros(len(rows), bool)
    keep[half : len(rows) - half] = (rows[2 * half :] - rows[: len(rows) - 2 * half]) == 2 * half
    return rows[keep]


def _argmax(a: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.unravel_index(np.nanargmax(a), a.shape))


def test_the_real_plan_passes_every_check(planned):
    planner, traj, ver = planned
    assert ver.ok, ver.violations[:5]
    assert ver.checks["min_singularity_indicator"] >= planner.kin.model.limits.singularity_min
    assert ver.checks["min_foot_distance"] > 0.0
    for split in ("qp",):
        assert verify(planner.kin, planner.idm, _window(traj, len(traj.t) // 2, 200), load_split=split).ok


@pytest.mark.parametrize("quantity, key, what", [
    ("length", "length_max", "actuator"),
    ("velocity", "velocity_max", "actuator"),
    ("acceleration", "acceleration_max", "actuator"),
    ("force", "force_max", "actuator"),
    ("jerk", "jerk_max", "actuator"),
])
def test_actuator_limits_just_past_and_just_inside(planned, quantity, key, what):
    planner, traj, ver = planned
    values = {"length": ver.positions["length"], "velocity": np.abs(ver.length_rate),
              "acceleration": np.abs(ver.length_accel), "force": np.abs(ver.force_friction),
              "jerk": np.abs(ver.length_jerk)}[quantity]
    s, c = _argmax(values)
    window = _window(traj, s, 3)
    past, inside = _just_past(values, s, tol=0.0 if quantity == "length" else 1e-6)
    for bound, fails in ((past, True), (inside, False)):
        kin, idm = _with(planner, actuator={key: bound})
        got = verify(kin, idm, window)
        if quantity == "jerk":  # (the window's end takes its last interval's jerk)
            got.records = [r for r in got.records if r.time != window.t[-1]]
            got.ok = not got.records
        if fails:
            _only(got, quantity, ACTUATOR_NAMES[c], traj.t[s])
            assert got.first.limb == ACTUATOR_NAMES[c] and got.first.platform is None
        else:
            assert got.ok, got.violations[:3]


@pytest.mark.parametrize("quantity", ["cardan_sum", "flare", "singularity_indicator"])
def test_joint_limits_just_past_and_just_inside(planned, quantity):
    planner, traj, ver = planned
    model = planner.kin.model
    pos = ver.positions
    # oriented so that the limit breaks when the value exceeds the bound
    if quantity == "cardan_sum":
        values, labels, key, sign = np.abs(pos["cardan_alpha"]) + np.abs(pos["cardan_beta"]), ACTUATOR_NAMES, \
            "cardan_sum_max", 1.0
    elif quantity == "flare":
        values, labels, key, sign = -pos["flare"], limits.DCJ_LABELS, "flare_min", -1.0
    else:  # the model's margin on I_s, not 0 (5.4.1)
        values, labels, key, sign = -limits.singularity_distance(pos), ("leg1", "leg2"), "singularity_min", -1.0
    s, c = _argmax(values)
    window = _window(traj, s, 3)
    past, inside = _just_past(values, s)
    kin, idm = _with(planner, limits_={key: sign * past})
    _only(verify(kin, idm, window), quantity, labels[c], traj.t[s])
    kin, idm = _with(planner, limits_={key: sign * inside})
    assert verify(kin, idm, window).ok
    assert model.limits.singularity_min > 0.0  # (the default check uses the model's margin)


def _single_support_rows(traj, foot: int) -> np.ndarray:
    return np.flatnonzero(traj.support == f"foot{foot}")


def _stance_wrench(planner, traj, rows, stance):
    twist, accel = traj.twist[rows].copy(), traj.accel[rows].copy()
    twist[:, 6 * stance : 6 * stance + 6] = 0.0
    accel[:, 6 * stance : 6 * stance + 6] = 0.0
    return planner.idm.single_support(traj.pose[rows], twist, accel, stance=stance).ground_wrench


def test_friction_vertical_load_and_fri_in_single_support(planned, monkeypatch):
    """The stance foot carries the whole gravito-inertial wrench: its friction, its vertical
    load and its FRI (the CoP) in the sole, each just past and just inside."""
    planner, traj, ver = planned
    rows = _interior(_single_support_rows(traj, 1))
    w = _stance_wrench(planner, traj, rows, 1)
    ratio = np.hypot(w[:, 0], w[:, 1]) / w[:, 2]
    k = int(np.argmax(ratio))
    window = _window(traj, rows[k], 2)
    assert set(window.support) == {"foot1"}
    # (just past: beyond the check's slack of 1e-7 of the load, which a slow step's small
    # tangential ratio would not clear at 1e-6 of it)
    kin, idm = _with(planner, limits_={"friction_mu": ratio[k] * (1 - 1e-4)})
    got = verify(kin, idm, window)
    assert ("friction", "foot1", traj.t[rows[k]]) in {(r.limit, r.where, r.time) for r in got.records}
    assert {r.limit for r in got.records} <= {"friction", "yaw_torque"}  # (the yaw bound uses mu too)
    near = np.arange(rows[k] - 2, rows[k] + 3)
    w_near = _stance_wrench(planner, traj, near, 1)
    top = (np.hypot(w_near[:, 0], w_near[:, 1]) / w_near[:, 2]).max()
    kin, idm = _with(planner, limits_={"friction_mu": top * (1 + 1e-6)})
    assert not any(r.limit == "friction" for r in verify(kin, idm, window).records)
    # the vertical load: the smallest of the stance's
    rows = _single_support_rows(traj, 1)
    w = _stance_wrench(planner, traj, rows, 1)
    k = int(np.argmin(w[:, 2]))
    window = _rows(traj, rows[max(0, k - 2) : k + 3])
    monkeypatch.setattr(contact_checks, "CONTACT_FZ_MIN", float(w[k, 2]) * (1 + 1e-9))
    _only(verify(planner.kin, planner.idm, window), "vertical_load", "foot1", traj.t[rows[k]])
    monkeypatch.setattr(contact_checks, "CONTACT_FZ_MIN", float(w[k, 2]) * (1 - 1e-9))
    assert verify(planner.kin, planner.idm, window).ok
    # the FRI in the stance sole (the support polygon of single support)
    margin = ver.margin[rows]
    k = int(np.argmin(margin))
    window = _rows(traj, rows[max(0, k - 2) : k + 3])
    _only(verify(planner.kin, planner.idm, window, fri_margin=margin[k] + 1.5e-9), "fri_margin", "foot1",
          traj.t[rows[k]])
    assert verify(planner.kin, planner.idm, window, fri_margin=margin[k] - 1e-9).ok


def test_yaw_torque_of_the_stance_foot(planned):
    """A yaw moment planted on a real stance wrench just past the sole's contact-wrench cone
    is reported for that foot and time; just inside it is not."""
    planner, traj, _ = planned
    rows = _single_support_rows(traj, 2)[:40]
    w = _stance_wrench(planner, traj, rows, 2)
    pos = planner.kin.positions(traj.pose[rows])
    contacts = st.foot_contacts(planner.kin.model, pos)
    leg = planner.kin.model.legs[1]
    lo, hi = leg.sole.min(axis=0), leg.sole.max(axis=0)
    centre = pos["body_origin"][:, 2] + np.einsum("nij,j->ni", pos["body_rotation"][:, 2],
                                                    np.append(0.5 * (lo + hi), -leg.sole_offset))
    about = st.transport_wrench(w, pos["body_origin"][:, 2], centre)
    rot = pos["body_rotation"][:, 2]
    local = np.concatenate([np.einsum("nji,nj->ni", rot, about[:, :3]), np.einsum("nji,nj->ni", rot, about[:, 3:])], 1)
    half = 0.5 * (hi - lo)
    _, top = yaw_torque_bounds(local, *half, planner.kin.model.limits.friction_mu / np.sqrt(2))
    k = 17
    # (just past and just inside the check's slack, 1e-7 of the load times the sole's X + Y)
    step = 1e-6 * half.sum() * local[k, 2]
    for extra, fails in ((step, True), (-step, False)):
        planted = w.copy()
        planted[k, 5] += top[k] - local[k, 5] + extra  # (a moment about z is the same about every point)
        found = []
        contact_violations(planner.kin.model, 2, np.arange(len(rows)), planted, pos, contacts, None, 0.0,
                                 lambda *a: found.append(a), yaw=True)
        assert [(f[0], f[1], f[2]) for f in found] == ([("yaw_torque", "foot2", k)] if fails else [])


def test_yaw_torque_bounds_are_the_contact_wrench_cone():
    """The closed form against its definition: the wrench is a sum of four corner forces in
    their friction pyramids iff ``tau_min <= tau_z <= tau_max`` (random wrenches, an LP)."""
    from scipy.optimize import linprog

    rng = np.random.default_rng(3)
    x, y, mu = 0.13, 0.075, 0.42
    corners = np.array([[sx * x, sy * y, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    gens = np.array([[a * mu, b * mu, 1.0] for a in (-1, 1) for b in (-1, 1)])  # pyramid edges
    cols = []
    for c in corners:
        for g in gens:
            cols.append(np.concatenate([g, np.cross(c, g)]))
    basis = np.array(cols).T  # (6, 16)
    agree = 0
    for _ in range(300):
        w = np.concatenate([rng.normal(0, 0.25, 2), [1.0], rng.normal(0, [0.05, 0.1]), rng.normal(0, 0.04, 1)])
        lo, hi = yaw_torque_bounds(w[None], x, y, mu)
        inside_pyramid = abs(w[0]) <= mu and abs(w[1]) <= mu and abs(w[3]) <= y and abs(w[4]) <= x
        closed = inside_pyramid and lo[0] <= w[5] <= hi[0]
        lp = linprog(np.zeros(16), A_eq=basis, b_eq=w, bounds=[(0, None)] * 16, method="highs")
        assert closed == (lp.status == 0), w
        agree += closed
    assert 20 < agree < 280  # both kinds of wrench were drawn


def _double_support_row(traj, ver) -> int:
    rows = np.flatnonzero(traj.support == "both")
    return int(rows[len(rows) // 4])


def test_a_lifted_tilted_moving_or_slipping_standing_foot(planned):
    """A standing foot lifted 5 mm (and 0.5 um: inside), rotated, moving or slipping at one
    sample is named with its time."""
    planner, traj, ver = planned
    s = _double_support_row(traj, ver)
    window = _window(traj, s, 3)
    i = 3

    def planted(edit):
        w = _rows(window, np.arange(len(window.t)))
        edit(w)
        return verify(planner.kin, planner.idm, w)

    def lift(dz):
        return lambda w: w.pose.__setitem__((i, 7 + 2), w.pose[i, 7 + 2] + dz)

    _only(planted(lift(0.005)), "foot_height", "foot1", window.t[i])
    assert planted(lift(0.5e-6)).ok

    def rotate(angle):
        def edit(w):
            q = Rotation.from_rotvec([angle, 0.0, 0.0]) * Rotation.from_quat(w.pose[i, 10:14])
            w.pose[i, 10:14] = q.as_quat()
        return edit

    _only(planted(rotate(1e-3)), "foot_tilt", "foot1", window.t[i])
    assert planted(rotate(0.5e-6)).ok

    def move(v):
        return lambda w: w.twist.__setitem__((i, 6 + 0), v)

    _only(planted(move(1e-3)), "foot_velocity", "foot1", window.t[i])
    assert planted(move(0.5e-6)).ok

    def slip(dx):
        def edit(w):
            w.pose[i:, 14 + 0] += dx  # foot 2 from sample i on
        return edit

    got = planted(slip(2e-6))
    assert got.first[:3] == ("foot_slip", "foot2", window.t[i]) and {r.limit for r in got.records} == {"foot_slip"}
    assert planted(slip(0.5e-6)).ok


def test_a_swing_labelled_double_support_is_named(planned):
    """Relabel the first swing as double support: the swinging foot is named, at the first
    sample where it moves."""
    planner, traj, _ = planned
    rows = _single_support_rows(traj, 1)  # foot 2 swings
    window = _rows(traj, rows[:60])
    window.support[:] = "both"
    got = verify(planner.kin, planner.idm, window)
    assert not got.ok
    first = got.first
    assert first.platform == "foot2" and first.limit in ("foot_velocity", "foot_height")
    assert traj.t[rows[0]] <= first.time <= traj.t[rows[0]] + 0.005


def test_a_swing_sole_in_the_ground_and_below_its_clearance(planned):
    planner, traj, ver = planned
    rows = _single_support_rows(traj, 1)
    rows = rows[traj.phase[rows] == traj.phase[rows[0]]]  # the whole first swing
    rows = np.arange(rows[0] - 3, rows[-1] + 4)  # with its neighbours (double support)
    phase = _rows(traj, rows)
    model = planner.kin.model
    sole = sole_lowest(model, ver.positions, rows, 2)
    sole = np.where(phase.support == "foot1", sole, 0.0)
    k = int(np.argmax(sole))
    window = _window(phase, k, 3)
    w = _rows(window, np.arange(len(window.t)))
    w.pose[3, 14 + 2] -= sole[k] + 1e-3  # its lowest corner 1 mm into the ground
    got = verify(planner.kin, planner.idm, w)
    assert ("sole_above_ground", "foot2", round(window.t[3], 9)) in {(r.limit, r.where, round(r.time, 9)) for r in got.records}
    assert {r.limit for r in got.records} <= {"sole_above_ground", "velocity", "acceleration"}
    # the clearance: the apex of the whole swing just below swing_clearance - tolerance
    top = float(sole.max())
    for target, fails in ((model.limits.swing_clearance - SWING_CLEARANCE_TOL - 1e-6, True),
                          (model.limits.swing_clearance - SWING_CLEARANCE_TOL + 1e-6, False)):
        w = _rows(phase, np.arange(len(phase.t)))
        w.pose[:, 14 + 2] -= np.maximum(sole - target, 0.0) * (sole > 0.5 * top)
        got = verify(planner.kin, planner.idm, w)
        clearance_hits = [r for r in got.records if r.limit == "swing_clearance"]
        if fails:
            assert len(clearance_hits) == 1 and clearance_hits[0].where == "foot2"
            swing_t = phase.t[phase.support == "foot1"]
            mid = 0.5 * (swing_t[0] + swing_t[-1])
            assert abs(clearance_hits[0].time - mid) <= 1.0 / RATE
        else:
            assert not clearance_hits


@pytest.mark.parametrize("limit, constant, measure", [
    ("leg_collision", "LIMB_CLEARANCE", "leg"),
    ("limb_collision", "WITHIN_LEG_CLEARANCE", "within"),
    ("foot_collision", "FOOT_CLEARANCE", "foot"),
])
def test_collisions_just_past_and_just_inside(planned, monkeypatch, limit, constant, measure):
    planner, traj, ver = planned
    pos = ver.positions
    if measure == "leg":
        d, pair = clearance.leg_pair_distance(pos)
        s = int(np.argmin(d))
        a, b = divmod(int(pair[s]), 6)
        where, value = f"{ACTUATOR_NAMES[a]}-{ACTUATOR_NAMES[6 + b]}", d[s]
    elif measure == "within":
        d = clearance.within_leg_distance(pos)
        s, g, k = _argmax(-d)
        a, b = clearance.WITHIN_LEG_PAIRS[k]
        where, value = f"{ACTUATOR_NAMES[6 * g + a]}-{ACTUATOR_NAMES[6 * g + b]}", d[s, g, k]
    else:
        d = clearance.foot_distance(planner.kin.model, pos)
        s = int(np.argmin(d))
        where, value = "feet", d[s]
    window = _window(traj, s, 2)
    monkeypatch.setattr(collisions, constant, float(value) * (1 + 1e-9))
    _only(verify(planner.kin, planner.idm, window), limit, where, traj.t[s])
    monkeypatch.setattr(collisions, constant, float(value) * (1 - 1e-9))
    assert verify(planner.kin, planner.idm, window).ok


def test_limbs_against_the_ground_and_the_other_foot(planned, monkeypatch):
    planner, traj, ver = planned
    heights = clearance.limb_heights(ver.positions)
    s, c = _argmax(-heights)
    window = _window(traj, s, 0)
    low = heights[s]
    tied = {ACTUATOR_NAMES[j] for j in np.flatnonzero(np.abs(heights[s] - low[c]) < 1e-9)}
    monkeypatch.setattr(collisions, "LIMB_GROUND_CLEARANCE", float(low[c]) * (1 + 1e-9))
    _only(verify(planner.kin, planner.idm, window), "limb_ground", tied, traj.t[s])
    monkeypatch.setattr(collisions, "LIMB_GROUND_CLEARANCE", float(low[c]) * (1 - 1e-9))
    assert verify(planner.kin, planner.idm, window).ok
    # a limb through the other leg's foot: foot 2 moved onto limb 1A's axis (geometry only)
    pos = planner.kin.positions(traj.pose[s : s + 1])
    hip, foot = pos["body_origin"][0, 3], pos["body_origin"][0, 15]
    moved = dict(pos)
    moved["body_origin"] = pos["body_origin"].copy()
    moved["body_origin"][0, 2] = 0.5 * (hip + foot)
    assert clearance.limb_foot_hits(planner.kin.model, moved)[0, 0]
    assert not clearance.limb_foot_hits(planner.kin.model, pos).any()


def test_hip_limits_and_a_jerk_spike(planned):
    planner, traj, ver = planned
    model = planner.kin.model
    a_hip = np.linalg.norm(traj.accel[:, :3], axis=1)
    s = int(np.argmax(a_hip))
    window = _window(traj, s, 2)
    kin, idm = _with(planner, limits_={"hip_acceleration_max": a_hip[s] * (1 - 1e-6)})
    _only(verify(kin, idm, window), "hip_acceleration", "hip", traj.t[s])
    kin, idm = _with(planner, limits_={"hip_acceleration_max": a_hip[s] * (1 + 1e-6)})
    assert verify(kin, idm, window).ok
    # a jerk spike: one sample's hip acceleration raised where the hip's jerk is least, by
    # four times that jerk over one sample interval (the bound 1.5 times it)
    quiet = np.convolve(ver.hip_jerk, np.ones(7), "same")[3:-3].argmin() + 3
    window = _window(traj, quiet, 3)
    jerk = float(ver.hip_jerk[quiet - 3 : quiet + 4].max()) + 1.0
    kin, idm = _with(planner, limits_={"hip_jerk_max": 1.5 * jerk})
    got = verify(kin, idm, window)
    assert not any(r.limit == "hip_jerk" and r.time < window.t[-1] for r in got.records)
    w = _rows(window, np.arange(len(window.t)))
    w.accel[3, 2] += 4.0 * jerk / RATE
    got = verify(kin, idm, w)
    spikes = {(r.limit, r.where, r.time) for r in got.records if r.time < window.t[-1]}
    assert spikes == {("hip_jerk", "hip", window.t[2]), ("hip_jerk", "hip", window.t[3])}, got.violations
    del model


def test_the_gate_names_limb_or_platform_in_the_error():
    from planner.checks import CheckViolation

    v = CheckViolation("length", "1A", 0.5, 0.9, 0.85)
    assert v.details() == {"limit": "length", "limb": "1A", "time": 0.5, "value": 0.9, "bound": 0.85}
    v = CheckViolation("foot_height", "foot2", 0.1, 0.005, 1e-6)
    assert v.details()["platform"] == "foot2" and "limb" not in v.details()
    limit, where, t, value, bound = v  # (a tuple too, for the callers that unpack it)
    assert (limit, where) == ("foot_height", "foot2")


def test_double_cardan_sections_just_past_and_just_inside(planned):
    """Table 5.1 replaced by one box that just holds the window's DCJ angles but for the
    largest shaft angle gamma_x: that shaft alone is outside every section."""
    planner, traj, ver = planned
    pos = ver.positions
    gx = np.abs(pos["shaft_gamma_x"])
    s, c = _argmax(gx)
    rows = np.arange(max(0, s - 3), min(len(traj.t), s + 4))
    window = _rows(traj, rows)
    top_z = np.abs(pos["dcj_gamma_z"][rows]).max() * (1 + 1e-6)
    top_y = np.abs(pos["dcj_gamma_y"][rows]).max() * (1 + 1e-6)
    past, inside = _just_past(gx, s)
    for bound, fails in ((past, True), (inside, False)):
        box = np.array([[0.0, bound, 0.0, top_z, 0.0, top_y]])
        kin, idm = _with(planner, limits_={"dcj_sections": box})
        got = verify(kin, idm, window)
        if fails:
            _only(got, "dcj_section", ACTUATOR_NAMES[c], traj.t[s])
        else:
            assert got.ok, got.violations[:3]


def test_hip_tilt_and_yaw_rate_just_past_and_just_inside(planned):
    planner, traj, _ = planned
    for key, values in (("hip_tilt_max", np.abs(traj.coords[:, 3:5]).max(axis=1)),
                        ("hip_yaw_rate_max", np.abs(traj.twist[:, 5]))):
        s = int(np.argmax(values))
        window = _window(traj, s, 3)
        past, inside = _just_past(values[:, None], s, tol=1e-6)
        kin, idm = _with(planner, limits_={key: past})
        _only(verify(kin, idm, window), key.removesuffix("_max"), "hip", traj.t[s])
        kin, idm = _with(planner, limits_={key: inside})
        assert verify(kin, idm, window).ok


def test_the_global_fri_in_double_support(planned):
    """In double support the FRI of both feet's wrenches against the hull of both soles."""
    planner, traj, ver = planned
    rows = np.flatnonzero(traj.support == "both")
    k = int(np.argmin(ver.margin[rows]))
    window = _rows(traj, rows[max(0, k - 2) : k + 3])
    margin = ver.margin[rows[k]]
    got = verify(planner.kin, planner.idm, window, fri_margin=margin + 1.5e-9)
    # (the split keeps the local FRIs in by the same margin: there it cannot either, so the
    # foot that carries the global FRI's load is named at the same time)
    assert ("fri_margin", "feet", traj.t[rows[k]]) in {(r.limit, r.where, r.time) for r in got.records}
    # (a smooth motion's margin can be flat at its minimum: every sample within the planted
    # 1.5e-9 of it is past the margin; the split, asked for the same margin on the local FRIs,
    # may miss it at a neighbour too, but nothing else is reported)
    at_minimum = {traj.t[r] for r in rows[max(0, k - 2) : k + 3] if ver.margin[r] < margin + 1.5e-9}
    assert {r.time for r in got.records if r.where == "feet"} == at_minimum
    assert {r.limit for r in got.records} == {"fri_margin"}
    # (just inside is the plan itself: with that margin the local FRIs cannot keep it too)
    assert verify(planner.kin, planner.idm, window).ok and margin > 0.0


def test_the_motor_collision_curve_of_limbs_a_and_f(planned):
    """(5.1) on limb 1A: its Cardan beta planted just above (and just below) the curve at the
    sample nearest to it, through the kinematics' outputs of the real samples."""
    planner, traj, ver = planned
    model = planner.kin.model
    sign = model.legs[0].cardan_af_alpha_sign[0]
    s = int(np.argmin(limits.margins(model, ver.positions)["cardan_af_curve"][:, 0]))
    window = _window(traj, s, 2)
    i = int(np.flatnonzero(window.t == traj.t[s])[0])
    base = planner.kin.positions(window.pose)
    upper = float(limits.cardan_af_upper(np.array([sign * base["cardan_alpha"][i, 0]]))[0])
    for beta, fails in ((upper + 1e-7, True), (upper - 1e-7, False)):
        planted = {k: v.copy() for k, v in base.items()}
        planted["cardan_beta"][i, 0] = beta

        class Planted(_Kin):
            def positions(self, pose):
                return planted

        got = verify(Planted(planner.kin, model), planner.idm, window)
        if fails:
            _only(got, "cardan_af_curve", "1A", traj.t[s])
        else:
            assert got.ok, got.violations[:3]


def test_a_limb_against_the_other_legs_foot(planned, monkeypatch):
    """The limb radius at which a limb first meets the other leg's foot box (bisection over
    the whole plan), then the check with the radius just past and just inside it."""
    planner, traj, ver = planned
    model, pos = planner.kin.model, ver.positions
    lo, hi = 0.0, 1.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        monkeypatch.setattr(clearance, "LIMB_RADIUS", mid)
        lo, hi = (lo, mid) if clearance.limb_foot_hits(model, pos).any() else (mid, hi)
    monkeypatch.setattr(clearance, "LIMB_RADIUS", hi * (1 + 1e-9))
    s, c = (int(i) for i in np.argwhere(clearance.limb_foot_hits(model, pos))[0])
    window = _window(traj, s, 0)
    _only(verify(planner.kin, planner.idm, window), "limb_foot_collision", ACTUATOR_NAMES[c], traj.t[s])
    assert hi > clearance.LIMB_CLEARANCE / 2  # (the plan keeps the real housings apart)
    monkeypatch.setattr(clearance, "LIMB_RADIUS", lo * (1 - 1e-9))
    assert verify(planner.kin, planner.idm, window).ok


def test_a_screening_check_gives_the_same_verdict(planned):
    """``screen=5``: a passing motion gets the full check; a failing one the answer of every
    fifth sample when they show it, else the full check's (a violation between them)."""
    planner, traj, ver = planned
    window = _rows(traj, np.arange(1000, 1400))
    full = verify(planner.kin, planner.idm, window)
    quick = verify(planner.kin, planner.idm, window, screen=5)
    assert full.ok and quick.ok and not quick.screened and len(quick.force) == len(window.t)
    np.testing.assert_array_equal(quick.force, full.force)
    a_hip = np.linalg.norm(window.accel[:, :3], axis=1)
    bound = 1.01 * float(a_hip.max())
    kin, idm = _with(planner, limits_={"hip_acceleration_max": bound})
    for s, screened in ((200, True), (201, False)):  # (every fifth sample from the first is screened)
        w = _rows(window, np.arange(len(window.t)))
        w.accel[s, :3] *= 1.02 * bound / a_hip[s]  # one sample 2 % past the bound
        got = verify(kin, idm, w, screen=5)
        assert not got.ok and got.screened == screened
        assert ("hip_acceleration", "hip", window.t[s]) in {(r.limit, r.where, r.time) for r in got.records}


def test_the_feet_standing_in_the_motion_are_those_of_its_phases(planned):
    """From the motion alone (planner.checks.standing_feet): every foot a phase
    calls standing stands; a foot the phases call swinging stands only at the instants of its
    lift-off and touch-down (at rest on the ground, unloaded)."""
    planner, traj, ver = planned
    derived = standing_feet(planner.kin.model, traj, ver.positions)
    labelled = np.stack([(traj.support == "both") | (traj.support == f"foot{f}") for f in (1, 2)], 1)
    assert np.all(derived[labelled])
    extra = np.flatnonzero((derived & ~labelled).any(axis=1))
    boundaries = traj.t[np.flatnonzero(np.diff(traj.phase)) + 1]
    assert all(np.abs(boundaries - traj.t[k]).min() <= 0.01 for k in extra)
