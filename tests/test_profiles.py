"""The plan record: every sampled profile consistent with the model and with itself, and
continuity across phases and chained steps.

One gait of two straight 0.5 m steps (the walk of ``test_gait_cli``; with the shared planner a
warm start when that module ran first) is planned once for the module.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from planner import stability as st
from planner.api import shared_planner
from planner.profiles.readback import trajectory_of
from planner.trajectory.segments import Timeline

GAIT = {"id": "two-steps", "steps": [{"kind": "straight", "length": 0.5}, {"kind": "straight", "length": 0.5}]}


@pytest.fixture(scope="module")
def planned():
    planner = shared_planner()
    timeline, gait = planner.gait_timeline(GAIT)
    plan = planner.record(timeline, gait)
    plan = json.loads(json.dumps(plan))  # exactly what a client receives
    return planner, timeline, plan


def _a(plan, *keys):
    obj = plan
    for k in keys:
        obj = obj[k]
    return np.array(obj, dtype=float)


def test_schema_fields(planned):
    planner, _, plan = planned
    assert plan["schema"] == "centaurob.plan/1" and plan["status"] == "ok" and plan["id"] == "two-steps"
    assert plan["model"] == {"name": planner.model.name, "sha256": planner.model.sha256}
    t = _a(plan, "t")
    m = len(t)
    assert t[0] == 0.0 and np.allclose(np.diff(t), 1.0 / plan["rate_hz"])
    for name in ("hip", "foot1", "foot2"):
        for key, n in (("p", 3), ("q", 4), ("v", 6), ("a", 6)):
            assert _a(plan, "platforms", name, key).shape == (m, n)
    acts = plan["actuators"]
    assert acts["names"] == [f"{i}{j}" for i in (1, 2) for j in "ABCDEF"]
    for key in ("length", "length_cmd", "velocity", "acceleration", "force", "force_friction", "passive_rotation"):
        assert _a(plan, "actuators", key).shape == (m, 12)
    stab = plan["stability"]
    assert _a(plan, "stability", "fri").shape == (m, 2) and _a(plan, "stability", "gcom").shape == (m, 2)
    assert len(stab["fri_local"]) == m and len(stab["support_polygon"]) == m
    bounds_jerk = planner.model.actuator.jerk_max is not None or planner.model.limits.hip_jerk_max is not None
    jerk = {"max_abs_jerk", "max_hip_jerk"} if bounds_jerk else set()
    assert set(plan["checks"]) == {"ok", "min_length_margin", "max_abs_velocity", "max_abs_force",
                                   "min_singularity_indicator", "min_flare_angle", "min_fri_margin",
                                   "joint_ranges_ok"} | jerk
    assert set(plan["solver"]) == {"name", "status", "iterations", "solve_time_s", "objective"}
    assert [p["name"] for p in plan["phases"]][:6] == ["step1.weight_shift", "step1.swing_foot1", "step1.hip_shift",
                                                     "step1.swing_foot2", "step1.centre", "step2.weight_shift"]
    assert plan["phases"][1]["support"] == ["foot2"] and plan["phases"][1]["moving"] == ["hip", "foot1"]
    assert plan["phases"][0]["t0"] == 0.0 and plan["phases"][-1]["t1"] == pytest.approx(t[-1])
    for a, b in zip(plan["phases"], plan["phases"][1:]):
        assert a["t1"] == pytest.approx(b["t0"])


def _trapezoid_error(y: np.ndarray, dy: np.ndarray, dt: float) -> np.ndarray:
    """``|(y[k+1] - y[k]) / dt - (dy[k] + dy[k+1]) / 2|``: zero up to the sampling error
    (``dt^2 / 12`` times the third derivative) when ``dy`` is the derivative of ``y``; a step
    in ``dy`` between two samples shows as up to half the step."""
    return np.abs(np.diff(y, axis=0) / dt - (dy[1:] + dy[:-1]) / 2)


def test_actuator_profiles_are_consistent(planned):
    """d(length)/dt = velocity and d(velocity)/dt = acceleration within the sampling error, for
    the actuators and the platforms (an acceleration step, e.g. a bang-bang switch of TOPP-RA's
    own law, would show as a sizeable fraction of the bound); length_cmd - length is the
    passive-rotation shift."""
    planner, _, plan = planned
    model = planner.model
    act = model.actuator
    dt = 1.0 / plan["rate_hz"]
    length, vel, acc = (_a(plan, "actuators", k) for k in ("length", "velocity", "acceleration"))
    err_v = _trapezoid_error(length, vel, dt)
    err_a = _trapezoid_error(vel, acc, dt)
    print(f"|dl/dt - v|: max {err_v.max() * 1e3:.3f} mm/s; |dv/dt - a|: max {err_a.max():.4f}, "
          f"99th percentile {np.percentile(err_a.max(1), 99):.4f} m/s^2")
    assert err_v.max() < 0.005 * act.velocity_max
    assert err_a.max() < 0.05 * act.acceleration_max
    # (the quintic time law's jerk changes at its knots show as about dt * (jerk change) / 8,
    # a few percent of the bound on the steepest samples)
    assert np.percentile(err_a.max(1), 99) < 0.03 * act.acceleration_max
    for name in ("hip", "foot1", "foot2"):
        p, v, a = (_a(plan, "platforms", name, k) for k in ("p", "v", "a"))
        assert _trapezoid_error(p, v[:, :3], dt).max() < 1e-3, name  # m/s
        assert _trapezoid_error(v, a, dt).max() < 0.05 * model.limits.hip_acceleration_max, name
    shift = _a(plan, "actuators", "length_cmd") - length
    passive = _a(plan, "actuators", "passive_rotation")
    assert np.allclose(shift, -passive * model.actuator.lead / (2 * np.pi), atol=2e-9)
    assert np.abs(passive).max() > 0  # the shift is not trivially zero


def test_forces_and_stability_are_the_model_at_the_samples(planned):
    """Single support: the forces are the inverse dynamics of the sampled motion (unique),
    force_friction adds the friction model, and the FRI is that of the ground wrench; double
    support: the forces satisfy the hip's dynamics and the global FRI does not depend on
    the split. Margins are the FRI's distance to the recorded polygon."""
    planner, _, plan = planned
    kin, idm, model = planner.kin, planner.idm, planner.model
    traj = trajectory_of(plan)
    force, fric = _a(plan, "actuators", "force"), _a(plan, "actuators", "force_friction")
    vel = _a(plan, "actuators", "velocity")
    fri = _a(plan, "stability", "fri")
    assert np.allclose(fric - force, idm.friction(vel), atol=1e-3)  # rates rounded to 1e-9 m/s
    pos = kin.positions(traj.pose)
    contacts = st.foot_contacts(model, pos)
    for foot in (1, 2):
        rows = np.flatnonzero(traj.support == f"foot{foot}")
        assert rows.size > 100
        tw, ac = traj.twist[rows].copy(), traj.accel[rows].copy()
        tw[:, 6 * foot : 6 * foot + 6], ac[:, 6 * foot : 6 * foot + 6] = 0.0, 0.0
        ss = idm.single_support(traj.pose[rows], tw, ac, stance=foot)
        assert np.abs(ss.force - force[rows]).max() < 1e-4 * model.actuator.force_max
        expect = st.fri_from_wrench(ss.ground_wrench, contacts.origin[rows, foot - 1], contacts.sole_height[rows, foot - 1])
        assert np.abs(expect - fri[rows]).max() < 1e-5
    rows = np.flatnonzero(traj.support == "both")
    tw, ac = traj.twist[rows].copy(), traj.accel[rows].copy()
    tw[:, 6:], ac[:, 6:] = 0.0, 0.0
    ds = idm.double_support(traj.pose[rows], tw, ac)
    assert np.abs(ds.residual(force[rows])).max() < 1e-4 * model.actuator.force_max
    tau = np.einsum("nij,nj->ni", np.linalg.pinv(ds.A), ds.b)  # another split, same global FRI
    w = ds.ground_wrenches(tau)
    zero = np.zeros((len(rows), 3))
    w_sum = sum(st.transport_wrench(w[:, i], contacts.origin[rows, i], zero) for i in range(2))
    expect = st.fri_from_wrench(w_sum, zero, contacts.sole_height[rows].mean(axis=1))
    assert np.abs(expect - fri[rows]).max() < 1e-5
    margin = _a(plan, "stability", "margin")
    polys = plan["stability"]["support_polygon"]
    recomputed = np.array([st.polygon_margin(fri[i][None], np.array(polys[i]))[0] for i in range(len(fri))])
    assert np.allclose(recomputed, margin, atol=1e-8)
    assert plan["checks"]["min_fri_margin"] == pytest.approx(margin.min(), abs=1e-8)


def test_continuity_across_phases_and_steps(planned):
    """Exactly at every phase and step boundary the state from the left equals the state from
    the right (pose, rate, acceleration); on the samples nothing jumps more than the motion's
    own derivatives allow."""
    planner, timeline, plan = planned
    assert len(timeline.segments) == 2
    a, b = timeline.segments
    assert np.abs(a.end_row() - b.start_row()).max() < 1e-9  # step boundary, at rest
    assert np.abs(a.end_row()[18:]).max() < 1e-9
    eps = 1e-7
    for seg in timeline.segments:
        for ph in seg.phases[1:]:
            left, right = seg.coords(np.array([ph.t0 - eps]))[0], seg.coords(np.array([ph.t0 + eps]))[0]
            jump = np.abs(left - right)
            assert jump[:36].max() < 1e-5, ph.name  # pose and rate
            assert jump[36:].max() < 0.05, ph.name  # acceleration (smoothed law: no switch steps)
    dt = 1.0 / plan["rate_hz"]
    for name in ("hip", "foot1", "foot2"):
        p, v, acc = (_a(plan, "platforms", name, k) for k in ("p", "v", "a"))
        assert np.abs(np.diff(p, axis=0)).max() <= np.abs(v).max() * dt * 1.05 + 1e-9
        assert np.abs(np.diff(v, axis=0)).max() <= np.abs(acc).max() * dt * 1.05 + 1e-9
    sample_rows = Timeline([a, b], ["", ""]).sample(plan["rate_hz"])
    assert np.allclose(sample_rows.pose, trajectory_of(plan).pose, atol=2e-9)


def test_stop_request_and_request_errors(planned):
    """A ``stop`` from a moving start is a checked Ruckig stop ending at rest; a bad request
    names its field."""
    planner = planned[0]
    x = planner.kin.nominal
    pose = lambda b: {"p": x[7 * b : 7 * b + 3].tolist(), "q": x[7 * b + 3 : 7 * b + 7].tolist()}
    start = {"hip": pose(0), "foot1": pose(1), "foot2": pose(2), "hip_v": [0.1, -0.05, 0.02, 0.0, 0.0, 0.05]}
    plan = planner.plan_step({"id": "halt", "kind": "stop", "start": start})
    assert plan["status"] == "ok" and plan["checks"]["ok"] and plan["id"] == "halt"
    assert plan["solver"]["name"] == "ruckig"
    assert [p["name"] for p in plan["phases"]] == ["stop"] and plan["phases"][0]["moving"] == ["hip"]
    v = _a(plan, "platforms", "hip", "v")
    assert np.allclose(v[0], start["hip_v"], atol=1e-9) and np.abs(v[-1]).max() < 1e-9
    assert np.abs(_a(plan, "platforms", "foot1", "v")).max() == 0.0  # the feet stand
    print(f"stop from 0.11 m/s: {plan['t'][-1]:.3f} s")
    from planner.requests import InvalidRequest

    with pytest.raises(InvalidRequest) as err:
        planner.plan_step({"kind": "straight", "length": 0.5, "duraton": 3.0})
    assert err.value.code == "invalid_request" and err.value.details["field"] == "duraton"


def test_a_retimed_step_skips_the_optimizers_check_and_a_kept_timing_gets_it(retiming_model, monkeypatch):
    """``check=False`` returns the solution unchecked; the same call with ``check=True`` reuses
    it and checks it. When the retiming fails, the plan keeps the optimizer's timing, checked.
    (On the model without jerk bounds: with them no step is retimed, tests/test_jerk_bounded_ocp.py.)"""
    import planner.api as api
    from planner.api import Planner
    from planner.optimization.planner import nominal_stance
    from planner.timing.toppra import RetimeFailed

    planner = Planner(retiming_model)
    start = nominal_stance(planner.kin)
    bare = planner.steps.plan("straight", start, length=0.3, check=False)
    assert bare.verification is None and bare.trajectory is None
    checked = planner.steps.plan("straight", start, length=0.3)
    assert checked.solver is bare.solver and checked.verification.ok  # (no re-solve)

    def no_law(*args, **kwargs):
        raise RetimeFailed("TOPP-RA found no parametrization of the path within the limits", limit="path",
                           where="toppra")

    checks = []
    plan_step_of = planner.steps.plan

    def recording(*args, **kwargs):
        checks.append(kwargs.get("check", True))
        return plan_step_of(*args, **kwargs)

    monkeypatch.setattr(planner.steps, "plan", recording)
    retimed = planner.plan_step({"kind": "straight", "length": 0.3})
    assert checks == [False] and retimed["checks"]["ok"]  # the retimed step's check only
    assert retimed["t"][-1] < sum(p.duration for p in checked.plan.phases)
    checks.clear()
    monkeypatch.setattr(api, "retime", no_law)
    plan = planner.plan_step({"kind": "straight", "length": 0.3})
    assert checks == [False, True]  # no retiming: the optimizer's timing, checked
    assert plan["status"] == "ok" and plan["checks"]["ok"]
    assert plan["t"][-1] == pytest.approx(sum(p.duration for p in checked.plan.phases), abs=1e-9)


def test_a_bug_in_a_gaits_step_says_which_step(planned, monkeypatch):
    """An exception that is not a PlannerError (a bug) is not caught, but it carries the
    gait's step in a note (the service's ``internal`` reply shows it)."""
    planner = planned[0]
    calls = []

    def second_step_fails(req, state, rate_hz):
        calls.append(req["kind"])
        if len(calls) == 2:
            raise ZeroDivisionError("a bug")
        return real(req, state, rate_hz)

    real = planner._step_segments
    monkeypatch.setattr(planner, "_step_segments", second_step_fails)
    gait = {"steps": [{"kind": "stop"}, {"kind": "stop"}]}
    with pytest.raises(ZeroDivisionError) as err:
        planner.gait_timeline(gait)
    assert err.value.__notes__ == ["in steps[1] of the gait"]
