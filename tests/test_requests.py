"""Step-request and gait validation: every malformed class names its field, defaults are
filled as the contract says, and normalising is idempotent."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.kinematics.robot import nominal_pose
from planner.optimization.phases import phases_for
from planner.optimization.planner import nominal_stance
from planner.requests import (
    MAX_PAYLOAD_BYTES,
    STEP_KINDS,
    InvalidRequest,
    hip_height_range,
    normalize_gait,
    normalize_step,
)

POSE = {"p": [0.1, 0.0, 1.05], "q": [0.0, 0.0, 0.0, 1.0]}


def field_of(payload, model, gait: bool = False) -> str:
    with pytest.raises(InvalidRequest) as err:
        (normalize_gait if gait else normalize_step)(payload, model)
    assert err.value.code == "invalid_request"
    assert err.value.details["field"] in str(err.value)
    return err.value.details["field"]


def test_defaults_follow_the_contract(model):
    r = normalize_step({"kind": "straight", "length": 0.5, "id": "x1"}, model)
    assert r["id"] == "x1" and r["duration"] is None and r["rate_hz"] == 200.0
    assert r["hip_height"] == model.nominal_hip_height and r["lead_foot"] == 1
    assert r["options"] == {"solver": "ipopt", "load_split": "qp", "retime": False, "time_limit_s": None}
    x = nominal_pose(model)
    assert np.allclose(r["start"]["hip"]["p"] + r["start"]["hip"]["q"], x[0:7])
    assert np.allclose(r["start"]["foot2"]["p"] + r["start"]["foot2"]["q"], x[14:21])
    assert r["start"]["foot1_v"] == [0.0] * 6
    assert "id" not in normalize_step('{"kind": "stop"}', model)
    # bytes and str payloads give the same
    assert normalize_step(json.dumps(r).encode(), model) == r


def test_lead_foot_defaults_agree_with_the_phases(model, kin):
    start = nominal_stance(kin)
    for kind, length in (("straight", 0.4), ("straight", -0.4), ("side", 0.3), ("side", -0.3)):
        r = normalize_step({"kind": kind, "length": length}, model)
        plan = phases_for(model, kind, start, length=length)
        first_swing = next(p for p in plan.phases if p.support != "both").swing_foot
        assert r["lead_foot"] == first_swing, (kind, length)
    turn = normalize_step({"kind": "turn", "angle": 0.5}, model)
    plan = phases_for(model, "turn", start, angle=0.5)
    assert turn["lead_foot"] == next(p for p in plan.phases if p.support != "both").swing_foot


def test_hip_height_defaults_and_range(model):
    lo, hi = hip_height_range(model)
    assert lo < model.nominal_hip_height < hi
    start = normalize_step({"kind": "stop"}, model)["start"]
    start["hip"]["p"][2] = 1.0
    assert normalize_step({"kind": "straight", "length": 0.2, "start": start}, model)["hip_height"] == 1.0
    stand = normalize_step({"kind": "stand", "target": {"hip": POSE}}, model)
    assert stand["hip_height"] == 1.05
    assert field_of({"kind": "straight", "length": 0.2, "hip_height": hi + 0.1}, model) == "hip_height"
    assert field_of({"kind": "stand", "target": {"hip": POSE}, "hip_height": 1.0}, model) == "hip_height"


@pytest.mark.parametrize(
    "payload, field",
    [
        (b"{not json", "payload"),
        (b"\xff\xfe", "payload"),
        ("[1, 2]", "payload"),
        ('{"kind": "stop", "kind": "stop"}', "kind"),
        ({"kind": "straight", "length": 0.5, "lenght": 0.5}, "lenght"),
        ({"length": 0.5}, "kind"),
        ({"kind": "hop"}, "kind"),
        ({"kind": 3}, "kind"),
        ({"kind": "straight"}, "length"),
        ({"kind": "turn"}, "angle"),
        ({"kind": "swing"}, "target"),
        ({"kind": "swing", "target": {"foot": 1}}, "target.pose"),
        ({"kind": "swing", "target": {"foot": 3, "pose": POSE}}, "target.foot"),
        ({"kind": "shift", "target": {}}, "target.hip"),
        ({"kind": "custom", "target": {"phases": []}}, "target.phases"),
        ({"kind": "custom", "target": {"phases": [{"support": "both"}]}}, "target.phases[0].duration"),
        ({"kind": "custom", "target": {"phases": [{"support": "air", "duration": 1}]}}, "target.phases[0].support"),
        ({"kind": "straight", "length": "0.5"}, "length"),
        ({"kind": "straight", "length": True}, "length"),
        ({"kind": "straight", "length": float("nan")}, "length"),
        ('{"kind": "straight", "length": Infinity}', "length"),
        ('{"kind": "straight", "length": 1e999}', "length"),
        ({"kind": "straight", "length": 6.0}, "length"),
        ({"kind": "side", "length": -5.5}, "length"),
        ({"kind": "turn", "angle": 13.0}, "angle"),
        ({"kind": "straight", "length": 0.5, "duration": -1.0}, "duration"),
        ({"kind": "straight", "length": 0.5, "duration": 0}, "duration"),
        ({"kind": "straight", "length": 0.5, "duration": 1e-300}, "duration"),
        ({"kind": "custom", "target": {"phases": [{"support": "both", "duration": 1e-4}]}}, "target.phases[0].duration"),
        ({"kind": "straight", "length": 0.5, "rate_hz": 0.5}, "rate_hz"),
        ({"kind": "straight", "length": 0.5, "rate_hz": 2001}, "rate_hz"),
        ({"kind": "straight", "length": 0.5, "lead_foot": 3}, "lead_foot"),
        ({"kind": "straight", "length": 0.5, "angle": 0.1}, "angle"),
        ({"kind": "straight", "length": 0.5, "id": 7}, "id"),
        ({"kind": "straight", "length": 0.5, "options": {"solver": "snopt"}}, "options.solver"),
        ({"kind": "straight", "length": 0.5, "options": {"retime": 1}}, "options.retime"),
        ({"kind": "straight", "length": 0.5, "options": {"time_limit_s": -2}}, "options.time_limit_s"),
        ({"kind": "straight", "length": 0.5, "options": {"speed": 2}}, "options.speed"),
        ({"kind": "straight", "length": 0.5, "id": "a\x7fb"}, "id"),
        ({"kind": "straight", "length": 0.5, "id": "a\u2028b"}, "id"),
        ({"kind": "straight", "length": 0.5, "id": "a\x85b"}, "id"),
        # (JSON text: a key given twice names its whole path; a literal Python cannot read)
        ('{"kind": "straight", "length": 0.3, "options": {"solver": "ipopt", "solver": "fatrop"}}', "options.solver"),
        ('{"kind": "straight", "kind": "side", "length": 0.3}', "kind"),
        ('{"kind": "straight", "length": ' + "1" * 5000 + "}", "payload"),
        ({"kind": "stop", "start": {"hip": POSE, "foot1": POSE}}, "start.foot2"),
        ({"kind": "stop", "start": {"hip": {"p": [0, 0, 1.07], "q": [0, 0, 0, 0]}, "foot1": POSE, "foot2": POSE}},
         "start.hip.q"),
        ({"kind": "stop", "start": {"hip": {"p": [0, 0, 1.07], "q": [0, 0, 0, 2]}, "foot1": POSE, "foot2": POSE}},
         "start.hip.q"),
        ({"kind": "stop", "start": {"hip": {"p": [0, 0], "q": [0, 0, 0, 1]}, "foot1": POSE, "foot2": POSE}},
         "start.hip.p"),
        ({"kind": "stop", "start": {"hip": POSE, "foot1": POSE, "foot2": POSE, "hip_v": [0] * 5}}, "start.hip_v"),
        ({"kind": "stop", "start": {"hip": {"p": [0, 0, 2.5], "q": [0, 0, 0, 1]}, "foot1": POSE, "foot2": POSE}},
         "start.hip.p"),
    ],
)
def test_malformed_requests_name_the_field(model, payload, field):
    if isinstance(payload, dict):
        payload = json.dumps(payload, allow_nan=True)
    assert field_of(payload, model) == field


def test_oversize_payload_is_refused(model):
    big = json.dumps({"kind": "stop", "id": "x" * (MAX_PAYLOAD_BYTES + 10)})
    assert field_of(big.encode(), model) == "payload"
    assert field_of(big, model) == "payload"


def test_pose_close_to_unit_is_normalised(model):
    q = [0.0, 0.0, 0.0, 1.004]
    r = normalize_step({"kind": "shift", "target": {"hip": {"p": [0, 0, 1.05], "q": q}}}, model)
    assert math.isclose(sum(c * c for c in r["target"]["hip"]["q"]), 1.0, rel_tol=1e-12)


def test_gait_defaults_and_field_paths(model):
    g = normalize_gait({"rate_hz": 100, "options": {"solver": "fatrop"}, "id": "g",
                        "steps": [{"kind": "straight", "length": 0.7},
                                  {"kind": "stand", "target": {"hip": POSE}},
                                  {"kind": "turn", "angle": 0.5, "options": {"retime": True}}]}, model)
    assert g["id"] == "g" and [s["rate_hz"] for s in g["steps"]] == [100.0] * 3
    assert "start" in g["steps"][0] and "start" not in g["steps"][1]
    assert g["steps"][2]["options"] == {"solver": "fatrop", "load_split": "qp", "retime": True, "time_limit_s": None}
    assert g["steps"][2]["hip_height"] == 1.05  # the stand's height carries on
    assert normalize_gait(g, model) == g
    assert field_of({"steps": []}, model, gait=True) == "steps"
    assert field_of({}, model, gait=True) == "steps"
    assert field_of({"steps": [{"kind": "stop"}], "pace": 1}, model, gait=True) == "pace"
    bad = {"steps": [{"kind": "stop"}, {"kind": "stop"}, {"kind": "straight", "length": 9}]}
    assert field_of(bad, model, gait=True) == "steps[2].length"
    bad = {"steps": [{"kind": "stop"}, {"kind": "stop", "rate_hz": 50}]}
    assert field_of(bad, model, gait=True) == "steps[1].rate_hz"
    start = normalize_step({"kind": "stop"}, model)["start"]
    bad = {"steps": [{"kind": "stop"}, {"kind": "stop", "start": start}]}
    assert field_of(bad, model, gait=True) == "steps[1].start"
    assert field_of({"steps": [3]}, model, gait=True) == "steps[0]"


# --------------------------------------------------------------------------------------
# generated requests: valid ones normalise idempotently, anything else names a field

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
anything = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)
valid_step = st.one_of(
    st.fixed_dictionaries({"kind": st.sampled_from(["straight", "side"]), "length": st.floats(-2, 2)},
                          optional={"duration": st.floats(0.5, 20), "lead_foot": st.sampled_from([1, 2]),
                                    "rate_hz": st.floats(1, 2000), "id": st.text(max_size=20)}),
    st.fixed_dictionaries({"kind": st.just("turn"), "angle": st.floats(-6, 6)},
                          optional={"hip_height": st.floats(1.0, 1.2)}),
    st.fixed_dictionaries({"kind": st.just("stand"),
                           "target": st.fixed_dictionaries({"hip": st.fixed_dictionaries(
                               {"p": st.tuples(finite.filter(lambda v: abs(v) < 1), st.just(0.0),
                                               st.floats(1.0, 1.2)).map(list),
                                "q": st.just([0.0, 0.0, 0.0, 1.0])})})}),
)


@settings(max_examples=150, deadline=None)
@given(valid_step)
def test_valid_requests_normalise_idempotently(model, request):
    try:
        r = normalize_step(request, model)
    except InvalidRequest as exc:  # e.g. an id with control characters
        assert exc.details["field"] == "id"
        return
    assert normalize_step(r, model) == r
    assert normalize_step(json.dumps(r), model) == r


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(["kind", "length", "angle", "target", "duration", "hip_height",
                                        "lead_foot", "start", "rate_hz", "options", "id", "extra"]),
                       anything | st.sampled_from(STEP_KINDS), max_size=6))
def test_arbitrary_payloads_are_accepted_or_name_a_field(model, payload):
    try:
        normalize_step(payload, model)
    except InvalidRequest as exc:
        assert isinstance(exc.details["field"], str) and exc.details["field"]


def test_a_key_given_twice_in_a_gait_names_its_step(model):
    text = '{"steps": [{"kind": "straight", "length": 0.3}, {"kind": "straight", "length": 0.3, "id": "a", "id": "b"}]}'
    with pytest.raises(InvalidRequest) as err:
        normalize_gait(text, model)
    assert err.value.details["field"] == "steps[1].id"


def test_printable_ids_are_kept(model):
    for rid in ("step-ü-7", "é", "🦿 walk"):
        assert normalize_step({"kind": "straight", "length": 0.3, "id": rid}, model)["id"] == rid
