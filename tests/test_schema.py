"""The step request's schema (planner.schema) is the one its users read: request validation,
the kinds' phases, the step planner and the command line's flags agree with it field by field."""

from __future__ import annotations

import argparse

import pytest

from planner import schema
from planner.kinematics.robot import RobotKinematics
from planner.model import load
from planner.optimization.phases import InvalidStep, phases_for
from planner.optimization.planner import nominal_stance
from planner.requests import InvalidRequest, normalize_step

FOOT1 = {"p": [0.05, -0.211, 0.0], "q": [0.0, 0.0, 0.0, 1.0]}
HIP = {"p": [0.05, 0.0, 1.05], "q": [0.0, 0.0, 0.0, 1.0]}
#: a value each field may take (in the request's units)
VALUES = {"length": 0.2, "angle": 0.3, "distance": 1.0, "lateral": 0.0, "step_length": 0.3, "duration": 4.0,
          "hip_height": 1.05, "lead_foot": 1}
#: what each kind needs, besides ``kind``
MINIMAL = {"walk": {"distance": 1.0}, "straight": {"length": 0.2}, "side": {"length": 0.2}, "turn": {"angle": 0.3},
           "swing": {"target": {"foot": 1, "pose": FOOT1}}, "shift": {"target": {"hip": HIP}},
           "stand": {"target": {"hip": HIP}}, "stop": {},
           "custom": {"target": {"phases": [{"support": "both", "duration": 1.0, "hip_pose": HIP}]}}}
EVERY_FIELD = sorted({f for k in schema.STEP_KINDS for f in schema.kind_fields(k)})


@pytest.fixture(scope="module")
def model():
    return load()


def test_one_dataclass_per_kind_with_its_literal_kind():
    assert tuple(schema.STEP_TYPES) == schema.STEP_KINDS
    for kind, typ in schema.STEP_TYPES.items():
        assert typ.kind == kind and issubclass(typ, schema.StepRequest)
        assert set(schema.required_fields(kind)) <= set(schema.kind_fields(kind))
    assert set(EVERY_FIELD) == set(schema.FIELD_DOCS)


@pytest.mark.parametrize("kind", schema.STEP_KINDS)
def test_validation_accepts_exactly_the_kinds_fields(model, kind):
    """Each field the schema gives a kind is accepted for it; every other kind field is refused
    by name; each required field, left out, is named as missing."""
    base = {"kind": kind, **MINIMAL[kind]}
    assert normalize_step(base, model)["kind"] == kind
    for name in EVERY_FIELD:
        value = MINIMAL[kind].get(name, VALUES.get(name, MINIMAL["swing"]["target"]))
        if name in schema.kind_fields(kind):
            normalize_step({**base, name: value}, model)
        else:
            with pytest.raises(InvalidRequest, match="does not apply") as err:
                normalize_step({**base, name: value}, model)
            assert err.value.details["field"] == name
    for name in schema.required_fields(kind):
        with pytest.raises(InvalidRequest, match="missing") as err:
            normalize_step({k: v for k, v in base.items() if k != name}, model)
        assert err.value.details["field"] == name


@pytest.mark.parametrize("kind", ["straight", "side", "turn", "swing", "shift", "stand", "custom"])
def test_the_phases_apply_the_same_schema(model, kind):
    """phases_for refuses a field that does not apply to the kind, and one the kind needs,
    naming it as validation does."""
    start = nominal_stance(RobotKinematics(model))
    alien = next(f for f in ("length", "angle", "lead_foot", "duration") if f not in schema.kind_fields(kind))
    with pytest.raises(InvalidStep) as err:
        phases_for(model, kind, start, **{alien: 1.0})
    assert err.value.details["field"] == alien
    for name in schema.required_fields(kind):
        with pytest.raises(InvalidStep) as err:
            phases_for(model, kind, start)
        assert err.value.details["field"] == name


def test_a_normalised_request_reads_back_as_its_typed_request(model):
    req = normalize_step({"kind": "straight", "length": 0.25, "duration": 4.0}, model)
    typed = schema.StepRequest.from_fields(req)
    assert isinstance(typed, schema.StraightStep)
    assert typed.fields() == {"length": 0.25, "duration": 4.0, "hip_height": req["hip_height"], "lead_foot": 1}
    with pytest.raises(TypeError):
        schema.StraightStep()  # (a straight step needs its length)


def test_the_command_line_has_a_flag_for_every_kind_field():
    from planner.cli import build_parser

    parser = build_parser()
    request = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices["request"]
    step = next(a for a in request._actions if isinstance(a, argparse._SubParsersAction)).choices["step"]
    dests = {a.dest for a in step._actions}
    assert set(EVERY_FIELD) - {"target"} <= dests and "target" in dests
    args = step.parse_args(["--kind", "walk", "--distance", "1.5", "--step-length", "0.3", "--lead-foot", "2"])
    assert (args.distance, args.step_length, args.lead_foot) == (1.5, 0.3, 2)
    assert type(args.lead_foot) is int and type(args.distance) is float
