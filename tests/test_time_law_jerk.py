"""The jerk-limited time law (issue 18): model keys, jerk in the dense check, the internal check
grid, and retimed steps with continuous accelerations and bounded jerk at any output rate.

The retiming tests plan on a copy of the default model carrying the revised envelope (model
specification section 3: actuator |v| <= 0.60 m/s, |a| <= 4.0 m/s^2, jerk 40 m/s^3, hip
jerk 15 m/s^3). The side step's path, optimized without jerk bounds, needs its speed soon
after lift-off (its FRI), and no law within 15 m/s^3 of hip jerk keeps it: it is retimed with
a hip jerk bound of 25 m/s^3 (docs/timing.md).
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from conftest import without_jerk_bounds
from planner.dynamics import InverseDynamics
from planner.kinematics.robot import RobotKinematics
from planner.model import ModelError, loads
from planner.optimization.planner import StepPlanner
from planner.optimization.segment import OptimizedSegment
from planner.checks import MIN_CHECK_HZ, DenseChecker, check_rate, sample_jerk, verify
from planner.timing.jerk_law import CubicLaw
from planner.timing.toppra import retime
from planner.trajectory.segments import RetimedSegment, Timeline

RATES = (50.0, 100.0, 200.0, 1000.0)


def _source():
    from planner._data import data_dir

    return data_dir("models") / "centaurob.toml"


_SOURCE = _source()


def _text() -> str:
    """The default model file without the jerk keys (whether or not it carries them)."""
    text = _SOURCE.read_text()
    return re.sub(r"(?m)^\s*(hip_)?jerk_max\s*=.*\n", "", text)


def _with_key(text: str, table: str, line: str) -> str:
    """The model text with ``line`` added at the top of ``[table]``."""
    head = f"[{table}]\n"
    assert head in text
    return text.replace(head, head + line + "\n", 1)


# ---------------------------------------------------------------------------- model keys


def test_jerk_keys_optional_and_read():
    text = _text()
    base = loads(text, source=_SOURCE)
    assert base.actuator.jerk_max is None and base.limits.hip_jerk_max is None
    m = loads(source=_SOURCE, text=_with_key(_with_key(text, "actuator", "jerk_max = 40.0"), "limits", "hip_jerk_max = 15"))
    assert m.actuator.jerk_max == 40.0 and m.limits.hip_jerk_max == 15.0


@pytest.mark.parametrize("table,key", [("actuator", "jerk_max"), ("limits", "hip_jerk_max")])
@pytest.mark.parametrize("value", ["0.0", "-3.0", "nan", "inf", '"40"', "true"])
def test_jerk_keys_rejected(table, key, value):
    with pytest.raises(ModelError, match=re.escape(f"{table}.{key}")):
        loads(source=_SOURCE, text=_with_key(_text(), table, f"{key} = {value}"))


# ---------------------------------------------------------------------------- the check grid


def test_check_rate_is_a_multiple_of_the_output_rate():
    for rate in (1.0, 50.0, 100.0, 200.0, 300.0, 1000.0, 2000.0, 333.0):
        fine = check_rate(rate)
        assert fine >= MIN_CHECK_HZ and fine >= rate
        assert abs(fine / rate - round(fine / rate)) < 1e-12
    assert check_rate(50.0) == 1000.0 and check_rate(300.0) == 1200.0 and check_rate(2000.0) == 2000.0
    with pytest.raises(ValueError):
        check_rate(0.0)


def test_sample_jerk_of_a_cubic_is_exact():
    t = np.linspace(0.0, 1.0, 1001)
    acc = np.stack([3.0 * t, -2.0 * t + 1.0], axis=1)  # jerk 3 and -2
    j = sample_jerk(t, acc)
    assert j.shape == acc.shape
    assert np.allclose(j[:, 0], 3.0) and np.allclose(j[:, 1], -2.0)


# ---------------------------------------------------------------------------- CubicLaw


def test_cubic_law_derivatives_and_inverse():
    # s''' = 6 on [0, 1], -6 on [1, 2]: s'' rises and falls linearly, continuous at t = 1
    t = np.array([0.0, 1.0, 2.0])
    law = CubicLaw(t, np.array([0.0, 1.0, 4.0]), np.array([0.0, 3.0, 6.0]), np.array([0.0, 6.0, 0.0]),
                   np.array([6.0, -6.0]))
    tt = np.array([0.5, 1.0 - 1e-9, 1.0, 1.5])
    s, sd, sdd, j = law.derivatives(tt)
    assert np.allclose(s[0], 0.125) and np.allclose(sd[0], 0.75) and np.allclose(sdd[0], 3.0)
    assert abs(sdd[1] - sdd[2]) < 1e-6  # continuous acceleration at the knot
    assert np.allclose(j, [6.0, 6.0, -6.0, -6.0])
    assert np.allclose(law.time_of(s), tt, atol=1e-9)
    out = law.derivatives(np.array([-1.0, 3.0]))
    assert np.all(out[1] == 0.0) and np.all(out[2] == 0.0)


# ---------------------------------------------------------------------------- retimed steps


def _revised(model, hip_jerk_max: float = 15.0):
    """The model with the revised envelope of the model specification, section 3."""
    act = dataclasses.replace(model.actuator, velocity_max=0.60, acceleration_max=4.0, jerk_max=40.0)
    return dataclasses.replace(model, actuator=act, limits=dataclasses.replace(model.limits, hip_jerk_max=hip_jerk_max))


@pytest.fixture(scope="module")
def revised(model):
    m = _revised(model)
    kin = RobotKinematics(m)
    return m, kin, InverseDynamics(kin), StepPlanner(m, checker=DenseChecker)


def _path(planner: StepPlanner, kind: str, length: float) -> OptimizedSegment:
    return OptimizedSegment.from_result(planner.plan(kind, length=length, check=False, jerk_limits=False))


def _assert_smooth(kin, idm, seg: RetimedSegment, model) -> None:
    """Accelerations continuous on a 1 kHz grid (no jump beyond jerk_max * dt), jerk within
    the bounds, the dense check passes."""
    traj = Timeline([seg], [""]).sample(1000.0)
    ver = verify(kin, idm, traj)
    assert ver.ok, ver.violations[:3]
    dt = np.diff(traj.t)[:, None]
    jump = np.abs(np.diff(ver.length_accel, axis=0))
    assert np.all(jump <= model.actuator.jerk_max * dt * (1 + 1e-6) + 1e-12)
    hip_jump = np.linalg.norm(np.diff(traj.accel[:, 0:3], axis=0), axis=1)
    assert np.all(hip_jump <= model.limits.hip_jerk_max * dt[:, 0] * (1 + 1e-6) + 1e-12)
    assert ver.checks["max_abs_jerk"] <= model.actuator.jerk_max * (1 + 1e-6)
    assert ver.checks["max_hip_jerk"] <= model.limits.hip_jerk_max * (1 + 1e-6)
    assert ver.checks["max_hip_acceleration"] <= model.limits.hip_acceleration_max * (1 + 1e-6)


def _same_motion(a: RetimedSegment, b: RetimedSegment) -> None:
    assert abs(a.duration - b.duration) < 1e-9
    t = np.arange(0.0, a.duration, 0.02)  # (common to every output grid)
    assert np.allclose(a.coords(t), b.coords(t), atol=1e-9)


@pytest.fixture(scope="module")
def straight(revised) -> OptimizedSegment:
    return _path(revised[3], "straight", 0.3)


def test_straight_step_jerk_limited_at_every_rate(revised, straight):
    model, kin, idm, _ = revised
    path = straight
    # (the slowest and the fastest rate: the law does not depend on the rate)
    found = {rate: retime(kin, idm, path, check=DenseChecker(kin, idm), rate_hz=rate, time_law="jerk_limited") for rate in (RATES[0], RATES[-1])}
    first = found[RATES[0]]
    assert first.time_law == "jerk_limited" and first.verification.ok
    _assert_smooth(kin, idm, first.segment, model)
    _same_motion(first.segment, found[RATES[-1]].segment)
    assert found[RATES[-1]].verification.ok
    # the output samples at each rate pass the check too (a subset of the 1 kHz grid)
    for rate in RATES:
        assert verify(kin, idm, Timeline([first.segment], [""]).sample(rate)).ok
    # TOPP-RA's own law on the same path: acceleration steps, the jerk check names them
    raw = verify(kin, idm, Timeline([first.raw], [""]).sample(1000.0))
    assert not raw.ok and raw.first[0] in ("jerk", "hip_jerk")
    assert raw.checks["max_abs_jerk"] > 5 * model.actuator.jerk_max
    # the jerk-limited law is slower than TOPP-RA's, but not by more than half
    assert first.raw.duration < first.duration < 1.5 * first.raw.duration


def test_side_step_jerk_limited_at_50_hz_is_smooth_on_1_khz(model):
    m = _revised(model, hip_jerk_max=25.0)
    kin = RobotKinematics(m)
    idm = InverseDynamics(kin)
    path = _path(StepPlanner(m, checker=DenseChecker), "side", 0.10)
    low = retime(kin, idm, path, check=DenseChecker(kin, idm), rate_hz=50.0, time_law="jerk_limited")
    _assert_smooth(kin, idm, low.segment, m)
    # (that the law does not depend on the rate is the straight step's test: here the 50 Hz
    # law's motion passes on its own samples, and on every millisecond between them above)
    assert verify(kin, idm, Timeline([low.segment], [""]).sample(50.0)).ok


def test_planted_jerk_violation_is_named(revised, straight):
    """A time law with an acceleration step: the check names actuator and hip jerk, and a
    model without jerk bounds reports the jerk but does not enforce it."""
    model, kin, idm, _ = revised
    path = straight
    d = path.duration
    # s'' = +a then -a (bang-bang, rest to rest): an acceleration step at the middle
    a = 4.0 * d / d**2
    t = np.array([0.0, d / 2, d])
    law = CubicLaw(t, np.array([0.0, d / 2, d]), np.array([0.0, a * d / 2, 0.0]), np.array([a, -a, -a]),
                   np.zeros(2))
    seg = RetimedSegment(path, law)
    traj = Timeline([seg], [""]).sample(1000.0)
    ver = verify(kin, idm, traj)
    named = {v.split(" ")[0] for v in ver.violations}
    assert {"jerk", "hip_jerk"} <= named
    unbounded = without_jerk_bounds(model)
    kin0 = RobotKinematics(unbounded)
    ver0 = verify(kin0, InverseDynamics(kin0), traj)
    assert not any(v.startswith(("jerk", "hip_jerk")) for v in ver0.violations)
    assert ver0.checks["max_abs_jerk"] == pytest.approx(ver.checks["max_abs_jerk"])
    assert ver0.checks["max_abs_jerk"] > model.actuator.jerk_max


def test_planner_option_checks_a_50_hz_plan_on_1_khz(model):
    """``Planner(time_law="jerk_limited")``: a 50 Hz plan carries the jerk checks of the
    1 kHz grid (at least the jerk its own 50 Hz samples show: a difference over 20 ms is the
    mean of the twenty 1 ms ones)."""
    from planner.api import Planner

    m = _revised(model)
    with pytest.raises(ValueError, match="time_law"):
        Planner(m, time_law="fastest")
    plan = Planner(m, time_law="jerk_limited").plan_step({"kind": "straight", "length": 0.3, "rate_hz": 50})
    checks = plan["checks"]
    assert checks["ok"]
    assert checks["max_abs_jerk"] <= m.actuator.jerk_max * (1 + 1e-6)
    assert checks["max_hip_jerk"] <= m.limits.hip_jerk_max * (1 + 1e-6)
    acc = np.asarray(plan["actuators"]["acceleration"], float)
    coarse = np.abs(np.diff(acc, axis=0)).max() / 0.02
    assert 0.0 < coarse <= checks["max_abs_jerk"] * (1 + 1e-6)
