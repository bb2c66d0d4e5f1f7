"""The optimizer's own motion under the revised envelope's jerk bounds (issue 18).

With ``actuator.jerk_max`` and ``limits.hip_jerk_max`` in the model file, the OCP bounds its
constant-jerk controls (:func:`planner.optimization.transcription.jerk_bounds`) and the
planner delivers the optimizer's own timing instead of a TOPP-RA law (whose path speed
changes faster than any jerk bound allows). The motion then has continuous accelerations by
construction; these tests measure that, and the bounds, on the delivered samples.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from test_pinocchio_plans import agrees

from planner.api import Planner
from planner.model import loads
from planner.optimization.transcription import OcpOptions, jerk_bounds

ENVELOPE = {"velocity_max": 0.60, "acceleration_max": 4.0}
JERK_MAX, HIP_JERK_MAX = 40.0, 15.0


def _envelope_text(text: str, jerk: bool = True) -> str:
    """The default model file with the revised envelope of the model specification, section 3."""
    text = re.sub(r"(?m)^\s*(hip_)?jerk_max\s*=.*\n", "", text)
    for key, value in ENVELOPE.items():
        text = re.sub(rf"(?m)^{key}\s*=\s*[0-9.]+", f"{key} = {value}", text)
    if jerk:
        text = text.replace("[actuator]\n", f"[actuator]\njerk_max = {JERK_MAX}\n", 1)
        text = text.replace("[limits]\n", f"[limits]\nhip_jerk_max = {HIP_JERK_MAX}\n", 1)
    return text


@pytest.fixture(scope="module")
def envelope_model():
    return loads(_envelope_text(_default_text()), source=_default_path())


def _default_path():
    from planner._data import data_dir

    return data_dir("models") / "centaurob.toml"


def _default_text() -> str:
    return _default_path().read_text()


@pytest.fixture(scope="module")
def planner(envelope_model):
    return Planner(envelope_model)


def test_jerk_bounds_keep_the_norms(envelope_model):
    """The hip's three linear bounds have a norm within hip_jerk_max, every other coordinate
    is bounded, and a model without jerk keys leaves the controls free."""
    opt = OcpOptions()
    b = jerk_bounds(envelope_model, opt)
    assert b.shape == (18,) and np.all(np.isfinite(b)) and np.all(b > 0)
    assert np.linalg.norm(b[0:3]) <= HIP_JERK_MAX * opt.jerk_safety + 1e-9
    # a platform's linear jerk per axis: within the actuators' bound split over three axes
    assert np.all(b[6:9] <= JERK_MAX / np.sqrt(3.0) + 1e-9)
    free = loads(_envelope_text(_default_text(), jerk=False), source=_default_path())
    assert np.all(np.isinf(jerk_bounds(free, opt)))
    assert np.all(np.isinf(jerk_bounds(envelope_model, OcpOptions(jerk_limits=False))))


def _continuity(plan: dict) -> tuple[float, float]:
    """Largest jump of the hip's and of the actuators' acceleration between two samples,
    divided by the sample interval [m/s^3]: a bound on the jerk the samples show."""
    t = np.asarray(plan["t"])
    dt = np.diff(t)
    hip_acc = np.asarray(plan["platforms"]["hip"]["a"])[:, 0:3]
    act_acc = np.asarray(plan["actuators"]["acceleration"])
    hip = np.max(np.linalg.norm(np.diff(hip_acc, axis=0), axis=1) / dt)
    act = np.max(np.abs(np.diff(act_acc, axis=0)) / dt[:, None])
    return float(hip), float(act)


@pytest.mark.parametrize("kind, length", [("straight", 0.3), ("side", 0.3)])
def test_steps_keep_the_jerk_bounds_at_any_output_rate(planner, kind, length):
    plans = {rate: planner.plan_step({"kind": kind, "length": length, "rate_hz": rate}) for rate in (50, 1000)}
    fine = plans[1000]
    agrees(plans[50], planner.model)  # (the independent Pinocchio model on the whole step)
    assert fine["checks"]["max_abs_jerk"] <= JERK_MAX
    assert fine["checks"]["max_hip_jerk"] <= HIP_JERK_MAX
    # at 1 kHz, the samples themselves show accelerations that change by at most the bounds
    hip, act = _continuity(fine)
    assert hip <= HIP_JERK_MAX * 1.02 and act <= JERK_MAX * 1.02, (hip, act)
    # the same motion whatever the output rate: same duration, and the 50 Hz samples are
    # samples of the 1 kHz motion
    coarse = plans[50]
    assert coarse["t"][-1] == pytest.approx(fine["t"][-1], abs=1e-9)
    lengths_fine = np.asarray(fine["actuators"]["length"])
    lengths_coarse = np.asarray(coarse["actuators"]["length"])
    np.testing.assert_allclose(lengths_coarse, lengths_fine[::20][: len(lengths_coarse)], atol=1e-6)
    # and the 50 Hz plan's verdict was reached on the fine grid (its jerk is the motion's)
    assert coarse["checks"]["max_hip_jerk"] == pytest.approx(fine["checks"]["max_hip_jerk"], rel=0.05)


def test_with_jerk_bounds_no_step_is_retimed(planner, monkeypatch):
    """TOPP-RA's laws change the path speed faster than the jerk bounds allow: the planner
    asks the optimizer once, for its own checked timing, and delivers that."""
    calls = []
    plan_of = planner.steps.plan

    def recording(*args, **kwargs):
        calls.append((kwargs.get("check", True), kwargs.get("jerk_limits", True)))
        return plan_of(*args, **kwargs)

    monkeypatch.setattr(planner.steps, "plan", recording)
    plan = planner.plan_step({"kind": "straight", "length": 0.25})
    assert calls == [(True, True)] and plan["checks"]["ok"]
    assert plan["solver"]["name"] == "ipopt"


def test_the_three_step_gait_plans_at_100_hz(planner):
    """Issue 18's gait (a 0.30 m side step, a 0.45 rad turn and a 0.40 m straight step at hip
    height 1.03 m), which failed the dense check at 100 Hz under TOPP-RA's law (its FRI 36 mm
    outside at t = 10.06 s): planned at 100 Hz, within every bound, jerk included."""
    gait = {"rate_hz": 100, "steps": [{"kind": "side", "length": 0.30, "hip_height": 1.03},
                                      {"kind": "turn", "angle": 0.45, "hip_height": 1.03},
                                      {"kind": "straight", "length": 0.40, "hip_height": 1.03}]}
    plan = planner.plan_gait(gait)
    assert plan["status"] == "ok" and plan["checks"]["ok"]
    assert plan["checks"]["max_abs_jerk"] <= JERK_MAX and plan["checks"]["max_hip_jerk"] <= HIP_JERK_MAX
    assert plan["checks"]["min_fri_margin"] >= 0.0
    agrees(plan, planner.model, samples=60)  # (the independent Pinocchio model on the whole gait)
